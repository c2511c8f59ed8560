"""Test helpers for the physics tests: an independent numpy re-computation of the two
rigid bodies' kinematics, the energy, the momenta, smooth random inputs, a tight
DOP853 integrator and a backend picker.

The kinematics here are written from the project's conventions alone (z up,
R0 = Rz(yaw) Ry(pitch) Rx(roll), R1b = Rz(theta1) Ry(theta2), arm mounted at the
quadrotor CoM, link CoM at R1b [0,0,-l/2], end effector at R1b [0,0,-l], inertias
about each body's CoM in its own frame); they share no code with derive/ or the
generated model, which is the point: agreement is evidence, not a restatement.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from qrm_toolchain.formats.model_file import PARAM_NAMES, load

NQ = 8
E3 = np.array([0.0, 0.0, 1.0])
RTOL, ATOL = 1e-13, 1e-13  # DOP853 tolerances used throughout


# --- measured numbers ---------------------------------------------------------------
class Measured(dict):
    """The worst value seen per check in one test module, printed after its tests
    (pytest -s) so that the margins to the tolerances stay visible."""

    def record(self, key, value):
        self[key] = max(float(value), self.get(key, 0.0))

    def show(self):
        for k, v in sorted(self.items()):
            print(f"  {k:72s} {v:.3e}")


# --- parameters -------------------------------------------------------------------
def param_dict(params=None) -> dict[str, float]:
    """Default parameters (models/paper.toml) with a dict of overrides applied."""
    values = dict(load().parameters)
    if params:
        unknown = set(params) - set(PARAM_NAMES)
        assert not unknown, unknown
        values.update({k: float(v) for k, v in params.items()})
    return values


def param_vector(params=None) -> np.ndarray:
    d = param_dict(params)
    return np.array([d[k] for k in PARAM_NAMES], dtype=float)


def inertia(d: dict, prefix: str) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = (d[f"{prefix}{k}"] for k in ("xx", "yy", "zz", "xy", "xz", "yz"))
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


# --- independent kinematics ------------------------------------------------------------
def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass
class Bodies:
    """Both rigid bodies at one state, inertial frame: CoM position r, CoM velocity v,
    rotation R (body -> inertial), inertial angular velocity w, mass m, inertia J
    (about the CoM, body frame)."""

    r: tuple[np.ndarray, np.ndarray]
    v: tuple[np.ndarray, np.ndarray]
    R: tuple[np.ndarray, np.ndarray]
    w: tuple[np.ndarray, np.ndarray]
    m: tuple[float, float]
    J: tuple[np.ndarray, np.ndarray]
    ee: np.ndarray

    @property
    def mass(self) -> float:
        return self.m[0] + self.m[1]

    @property
    def com(self) -> np.ndarray:
        return (self.m[0] * self.r[0] + self.m[1] * self.r[1]) / self.mass

    @property
    def com_velocity(self) -> np.ndarray:
        return (self.m[0] * self.v[0] + self.m[1] * self.v[1]) / self.mass

    def kinetic_energy(self) -> float:
        T = 0.0
        for m, v, R, w, J in zip(self.m, self.v, self.R, self.w, self.J):
            wb = R.T @ w
            T += 0.5 * m * v @ v + 0.5 * wb @ J @ wb
        return float(T)

    def linear_momentum(self) -> np.ndarray:
        return self.m[0] * self.v[0] + self.m[1] * self.v[1]

    def angular_momentum(self, about=None) -> np.ndarray:
        """Total angular momentum about a point (default: the system CoM)."""
        c = self.com if about is None else np.asarray(about)
        L = np.zeros(3)
        for m, r, v, R, w, J in zip(self.m, self.r, self.v, self.R, self.w, self.J):
            L += m * np.cross(r - c, v) + R @ J @ R.T @ w
        return L


def bodies(q, qd, params=None) -> Bodies:
    full = isinstance(params, dict) and set(params) >= set(PARAM_NAMES)
    d = params if full else param_dict(params)
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    roll, pitch, yaw, t1, t2 = q[3:8]
    droll, dpitch, dyaw, dt1, dt2 = qd[3:8]
    ex, ey, ez = np.eye(3)
    R0 = Rz(yaw) @ Ry(pitch) @ Rx(roll)
    R1b = Rz(t1) @ Ry(t2)
    R1 = R0 @ R1b
    # inertial angular velocities: each rate about its axis as carried by the rotations before it
    w0 = dyaw * ez + dpitch * (Rz(yaw) @ ey) + droll * (Rz(yaw) @ Ry(pitch) @ ex)
    w1 = w0 + R0 @ (dt1 * ez + dt2 * (Rz(t1) @ ey))
    l = d["l"]
    r1_rel = R1 @ np.array([0.0, 0.0, -l / 2])  # link CoM relative to the mount = eta0
    eta0, v0 = q[0:3].copy(), qd[0:3].copy()
    return Bodies(
        r=(eta0, eta0 + r1_rel),
        v=(v0, v0 + np.cross(w1, r1_rel)),
        R=(R0, R1),
        w=(w0, w1),
        m=(d["m0"], d["m1"]),
        J=(inertia(d, "I0"), inertia(d, "I1")),
        ee=eta0 + R1 @ np.array([0.0, 0.0, -l]),
    )


def independent_mass_matrix(q, params=None) -> np.ndarray:
    """M(q) from the kinetic energy alone (T is a quadratic form in qd, so polarization
    recovers it exactly: M_ii = 2 T(e_i), M_ij = T(e_i + e_j) - T(e_i) - T(e_j))."""
    d = param_dict(params)
    I = np.eye(NQ)
    T1 = np.array([bodies(q, I[i], d).kinetic_energy() for i in range(NQ)])
    M = np.diag(2 * T1)
    for i in range(NQ):
        for j in range(i + 1, NQ):
            M[i, j] = M[j, i] = bodies(q, I[i] + I[j], d).kinetic_energy() - T1[i] - T1[j]
    return M


# --- inputs ---------------------------------------------------------------------------------
class SmoothInput:
    """tau(t) = offset + sum_k a_k sin(w_k t + phi_k) per coordinate: smooth (C-infinity),
    time-varying, reproducible from a seeded Generator."""

    def __init__(self, rng: np.random.Generator, amplitude, n_modes: int = 3, w_range=(0.3, 3.0), offset=None):
        amplitude = np.broadcast_to(np.asarray(amplitude, float), (NQ,))
        self.a = rng.normal(size=(n_modes, NQ)) * amplitude / np.sqrt(n_modes)
        self.w = rng.uniform(*w_range, size=(n_modes, NQ))
        self.phi = rng.uniform(0, 2 * np.pi, size=(n_modes, NQ))
        self.offset = np.zeros(NQ) if offset is None else np.asarray(offset, float)

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + (self.a * np.sin(self.w * t + self.phi)).sum(axis=0)


# --- integration ------------------------------------------------------------------------------
def simulate(
    model,
    q0,
    qd0,
    t_end: float,
    tau=None,
    n_eval: int = 201,
    work: bool = False,
    rtol: float = RTOL,
    atol: float = ATOL,
):
    """Integrate M qdd + C qd + G = tau(t, q, qd) with DOP853 (8th order, error-controlled).

    Returns (t, q, qd, W, sol) with W(t) = int_0^t qd^T tau dt integrated as an extra
    state (only if work=True; else None)."""
    zero = np.zeros(NQ)

    def f(t, y):
        q, qd = y[:NQ], y[NQ : 2 * NQ]
        u = zero if tau is None else tau(t, q, qd)
        qdd = model.forward_dynamics(q, qd, u)
        out = np.concatenate([qd, qdd, [qd @ u]]) if work else np.concatenate([qd, qdd])
        return out

    y0 = np.concatenate([q0, qd0, [0.0]] if work else [q0, qd0])
    t_eval = np.linspace(0.0, t_end, n_eval)
    sol = solve_ivp(f, (0.0, t_end), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    assert sol.success, sol.message
    Y = sol.y.T
    q, qd = np.ascontiguousarray(Y[:, :NQ]), np.ascontiguousarray(Y[:, NQ : 2 * NQ])
    return sol.t, q, qd, (Y[:, -1].copy() if work else None), sol


# --- backends -----------------------------------------------------------------------------------
class Lambdified:
    """tests/lambdified.py (the derivation as numpy) behind the runtime model's interface:
    the development stand-in until runtime.load_model exists, and a third backend."""

    def __init__(self, params=None):
        import lambdified as L

        self._L = L
        self.p = param_vector(params)

    def mass_matrix(self, q):
        return self._L.mass_matrix(q, self.p)

    def coriolis_matrix(self, q, qd):
        return self._L.coriolis_matrix(q, qd, self.p)

    def gravity(self, q):
        return self._L.gravity(q, self.p)

    def bias(self, q, qd):
        return self._L.bias(q, qd, self.p)

    def forward_dynamics(self, q, qd, tau):
        return self._L.forward_dynamics(q, qd, tau, self.p)

    def system_com(self, q):
        return self._L.quantity("eta_qm", q, self.p).ravel()

    def end_effector(self, q):
        return self._L.quantity("eta_ee", q, self.p).ravel()

    def locked_map(self, zeta):
        q = np.concatenate([np.zeros(3), zeta])
        return self._L.quantity("N", q, self.p)

    def shape_mass_matrix(self, zeta):
        q = np.concatenate([np.zeros(3), zeta])
        return self._L.quantity("M_S", q, self.p)

    def shape_coriolis_matrix(self, zeta, zeta_dot):
        q = np.concatenate([np.zeros(3), zeta])
        qd = np.concatenate([np.zeros(3), zeta_dot])
        return self._L.quantity("C_S", q, qd, self.p)


# QRM_TEST_BACKENDS (comma list; default "c,casadi"): the generated backends the physics and
# property tests run on.
BACKENDS = [b for b in os.environ.get("QRM_TEST_BACKENDS", "c,casadi").split(",") if b]
assert BACKENDS, "QRM_TEST_BACKENDS selects no backend"


def backend_model(backend, params=None):
    return load_model(params, backend)  # a broken runtime fails here, never skips


def load_model(params=None, backend: str = "c"):
    """The model under test: runtime.load_model for "c"/"casadi", the lambdified
    derivation for "sympy"."""
    if backend == "sympy":
        return Lambdified(params)
    from qrm_toolchain import runtime

    return runtime.load_model(params=params, backend=backend)


class PerturbedCoriolis:
    """A deliberately wrong model: the Coriolis/centrifugal forces scaled by (1 + eps),
    i.e. bias = (1 + eps) C qd + G.  It breaks qd^T (Mdot - 2C) qd = 0 and so the energy
    balance; the tests use it once to show they can fail."""

    def __init__(self, model, eps: float):
        self.model, self.eps = model, eps

    def __getattr__(self, name):
        return getattr(self.model, name)

    def bias(self, q, qd):
        return self.model.bias(q, qd) + self.eps * self.model.coriolis_matrix(q, qd) @ qd

    def forward_dynamics(self, q, qd, tau):
        return np.linalg.solve(self.model.mass_matrix(q), np.asarray(tau) - self.bias(q, qd))


class PerturbedGravity(PerturbedCoriolis):
    """A deliberately wrong model: bias = C qd + (1 + eps) G."""

    def bias(self, q, qd):
        return self.model.bias(q, qd) + self.eps * self.model.gravity(q)
