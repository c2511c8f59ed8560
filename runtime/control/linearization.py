"""The coupled plant linearized, and the controllability of a linearization (issue 23, part 3).

x = [q, qd] (2 nq), u = [rotor thrusts, joint torques] (runtime.control.trim), and

  x' = f(x, u) = [qd;  qdd(q, qd, tau(q, u))]                               (paper eq. (9))
  A = [[0, I], [dqdd/dq + M^-1 dtau/dq,  dqdd/dqd]],   B = [[0], [M^-1 dtau/du]]

with dqdd/dq, dqdd/dqd and M^-1 from the generated derivative kernels
(forward_dynamics_derivatives) and the input map's derivatives from trim.input_map.
Controllability: the PBH test at every eigenvalue of A, and the derivative order at which
the inputs first reach each output (2: directly, as a force; 4: through the attitude, as
the system CoM's x and y are: only the tilted thrust moves the CoM sideways).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qrm_toolchain.formats.model_file import Actuators
from qrm_toolchain.runtime.control.trim import (
    ROTORS,
    TrimError,
    check_chart,
    check_vector,
    forward_derivatives,
    input_map,
)
from qrm_toolchain.runtime.model.qrm_model import QRMModel

TRIM_TOL = 1e-8  # |x'|_inf at a state asked to be a trim (m/s, rad/s, m/s^2, rad/s^2)
PBH_TOL = 1e-9  # sigma_min([A - lambda I, B]) / max(1, |[A, B]|_2) below this: uncontrollable


def linearize_plant(
    model: QRMModel, actuators: Actuators, x, u, p, at_trim: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the coupled plant at (x, u) for parameters p; at_trim: refuse a state that
    is not an equilibrium (x' != 0), naming the residual."""
    nq = model.nq
    x = check_vector(x, 2 * nq, "x")
    u = check_vector(u, ROTORS + model.n_joints, "u")
    q, qd = x[:nq], x[nq:]
    check_chart(q, "linearize")
    tau, dtau_dq, dtau_du = input_map(model, actuators, q, u)
    dq, dqd, Minv, qdd = forward_derivatives(model, q, qd, tau, p)
    if at_trim:
        residual = np.abs(np.concatenate([qd, qdd]))
        if residual.max() > TRIM_TOL:
            worst = int(residual.argmax())
            name = model.coordinate_names[worst % nq] + ("' (a velocity)" if worst < nq else "'' (qdd)")
            raise TrimError(
                f"linearize(at_trim=True): (x, u) is not a trim: |x'| = {residual.max():.3g} > {TRIM_TOL:g}, "
                f"largest on {name}; runtime.hover gives a trim"
            )
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [dq + Minv @ dtau_dq, dqd]])
    B = np.vstack([np.zeros((nq, u.size)), Minv @ dtau_du])
    return A, B


@dataclass(frozen=True)
class Controllability:
    """rank: the PBH rank min over the eigenvalues of A (n when controllable); uncontrollable:
    the eigenvalues whose PBH matrix loses rank; reach_order: per output (row of C), the
    derivative order at which the inputs first reach it (None: never); tolerance: PBH_TOL."""

    n: int
    rank: int
    uncontrollable: tuple
    reach_order: tuple
    tolerance: float = PBH_TOL

    @property
    def controllable(self) -> bool:
        return not self.uncontrollable


def controllability(A: np.ndarray, B: np.ndarray, C: np.ndarray | None = None, tol: float = PBH_TOL) -> Controllability:
    """The PBH test of (A, B): rank [A - lambda I, B] = n at every eigenvalue lambda of A,
    with singular values relative to max(1, |[A, B]|); reach orders of the outputs C x
    (default: the coordinates q, the first half of x)."""
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(np.hstack([A, B]), 2)))
    ranks, lost = [], []
    for lam in _distinct(np.linalg.eigvals(A)):
        s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)
        r = int(np.count_nonzero(s > tol * scale))
        ranks.append(r)
        if r < n:
            lost.append(complex(lam))
    if C is None:
        C = np.eye(n)[: n // 2]
    return Controllability(n, min(ranks), tuple(lost), _reach_orders(A, B, C, tol * scale))


def _distinct(eigenvalues: np.ndarray, tol: float = 1e-7) -> list:
    out: list = []
    for lam in eigenvalues:
        if all(abs(lam - mu) > tol * max(1.0, abs(mu)) for mu in out):
            out.append(lam)
    return out


def _reach_orders(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float) -> tuple:
    """For each output row c_i of C, the smallest k with c_i A^(k-1) B nonzero: the inputs
    reach that output's k-th derivative (None: never)."""
    orders: list = [None] * C.shape[0]
    P = B.copy()
    for k in range(1, A.shape[0] + 1):
        for i in range(C.shape[0]):
            if orders[i] is None and np.linalg.norm(C[i] @ P) > tol * max(1.0, np.linalg.norm(C[i])):
                orders[i] = k
        P = A @ P
    return tuple(orders)
