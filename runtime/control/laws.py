"""The paper's observer-based controller, written once on CasADi SX symbols (§III).

Everything here builds SX expressions from the *generated* model functions
(``generated/casadi/qrm_casadi.py``: ``locked_map`` N, ``shape_mass_matrix`` M_S,
``shape_coriolis_matrix`` C_S (Christoffel), ``system_com`` ...); no model equation
is typed here.  The closed loop (runtime.simulation.loop) evaluates or compiles these
expressions; the same graph is used by the C loop and by the Python reference.

Pieces (paper equation numbers) and where they live in runtime.control:
  * locked law       u_ct = m g e3 - tau_hat + m x1d'' - m lambda_l e_x1' - K_l S_l   (eq. ps_locked_ctrl, z up)
  * observer         tau_hat, z' (eqs. error estimation, OB dynamics): observer.py
  * desired attitude roll/pitch from u_ct (eqs. pitch desired / roll desired) with a
                     yaw chosen by ``yaw`` ("measured": the vehicle's yaw, "desired": the
                     reference yaw, as printed in the paper).
  * shape law        tau_S = C_S(-lambda_s e_y1 + y1d') - N^T tau_hat + M_S y1d''
                             - M_S lambda_s e_y1' - K_s S_s                            (eq. ps_shape_ctrl)
                     C_S's products: coriolis.py
  * vehicle map      u_t = <u_ct, R0 e3>,  [u_Phi; u_Theta] = tau_S - N^T (u_t R0 e3)  (tau_bar, §II-D)
                     tau_b = T(Phi)^-T u_Phi,  rotor speeds from Remark 2's mixer: mixer.py
  * limits           ``saturation``: rotor speeds clipped to [0, max_rotor_speed], joint
                     torques to +- each joint's torque limit (mixer.py); the desired attitude
                     uses max(<u_ct, e3>, 0.1 m g).  Logged as ``limits`` (LIMIT_FIELDS).
  * PD baseline      ``law="pd"``: the same locked PD (no observer) and attitude generation,
                     tau_S = -K_s S_s without model terms.  docs/robustness.md.
Gains: gains.py (Theorem 1's conditions: stability.py); options and their checks: options.py.

The desired-attitude derivatives y1d', y1d'' (docs/paper-errata.md, item 6) are
obtained by forward automatic differentiation of u_ct along the controller's
own model of the closed-loop vector field (``attitude_derivatives="analytic"``):
x1' = x2, x2' = (u_t R0 e3 + tau_hat)/m - g e3 (the disturbance replaced by its
estimate), z' from the observer, Phi' measured.  u_ct' needs x'', u_ct'' the jerk;
neither needs an angular acceleration, so there is no algebraic loop.  The one
term that does, the measured yaw's acceleration in y1d'', is predicted from the
shape dynamics in which the M_S y1d'' feed-forward cancels exactly
(``_yaw_acceleration``).  docs/controller.md has the derivation and numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca

from qrm_toolchain.runtime.control.coriolis import coriolis_products
from qrm_toolchain.runtime.control.frames import E3, YAW, rotation_zyx
from qrm_toolchain.runtime.control.gains import gain_matrix, gain_vector, symbolic_gains
from qrm_toolchain.runtime.control.input_law import LawState, input_law
from qrm_toolchain.runtime.control.lqr import lqr_law
from qrm_toolchain.runtime.control.mixer import NO_ACTUATORS, Actuation, vehicle_inputs
from qrm_toolchain.runtime.control.observer import disturbance_estimate, observer_dynamics
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
from qrm_toolchain.runtime.control.references import COM_COLUMNS, ORDERS
from qrm_toolchain.runtime.model.qrm_model import QRMModel

# The desired attitude needs <u_ct, e3> > 0 (paper eqs. pitch/roll desired divide by it).
# Below this fraction of m g the vertical component is floored for the attitude only
# (docs/robustness.md, "Limits and state checks"); the paper's missions never reach it.
MIN_VERTICAL_FRACTION = 0.1
# The log field "limits" (3): rotors outside [0, max_rotor_speed], joints over their
# torque limit, vertical floor active (0/1).  Counted whether or not saturation is on.
LIMIT_FIELDS = ("rotors_saturated", "joints_saturated", "vertical_floor")


# --------------------------------------------------------------------------- locked law
def locked_law(model: QRMModel, x1, x2, z, phi, refs, p, opts: ControllerOptions) -> dict:
    """u_ct, tau_hat, the applied locked force u_t R0 e3, z' and the model's x2'
    (eq. ps_locked_ctrl with the observer of observer.py).

    refs = [x1d, x1d', x1d'', ...] (3-vectors).  Returns SX expressions."""
    g = opts.gains
    m = model.mass(p)
    grav = model.gravity_acceleration(p)
    lam = gain_matrix(g.lambda_l)
    Kl = gain_matrix(g.K_l)
    x1d, x1dd, x1ddd = refs[0], refs[1], refs[2]
    e1 = x1 - x1d
    e2 = x2 - x1dd
    S_l = e2 + lam @ e1
    # Without the observer (and for the PD law) this is the gravity-compensated PD
    # u_ct = m g e3 + m x1d'' - (K_l + m lambda_l) e' - K_l lambda_l e.
    tau_hat = disturbance_estimate(z, S_l, m, opts)
    u_ct = m * grav * E3 - tau_hat + m * x1ddd - m * (lam @ e2) - Kl @ S_l
    r3 = rotation_zyx(model, phi)[:, 2]
    u_t = ca.dot(u_ct, r3)
    tau_L = u_t * r3
    zdot = observer_dynamics(model, tau_L, tau_hat, e2, x1ddd, p, opts)
    x2dot = (tau_L + tau_hat) / m - grav * E3  # the controller's model, tau_d -> tau_hat
    return dict(
        u_ct=u_ct, tau_hat=tau_hat, S_l=S_l, u_t=u_t, tau_L=tau_L, zdot=zdot, x2dot=x2dot, e2=e2, x1dd=x1ddd, r3=r3
    )


# --------------------------------------------------------------------------- desired attitude
def desired_roll_pitch(u, yaw, floor=None):
    """Paper eqs. (pitch desired), (roll desired): invert R0 e3 = u/|u| at a given yaw.
    atan2 equals the paper's atan for <u, e3> > 0.  The formulas are undefined for
    <u, e3> <= 0 (a commanded downward acceleration above g would flip the vehicle
    through the Euler singularity): with ``floor`` the vertical component is taken as
    max(<u, e3>, floor) -- the thrust axis stays in the upper half-space."""
    uz = u[2] if floor is None else ca.fmax(u[2], floor)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    pitch = ca.atan2(cy * u[0] + sy * u[1], uz)
    roll = ca.atan2(ca.cos(pitch) * (sy * u[0] - cy * u[1]), uz)
    return ca.vertcat(roll, pitch)


def _uct_derivatives(model: QRMModel, opts: ControllerOptions):
    """A Function (x1, x2, z, phi, phid, R[5]) -> u_ct, u_ct', u_ct'' by forward AD along
    the controller's model of the closed loop (no finite differences, no filter)."""
    x1, x2, z, phi, phid = (ca.SX.sym(n, 3) for n in ("x1", "x2", "z", "phi", "phid"))
    R = [ca.SX.sym(f"r{k}", 3) for k in range(ORDERS)]  # x1d and its derivatives 1..4
    P = ca.SX.sym("p", model.n_params)
    extra = []
    if opts.gains.symbolic:  # the gains become this Function's input too
        G, Gv = symbolic_gains(model.ns)
        opts, extra = replace(opts, gains=G), [Gv]
    locked = locked_law(model, x1, x2, z, phi, R, P, opts)
    var = ca.vertcat(x1, x2, z, phi, *R[:4])
    direction = ca.vertcat(x2, locked["x2dot"], locked["zdot"], phid, *R[1:ORDERS])
    u1 = ca.jtimes(locked["u_ct"], var, direction)
    # u_ct' depends on the attitude (through x2', z') but not on its rate: the
    # second derivative needs no angular acceleration.  Checked, not assumed.
    if ca.depends_on(u1, phid):
        raise AssertionError("u_ct' depends on the attitude rate: u_ct'' would need Phi''")
    u2 = ca.jtimes(u1, var, direction)
    return ca.Function("uct_derivatives", [x1, x2, z, phi, phid, ca.vertcat(*R), P, *extra], [locked["u_ct"], u1, u2])


def _roll_pitch_derivatives():
    """(u, yaw, u', yaw', u'', yaw'', floor) -> (roll, pitch) and its first two time
    derivatives (floor: the vertical floor of desired_roll_pitch)."""
    v, v1, v2 = ca.SX.sym("v", 4), ca.SX.sym("v1", 4), ca.SX.sym("v2", 4)
    floor = ca.SX.sym("floor")
    h = desired_roll_pitch(v[0:3], v[3], floor)
    h1 = ca.jtimes(h, v, v1)
    h2 = ca.jtimes(h1, ca.vertcat(v, v1), ca.vertcat(v1, v2))
    return ca.Function("roll_pitch_derivatives", [v, v1, v2, floor], [h, h1, h2])


def _desired_shape(opts: ControllerOptions, q, qd, u_ct_series, rows, floor):
    """y1d, y1d' and y1d'' as a function of the yaw's acceleration: roll and pitch from
    u_ct and its derivatives u_ct_series (eqs. pitch desired / roll desired), yaw and joints
    from their reference rows (orders 0..2)."""
    u_ct, u1, u2 = u_ct_series
    yaw, yaw1 = (q[YAW], qd[YAW]) if opts.yaw == "measured" else (rows[0][0], rows[1][0])
    hfun = _roll_pitch_derivatives()
    rp, rp1, _ = hfun(ca.vertcat(u_ct, yaw), ca.vertcat(u1, yaw1), ca.SX.zeros(4), floor)
    if opts.attitude_derivatives == "none":
        rp1 = ca.SX.zeros(2)

    def roll_pitch_acceleration(yaw2):
        return hfun(ca.vertcat(u_ct, yaw), ca.vertcat(u1, yaw1), ca.vertcat(u2, yaw2), floor)[2]

    return ca.vertcat(rp, rows[0]), ca.vertcat(rp1, rows[1]), roll_pitch_acceleration


# --------------------------------------------------------------------------- shape law
@dataclass(frozen=True)
class _ShapeTracking:
    """The shape coordinates zeta = [Phi; Theta] against their desired y1d: zeta, zeta',
    e_y1 = zeta - y1d, e_y1', S_s = e_y1' + lambda_s e_y1, y1d', and the reference rows of
    yaw and joints (orders 0..2)."""

    zeta: ca.SX
    zeta_dot: ca.SX
    e: ca.SX
    e_dot: ca.SX
    S_s: ca.SX
    ref_dot: ca.SX
    rows: list


def _shape_law(
    model: QRMModel, track: _ShapeTracking, N, locked: dict, p, opts: ControllerOptions, roll_pitch_acceleration
):
    """tau_S = C_S(-lambda_s e_y1 + y1d') - N^T tau_hat + M_S y1d'' - M_S lambda_s e_y1'
    - K_s S_s (eq. ps_shape_ctrl) and y1d''."""
    M_S = model.functions["shape_mass_matrix"](track.zeta, p)
    C_S = coriolis_products(model, track.zeta, track.zeta_dot, p, N)
    lam_s = gain_matrix(opts.gains.lambda_s)
    K_s = gain_matrix(opts.gains.K_s)
    # tau_S without its M_S y1d'' feed-forward (that term is added below).
    tau_S0 = (
        C_S(-lam_s @ track.e + track.ref_dot) - N.T @ locked["tau_hat"] - M_S @ (lam_s @ track.e_dot) - K_s @ track.S_s
    )
    if opts.attitude_derivatives == "none":
        rp2 = ca.SX.zeros(2)
    else:
        yaw2 = (
            _yaw_acceleration(M_S, C_S, N, tau_S0, track.zeta_dot, locked["tau_hat"], track.rows[2][0])
            if opts.yaw == "measured"
            else track.rows[2][0]
        )
        rp2 = roll_pitch_acceleration(yaw2)
    y1d_ddot = ca.vertcat(rp2, track.rows[2])
    return tau_S0 + M_S @ y1d_ddot, y1d_ddot


def _yaw_acceleration(M_S, C_S, N, tau_S0, zeta_dot, tau_hat, yaw_d_ddot):
    """The measured yaw's acceleration, predicted by the controller's shape model.

    With tau_S = tau_S0 + M_S y1d'' the shape dynamics M_S zeta'' + C_S zeta' =
    tau_S + N^T tau_dL give zeta'' = M_S^-1 (tau_S0 + N^T tau_dL - C_S zeta') + y1d''.
    y1d'' enters zeta'' only through itself, so the yaw row of y1d'' is the reference
    yaw's psi_d'' and no loop through the roll/pitch rows arises; tau_dL -> tau_hat."""
    w = ca.solve(M_S, tau_S0 + N.T @ tau_hat - C_S(zeta_dot))
    return w[2] + yaw_d_ddot


# --------------------------------------------------------------------------- the law
def control_law(
    model: QRMModel, q, qd, z, ref, p, opts: ControllerOptions, actuation: Actuation = NO_ACTUATORS, held=None
) -> dict:
    """The whole controller as SX expressions of the measured state.

    q, qd: generalized coordinates and velocities (nq); z: observer state (3);
    ref: [x1d, x1d', x1d'', x1d''', x1d''''] (15, CoM reference and derivatives)
         followed by the references of model.reference_names (yaw and every joint), orders
         0, 1, 2 (3 (1 + n));
    p: the controller's model parameters (may differ from the plant's).
    opts.law = "ndobc": eqs. ps_locked_ctrl, error estimation, OB dynamics, ps_shape_ctrl;
    "pd": the baseline of docs/robustness.md (same locked PD and attitude generation,
    tau_S = -K_s S_s without model terms, no observer).
    actuation: the [actuators] the mixer and the limits use (runtime.control.mixer.Actuation).
    Returns tau (nq, the generalized force the vehicle applies), zdot and logged signals.
    "lqr": u = u* - K (x - x_ref) (runtime.control.lqr).
    "nmpc": the inputs ``held`` (4 + n: rotor thrusts, joint torques) that the NMPC computed at
    the start of the control period (runtime.control.nmpc), with the observer running.
    """
    if opts.law == "lqr":
        return lqr_law(model, q, qd, ref, p, opts, actuation)
    if opts.law == "nmpc":
        if held is None:
            raise ControllerConfigError(
                "law = 'nmpc': solves a QP each control period (runtime.control.nmpc); "
                "qrm export-controller exports the ndobc and pd laws only"
            )
        if actuation.actuators is None:
            raise ControllerConfigError(
                "law = 'nmpc': needs the model file's [actuators] (its inputs are rotor thrusts)"
            )
        return input_law(model, LawState(q, qd, z, ref, (0.0, 0.0)), held, p, opts, actuation)
    F = model.functions
    nr = 1 + model.n_joints
    zeta, zeta_dot = q[3:], qd[3:]
    phi, phid = q[3:6], qd[3:6]
    x1 = F["system_com"](q, p)
    x2 = F["system_com_jacobian"](q, p) @ qd
    R = [ref[3 * k : 3 * k + 3] for k in range(ORDERS)]
    rows = [ref[COM_COLUMNS + nr * k : COM_COLUMNS + nr * (k + 1)] for k in range(3)]  # yaw, joints: orders 0..2

    locked = locked_law(model, x1, x2, z, phi, R, p, opts)
    gains_in = [gain_vector(opts.gains)] if opts.gains.symbolic else []
    u_ct, u1, u2 = _uct_derivatives(model, opts)(x1, x2, z, phi, phid, ref[0:COM_COLUMNS], p, *gains_in)
    N = F["locked_map"](zeta, p)
    floor = MIN_VERTICAL_FRACTION * model.mass(p) * model.gravity_acceleration(p)
    y1d, y1d_dot, roll_pitch_acceleration = _desired_shape(opts, q, qd, (u_ct, u1, u2), rows, floor)
    e_y1 = zeta - y1d
    e_y1dot = zeta_dot - y1d_dot
    S_s = e_y1dot + gain_matrix(opts.gains.lambda_s) @ e_y1
    if opts.law == "pd":
        y1d_ddot = ca.vertcat(ca.SX.zeros(2), rows[2])
        tau_S = -gain_matrix(opts.gains.K_s) @ S_s
    else:
        track = _ShapeTracking(zeta, zeta_dot, e_y1, e_y1dot, S_s, y1d_dot, rows)
        tau_S, y1d_ddot = _shape_law(model, track, N, locked, p, opts, roll_pitch_acceleration)
    applied = vehicle_inputs(model, locked, tau_S, N, phi, p, opts, actuation)
    limits = ca.vertcat(applied.pop("rotors_saturated"), applied.pop("joints_saturated"), u_ct[2] < floor)
    return dict(
        applied,
        u_ct=u_ct,
        tau_hat=locked["tau_hat"],
        tau_S=tau_S,
        zeta_ref=y1d,
        zeta_ref_dot=y1d_dot,
        zeta_ref_ddot=y1d_ddot,
        NT_tau_hat=N.T @ locked["tau_hat"],
        eta_qm=x1,
        eta_qm_dot=x2,
        S_l=locked["S_l"],
        S_s=S_s,
        limits=limits,
    )
