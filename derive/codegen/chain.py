"""The chain of one model unrolled as sympy expressions: the pieces the structured forms
(structured.py) are made of, in the derivation's kinematics (derive/kinematics.py: ``hat``,
``axis_rotation``, ``scaled``; derive/algebra.py: ``inertia``, over the ``ExpressionAlgebra``).

Nothing is expanded: the chain is unrolled as products of the per-joint rotations and the
recursions below, and ``lowering.lower`` shares what recurs by CSE.

Frames and symbols.  zeta = [Phi, Theta]; body frame = the quadrotor's.  Joint j:
Q_j = Q_{j-1} Rot(a_j, theta_j), origin o_j = o_{j-1} + Q_{j-1} origin_j, axis
z_j = Q_j a_j; link k on joint j(k): CoM c_k = o_j + Q_j com_k, inertia
Ib_k = Q_j I_k Q_j^T (body frame); cbar = sum_k m_k c_k.  Body-frame Jacobians in
zeta' of the rigid bodies: rotation  J = [T, (z_1 .. z_j, 0)], translation of
link CoM k relative to the quadrotor CoM  J_k = [-hat(c_k) T, (z_i x (c_k - o_i))_i].
The relative translational KE is 1/2 sum_k m_k |J_k zeta'|^2 - 1/(2m) |Jbar zeta'|^2
(Jbar = sum_k m_k J_k, eta_qm' = eta0' + w R0 Jbar zeta'), so (eqs. (10), (17), (22)):
    M_S  = [[T^T A T, T^T B], [B^T T, D]],  Mt22 the same without the -w terms,
    Mt12 = R0 Jbar,  N = -w R0 Jbar,  N' zeta' = -w R0 abar.
Velocity products (all accelerations at zeta'' = 0, body coordinates): omega0 = T Phi',
a0 = T' Phi'; absolute angular velocities Omega_j = Omega_{j-1} + z_j theta_j' (Omega_{-1} =
omega0) and their rates alpha_j = alpha_{j-1} + Omega_{j-1} x z_j theta_j' (alpha_{-1} = a0);
joint origins  ao_j = ao_{j-1} + alpha_{j-1} x s_j + Omega_{j-1} x (Omega_{j-1} x s_j)
(s_j = o_j - o_{j-1}, ao of the quadrotor CoM = 0); link CoM (r_k = c_k - o_j)
a_k = ao_j + alpha_j x r_k + Omega_j x (Omega_j x r_k)  (= R0^T r_k'');
link rotation f_k = Ib_k alpha_j + Omega_j x Ib_k Omega_j,
quadrotor f_0 = I0 a0 + omega0 x I0 omega0.  The generalized force of body wrenches
sum_b J_b^T f_b = [T^T (f_0 + sum_k f_k + c_k x F_k);  z_j . (n_j - o_j x F_j)] with the
backward sums n_j, F_j over the links beyond joint j (Newton-Euler's backward pass):
    C_S zeta' : F_k = m_k a_k - m_k w abar,
    h_S (q coordinates, with gravity) : F_k = m_k (a_k + g R0^T e3),
    forward dynamics rhs = tau_zeta + N^T tau_xyz - C_S zeta' : F_k = m_k a_k - m_k w (abar - R0^T tau_xyz)
(structured.py's ``forward_dynamics``: that system in body coordinates, solved by ``block_solve``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from qrm_toolchain.formats.model_file import Model

from ..algebra import ExpressionAlgebra, exact, expressions
from ..kinematics import angular_jacobian, axis_rotation, axis_vector, cross, dot, euler_zyx, hat, scaled
from .derivatives import geometric_rules


class Leaves:
    """Named intermediate quantities (frames, origins, axes, CoMs, body inertias,
    velocity products): later expressions refer to them by symbol, so expressions
    stay small, derivatives follow the chain rule through them, and the emitted
    code computes each once.  ``defs``: (symbol, expression) in dependency order."""

    def __init__(self) -> None:
        self.defs: list[tuple[sp.Symbol, sp.Expr]] = []

    def matrix(self, name: str, M, symmetric: bool = False) -> sp.Matrix:
        """M with every non-numeric entry replaced by a leaf k_<name>_<i><j> (or k_<name>_<i>
        for a column); with ``symmetric`` the lower triangle mirrors the upper."""
        M = sp.Matrix(M)
        out = sp.zeros(*M.shape)
        for i in range(M.shape[0]):
            for j in range(M.shape[1]):
                if symmetric and j < i:
                    out[i, j] = out[j, i]
                    continue
                e = M[i, j]
                if e.is_number:
                    out[i, j] = e
                    continue
                sym = sp.Symbol(f"k_{name}_{i}{j}" if M.shape[1] > 1 else f"k_{name}_{i}")
                self.defs.append((sym, e))
                out[i, j] = sym
        return out


@dataclass
class Chain:
    """The structured pieces of one model (module docstring), sympy expressions; the
    working state of the structured forms stage (the solvers add leaves to it)."""

    model: Model
    alg: ExpressionAlgebra
    leaves: Leaves
    rules: dict  # joint index i -> {leaf symbol: d leaf / d theta_i}
    angles: tuple
    R0: sp.Matrix
    dR0: tuple  # dR0/dphi_i, i = 0..2
    T: sp.Matrix
    R0T: sp.Matrix  # R0 T (ZYX: [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]]), reduced
    dT: tuple  # dT/dphi_i
    Tadj: sp.Matrix  # adj(T), reduced on the circles s^2 + c^2 = 1
    Tdet: sp.Expr  # det(T), reduced likewise
    a0: sp.Matrix
    omega0: sp.Matrix
    Q: list
    o: list
    z: list
    links: list  # (joint index, mass symbol, inertia body frame, c_k)
    p_ee: sp.Matrix
    cbar: sp.Matrix
    Ybar: sp.Matrix  # 3 x n
    abar: sp.Matrix
    a: list  # per link: a_k
    f_rot: list  # per link: f_k (body coordinates)
    f0: sp.Matrix
    rotations: list  # per joint: Rot(a_j, theta_j), Q_j = Q_{j-1} Rot(a_j, theta_j)
    Om_tip: sp.Matrix  # Omega_{n-1}, the last joint's absolute angular velocity (body coordinates)
    alpha_rel: sp.Matrix  # alpha_{n-1} - a0 = sum_j Omega_{j-1} x z_j theta_j' (the joints' part)
    Ti: sp.Matrix | None = None  # T^-1 as leaves, made once (structured.py's ``T_inverse``)


def adjugate3(t: np.ndarray) -> np.ndarray:
    """The adjugate of a 3 x 3 array (any ring): adj(t) t = det(t) I."""
    adj = np.empty((3, 3), dtype=object)
    for i in range(3):
        for j in range(3):
            r = [k for k in range(3) if k != j]
            c = [k for k in range(3) if k != i]
            adj[i, j] = (-1) ** (i + j) * (t[r[0], c[0]] * t[r[1], c[1]] - t[r[0], c[1]] * t[r[1], c[0]])
    return adj


def _ring_to_sympy(arr) -> list:
    return [p.as_expr() for p in list(arr)]


def _ring_matrix(arr) -> sp.Matrix:
    return sp.Matrix(3, 3, _ring_to_sympy(np.asarray(arr).ravel()))


@dataclass(frozen=True)
class Attitude:
    """R0 and the Euler-rate map T with what the forms need of them, derived exactly in the
    3-angle ring (derive/kinematics.py's ``euler_zyx``, ``angular_jacobian``) and reduced there."""

    R0: sp.Matrix
    dR0: tuple
    T: sp.Matrix
    dT: tuple
    R0T: sp.Matrix
    Tadj: sp.Matrix
    Tdet: sp.Expr
    a0: sp.Matrix


def attitude() -> Attitude:
    E = exact((), 1)
    R0r = E.canon(euler_zyx(E))
    Tr = angular_jacobian(R0r, E)[:, 3:6]
    Phid_r = [E.QD[3], E.QD[4], E.QD[5]]
    a0r = E.canon(E.time_derivative(Tr) @ Phid_r)
    dT = tuple(_ring_matrix(E.canon(E.d_q_array(Tr, 3 + i))) for i in range(3))
    dR0 = tuple(_ring_matrix(E.canon(E.d_q_array(R0r, 3 + i))) for i in range(3))
    Tadj_r = adjugate3(Tr)
    return Attitude(
        R0=_ring_matrix(R0r),
        dR0=dR0,
        T=_ring_matrix(Tr),
        dT=dT,
        R0T=_ring_matrix(E.canon(R0r @ Tr)),  # R0 T: Euler rates -> inertial angular velocity
        Tadj=_ring_matrix(E.canon(Tadj_r)),
        Tdet=E.canon(sum(Tr[0, j] * Tadj_r[j, 0] for j in range(3))).as_expr(),
        a0=sp.Matrix(_ring_to_sympy(a0r)),
    )


def _mass_weighted(links: list, o: list, z: list, A: ExpressionAlgebra) -> tuple[sp.Matrix, sp.Matrix]:
    """(cbar, Ybar): sum_k m_k c_k and its Jacobian in Theta', column j = sum over the links
    beyond joint j of m_k z_j x (c_k - o_j) (module docstring)."""
    cbar = sum((mk * ck for _, mk, _, ck in links), sp.zeros(3, 1))
    Ybar = sp.zeros(3, len(z))
    for j in range(len(z)):
        for jk, mk, _, ck in links:
            if jk >= j:
                Ybar[:, j] += mk * cross(z[j], ck - o[j], A)
    return cbar, Ybar


def chain(model: Model) -> Chain:
    """The model's chain forward (module docstring): frames, origins, axes, the link CoMs and
    body inertias, and the velocity products by the absolute angular velocity Om_j (body
    coordinates) and its rate alpha_j = alpha_{j-1} + Om_{j-1} x z_j theta_j' (alpha_0 = a0):
    a point r fixed in link j accelerates (zeta'' = 0) by alpha_j x r + Om_j x (Om_j x r)
    relative to its joint."""
    A = expressions(tuple(model.joint_names), len(model.links))
    qd = A.QD
    att = attitude()
    omega0 = att.T * sp.Matrix(qd[3:6])
    Q, o, z = [], [], []
    Qj, oj = sp.eye(3), sp.zeros(3, 1)
    lv = Leaves()
    Om = lv.matrix("om", omega0)  # absolute angular velocity of the current body
    alpha = att.a0  # its rate at zeta'' = 0
    ao = sp.zeros(3, 1)  # joint-origin acceleration (zeta'' = 0)
    links, a, f_rot, rotations = [], [], [], []
    alpha_rel = sp.zeros(3, 1)
    for j, joint in enumerate(model.joints):
        step = Qj * scaled(joint.origin, model.length, A)
        if any(x != 0 for x in step):
            ao = lv.matrix(f"ao{j}", ao + cross(alpha, step, A) + cross(Om, cross(Om, step, A), A))
        oj = lv.matrix(f"o{j}", oj + step)
        zj = lv.matrix(f"z{j}", Qj * axis_vector(joint.axis, A))
        th = qd[6 + j]
        rate = cross(Om, zj, A) * th  # Omega_{j-1} x z_j theta_j'
        alpha_rel = alpha_rel + rate
        alpha = lv.matrix(f"al{j}", alpha + rate)
        Om = lv.matrix(f"Om{j}", Om + zj * th)
        rotations.append(axis_rotation(joint.axis, 3 + j, A))
        Qj = lv.matrix(f"Q{j}", Qj * rotations[-1])
        Q.append(Qj)
        o.append(oj)
        z.append(zj)
        if joint.link is not None:
            k = len(links) + 1
            r = lv.matrix(f"r{k}", Qj * scaled(joint.link.com, model.length, A))
            ck = lv.matrix(f"c{k}", oj + r) if any(x != 0 for x in oj) else r
            Ib = lv.matrix(f"Ib{k}", Qj * A.inertia(k) * Qj.T, symmetric=True)
            mk = A.GEN[f"m{k}"]
            links.append((j, mk, Ib, ck))
            a.append(lv.matrix(f"a{k}", ao + cross(alpha, r, A) + cross(Om, cross(Om, r, A), A)))
            f_rot.append(lv.matrix(f"f{k}", Ib * alpha + cross(Om, Ib * Om, A)))
    p_ee = lv.matrix("ee", oj + Qj * scaled(model.end_effector, model.length, A))
    rules = geometric_rules(Q, o, z, links, A)
    cbar, Ybar = _mass_weighted(links, o, z, A)
    abar = sum((mk * ak for (_, mk, _, _), ak in zip(links, a)), sp.zeros(3, 1))
    I0 = A.inertia(0)
    f0 = I0 * att.a0 + cross(omega0, I0 * omega0, A)
    return Chain(
        model=model,
        alg=A,
        leaves=lv,
        rules=rules,
        angles=A.angles,
        R0=att.R0,
        dR0=att.dR0,
        T=att.T,
        R0T=att.R0T,
        dT=att.dT,
        Tadj=att.Tadj,
        Tdet=att.Tdet,
        a0=att.a0,
        omega0=omega0,
        Q=Q,
        o=o,
        z=z,
        links=links,
        p_ee=p_ee,
        cbar=cbar,
        Ybar=Ybar,
        abar=abar,
        a=a,
        f_rot=f_rot,
        f0=f0,
        rotations=rotations,
        Om_tip=Om,
        alpha_rel=alpha_rel,
    )


def wrench_sums(
    ch: Chain, f0: sp.Matrix, f_rot: Sequence[sp.Matrix], F: Sequence[sp.Matrix]
) -> tuple[sp.Matrix, sp.Matrix]:
    """(top, theta) of sum_b J_b^T f_b = [T^T top; theta] (module docstring): the body-frame
    moment about the quadrotor CoM and the joint components, by a backward pass."""
    A = ch.alg
    n = len(ch.z)
    top = f0 + sum((fr + cross(ck, Fk, A) for fr, (_, _, _, ck), Fk in zip(f_rot, ch.links, F)), sp.zeros(3, 1))
    theta = []
    for j in range(n):
        nj, Fj = sp.zeros(3, 1), sp.zeros(3, 1)
        for fr, (jk, _, _, ck), Fk in zip(f_rot, ch.links, F):
            if jk >= j:
                nj += fr + cross(ck, Fk, A)
                Fj += Fk
        theta.append(dot(ch.z[j], nj - cross(ch.o[j], Fj, A), A))
    return top, sp.Matrix(theta)


def generalized_force(ch: Chain, f0: sp.Matrix, f_rot: Sequence[sp.Matrix], F: Sequence[sp.Matrix]) -> sp.Matrix:
    """sum_b J_b^T f_b (module docstring), zeta coordinates, by a backward pass."""
    top, theta = wrench_sums(ch, f0, f_rot, F)
    return (ch.T.T * top).col_join(theta)


def reduced_mass(ch: Chain) -> sp.Expr:
    """m0 m1 / (m0 + m1) = m1 - w m1^2, for a chain with one massive link."""
    return ch.alg.GEN["m0"] * ch.links[0][1] * ch.alg.W


Blocks = tuple[sp.Matrix, sp.Matrix, sp.Matrix]


def blocks(ch: Chain, relative: bool) -> Blocks:
    """(A, B, D) of M_S (relative=True: with the -w Jbar^T Jbar term) or of Mt22."""
    alg = ch.alg
    n = len(ch.z)
    w = alg.W
    A = alg.inertia(0)
    B = sp.zeros(3, n)
    D = sp.zeros(n, n)
    # One massive link: the relative terms merge, m1 - w m1^2 = m0 m1 w (the reduced mass).
    single = relative and len(ch.links) == 1
    for jk, mk, Ib, ck in ch.links:
        Yw = sp.zeros(3, n)
        Yt = sp.zeros(3, n)
        for i in range(jk + 1):
            Yw[:, i] = ch.z[i]
            Yt[:, i] = cross(ch.z[i], ck - ch.o[i], alg)
        Hc = hat(ck, alg)
        mt = reduced_mass(ch) if single else mk
        A += Ib + mt * Hc.T * Hc
        B += Ib * Yw - mt * Hc.T * Yt
        D += Yw.T * Ib * Yw + mt * Yt.T * Yt
    if relative and not single:
        Hb = hat(ch.cbar, alg)
        A -= w * Hb.T * Hb
        B -= -w * Hb.T * ch.Ybar
        D -= w * ch.Ybar.T * ch.Ybar
    return A, B, D


def fast_blocks(ch: Chain, relative: bool) -> Blocks:
    """``blocks`` by the composite A_k = Ib_k + m_k hat(c_k)^T hat(c_k) of each link (its
    inertia about the quadrotor CoM; m_k: the reduced mass for one massive link in the
    relative form) and p_i = o_i x z_i:  B_i = A_k z_i - m_k hat(c_k)^T p_i,
    D_ij = z_i . B_j + m_k p_i . Y_j (Y_j = z_j x (c_k - o_j)); p_i = 0 for a joint at the
    quadrotor CoM.  For the value kernels (M, forward dynamics); the derivatives (C, C_S)
    differentiate ``blocks``.  (Also tried: A_k = Q_j (I_k + m_k hat(r_k)^T hat(r_k)) Q_j^T
    in the link frame, its axes sparse there: more operations after CSE than through Ib_k.)"""
    alg = ch.alg
    n = len(ch.z)
    single = relative and len(ch.links) == 1
    if relative and not single:
        return blocks(ch, relative)
    A = alg.inertia(0)
    B = sp.zeros(3, n)
    D = sp.zeros(n, n)
    for jk, mk, Ib, ck in ch.links:
        mt = reduced_mass(ch) if single else mk
        Hc = hat(ck, alg)
        Ak = Ib + mt * Hc.T * Hc
        A += Ak
        P = [cross(ch.o[i], ch.z[i], alg) for i in range(jk + 1)]
        Bk = [Ak * ch.z[i] - mt * Hc.T * P[i] for i in range(jk + 1)]
        Y = [cross(ch.z[i], ck - ch.o[i], alg) for i in range(jk + 1)]
        for i in range(jk + 1):
            B[:, i] += Bk[i]
            for j in range(jk + 1):
                D[i, j] += dot(ch.z[i], Bk[j], alg) + mt * dot(P[i], Y[j], alg)
    return A, B, D


def congruence(ch: Chain, A: sp.Matrix, B: sp.Matrix, D: sp.Matrix) -> sp.Matrix:
    """[[T^T A T, T^T B], [B^T T, D]]."""
    TB = ch.T.T * B
    return (ch.T.T * A * ch.T).row_join(TB).col_join(TB.T.row_join(D))


def jbar(ch: Chain) -> sp.Matrix:
    """Jbar = [-hat(cbar) T, Ybar] (3 x (3 + n))."""
    return (-hat(ch.cbar, ch.alg) * ch.T).row_join(ch.Ybar)
