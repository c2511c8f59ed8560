"""The controller (paper §III) and the missions' references (§IV), one concept per module:

options     ControllerOptions: the [controller] table, its checks, the law's choices
gains       Table I's gains, the inertia-scaled defaults of another arm, the gain vector
stability   the theorem's gain conditions and the model bounds they use (Claim 1)
observer    the disturbance observer: tau_hat and z' (eqs. error estimation, OB dynamics)
laws        the locked and shape laws, the desired attitude, control_law (the whole law)
coriolis    the shape law's C_S products
mixer       Remark 2's mixer, the actuator limits, what the vehicle applies
frames      R0(Phi) and T(Phi) from the generated model
references  the reference trajectories (waypoints, blends, setpoints, polynomials)
trim        the plant's inputs (rotor thrusts, joint torques) and the hover trim, solved
linearization  the coupled plant's (A, B) from the derivative kernels; PBH controllability
lqr_options the LQR law's data: Bryson's tolerances (lqr_* keys) and the gain a run computes
lqr         the LQR law: the Riccati gain at the hover trim, u = u* - K (x - x_ref)
"""
