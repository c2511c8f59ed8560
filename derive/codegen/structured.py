"""Cheap structured forms of the dynamics, derived from the kinematics (not typed in).

Three 'bodies' carry the shape kinetic energy, each with a body-frame velocity
v_b = J_b(zeta) zeta' and a constant weight I_b: the quadrotor rotation (omega0, I0),
the link rotation (omega1, I1, link frame) and the link CoM relative to the
quadrotor CoM in the quadrotor frame (u = R0^T r', r = R0 eta1b, weight mu I3,
mu = m0 m1 / m).  With zeta = [Phi, Theta]:
    omega0 = T Phi',  omega1 = X1 omega0 + Y1 Theta',  u = omega0 x e + Yu Theta'
(X1 = R1b^T, e = eta1b, Yu = de/dTheta), i.e. J_b = X_b [T 0] + [0 Y_b] with
X_u = -hat(e).  Then (eqs. (10), (17), (22), (25)):
    M_S = sum_b J_b^T I_b J_b = [[T^T A T, T^T B], [B^T T, D]],  A, B, D Theta-only,
    C_S zeta' = J_0^T (I0 a_0 + omega0 x I0 omega0) + J_1^T (I1 a_1 + omega1 x I1 omega1)
                + mu J_u^T a_u,
with the velocity-product accelerations a_b (d/dt v_b at zeta'' = 0, recursively)
    a_1 = X1 a_0 + (X1 omega0) x (Y1 Theta') + Y1' Theta',
    a_u = omega0 x u + a_0 x e + omega0 x (Yu Theta') + Yu' Theta'   (= R0^T r'' at zeta'' = 0),
Lagrange's equations for a rigid body in body coordinates and for a point; and
    N = -(m1/m) R0 J_u,  N' zeta' = -(m1/m) R0 a_u,  Mt12 = m1 R0 J_u,
    Mt22 = (M_S with m1 in place of mu),
    h_L = m1 R0 a_u + m g e3,   h_S = C_S zeta' + (m1/m) J_u^T (m1 a_u + m g R0^T e3)
(from B^T (M q'' + h) = Mbar nu' + Cbar nu + Gbar at q'' = 0, nu' = -[N' zeta'; 0]).
``pieces`` checks every kinematic relation above in the ring; tests/test_codegen.py
proves the emitted M, h, M_S, C_S zeta', N, N' zeta' equal the derivation exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .. import algebra as A
from ..kinematics import hat, rate_matrix, symmetric_inertia


@dataclass(frozen=True)
class Pieces:
    """Short canonical ring arrays the structured forms are assembled from."""
    R0: np.ndarray      # 3x3
    T: np.ndarray       # 3x3, omega0 = T Phi'
    a0: np.ndarray      # 3, T' Phi'
    X1: np.ndarray      # 3x3, R1b^T
    Y1: np.ndarray      # 3x2
    Y1d: np.ndarray     # 3, Y1' Theta'
    e: np.ndarray       # 3, eta1b
    Yu: np.ndarray      # 3x2, d eta1b / d Theta
    Yud: np.ndarray     # 3, Yu' Theta'
    blocks_S: tuple     # (A, B, D) with weight mu  (M_S)
    blocks_M: tuple     # (A, B, D) with weight m1  (Mt22)


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]],
                    dtype=object)


def pieces(d) -> Pieces:
    kin = d.kin
    qd = np.array(A.QD, dtype=object)
    zd, Phid, Thd = qd[3:8], qd[3:6], qd[6:8]
    J0 = rate_matrix(kin.omega0)[:, 3:8]
    J1 = rate_matrix(kin.omega1)[:, 3:8]
    T, e = J0[:, 0:3], kin.eta1b
    X1, Xu = kin.R1b.T, -hat(e)
    Y1 = J1[:, 3:5]
    Yu = np.array([[A.d_q(e[i], 6 + k) for k in range(2)] for i in range(3)], dtype=object)
    r = A.canon(kin.R0 @ e)
    Jr = np.array([[A.d_q(r[i], 3 + k) for k in range(5)] for i in range(3)], dtype=object)
    Ju = A.canon(kin.R0.T @ Jr)
    # The factorizations J_b = X_b [T 0] + [0 Y_b] (module docstring), checked exactly.
    assert A.is_zero(J0[:, 3:5]) and A.is_zero(J1[:, 0:3] - X1 @ T), "omega1 = X1 omega0 + Y1 Theta'"
    assert A.is_zero(Ju[:, 0:3] - Xu @ T) and A.is_zero(Ju[:, 3:5] - Yu), "u = omega0 x e + Yu Theta'"
    a0 = A.canon(A.time_derivative(T) @ Phid)
    Y1d = A.canon(A.time_derivative(Y1) @ Thd)
    Yud = A.canon(A.time_derivative(Yu) @ Thd)
    w0 = T @ Phid
    a1 = X1 @ a0 + _cross(X1 @ w0, Y1 @ Thd) + Y1d
    u = _cross(w0, e) + Yu @ Thd
    au = _cross(w0, u) + _cross(a0, e) + _cross(w0, Yu @ Thd) + Yud
    assert A.is_zero(a1 - A.time_derivative(J1) @ zd), "a_1 recursion"
    assert A.is_zero(au - kin.R0.T @ (A.time_derivative(Jr) @ zd)), "a_u recursion"
    I0, I1 = symmetric_inertia("I0"), symmetric_inertia("I1")

    def blocks(weight):
        return (A.canon(I0 + X1.T @ I1 @ X1 + Xu.T @ Xu * weight),
                A.canon(X1.T @ I1 @ Y1 + Xu.T @ Yu * weight),
                A.canon(Y1.T @ I1 @ Y1 + Yu.T @ Yu * weight))
    g = A.GEN
    return Pieces(R0=kin.R0, T=T, a0=a0, X1=X1, Y1=Y1, Y1d=Y1d, e=e, Yu=Yu, Yud=Yud,
                  blocks_S=blocks(g["m0"] * g["m1"] * A.W), blocks_M=blocks(g["m1"]))


def _m(arr, conv):
    arr = np.asarray(arr, dtype=object)
    if arr.ndim == 1:
        return sp.Matrix([conv(p) for p in arr])
    return sp.Matrix(arr.shape[0], arr.shape[1], [conv(p) for p in arr.ravel()])


def _inertia(prefix):
    return sp.Matrix(3, 3, [sp.Symbol(str(p)) for p in symmetric_inertia(prefix).ravel()])


def _scross(a, b):
    return sp.Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def forms(d, conv):
    """The structured forms as sympy expressions of the converted (``conv``) ring pieces."""
    P = pieces(d)
    R0, T, a0, X1, Y1, Y1d, e, Yu, Yud = (_m(getattr(P, k), conv) for k in
                                          ("R0", "T", "a0", "X1", "Y1", "Y1d", "e", "Yu", "Yud"))
    Phid = sp.Matrix([sp.Symbol(f"qd{3 + i}") for i in range(3)])
    Thd = sp.Matrix([sp.Symbol(f"qd{6 + i}") for i in range(2)])
    m0, m1, w, g = (sp.Symbol(n) for n in ("m0", "m1", "w", "g"))
    I0, I1 = _inertia("I0"), _inertia("I1")
    mu, m = m0 * m1 * w, m0 + m1
    w0 = T * Phid
    X1w0 = X1 * w0
    wr = Y1 * Thd
    w1 = X1w0 + wr
    ed = Yu * Thd
    u = _scross(w0, e) + ed
    a1 = X1 * a0 + _scross(X1w0, wr) + Y1d
    au = _scross(w0, u) + _scross(a0, e) + _scross(w0, ed) + Yud

    def JuT(v):
        """J_u^T v = [T^T (e x v); Yu^T v]  (J_u = [-hat(e) T, Yu])."""
        return (T.T * _scross(e, v)).col_join(Yu.T * v)

    f0 = I0 * a0 + _scross(w0, I0 * w0)
    f1 = I1 * a1 + _scross(w1, I1 * w1)
    fu = mu * au
    # sum_b J_b^T f_b with J_b^T f = [T^T X_b^T f; Y_b^T f]
    cs_zd = (T.T * (f0 + X1.T * f1 + _scross(e, fu))).col_join(Y1.T * f1 + Yu.T * fu)

    def congruence(blocks):
        """sum_b J_b^T I_b J_b = [[T^T A T, T^T B], [B^T T, D]]."""
        Ab, Bb, Db = (_m(x, conv) for x in blocks)
        TB = T.T * Bb
        return (T.T * Ab * T).row_join(TB).col_join(TB.T.row_join(Db))

    Ju = (-_hat(e) * T).row_join(Yu)
    e3 = sp.Matrix([0, 0, 1])
    h_L = m1 * (R0 * au) + m * g * e3
    h_S = cs_zd + (m1 * w) * JuT(m1 * au + m * g * R0[2, :].T)
    M = sp.zeros(8, 8)
    M[0:3, 0:3] = m * sp.eye(3)
    M[0:3, 3:8] = m1 * (R0 * Ju)
    M[3:8, 0:3] = M[0:3, 3:8].T
    M[3:8, 3:8] = congruence(P.blocks_M)
    return dict(R0=R0, Ju=Ju, au=au, cs_zd=cs_zd, M_S=congruence(P.blocks_S), JuT=JuT,
                N=-(m1 * w) * (R0 * Ju), Ndot_zd=-(m1 * w) * (R0 * au),
                h=h_L.col_join(h_S), M=M)


def _hat(v):
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
