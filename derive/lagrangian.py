"""Lagrangian dynamics: M(q) q'' + C(q, q') q' + G(q) = tau  (paper eq. (9)).

The kinetic energy of the rigid bodies (quadrotor and every massive link, full
inertia tensors in their own frames, eqs. (5)-(6)) is quadratic in q', so its
Hessian is M = sum_b m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b with the velocity Jacobians
of the kinematics (lemma kinetic_energy checks KE = 1/2 q'^T M q').  C is built
from the Christoffel symbols of the first kind of M, G = dU/dq with
U = g sum_b m_b <eta_b, e3> (z up; the paper's eq. (7) has the opposite sign,
docs/paper-errata.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Kinematics, angular_jacobian, body_angular_velocity, point_jacobian


def _bodies(kin: Kinematics, A):
    """(mass, inertia, CoM (inertial), rotation (inertial)) of every rigid body."""
    yield A.GEN["m0"], A.inertia(0), kin.eta0, kin.R0
    for k, (eta, Rk) in enumerate(zip(kin.eta_links, kin.R_links)):
        yield A.GEN[f"m{k + 1}"], A.inertia(k + 1), eta, A.canon(kin.R0 @ Rk)


def kinetic_energy(kin: Kinematics, A, velocity=None):
    """KE of all rigid bodies along q' = velocity (default QD), eqs. (5)-(6)."""
    half = A.const(0.5)
    ke = A.ZERO
    for m, I, eta, Rb in _bodies(kin, A):
        v = A.time_derivative(eta, velocity)
        om = body_angular_velocity(Rb, A, velocity)
        ke = ke + half * m * (v @ v) + half * (om @ I @ om)
    return A.canonical(ke)


def potential_energy(kin: Kinematics, A):
    return A.canonical(A.GEN["g"] * sum((m * eta[2] for m, _, eta, _ in _bodies(kin, A)), A.ZERO))


def mass_matrix(kin: Kinematics, A):
    """M = the Hessian of KE in q' (module docstring)."""
    M = A.zeros(A.nq, A.nq)
    for m, I, eta, Rb in _bodies(kin, A):
        Jv, Jw = point_jacobian(eta, A), angular_jacobian(Rb, A)
        M = M + (Jv.T @ Jv) * m + Jw.T @ I @ Jw
    return A.canon(M)


def christoffel(M, coords, A):
    """Gamma[k][j][i] = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k), coords = q indices."""
    n = len(coords)
    dM = [A.d_q_array(M, c) for c in coords]
    half = A.const(0.5)
    return np.array(
        [
            [[A.canonical(half * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j])) for i in range(n)] for j in range(n)]
            for k in range(n)
        ],
        dtype=object,
    )


def coriolis(gamma, velocity, A):
    """C_kj = sum_i Gamma_kji v_i."""
    n = gamma.shape[0]
    return np.array(
        [
            [A.canonical(sum((gamma[k, j, i] * velocity[i] for i in range(n)), A.ZERO)) for j in range(n)]
            for k in range(n)
        ],
        dtype=object,
    )


@dataclass(frozen=True)
class Lagrangian:
    KE: object
    U: object
    M: np.ndarray  # nq x nq
    gamma: np.ndarray  # nq x nq x nq Christoffel symbols of the first kind
    C: np.ndarray  # nq x nq, C(q, qd)
    G: np.ndarray  # nq


def derive_lagrangian(kin: Kinematics, A) -> Lagrangian:
    M = mass_matrix(kin, A)
    U = potential_energy(kin, A)
    gamma = christoffel(M, list(range(A.nq)), A)
    C = coriolis(gamma, A.QD, A)
    G = np.array([A.canonical(A.d_q(U, i)) for i in range(A.nq)], dtype=object)
    return Lagrangian(KE=kinetic_energy(kin, A), U=U, M=M, gamma=gamma, C=C, G=G)
