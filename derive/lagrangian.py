"""Lagrangian dynamics: M(q) q'' + C(q, q') q' + G(q) = tau  (paper eq. (9)).

M is the Hessian of the kinetic energy in q' (eq. (8)), C is built from the
Christoffel symbols of the first kind of M, G = dU/dq with U = g sum m_i <eta_i, e3>
(z up; the paper's eq. (7) has the opposite sign, docs/paper-errata.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import algebra as A
from .kinematics import Kinematics, symmetric_inertia


def kinetic_energy(kin: Kinematics):
    """KE of both rigid bodies, full inertia tensors in their own frames (eqs. (5)-(6))."""
    g = A.GEN
    v0 = A.time_derivative(kin.eta0)
    v1 = A.time_derivative(kin.eta1)
    I0, I1 = symmetric_inertia("I0"), symmetric_inertia("I1")
    half = A.const(0.5)
    ke = half * g["m0"] * (v0 @ v0) + half * (kin.omega0 @ I0 @ kin.omega0)
    ke += half * g["m1"] * (v1 @ v1) + half * (kin.omega1 @ I1 @ kin.omega1)
    return A.canonical(ke)


def potential_energy(kin: Kinematics):
    g = A.GEN
    return A.canonical(g["g"] * (g["m0"] * kin.eta0[2] + g["m1"] * kin.eta1[2]))


def hessian_qd(ke):
    n = A.NQ
    first = [ke.diff(A.QD[i]) for i in range(n)]
    return np.array([[A.canonical(first[i].diff(A.QD[j])) for j in range(n)]
                     for i in range(n)], dtype=object)


def christoffel(M, coords):
    """Gamma[k][j][i] = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k), coords = q indices."""
    n = len(coords)
    dM = [A.d_q_array(M, c) for c in coords]
    half = A.const(0.5)
    return np.array([[[A.canonical(half * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]))
                       for i in range(n)] for j in range(n)] for k in range(n)], dtype=object)


def coriolis(gamma, velocity):
    """C_kj = sum_i Gamma_kji v_i."""
    n = gamma.shape[0]
    return np.array([[A.canonical(sum((gamma[k, j, i] * velocity[i] for i in range(n)), A.ZERO))
                      for j in range(n)] for k in range(n)], dtype=object)


@dataclass(frozen=True)
class Lagrangian:
    KE: object
    U: object
    M: np.ndarray        # 8x8
    gamma: np.ndarray    # 8x8x8 Christoffel symbols of the first kind
    C: np.ndarray        # 8x8, C(q, qd)
    G: np.ndarray        # 8


def derive_lagrangian(kin: Kinematics) -> Lagrangian:
    ke = kinetic_energy(kin)
    U = potential_energy(kin)
    M = hessian_qd(ke)
    gamma = christoffel(M, list(range(A.NQ)))
    C = coriolis(gamma, A.QD)
    G = np.array([A.canonical(A.d_q(U, i)) for i in range(A.NQ)], dtype=object)
    return Lagrangian(KE=ke, U=U, M=M, gamma=gamma, C=C, G=G)
