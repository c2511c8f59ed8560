"""``runtime.hover`` and ``runtime.linearize`` of a model or a mission, and the trim point a
mission's LQR law is designed at (issue 23, parts 3 and 4).

A model is a QRMModel or what load_model takes (a shipped name, a model file, a generated
directory); a mission a Mission, a shipped mission name or a mission file (a TOML with a
[reference] table).  A mission's trim point is its reference at its end time: the
end-effector target mapped to the CoM by Algorithm 1 (com_reference at the shape
reference with the base level) and moved to the base, the yaw and joint references.
The trims, linearizations and Riccati gains themselves: runtime.control.trim,
linearization, lqr.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.formats.resources import shipped_names
from qrm_toolchain.runtime.control.linearization import linearize_plant
from qrm_toolchain.runtime.control.lqr import resolve_lqr
from qrm_toolchain.runtime.control.options import ControllerOptions
from qrm_toolchain.runtime.control.references import COM_COLUMNS
from qrm_toolchain.runtime.control.trim import Hover, TrimError, TrimPoint, hover_trim
from qrm_toolchain.runtime.model.params import parameters
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.simulation.mission import Mission


def mission_trim_point(mission: Mission, model: QRMModel, p) -> TrimPoint:
    """Where a mission ends: its reference at t = duration, as a hover point of the base."""
    ref = mission.reference(np.zeros(3) if mission.start == "initial" else None).sample(mission.duration)[0]
    shape = ref[COM_COLUMNS : COM_COLUMNS + 1 + model.n_joints]
    zeta = np.r_[0.0, 0.0, shape]
    com = np.asarray(model.com_reference(ref[0:3], zeta, params=p), dtype=np.float64).ravel()
    offset = np.asarray(model.system_com(np.r_[np.zeros(3), zeta], params=p), dtype=np.float64).ravel()
    return TrimPoint(position=tuple(com - offset), yaw=float(shape[0]), joints=tuple(shape[1:]))


def lqr_for_mission(mission: Mission, opts: ControllerOptions, model: QRMModel, p, actuators) -> ControllerOptions:
    """opts with the LQR gain at the mission's trim point (law "lqr"; the others unchanged)."""
    if opts.law != "lqr":
        return opts
    return resolve_lqr(opts, model, p, actuators, mission_trim_point(mission, model, p))


def _is_mission(arg: Any) -> bool:
    if isinstance(arg, Mission):
        return True
    if not isinstance(arg, (str, Path)):
        return False
    if str(arg) in shipped_names("mission"):
        return True
    path = Path(arg)
    try:
        return path.is_file() and "reference" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return False


def _resolve(arg: Any, params: Any) -> tuple:
    """(model, parameter vector, actuators, default TrimPoint) of a model or mission."""
    from qrm_toolchain.runtime.model.loading import load_model
    from qrm_toolchain.runtime.simulation.mission import load as load_mission

    if _is_mission(arg):
        mission = arg if isinstance(arg, Mission) else load_mission(arg)
        model = load_model(mission.model, backend="casadi")
        resolved = parameters(params, model)
        return model, resolved.vector, resolved.model.actuators, mission_trim_point(mission, model, resolved.vector)
    model = arg if isinstance(arg, QRMModel) else load_model(arg, backend="casadi")
    if params is None:
        p = np.asarray(model.params, dtype=np.float64)
        described = parameters(None, model).model
    else:
        resolved = parameters(params, model)
        p, described = resolved.vector, resolved.model
    if described.actuators is None:
        raise TrimError(f"model {model.name!r} has no [actuators]: its inputs (rotor thrusts) are undefined")
    return model, p, described.actuators, TrimPoint()


def hover(
    model: Any,
    *,
    position: Any = None,
    yaw: float | None = None,
    joints: Any = None,
    force: Any = (0.0, 0.0, 0.0),
    params: Any = None,
) -> Hover:
    """The hover trim of a model (or of a mission's end point), solved, not assumed.

    Parameters
    ----------
    model : QRMModel, str or path
        A model (as load_model takes it) or a mission (its reference's end point).
    position, yaw, joints : the base's position (m), yaw (rad) and joint angles (rad);
        None: the origin, 0 and zeros (a mission: its end point's).
    force : 3 numbers, N
        A constant locked force held at the trim (e.g. a mission's tau_dL): the base tilts.
    params : the model's parameters as load_model's params= (None: the model's own).

    Returns
    -------
    Hover
        x* = [q*, 0], u* = [rotor thrusts (N), joint torques (N m)], each rotor's share of
        the thrust and speed (rad/s), tau*, the residual |qdd| (<= 1e-12) and iterations.
        Newton on qdd(q, 0, tau(q, u)) = 0 (paper eq. (9)) in roll, pitch and u, with the
        derivative kernels (forward_dynamics_derivatives).  TrimError (a ValueError) when
        it does not converge or a rotor would need a negative or too high thrust.
    """
    m, p, actuators, at = _resolve(model, params)
    at = TrimPoint(
        position=at.position if position is None else position,
        yaw=at.yaw if yaw is None else yaw,
        joints=at.joints if joints is None else joints,
        force=force,
    )
    return hover_trim(m, actuators, p, at)


