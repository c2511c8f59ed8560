"""The optimal control problem of a mission, transcribed by direct multiple shooting (issue 24).

State x = [q, qd] (2 nq), input u = [f_1 .. f_4, tau_theta] (the rotor thrusts, N, and the
joint torques, N m; runtime.control.trim's inputs).  Over N intervals of length h:

  x_{k+1} = RK4_h(x_k, u_k)     x' = [qd; qdd(q, qd, tau(q, u))]      (paper eq. (9), tau_bar §II-D)
  0 <= f_i <= a w_max^2          (Remark 2: rotor speed within [0, w_max])
  |tau_theta_j| <= its limit     (the model file's effort, else max_joint_torque)
  lower_j <= theta_j <= upper_j  (where [arm.joints.limits] declares them)
  |roll|, |pitch| <= 80 deg      (the ZYX chart the generated model is written in)
  ee(q_{k_i}) = p_i              (each waypoint at its time, or within a tolerance)
  x_0 = x(0), qd_N = 0           (the mission's start; at rest at the end)

  J = sum_k h (w_e |S (u_k - u*)|^2 + w_s |S (u_{k+1} - u_k) / h|^2 + w_v |qd_k|^2)

u* is the hover trim at the mission's end point (runtime.hover), S scales each input by its
limit.  The dynamics are the generated set's CasADi function (model.functions), never
re-derived; the step is one SX function, called once per interval through ``map``.

The transcription is parametric (``Transcription``: the start state, the waypoint targets
and u* are NLP parameters), so a receding-horizon law can rebuild nothing between periods:
it shifts the last solution one interval (``shifted``) and solves again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.trim import ROTORS, input_force
from qrm_toolchain.runtime.model.qrm_model import QRMModel

CHART_LIMIT = math.radians(80.0)  # |roll|, |pitch| bound: the ZYX chart (mission.MAX_INITIAL_PITCH)


@dataclass(frozen=True)
class Limits:
    """The input and state bounds: per-rotor thrust (N), per-joint torque (N m), the joints'
    position limits (None where undeclared)."""

    max_thrust: float
    joint_torque: tuple
    joint_position: tuple


@dataclass(frozen=True)
class Horizon:
    """N intervals of h seconds; waypoints: (knot index, 3-vector target) pairs."""

    steps: int
    step: float
    knots: tuple  # knot index of each waypoint


def vector_field(model: QRMModel, actuators, p, disturbance: bool = False) -> ca.Function:
    """(x, u) -> x' = [qd; qdd(q, qd, tau(q, u))] on the generated forward_dynamics (SX);
    disturbance: (x, u, w) -> the same with tau(q, u) + [w; 0], w a force on x, y, z (the
    NMPC's held estimate, runtime.control.nmpc).  p: the parameter vector, or an SX symbol of
    its size, then the function's last input."""
    nq, nu = model.nq, ROTORS + model.n_joints
    x, u, w = ca.SX.sym("x", 2 * nq), ca.SX.sym("u", nu), ca.SX.sym("w", 3)
    fd = model.functions["forward_dynamics"]
    P = p if isinstance(p, ca.SX) else ca.DM(np.asarray(p, dtype=float))  # a symbol: an input
    q, qd = x[:nq], x[nq:]
    tau = input_force(model, actuators, q, u)
    if disturbance:
        tau = tau + ca.vertcat(w, ca.SX.zeros(nq - 3))
    xdot = ca.vertcat(qd, fd(q, qd, tau, P))
    inputs = [x, u, w] if disturbance else [x, u]
    return ca.Function("qrm_field", inputs + ([P] if isinstance(p, ca.SX) else []), [xdot])


def rk4(v: ca.Function, x, u, h):
    """RK4_h(x, u) of the vector field v(x, u) (h a number or a symbol)."""
    k1 = v(x, u)
    k2 = v(x + h / 2 * k1, u)
    k3 = v(x + h / 2 * k2, u)
    k4 = v(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step(model: QRMModel, actuators, p, h: float) -> ca.Function:
    """x_{k+1} = RK4_h(x_k, u_k) on the generated forward_dynamics, as one SX function."""
    nq, nu = model.nq, ROTORS + model.n_joints
    x, u = ca.SX.sym("x", 2 * nq), ca.SX.sym("u", nu)
    return ca.Function("qrm_rk4", [x, u], [rk4(vector_field(model, actuators, p), x, u, h)])


def ee_function(model: QRMModel, p) -> ca.Function:
    """q -> the end-effector position (the generated kernel at the model's parameters)."""
    q = ca.SX.sym("q", model.nq)
    return ca.Function("qrm_ee", [q], [model.functions["end_effector"](q, ca.DM(np.asarray(p, dtype=float)))])


@dataclass(frozen=True)
class Transcription:
    """The NLP of one horizon: decision vector w = [x_0, u_0, x_1, u_1, ..., x_N] (stage-wise,
    the order structure-exploiting solvers read), parameters [x(0), waypoint targets, u*].

    layout: (nx, nu, N); bounds lbw/ubw on w; g = [multiple-shooting defects (stage order,
    each stage's waypoint after its defect), final rest]; lbg/ubg; names[i] says what row i
    of g is and at which knot."""

    nlp: dict
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    nx: int
    nu: int
    horizon: Horizon
    rows: tuple  # (what, knot) per row of g

    def unpack(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(X (N+1, nx), U (N, nu)) from a decision vector."""
        w = np.asarray(w, dtype=float).ravel()
        nx, nu, N = self.nx, self.nu, self.horizon.steps
        body = w[: N * (nx + nu)].reshape(N, nx + nu)
        X = np.vstack([body[:, :nx], w[N * (nx + nu) :][None]])
        return X, body[:, nx:].copy()

    def pack(self, X, U) -> np.ndarray:
        X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        return np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])


@dataclass(frozen=True)
class Costs:
    """The cost's weights (dimensionless: inputs scaled by their limits; see the module docstring)."""

    effort: float
    smoothness: float
    velocity: float


def stages(W, nx: int, nu: int, N: int):
    """(X (nx, N+1), U (nu, N)): the states and inputs of a decision vector (MX)."""
    body = ca.reshape(W[: N * (nx + nu)], nx + nu, N)
    return ca.horzcat(body[:nx, :], W[N * (nx + nu) :]), body[nx:, :]


def transcribe(model: QRMModel, actuators, p, limits: Limits, horizon: Horizon, costs: Costs, tolerance: float = 0.0):
    """The multiple-shooting NLP (a Transcription) of the module docstring; tolerance (m): each
    waypoint within a box of that half-width (0: equality)."""
    nq, nu, N, h = model.nq, ROTORS + model.n_joints, horizon.steps, horizon.step
    nx = 2 * nq
    F = rk4_step(model, actuators, p, h).map(N, "thread", 2)
    ee = ee_function(model, p)
    W = ca.MX.sym("w", N * (nx + nu) + nx)
    X, U = stages(W, nx, nu, N)
    nwp = len(horizon.knots)
    P = ca.MX.sym("p", nx + 3 * nwp + nu)
    x_init, targets, u_ref = P[:nx], ca.reshape(P[nx : nx + 3 * nwp], 3, nwp), P[nx + 3 * nwp :]
    scale = ca.DM([1.0 / limits.max_thrust] * ROTORS + [1.0 / t for t in limits.joint_torque])
    defects = F(X[:, :-1], U) - X[:, 1:]
    g, rows, lbg, ubg = [X[:, 0] - x_init], [("start", 0)] * nx, [0.0] * nx, [0.0] * nx
    by_knot = {}
    for i, k in enumerate(horizon.knots):
        by_knot.setdefault(k, []).append(i)
    for k in range(N):
        g.append(defects[:, k])
        rows += [("dynamics", k + 1)] * nx
        lbg += [0.0] * nx
        ubg += [0.0] * nx
        for i in by_knot.get(k + 1, []):
            g.append(ee(X[:nq, k + 1]) - targets[:, i])
            rows += [(f"waypoint {i + 1}", k + 1)] * 3
            lbg += [-tolerance] * 3
            ubg += [tolerance] * 3
    g.append(X[nq:, N])
    rows += [("rest", N)] * nq
    lbg += [0.0] * nq
    ubg += [0.0] * nq
    dU = ca.diff(U, 1, 1) / h
    cost = h * (
        costs.effort * ca.sumsqr(scale * (U - u_ref))
        + costs.smoothness * ca.sumsqr(scale * dU)
        + costs.velocity * ca.sumsqr(X[nq:, :])
    )
    lbw, ubw = _bounds(model, limits, N, nx, nu)
    nlp = dict(x=W, p=P, f=cost, g=ca.vertcat(*g))
    return Transcription(nlp, lbw, ubw, np.array(lbg), np.array(ubg), nx, nu, horizon, tuple(rows))


def _bounds(model: QRMModel, limits: Limits, N: int, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    xl, xu = np.full(nx, -np.inf), np.full(nx, np.inf)
    xl[3:5], xu[3:5] = -CHART_LIMIT, CHART_LIMIT
    for j, lim in enumerate(limits.joint_position):
        if lim is not None:
            xl[6 + j], xu[6 + j] = lim
    ul = np.r_[np.zeros(ROTORS), -np.asarray(limits.joint_torque, dtype=float)]
    uu = np.r_[np.full(ROTORS, limits.max_thrust), np.asarray(limits.joint_torque, dtype=float)]
    lbw = np.concatenate([np.tile(np.r_[xl, ul], N), xl])
    ubw = np.concatenate([np.tile(np.r_[xu, uu], N), xu])
    return lbw, ubw


def shifted(tr: Transcription, w) -> np.ndarray:
    """The warm start one interval later: every stage moved one back, the last repeated
    (a receding horizon's initial guess)."""
    X, U = tr.unpack(w)
    return tr.pack(np.vstack([X[1:], X[-1:]]), np.vstack([U[1:], U[-1:]]))
