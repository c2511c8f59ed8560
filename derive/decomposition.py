"""Passive decomposition into the locked and shape systems (paper §II-C, §II-D).

With M = [[m I3, Mt12], [Mt12^T, Mt22]] (eq. (10)), zeta = [Phi, Theta] of
dimension 3 + n:
  N(zeta)   = -Mt12 / m                         (eq. (17)),
  B(zeta)   = [[I3, N], [0, I]],  q' = B nu,  nu = [eta_qm', zeta']   (eq. (20)),
  M_S       = Mt22 + N^T Mt12  (the Schur complement of m I3),       (eq. (22))
  C_S       = Christoffel matrix of M_S in zeta,                      (eq. (25))
  Mbar = B^T M B, Cbar = B^T (M B' + C B), Gbar = B^T G, taubar = B^T tau.
Algorithm 1: eta_qm^d = eta_ee^d + (eta_qm - eta_ee)(Phi^d, Theta^d), the
offset taken from the kinematics (the paper's undefined xi(m0, m1, zeta)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import Kinematics
from .lagrangian import Lagrangian, christoffel, coriolis


@dataclass(frozen=True)
class Decomposition:
    Mt12: np.ndarray  # 3 x ns
    Mt22: np.ndarray  # ns x ns
    N: np.ndarray  # 3 x ns
    B: np.ndarray  # nq x nq
    Bdot: np.ndarray  # nq x nq along zeta' = qd[3:]
    Ndot_zd: np.ndarray  # 3, N' zeta'
    M_S: np.ndarray  # ns x ns
    gamma_S: np.ndarray  # ns x ns x ns
    C_S: np.ndarray  # ns x ns in zeta' = qd[3:]
    ee_offset: np.ndarray  # 3, eta_qm - eta_ee (Algorithm 1)


def derive_decomposition(kin: Kinematics, lag: Lagrangian, A) -> Decomposition:
    M, nq = lag.M, A.nq
    Mt12, Mt22 = M[0:3, 3:nq], M[3:nq, 3:nq]
    assert A.is_zero(M[0:3, 0:3] - A.eye(3) * A.total_mass()), "M11 != m I3"
    N = A.canon(Mt12 * (-A.W))
    B = A.eye(nq)
    B[0:3, 3:nq] = N
    Bdot = A.canon(A.time_derivative(B))
    M_S = A.canon(Mt22 + N.T @ Mt12)
    # C_S is the Christoffel matrix of M_S in the zeta coordinates q[3:].
    gamma_S = christoffel(M_S, list(range(3, nq)), A)
    C_S = coriolis(gamma_S, A.QD[3:nq], A)
    Ndot_zd = A.canon(Bdot[0:3, 3:nq] @ np.array(A.QD[3:nq], dtype=object))
    ee_offset = A.canon(kin.eta_qm - kin.eta_ee)
    return Decomposition(
        Mt12=Mt12,
        Mt22=Mt22,
        N=N,
        B=B,
        Bdot=Bdot,
        Ndot_zd=Ndot_zd,
        M_S=M_S,
        gamma_S=gamma_S,
        C_S=C_S,
        ee_offset=ee_offset,
    )