def linearize(
    mission_or_model: Any, x: Any = None, u: Any = None, *, at_trim: bool = False, params: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the coupled plant x' = f(x, u) at (x, u).

    Parameters
    ----------
    mission_or_model : QRMModel, Mission, str or path
        A model (as load_model takes it) or a mission.
    x : 2 nq numbers, [q, qd]; u : 4 + n numbers, [rotor thrusts (N), joint torques (N m)].
        Both None: the hover trim (runtime.hover; a mission's at its end point).
    at_trim : bool
        Refuse a point that is not an equilibrium, naming the residual.
    params : the model's parameters as load_model's params= (None: the model's own).

    Returns
    -------
    A : (2 nq, 2 nq), B : (2 nq, 4 + n)
        A = [[0, I], [dqdd/dq + M^-1 dtau/dq, dqdd/dqd]], B = [[0], [M^-1 dtau/du]] from the
        derivative kernels and the mixer (runtime.control.linearization).  TrimError (a
        ValueError) for a wrong shape, a non-finite value, the Euler chart's singularity
        (pitch +-90 deg) or, with at_trim, a point that is not a trim.
    """
    m, p, actuators, at = _resolve(mission_or_model, params)
    if (x is None) != (u is None):
        raise TrimError("linearize: give both x and u, or neither (the hover trim)")
    if x is None:
        trim = hover_trim(m, actuators, p, at)
        x, u = trim.x, trim.u
    return linearize_plant(m, actuators, x, u, p, at_trim=at_trim)


def hover_report(model: Any) -> list[str]:
    """`qrm model`'s lines on the hover trim at the origin (level, joints at zero) and the
    controllability of its linearization (PBH, runtime.control.linearization)."""
    from qrm_toolchain.runtime.control.linearization import PBH_TOL, controllability

    m, p, actuators, at = _resolve(model, None)
    trim = hover_trim(m, actuators, p, at)
    J = np.asarray(m.system_com_jacobian(trim.q, params=p), dtype=np.float64)
    C = np.vstack([np.eye(m.nq, 2 * m.nq), np.hstack([J, np.zeros_like(J)])])  # q, then the system CoM
    A, B = linearize_plant(m, actuators, trim.x, trim.u, p, at_trim=True)
    c = controllability(A, B, C)
    f, tau = np.round(trim.u[:4], 4).tolist(), np.round(trim.u[4:], 4).tolist()
    out = [
        f"  hover trim (runtime.hover: at the origin, joints at 0, solved): rotor thrusts {f} N "
        f"(shares {np.round(trim.rotor_share, 4).tolist()}, {np.round(trim.rotor_speed, 1).tolist()} rad/s), "
        f"joint torques {tau} N m, "
        f"roll {trim.q[3]:.3g}, pitch {trim.q[4]:.3g} rad, |qdd| = {trim.residual:.1e}",
        f"  hover linearization (runtime.linearize; x = [q, qd] ({c.n}), u = 4 rotor thrusts + {m.n_joints} "
        f"joint torques): "
        + (
            f"controllable (PBH rank {c.n} at every eigenvalue of A"
            if c.controllable
            else f"NOT controllable (PBH rank {c.rank} of {c.n}; uncontrollable modes at {list(c.uncontrollable)}"
        )
        + f", singular values relative to |[A B]| above {PBH_TOL:g})",
    ]
    by_order: dict = {}
    for name, k in zip((*m.coordinate_names, "CoM x", "CoM y", "CoM z"), c.reach_order, strict=True):
        by_order.setdefault(k, []).append(name)
    words = {2: "directly (as forces: their 2nd derivative)", 4: "through the attitude (their 4th derivative)"}
    for k in sorted(by_order, key=lambda k: (k is None, k or 0)):
        how = "never" if k is None else words.get(k, f"at their derivative of order {k}")
        out.append(f"    the inputs reach {', '.join(by_order[k])} {how}")
    return out
