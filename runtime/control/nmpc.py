"""The NMPC law's solver (issue 24, part 2): real-time iterations of a Gauss-Newton SQP on
the generated model, one condensed QP per control period.

The optimal control problem over N intervals of h (nmpc_options), x = [q, qd], u = [rotor
thrusts (N), joint torques (N m)] (runtime.control.trim's inputs):

  x_{k+1} = RK4_h(x_k, u_k; tau_hat)   x' = [qd; qdd(q, qd, tau(q, u) + [tau_hat; 0])]  (eq. (9))
  J = sum_{k<N} h/2 (|ee(q_k) - p_k|^2_We + |x_k - xr_k|^2_Wx + |u_k - ur_k|^2_Wu)
      + 1/2 (|ee(q_N) - p_N|^2_WNe + |x_N - xr_N|^2_WNx)
  u_lower <= u_k <= u_upper            (rotor thrust in [0, a w_max^2], joint torque limits)
  lower_j <= theta_j(k) <= upper_j     (where the model file declares the joint's limits)

tau_hat, the disturbance observer's estimate at the start of the period, is held over the
horizon (offset-free; the plant's tau_dL enters the same first three rows, eq. (9)).
W = diag(1 / tolerance^2), Bryson's rule (runtime.control.lqr.bryson); WN = terminal x W.

One iteration: linearize RK4 and the end effector at the current guess (X, U) -- one compiled
call (CasADi's C of the step's Jacobians, in the content-addressed compile cache) --, condense
the multiple-shooting QP onto the inputs (numpy), solve it (CasADi's conic interface to the
dense QP solver), take the full step.  A period: the guess is the last solution shifted one
interval (``shift``); ``iterations`` iterations; the first input is applied and held.  A QP that
fails, or gives a non-finite or out-of-bounds step, is not taken: the shifted guess's first input
is applied and the failure reported (``Solver.control``'s flag).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import daqp
import numpy as np

from qrm_toolchain.runtime.control.nmpc_options import NMPCOptions
from qrm_toolchain.runtime.control.trim import ROTORS
from qrm_toolchain.runtime.model import cache as _cache
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.planning import ocp

CFLAGS = ("-O3", "-march=native", "-fPIC")  # strict IEEE: the solver's results are reproducible
LDFLAGS = ("-shared",)
WOLFE = 1e-9  # the QP's Hessian is regularized by this times its largest diagonal entry
INSIDE = 1e-9  # the applied input is kept this fraction of its range inside its bounds
# The step is compiled as one SX function up to this many instructions (the paper's arm: 22,000
# with the chain rule, 0.075 ms for 20 intervals, 8 s of gcc; the 3-joint arm's 55,000, 42 s),
# above as MX calling the vector field four times (the six-joint arm's expanded step would be
# 182,000; as MX the paper's runs in 0.53 ms after 1 s of gcc).
EXPAND_MAX = 60_000


@dataclass(frozen=True)
class Bounds:
    """Input bounds (nu each) and the joint position limits ((index in x, lower, upper) triples)."""

    u_lower: np.ndarray
    u_upper: np.ndarray
    joints: tuple


@dataclass(frozen=True)
class Weights:
    """The diagonal weights of the cost (module docstring): end effector (3), state (nx), input (nu)."""

    ee: np.ndarray
    state: np.ndarray
    input: np.ndarray
    terminal: float


@dataclass
class Guess:
    """The SQP's current trajectory: X (N + 1, nx), U (N, nu)."""

    X: np.ndarray
    U: np.ndarray

    def shift(self) -> None:
        """One interval later: every stage moved one back, the last repeated."""
        self.X = np.vstack([self.X[1:], self.X[-1:]])
        self.U = np.vstack([self.U[1:], self.U[-1:]])


@dataclass(frozen=True)
class Targets:
    """The references over the horizon: end effector P (N + 1, 3), state XR (N + 1, nx),
    input UR (N, nu)."""

    P: np.ndarray
    XR: np.ndarray
    UR: np.ndarray


