"""The plant's physical inputs and its hover trim, solved (issue 23, part 3).

Inputs u = [f_1 .. f_4, tau_theta]: the four rotor thrusts (N, f_i = a w_i^2) and the
joint torques (N m).  Through Remark 2's mixer (runtime.control.mixer.mixer_matrix, A/a
on thrusts) they give [u_t; tau_b], and the generalized force of paper eq. (9) is

  tau(q, u) = [u_t R0(Phi) e3;  T(Phi)^T tau_b;  tau_theta]            (tau_bar, §II-D)

The hover trim at a position, yaw and arm shape solves qdd(q, 0, tau(q, u) + [F; 0]) = 0
(eq. (9) at rest, F an optional constant locked force such as tau_dL) for the roll, the
pitch and u by Newton's method on the derivative kernels (forward_dynamics_derivatives:
dqdd/dq and M^-1).  Gravity's generalized force on x, y, z is m g e3 for any arm, so without
F the thrust is vertical and the base level: an off-axis arm is held by unequal rotor
thrusts (the body torque), not by a tilt.  With F the base tilts to lean the thrust
against it (tests/test_linearize.py).  Nothing is assumed: roll and pitch are unknowns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from qrm_toolchain.formats.model_file import Actuators
from qrm_toolchain.runtime.control.frames import euler_rate_map, rotation_zyx
from qrm_toolchain.runtime.control.mixer import mixer_matrix
from qrm_toolchain.runtime.model.qrm_model import QRMModel

ROTORS = 4
NEWTON_TOL = 1e-12  # |qdd|_inf at the trim, m/s^2 and rad/s^2
NEWTON_ITERATIONS = 30
PITCH_CHART_LIMIT = 1e-6  # |cos(pitch)| below this: the ZYX chart (and T(Phi)) is singular


class TrimError(ValueError):
    """No hover trim, or a bad argument to hover/linearize; one line naming what and why."""


@dataclass(frozen=True)
class Hover:
    """A hover trim: x* = [q*, 0], u* = [rotor thrusts, joint torques], each rotor's share
    of the total thrust, its speed, the generalized force tau* = tau(q*, u*), and the
    Newton residual |qdd|_inf with the iterations it took."""

    x: np.ndarray
    u: np.ndarray
    rotor_share: np.ndarray
    rotor_speed: np.ndarray
    tau: np.ndarray
    residual: float
    iterations: int

    @property
    def q(self) -> np.ndarray:
        return self.x[: self.x.size // 2]


def thrust_map(actuators: Actuators) -> np.ndarray:
    """[u_t; tau_b] = thrust_map f for rotor thrusts f (Remark 2's A over a)."""
    a = actuators.thrust_coefficient
    return mixer_matrix(a, actuators.drag_coefficient, actuators.rotor_arm) / a


def body_force(model: QRMModel, phi, v):
    """The first six entries of tau for v = [u_t; tau_b] (SX or MX): the thrust u_t R0 e3 and
    the Euler-coordinate torque T(Phi)^T tau_b."""
    return ca.vertcat(v[0] * rotation_zyx(model, phi)[:, 2], euler_rate_map(model, phi).T @ v[1:4])


def input_force(model: QRMModel, actuators: Actuators, q, u):
    """tau(q, u) (SX or MX): the rotor thrusts through [u_t; tau_b] = thrust_map f and
    body_force, then the joint torques (tau_bar, paper §II-D)."""
    return ca.vertcat(body_force(model, q[3:6], ca.DM(thrust_map(actuators)) @ u[:ROTORS]), u[ROTORS:])


@cache
def _input_map_function(model: QRMModel) -> ca.Function:
    """(phi, v = [u_t; tau_b]) -> the first six entries of tau and their Jacobians in phi
    and v (CasADi's symbolic derivative of the generated attitude and euler_rate_map: the
    input map's, exact; the dynamics' derivatives come from the kernels)."""
    phi, v = ca.SX.sym("phi", 3), ca.SX.sym("v", 4)
    out = body_force(model, phi, v)
    return ca.Function("qrm_input_map", [phi, v], [out, ca.jacobian(out, phi), ca.jacobian(out, v)])


def input_map(model: QRMModel, actuators: Actuators, q, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """tau(q, u), d tau/d q (nq x nq) and d tau/d u (nq x (4 + n))."""
    nq, W = model.nq, thrust_map(actuators)
    top, dtop_dphi, dtop_dv = (
        np.asarray(a, dtype=np.float64) for a in _input_map_function(model)(q[3:6], W @ u[:ROTORS])
    )
    dtau_dq = np.zeros((nq, nq))
    dtau_dq[0:6, 3:6] = dtop_dphi
    dtau_du = np.zeros((nq, ROTORS + model.n_joints))
    dtau_du[0:6, :ROTORS] = dtop_dv @ W
    dtau_du[6:, ROTORS:] = np.eye(model.n_joints)
    return np.concatenate([top.ravel(), u[ROTORS:]]), dtau_dq, dtau_du


def forward_derivatives(model: QRMModel, q, qd, tau, p) -> tuple:
    """The derivative kernel (dqdd/dq, dqdd/dqd, M^-1, qdd), or one line when the generated
    set predates it."""
    method = getattr(model, "forward_dynamics_derivatives", None)
    if method is None:
        raise TrimError(
            f"model {model.name!r}: its generated set has no forward_dynamics_derivatives "
            "(it predates them: regenerate it with qrm derive generate)"
        )
    return method(q, qd, tau, params=p)


def check_chart(q: np.ndarray, what: str) -> None:
    """The ZYX Euler chart is usable at q (cos(pitch) away from 0)."""
    if abs(math.cos(q[4])) < PITCH_CHART_LIMIT:
        raise TrimError(
            f"{what}: pitch = {float(q[4])!r} rad is the ZYX Euler chart's singularity (|pitch| = 90 deg; "
            "T(Phi) and M are singular there): no linearization in these coordinates"
        )


def check_vector(value, n: int, what: str) -> np.ndarray:
    """A finite float vector of n entries, or one TrimError line naming it."""
    try:
        v = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TrimError(f"{what} = {value!r}: must be {n} finite numbers") from None
    if v.shape != (n,):
        raise TrimError(f"{what}: shape {v.shape}, must be ({n},)")
    if not np.isfinite(v).all():
        raise TrimError(f"{what} = {v.tolist()}: must be finite (entry {int(np.flatnonzero(~np.isfinite(v))[0])})")
    return v


@dataclass(frozen=True)
class TrimPoint:
    """Where to hover: the base's position (m), yaw (rad) and joint angles (rad); force: a
    constant locked force on the system (N, inertial, e.g. tau_dL) held at the trim."""

    position: tuple = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    joints: tuple | None = None
    force: tuple = (0.0, 0.0, 0.0)


def hover_trim(model: QRMModel, actuators: Actuators, p, at: TrimPoint = TrimPoint()) -> Hover:
    """The hover trim of model (parameters p) at ``at``: Newton on qdd = 0 at qd = 0 in the
    unknowns (roll, pitch, u).  TrimError when it does not converge or a rotor's thrust
    would be negative or beyond max_rotor_speed (no trim the rotors can produce)."""
    n, nq = model.n_joints, model.nq
    joints = np.zeros(n) if at.joints is None else check_vector(at.joints, n, "joints")
    q = np.concatenate([check_vector(at.position, 3, "position"), [0.0, 0.0], check_vector([at.yaw], 1, "yaw"), joints])
    force = np.concatenate([check_vector(at.force, 3, "force"), np.zeros(nq - 3)])
    u = _level_guess(model, actuators, q, p, force)
    residual, it = math.inf, 0
    while it < NEWTON_ITERATIONS:
        it += 1
        check_chart(q, "hover")
        tau, dtau_dq, dtau_du = input_map(model, actuators, q, u)
        dq, _, Minv, qdd = forward_derivatives(model, q, np.zeros(nq), tau + force, p)
        residual = float(np.abs(qdd).max())
        if residual <= NEWTON_TOL:
            break
        J = np.hstack([(dq + Minv @ dtau_dq)[:, 3:5], Minv @ dtau_du])
        try:
            step = np.linalg.solve(J, -qdd)
        except np.linalg.LinAlgError:
            raise TrimError(f"hover: the Newton Jacobian of qdd = 0 is singular at q = {q.tolist()}") from None
        q[3:5] += step[0:2]
        u = u + step[2:]
    if not residual <= NEWTON_TOL:
        raise TrimError(
            f"hover: Newton on qdd = 0 did not converge (|qdd| = {residual:.3g} after {it} iterations, "
            f"roll = {q[3]:.4g}, pitch = {q[4]:.4g} rad): no hover trim at this point"
        )
    tau = input_map(model, actuators, q, u)[0]
    return _checked_hover(actuators, np.concatenate([q, np.zeros(nq)]), u, tau, residual, it)


def _level_guess(model: QRMModel, actuators: Actuators, q, p, force) -> np.ndarray:
    """u balancing gravity with the base level: tau(q, u) = G(q) - force (least squares)."""
    need = np.asarray(model.gravity(q, params=p), dtype=np.float64).ravel() - force
    _, _, dtau_du = input_map(model, actuators, q, np.zeros(ROTORS + model.n_joints))
    return np.linalg.lstsq(dtau_du, need, rcond=None)[0]


def _checked_hover(actuators: Actuators, x, u, tau, residual: float, it: int) -> Hover:
    f = u[:ROTORS]
    fmax = actuators.thrust_coefficient * actuators.max_rotor_speed**2
    for i, fi in enumerate(f):
        if fi <= 0:
            raise TrimError(
                f"hover: rotor {i + 1} would need thrust {fi:.4g} N (not positive; thrusts "
                f"{np.round(f, 4).tolist()} N): no trim the rotors can produce"
            )
        if fi > fmax:
            raise TrimError(
                f"hover: rotor {i + 1} would need {math.sqrt(fi / actuators.thrust_coefficient):.1f} rad/s "
                f"(over max_rotor_speed = {actuators.max_rotor_speed:g})"
            )
    arrays = dict(x=x, u=u, rotor_share=f / f.sum(), rotor_speed=np.sqrt(f / actuators.thrust_coefficient), tau=tau)
    for a in arrays.values():
        a.setflags(write=False)
    return Hover(**arrays, residual=residual, iterations=it)
