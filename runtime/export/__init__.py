"""What leaves the runtime: MJCF, the controller as C, animations and figures."""