def vector_field(model: QRMModel, actuators) -> ca.Function:
    """(x, u, w, p) -> (x', dx'/dx, dx'/du): the planner's vector field with the held
    disturbance w (runtime.planning.ocp.vector_field) at parameters p, its Jacobians dense (SX)."""
    P = ca.SX.sym("p", model.n_params)
    f = ocp.vector_field(model, actuators, P, disturbance=True)
    x, u, w = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(("x", "u", "w")))
    xdot = f(x, u, w, P)
    dense = ca.densify  # every output dense: numpy reads the buffers as arrays (Buffers)
    outs = [xdot, dense(ca.jacobian(xdot, x)), dense(ca.jacobian(xdot, u))]
    return ca.Function("nmpc_field", [x, u, w, P], outs)


def step_functions(model: QRMModel, actuators, h: float, steps: int) -> tuple[ca.Function, ca.Function]:
    """(stage, ee): stage(x, u, tau_hat, p) -> (RK4_h(x, u), d/dx, d/du) mapped over the N
    intervals; ee(q, p) -> (ee(q), d ee/dq) mapped over the N + 1 nodes; the parameters p an
    input, the same for every interval (one library per model and horizon: a controller's
    parameters drawn per run compile nothing).  The stage chains the four RK4 stages'
    Jacobians (the vector field's, one SX function called four times) by the chain rule in
    MX, expanded to SX when that is small (EXPAND_MAX)."""
    nq, nu = model.nq, ROTORS + model.n_joints
    field = vector_field(model, actuators)
    x, u, w, p = ca.MX.sym("x", 2 * nq), ca.MX.sym("u", nu), ca.MX.sym("w", 3), ca.MX.sym("p", model.n_params)
    eye = ca.MX.eye(2 * nq)
    k, dk_dx, dk_du = field(x, u, w, p)
    ks, jx, ju = [k], [dk_dx], [dk_du]
    for c in (h / 2, h / 2, h):
        k, A, B = field(x + c * ks[-1], u, w, p)
        jx.append(A @ (eye + c * jx[-1]))
        ju.append(A @ (c * ju[-1]) + B)
        ks.append(k)
    weights = (h / 6, h / 3, h / 3, h / 6)
    xn = x + sum(wi * ki for wi, ki in zip(weights, ks))
    Jx = eye + sum(wi * ji for wi, ji in zip(weights, jx))
    Ju = sum(wi * ji for wi, ji in zip(weights, ju))
    one = ca.Function("nmpc_stage", [x, u, w, p], [xn, Jx, Ju])
    expanded = one.expand()  # the SX of the whole step: 4x faster to run, slower to compile
    if expanded.n_instructions() <= EXPAND_MAX:
        one = expanded
    q, P = ca.SX.sym("q", nq), ca.SX.sym("p", model.n_params)
    e = model.functions["end_effector"](q, P)
    ee = ca.Function("nmpc_ee", [q, P], [e, ca.densify(ca.jacobian(e, q))])
    return one.map("nmpc_stages", "serial", steps, [3], []), ee.map("nmpc_ees", "serial", steps + 1, [1], [])


def compiled(functions: tuple[ca.Function, ...], name: str) -> tuple[ca.Function, ...]:
    """The functions as one C library in the compile cache (runtime/model/cache.py), loaded
    back as CasADi externals; without a C compiler, the functions themselves (CasADi's VM)."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fn in functions:
            cg.add(fn)
        cg.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    try:
        lib = _cache.build_library(name, source, CFLAGS, LDFLAGS)
    except _cache.CompilerNotFound:
        return functions
    return tuple(ca.external(fn.name(), str(lib)) for fn in functions)


_FUNCTIONS: dict = {}


def model_functions(model: QRMModel, actuators, opts: NMPCOptions) -> tuple[ca.Function, ca.Function]:
    """step_functions compiled (``compiled``), memoized per model, actuators and horizon: new
    parameters, weights or bounds build no code."""
    key = (model.digest, repr(actuators), opts.steps, opts.step)
    if key not in _FUNCTIONS:
        fns = step_functions(model, actuators, opts.step, opts.steps)
        _FUNCTIONS[key] = compiled(fns, f"nmpc_{model.digest[:12]}_{opts.steps}")
    return _FUNCTIONS[key]


class Buffers:
    """A Function called on numpy arrays in place (CasADi's buffer interface: no DM on the way).
    CasADi's matrices are column-major: an (r, c) input or output is a C-ordered (c, r) array."""

    def __init__(self, f: ca.Function, *fixed) -> None:
        """fixed: the values of f's last inputs, the same at every call (the parameters)."""
        self._buf, self._eval = f.buffer()
        self.out = [np.zeros((f.size2_out(i), f.size1_out(i))) for i in range(f.n_out())]
        for i, a in enumerate(self.out):
            self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg]  # the stub's size is the buffer's
        self._fixed = [np.ascontiguousarray(a, dtype=float) for a in fixed]
        for i, a in enumerate(self._fixed):
            self._buf.set_arg(f.n_in() - len(fixed) + i, memoryview(a))  # type: ignore[call-arg]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        keep = [np.ascontiguousarray(a, dtype=float) for a in args]
        for i, a in enumerate(keep):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg]
        self._eval()
        return self.out


