"""What leaves the runtime: the MJCF (mjcf), the controller as C (controller_c), animations
(animation, drawn by scene) and figures (figures) of a logged run, whose arrays run_file loads and checks."""
