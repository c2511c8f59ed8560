"""The closed loop (plant + observer + controller + attitude derivatives) as one
CasADi SX graph, and the layout of its rows; runtime/simulation/driver.py generates an
RK4 step of it to C, compiles it with a C time loop and runs it over all steps
(ClosedLoop).  Every size comes from the model's QRMModel (runtime.model.shared): any arm.

Layout (nq = 6 + n coordinates, ns = 3 + n shape variables, nr = 1 + n shape references)
  state x   : plant state (2 nq, runtime.plant.dynamics) followed by the observer state z (3).
  ref row   : runtime.control.references.reference_columns(nr): end-effector target and shape
              references with derivatives 0..4; Algorithm 1 maps it to the CoM
              reference (and its derivatives, by forward AD) once per row.
  dist row  : [tau_dL (3), noise_q (nq), noise_qd (nq)] at that time (model.ndist; any
              functions of time, sampled).  The controller sees q + noise_q and
              qd + noise_qd; the plant integrates the true state.  Logged q, qd, eta_ee
              are true; the controller's signals (eta_qm, S_l, S_s, ...) are what it
              computes from the measurement.
  pp, pc    : plant and controller parameter vectors (the layout's param_names order);
              they are separate inputs so that model mismatch is a run-time choice.
  Options of the plant (runtime.plant.options: rotor dynamics, body drag, wind; off by default)
  add the rotor speeds to the state (after z), the wind velocity to the dist row (after
  the noise) and their coefficients to pp (after the model's); without them the graph is
  exactly the one above.
Each step of size h takes 2 s + 1 reference/disturbance rows (s = substeps) on the
grid t_k + j h / (2 s): RK4 needs the signals at the start, middle and end of each
substep.  The control is continuous in time (evaluated at every RK4 stage), as in
the paper's analysis; nothing is sampled-and-held.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.frames import rotation_zyx
from qrm_toolchain.runtime.control.laws import control_law
from qrm_toolchain.runtime.control.mixer import Actuation
from qrm_toolchain.runtime.control.options import ControllerOptions
from qrm_toolchain.runtime.control.references import COM_COLUMNS, ORDERS, reference_columns
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import dynamics as plant_mod
from qrm_toolchain.runtime.plant import options as physics


def log_fields(model: QRMModel, features: physics.Features = physics.NONE) -> tuple:
    """Logged signals (name, width), in log-row order; the plant options' own signals
    (runtime.plant.options.extra_log_fields) come last."""
    nq, ns = model.nq, model.ns
    return (
        ("q", nq),
        ("qd", nq),
        ("z", 3),
        ("tau", nq),
        ("thrust", 1),
        ("u_ct", 3),
        ("tau_hat", 3),
        ("tau_d", 3),
        ("tau_S", ns),
        ("tau_b", 3),
        ("rotor_speed_sq", 4),
        ("zeta_ref", ns),
        ("zeta_ref_dot", ns),
        ("zeta_ref_ddot", ns),
        ("NT_tau_hat", ns),
        ("NT_tau_d", ns),
        ("eta_qm", 3),
        ("eta_qm_dot", 3),
        ("eta_qm_ref", 3),
        ("eta_ee", 3),
        ("eta_ee_ref", 3),
        ("S_l", 3),
        ("S_s", ns),
        ("limits", 3),  # limits: runtime.control.laws.LIMIT_FIELDS
        ("chain_points", 3 * (model.n_joints + 2)),  # [eta0, joint origins, eta_ee], x y z each
        *physics.extra_log_fields(features),
    )


def log_width(model: QRMModel, features: physics.Features = physics.NONE) -> int:
    return sum(w for _, w in log_fields(model, features))


def split_log(log: np.ndarray, model: QRMModel, features: physics.Features = physics.NONE) -> dict:
    out, i = {}, 0
    for name, w in log_fields(model, features):
        out[name] = log[:, i : i + w] if w > 1 else log[:, i]
        i += w
    return out


def n_refs(model: QRMModel) -> int:
    """Shape references per row: yaw and every joint."""
    return len(model.reference_names)


def ref_width(model: QRMModel) -> int:
    return reference_columns(n_refs(model))


def derived_width(model: QRMModel) -> int:
    """Derived reference row: CoM reference and derivatives 0..4 (15), shape references
    orders 0..2 (3 nr), end-effector target (3, logged only)."""
    return COM_COLUMNS + 3 * n_refs(model) + 3


def full_dist_rows(model: QRMModel, dist, width: int | None = None) -> np.ndarray:
    """(n, 3) disturbance-only rows (or one 3-/ndist-vector) -> (n, ndist) rows with zero noise
    (width: the loop's row width, runtime.plant.options.dist_width; default model.ndist)."""
    d = np.atleast_2d(np.asarray(dist, dtype=float))
    if d.shape[1] == 3:
        d = np.hstack([d, np.zeros((d.shape[0], (model.ndist if width is None else width) - 3))])
    return np.ascontiguousarray(d)


# --------------------------------------------------------------------------- Algorithm 1
def com_reference_derivatives(model: QRMModel, ref, p):
    """Algorithm 1 with time derivatives: eta_qm^d = com_reference(eta_ee^d, zeta_d) and
    its derivatives 1..4, by nested forward AD along the reference's own derivatives.
    zeta_d = [0, 0, phi_y^d, joints^d]: the hover attitude (the desired roll and pitch
    depend on u_ct, which depends on eta_qm^d -- using them would be a loop)."""
    F, nr, ns = model.functions, n_refs(model), model.ns
    a = [ca.SX.sym(f"a{k}", 3 + ns) for k in range(ORDERS)]  # [ee; zeta] and derivatives
    P = ca.SX.sym("P", model.n_params)
    c = [F["com_reference"](a[0][0:3], a[0][3:], P)]
    for k in range(1, ORDERS):
        c.append(ca.jtimes(c[-1], ca.vertcat(*a[:k]), ca.vertcat(*a[1 : k + 1])))
    f = ca.Function("alg1", [ca.vertcat(*a), P], [ca.vertcat(*c)])
    rows = []
    for k in range(ORDERS):
        ee = ref[3 * k : 3 * k + 3]
        sh = ref[COM_COLUMNS + nr * k : COM_COLUMNS + nr * (k + 1)]
        rows.append(ca.vertcat(ee, 0, 0, sh))
    return f(ca.vertcat(*rows), p)


def reference_row_function(model: QRMModel, name: str = "qrm_alg1_rows") -> ca.Function:
    """ref row -> derived row.  Algorithm 1 depends on the reference only, not on the
    state, so it runs once per sample row instead of in every RK4 stage."""
    nr = n_refs(model)
    ref = ca.SX.sym("ref", ref_width(model))
    pc = ca.SX.sym("pc", model.n_params)
    out = ca.vertcat(com_reference_derivatives(model, ref, pc), ref[COM_COLUMNS : COM_COLUMNS + 3 * nr], ref[0:3])
    return ca.Function(name, [ref, pc], [ca.cse(out)], ["ref", "pc"], ["dref"])


# --------------------------------------------------------------------------- the graph
def closed_loop_function(
    model: QRMModel,
    plant: str,
    opts: ControllerOptions,
    actuators=None,
    features: physics.Features = physics.NONE,
    joint_torque=None,
) -> ca.Function:
    """f(x, dref, dist, pp, pc) -> (x', log row); dref: a derived reference row.
    features: the plant options compiled in (runtime.plant.options; NONE: the paper's plant);
    joint_torque: each joint's torque limit (None: actuators.max_joint_torque)."""
    nq = model.nq
    x = ca.SX.sym("x", physics.state_width(model, features))
    dref = ca.SX.sym("dref", derived_width(model))
    dist = ca.SX.sym("dist", physics.dist_width(model, features))
    pp = ca.SX.sym("pp", len(physics.plant_param_names(model, features)))
    # law "nmpc": pc carries the period's held inputs after the model's parameters (held_inputs)
    pc_full = ca.SX.sym("pc", model.n_params + held_inputs(model, opts))
    pc, held = pc_full[0 : model.n_params], pc_full[model.n_params :]
    pm = pp[0 : model.n_params] if features.any else pp  # the model's parameters
    F = model.functions
    q, qd = plant_mod.to_generalized(model, x[0 : 2 * nq], pm, plant)
    z = x[2 * nq : 2 * nq + 3]
    com_ref = dref[0:COM_COLUMNS]
    tau_d = dist[0:3]
    nd = COM_COLUMNS + 3 * n_refs(model)
    # The controller acts on the measurement; the plant below on the true state.
    c = control_law(
        model,
        q + dist[3 : 3 + nq],
        qd + dist[3 + nq : 3 + 2 * nq],
        z,
        dref[0:nd],
        pc,
        opts,
        Actuation(actuators, joint_torque, rotor_command=features.rotors),
        held if held.numel() else None,
    )
    tau, extra, sig_over = c["tau"], [], {}
    if features.drag:  # at eta0: generalized force [F; 0], i.e. part of tau_dL
        sig_over = _drag_signals(model, features, q, qd, dist, pp)
        tau_d = tau_d + sig_over["drag_force"]
    if features.rotors:
        rotor_signals = _rotor_signals(model, x, q, c, actuators, pp)
        tau = rotor_signals["tau"]
        extra.append(rotor_signals.pop("rotor_speed_dot"))
        sig_over.update(rotor_signals)
    if features.payload:  # a point mass at the end effector (coupled plant only)
        if plant != "coupled":
            raise ValueError(f"plant = {plant!r}: a payload needs the coupled plant")
        mp = dist[physics.payload_column(model, features)]
        x_plant = physics.payload_rhs(model, x[0 : 2 * nq], tau, tau_d, pm, mp)
        sig_over.update(payload_mass=mp)
    else:
        x_plant = plant_mod.rhs(plant)(model, x[0 : 2 * nq], tau, tau_d, pm)
    xdot = ca.vertcat(x_plant, c["zdot"], *extra)
    N_true = F["locked_map"](q[3:], pm)
    eta_ee = F["end_effector"](q, pm)
    sig = dict(
        c,
        q=q,
        qd=qd,
        z=z,
        thrust=c["u_t"],
        tau_d=tau_d,
        NT_tau_d=N_true.T @ tau_d,
        eta_qm_ref=com_ref[0:3],
        eta_ee=eta_ee,
        eta_ee_ref=dref[nd : nd + 3],
        chain_points=ca.vec(F["chain_points"](q, pm)),
    )
    sig.update(sig_over)
    sig.setdefault("rotor_speed_sq", ca.SX.zeros(4))
    log = ca.vertcat(*[sig[name] for name, _ in log_fields(model, features)])
    xdot, log = ca.cse([xdot, log])
    return ca.Function(
        "closed_loop", [x, dref, dist, pp, pc_full], [xdot, log], ["x", "dref", "dist", "pp", "pc"], ["xdot", "log"]
    )


def held_inputs(model: QRMModel, opts: ControllerOptions) -> int:
    """The inputs a law holds over its control period, read from pc after the model's
    parameters: the NMPC's 4 rotor thrusts and n joint torques; none for the other laws."""
    return 4 + model.n_joints if opts.law == "nmpc" else 0


def _drag_signals(model: QRMModel, features: physics.Features, q, qd, dist, pp) -> dict:
    """Body drag at the true state (runtime.plant.options.drag_force) and the wind it acts in."""
    k = physics.drag_param_index(model, features)
    wind = dist[model.ndist : model.ndist + physics.WIND]
    drag = physics.drag_force(rotation_zyx(model, q[3:6]), qd[0:3], wind, pp[k : k + 3], pp[k + 3 : k + 6])
    return {"drag_force": drag, "wind": wind}


def _rotor_signals(model: QRMModel, x, q, c: dict, actuators, pp) -> dict:
    """The lagged rotors (runtime.plant.options.rotor_plant): the generalized force they
    apply, their speeds' rate and the signals logged in place of the commanded ones."""
    w = x[physics.rotor_state_slice(model)]
    tau, wdot, ub = physics.rotor_plant(
        model, q, w, c["rotor_speed_sq"], c["tau"], actuators, pp[physics.time_constant_index(model)]
    )
    return {
        "rotor_speed_dot": wdot,
        "tau": tau,
        "thrust": ub[0],
        "tau_b": ub[1:4],
        "rotor_speed_sq": w * w,
        "rotor_speed_cmd": ca.sqrt(c["rotor_speed_sq"]),
    }