class Solver:
    """The RTI solver of one model, parameter vector and options (module docstring)."""

    def __init__(self, model: QRMModel, actuators, p, opts: NMPCOptions, bounds: Bounds, weights: Weights) -> None:
        self.model, self.opts, self.bounds, self.weights = model, opts, bounds, weights
        self.N, self.h = opts.steps, opts.step
        self.nx, self.nu = 2 * model.nq, ROTORS + model.n_joints
        self.p = np.ascontiguousarray(p, dtype=float)
        self.stage, self.ee = (Buffers(f, self.p) for f in model_functions(model, actuators, opts))
        nU = self.N * self.nu
        self.n_rows = self.N * len(bounds.joints)
        self.qp = None if opts.solver == "daqp" else _conic(opts.solver, nU, self.n_rows)
        self.lbu = np.tile(bounds.u_lower, self.N)
        self.ubu = np.tile(bounds.u_upper, self.N)
        # the nodes' cost scale (h on 1..N-1, the terminal weight on N) and the QP's fixed parts
        self.scale = np.concatenate([np.full(self.N - 1, self.h), [weights.terminal]])
        self._R = np.tile(self.h * weights.input, self.N)
        self._diag = np.arange(nU)
        self._sense = np.zeros(nU + self.n_rows, np.int32)
        self._mu = 0.0  # the line search's l1 penalty: non-decreasing over the solver's (a run's) life

    def hover_guess(self, x0, u_ref) -> Guess:
        """The cold start: x0 at every node, u_ref at every interval."""
        return Guess(np.tile(np.asarray(x0, float), (self.N + 1, 1)), np.tile(np.asarray(u_ref, float), (self.N, 1)))

    def control(self, guess: Guess, x0, tau_hat, targets: Targets, iterations: int) -> tuple[np.ndarray, bool]:
        """``iterations`` SQP iterations from guess (updated in place) at the measured x0;
        returns the first input (the fallback's when a QP fails) and whether every QP solved."""
        ok = all(self.iterate(guess, x0, tau_hat, targets) for _ in range(iterations))  # stops at a failure
        # inside the bounds by a hair: the mixer's round trip f -> [u_t; tau_b] -> w^2 must not
        # read a zero thrust as a (counted) negative rotor speed squared
        margin = INSIDE * (self.bounds.u_upper - self.bounds.u_lower)
        return np.clip(guess.U[0], self.bounds.u_lower + margin, self.bounds.u_upper - margin), ok

    def iterate(self, guess: Guess, x0, tau_hat, targets: Targets, line_search: bool = False) -> bool:
        """One Gauss-Newton SQP iteration in place; False (guess unchanged) if the QP fails.
        line_search: the step is shortened until an l1 merit function decreases (for solves to
        convergence: the cold start, the bench; the real-time iteration takes the full step)."""
        N, nx, nu = self.N, self.nx, self.nu
        X, U = guess.X, guess.U
        w = np.tile(np.asarray(tau_hat, float), (N, 1))
        F, A, B = self.stage(X[:-1], U, w)
        A = A.reshape(N, nx, nx).transpose(0, 2, 1)  # (N nx, nx) column-major blocks: A_k^T
        B = B.reshape(N, nu, nx).transpose(0, 2, 1)
        GC = self._condense(A, B, F - X[1:], np.asarray(x0, float) - X[0])
        H, g, QGC = self._cost(X, U, targets, (A, B, GC))
        dU = self._solve_qp(H, g, self._state_rows(X, GC), U.ravel())
        if dU is None:
            return False
        dX = GC @ np.concatenate([dU, [1.0]])
        dU = dU.reshape(N, nu)
        alpha = 1.0
        if line_search:
            self._mu = max(self._mu, 2.0 * float(self._multipliers(A, QGC, dU).max()))
            alpha = self._step_length(guess, (dX, dU), (x0, w), targets)
        guess.U = U + alpha * dU
        guess.X = X + alpha * dX
        return True

    def _merit(self, X, U, xw: tuple, targets: Targets) -> tuple[float, float]:
        """(J over nodes 1..N -- node 0 is fixed by its constraint --, the shooting gaps' l1 norm)."""
        x0, w = xw
        nq, h, wt = self.model.nq, self.h, self.weights
        F = self.stage(X[:-1], U, w)[0]
        gaps = np.abs(F - X[1:]).sum() + np.abs(np.asarray(x0, float) - X[0]).sum()
        E = self.ee(X[:, :nq])[0]
        scale = self.scale
        node = ((E[1:] - targets.P[1:]) ** 2 @ wt.ee) + ((X[1:] - targets.XR[1:]) ** 2 @ wt.state)
        J = 0.5 * (scale @ node + h * np.sum((U - targets.UR) ** 2 @ wt.input))
        return float(J), float(gaps)

    def _step_length(self, guess: Guess, step: tuple, xw: tuple, targets: Targets) -> float:
        """The first of 1, 1/2, ... 1/2^7 at which the l1 merit J + mu |gaps|_1 decreases (else
        the last); mu, twice the largest shooting multiplier seen, is non-decreasing."""
        (dX, dU), X, U = step, guess.X, guess.U
        J0, th0 = self._merit(X, U, xw, targets)
        alpha = 1.0
        for _ in range(7):
            J, th = self._merit(X + alpha * dX, U + alpha * dU, xw, targets)
            if J + self._mu * th < J0 + self._mu * th0:
                return alpha
            alpha *= 0.5
        return alpha

    def _multipliers(self, A, QGC, dU) -> np.ndarray:
        """|lambda| of the shooting constraints at the QP's solution, by the adjoint recursion
        lambda_N = l_N, lambda_k = l_k + A_k^T lambda_{k+1}, l_k = Q_k dx_k + q_k = QGC_k [dU; 1]."""
        ell = QGC @ np.concatenate([dU.ravel(), [1.0]])
        lam = np.empty_like(ell)
        lam[-1] = ell[-1]
        for k in range(self.N - 2, -1, -1):
            lam[k] = ell[k] + A[k + 1].T @ lam[k + 1]
        return np.abs(lam)

    def _solve_qp(self, H, g, rows, u) -> np.ndarray | None:
        """min 1/2 dU' H dU + g' dU within the input bounds and the joints' rows; None if the
        solver fails or its step is not finite or leaves the bounds."""
        lba, uba, A = rows
        lbx, ubx = self.lbu - u, self.ubu - u
        if self.qp is None:  # the daqp package: first the simple bounds, then A's rows
            # presolve off: measured 0.54 against 0.92 ms on the paper's QP (120 inputs)
            up, lo = np.concatenate([ubx, uba]), np.concatenate([lbx, lba])
            dU, _, flag, _ = daqp.solve(H, g, A, up, lo, self._sense, presolve=0)
            ok = flag >= 1
        else:
            try:
                sol = self.qp(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
            except RuntimeError:
                return None
            dU, ok = np.asarray(sol["x"]).ravel(), bool(self.qp.stats().get("success", False))
        dU = np.asarray(dU, dtype=float)
        tol = 1e-6 * (1.0 + np.abs(u))
        if not ok or not np.all(np.isfinite(dU)) or np.any(dU < lbx - tol) or np.any(dU > ubx + tol):
            return None
        return dU

    def _condense(self, A, B, d, dx0) -> np.ndarray:
        """[G_k c_k] (N + 1, nx, N nu + 1): dx_k = G_k dU + c_k, from dx_{k+1} = A_k dx_k + B_k du_k
        + d_k and dx_0 = x0 - X_0 (fixed): one product per interval for both."""
        N, nx, nu = self.N, self.nx, self.nu
        GC = np.zeros((N + 1, nx, N * nu + 1))
        GC[0, :, -1] = dx0
        for k in range(N):
            GC[k + 1, :, : k * nu] = A[k] @ GC[k, :, : k * nu]
            GC[k + 1, :, -1] = A[k] @ GC[k, :, -1] + d[k]
            GC[k + 1, :, k * nu : (k + 1) * nu] = B[k]
        return GC

    def _cost(self, X, U, targets: Targets, lin: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The condensed Gauss-Newton Hessian and gradient in dU, and QGC_k = Q_k [G_k c_k] + [0 q_k]
        (q_k: node k's gradient), by the backward recursion Z_N = QGC_N, Z_k = QGC_k + A_k^T Z_{k+1}:
        row block i of [H g] is B_i^T Z_{i+1} (4x fewer operations than forming G^T Q G)."""
        A, B, GC = lin
        GC = GC[1:]  # nodes 1..N
        N, nq, h, w = self.N, self.model.nq, self.h, self.weights
        E, J = self.ee(X[:, :nq])
        Je = J.reshape(N + 1, nq, 3)[1:]  # (N, nq, 3): d ee / dq transposed, nodes 1..N
        scale = self.scale
        QGC = GC * (w.state[None, :, None] * scale[:, None, None])  # the diagonal part of Q_k
        We = w.ee * scale[:, None]
        QGC[:, :nq] += np.matmul(Je * We[:, None, :], np.matmul(Je.transpose(0, 2, 1), GC[:, :nq]))
        QGC[:, :nq, -1] += np.matmul(Je, ((E[1:] - targets.P[1:]) * We)[:, :, None])[:, :, 0]
        QGC[:, :, -1] += (X[1:] - targets.XR[1:]) * w.state * scale[:, None]
        rows = np.empty((N, self.nu, GC.shape[2]))
        Z = QGC[N - 1]
        for i in range(N - 1, -1, -1):
            rows[i] = B[i].T @ Z
            if i:
                Z = QGC[i - 1] + A[i].T @ Z
        H = rows[:, :, :-1].reshape(N * self.nu, -1)
        H = 0.5 * (H + H.T)
        d = self._diag
        H[d, d] += self._R
        g = rows[:, :, -1].ravel() + (h * w.input * (U - targets.UR)).ravel()
        H[d, d] += WOLFE * np.abs(H[d, d]).max()
        return H, g, QGC

    def _state_rows(self, X, GC) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joints' position limits at nodes 1..N as rows of the condensed QP."""
        if not self.n_rows:
            return np.zeros(0), np.zeros(0), np.zeros((0, self.N * self.nu))
        idx = np.array([j for j, _, _ in self.bounds.joints])
        lo = np.array([lo for _, lo, _ in self.bounds.joints])
        hi = np.array([hi for _, _, hi in self.bounds.joints])
        base = X[1:, idx] + GC[1:, idx, -1]
        return (lo - base).ravel(), (hi - base).ravel(), GC[1:, idx, :-1].reshape(-1, GC.shape[2] - 1)


def _conic(name: str, n: int, rows: int) -> ca.Function:
    """CasADi's interface to a dense QP solver (quiet, failures reported in its stats)."""
    opts: dict = {"error_on_fail": False}
    if name == "qpoases":
        opts |= {"printLevel": "none", "sparse": False}
    elif name == "osqp":
        opts |= {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 10000, "polishing": True}}
    elif name == "proxqp":
        opts |= {"proxqp": {"eps_abs": 1e-9}}
    return ca.conic("nmpc_qp", name, {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)}, opts)
