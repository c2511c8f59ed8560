"""Cheap structured forms of the dynamics for any serial arm, as sympy expressions.

Nothing is expanded: the chain is unrolled as products of the per-joint
rotations and the recursions below, and ``kernels.lower`` shares what recurs by
CSE.  ``kernels.build_kernels`` checks every emitted quantity against the
derivation (derive/pipeline.py) before anything is written: exactly for short
chains, at random points of GF(p) for long ones.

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
(``forward_dynamics``: that system in body coordinates, solved by ``block_solve``).
C and C_S are the Christoffel matrices 1/2 (M' + dq(M q') - dq(M q')^T) of the
structured M and M_S, differentiated symbolically (d s_k = c_k, d c_k = -s_k).
"""
from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import numpy as np
import sympy as sp

from qrm_toolchain.formats.exact import ratio, rational, unit_axis
from qrm_toolchain.formats.model_file import INERTIA_KEYS

from ..algebra import exact
from ..kinematics import EULER_ZYX, euler_zyx


def _sym(name):
    return sp.Symbol(name)


def _const(x):
    f = rational(x)
    return sp.Rational(f.numerator, f.denominator)


def _hat(v):
    return sp.Matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _cross(a, b):
    return sp.Matrix([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _dot(a, b):
    return sum((a[i] * b[i] for i in range(3)), sp.S.Zero)


def _rotate(rotations, v, transposed=False):
    """R_1 R_2 .. R_k v, or with ``transposed`` (R_1 .. R_k)^T v = R_k^T .. R_1^T v: a product
    of rotations applied one factor at a time (one plane rotation per axis-aligned factor)."""
    for R in (reversed(rotations) if not transposed else rotations):
        v = (R.T if transposed else R) * v
    return v


def _axis(joint):
    """The joint's axis exactly unit, as the derivation's (formats.exact.unit_axis)."""
    return sp.Matrix([_const(x) for x in unit_axis(joint.axis)])


def _rotation(axis, s, c):
    K = _hat([_const(a) for a in unit_axis(axis)])
    return sp.eye(3) + K * s + (K * K) * (1 - c)


def _inertia(k):
    xx, yy, zz, xy, xz, yz = (_sym(f"I{k}{key}") for key in INERTIA_KEYS)
    return sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _adjugate3(t):
    """The adjugate of a 3 x 3 array (any ring): adj(t) t = det(t) I."""
    adj = np.empty((3, 3), dtype=object)
    for i in range(3):
        for j in range(3):
            r = [k for k in range(3) if k != j]
            c = [k for k in range(3) if k != i]
            adj[i, j] = (-1) ** (i + j) * (t[r[0], c[0]] * t[r[1], c[1]] - t[r[0], c[1]] * t[r[1], c[0]])
    return adj


def _ring_to_sympy(arr):
    arr = list(arr)
    return [p.as_expr() for p in arr]


class Leaves:
    """Named intermediate quantities (frames, origins, axes, CoMs, body inertias,
    velocity products): later expressions refer to them by symbol, so expressions
    stay small, derivatives follow the chain rule through them, and the emitted
    code computes each once.  ``defs``: (symbol, expression) in dependency order."""

    def __init__(self):
        self.defs = []

    def matrix(self, name, M, symmetric=False):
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
    """The structured pieces of one model (module docstring), sympy expressions."""
    model: object
    leaves: Leaves
    rules: dict         # joint index i -> {leaf symbol: d leaf / d theta_i}
    angles: tuple
    R0: sp.Matrix
    dR0: tuple          # dR0/dphi_i, i = 0..2
    T: sp.Matrix
    R0T: sp.Matrix      # R0 T (ZYX: [[cy cp, -sy, 0], [sy cp, cy, 0], [-sp, 0, 1]]), reduced
    dT: tuple           # dT/dphi_i
    Tadj: sp.Matrix     # adj(T), reduced on the circles s^2 + c^2 = 1
    Tdet: sp.Expr       # det(T), reduced likewise
    a0: sp.Matrix
    omega0: sp.Matrix
    Q: list
    o: list
    z: list
    links: list         # (joint index, mass symbol, inertia body frame, c_k)
    p_ee: sp.Matrix
    cbar: sp.Matrix
    Ybar: sp.Matrix     # 3 x n
    abar: sp.Matrix
    a: list             # per link: a_k
    f_rot: list         # per link: f_k (body coordinates)
    f0: sp.Matrix
    rotations: list     # per joint: Rot(a_j, theta_j), Q_j = Q_{j-1} Rot(a_j, theta_j)
    Om_tip: sp.Matrix   # Omega_{n-1}, the last joint's absolute angular velocity (body coordinates)
    alpha_rel: sp.Matrix  # alpha_{n-1} - a0 = sum_j Omega_{j-1} x z_j theta_j' (the joints' part)


def chain(model) -> Chain:
    n = len(model.joints)
    angles = ("phi_r", "phi_p", "phi_y", *model.joint_names)
    s = [_sym(f"s_{a}") for a in angles]
    c = [_sym(f"c_{a}") for a in angles]
    qd = [_sym(f"qd{i}") for i in range(6 + n)]
    l, L = _sym("l"), model.length

    def geom(v):
        return sp.Matrix([_const(ratio(x, L)) * l for x in v])
    # The attitude and Euler-rate map: 3 angles, derived exactly in the Euler ring.
    E = exact((), 1)
    R0r = E.canon(euler_zyx(E))
    from ..kinematics import angular_jacobian
    Tr = angular_jacobian(R0r, E)[:, 3:6]
    Phid_r = [E.QD[3], E.QD[4], E.QD[5]]
    a0r = E.canon(E.time_derivative(Tr) @ Phid_r)
    R0 = sp.Matrix(3, 3, _ring_to_sympy(R0r.ravel()))
    dT = tuple(sp.Matrix(3, 3, _ring_to_sympy(E.canon(E.d_q_array(Tr, 3 + i)).ravel())) for i in range(3))
    dR0 = tuple(sp.Matrix(3, 3, _ring_to_sympy(E.canon(E.d_q_array(R0r, 3 + i)).ravel())) for i in range(3))
    T = sp.Matrix(3, 3, _ring_to_sympy(Tr.ravel()))
    Er = E.canon(R0r @ Tr)                       # R0 T: Euler rates -> inertial angular velocity
    R0T = sp.Matrix(3, 3, _ring_to_sympy(Er.ravel()))
    Tadj_r = _adjugate3(Tr)
    Tadj = sp.Matrix(3, 3, _ring_to_sympy(E.canon(Tadj_r).ravel()))
    Tdet = E.canon(sum(Tr[0, j] * Tadj_r[j, 0] for j in range(3))).as_expr()
    a0 = sp.Matrix(_ring_to_sympy(a0r))
    Phid = sp.Matrix(qd[3:6])
    omega0 = T * Phid
    # The chain, forward: frames, origins, axes, velocities and their products, by the
    # absolute angular velocity Om_j (body coordinates) and its velocity-product rate
    # alpha_j = alpha_{j-1} + Om_{j-1} x z_j theta_j' (alpha_0 = a0): a point r fixed in link
    # j accelerates (zeta'' = 0) by alpha_j x r + Om_j x (Om_j x r) relative to its joint.
    Q, o, z = [], [], []
    Qj, oj = sp.eye(3), sp.zeros(3, 1)
    lv = Leaves()
    Om = lv.matrix("om", omega0)                   # absolute angular velocity of the current body
    alpha = a0                                     # its rate at zeta'' = 0
    ao = sp.zeros(3, 1)                            # joint-origin acceleration (zeta'' = 0)
    links, a, f_rot, rotations = [], [], [], []
    alpha_rel = sp.zeros(3, 1)
    for j, joint in enumerate(model.joints):
        step = Qj * geom(joint.origin)
        if any(x != 0 for x in step):
            ao = lv.matrix(f"ao{j}", ao + _cross(alpha, step) + _cross(Om, _cross(Om, step)))
        oj = lv.matrix(f"o{j}", oj + step)
        zj = lv.matrix(f"z{j}", Qj * _axis(joint))
        th = qd[6 + j]
        rate = _cross(Om, zj) * th                  # Omega_{j-1} x z_j theta_j'
        alpha_rel = alpha_rel + rate
        alpha = lv.matrix(f"al{j}", alpha + rate)
        Om = lv.matrix(f"Om{j}", Om + zj * th)
        rotations.append(_rotation(joint.axis, s[3 + j], c[3 + j]))
        Qj = lv.matrix(f"Q{j}", Qj * rotations[-1])
        Q.append(Qj)
        o.append(oj)
        z.append(zj)
        if joint.link is not None:
            k = len(links) + 1
            r = lv.matrix(f"r{k}", Qj * geom(joint.link.com))
            ck = lv.matrix(f"c{k}", oj + r) if any(x != 0 for x in oj) else r
            Ib = lv.matrix(f"Ib{k}", Qj * _inertia(k) * Qj.T, symmetric=True)
            mk = _sym(f"m{k}")
            links.append((j, mk, Ib, ck))
            a.append(lv.matrix(f"a{k}", ao + _cross(alpha, r) + _cross(Om, _cross(Om, r))))
            f_rot.append(lv.matrix(f"f{k}", Ib * alpha + _cross(Om, Ib * Om)))
    p_ee = lv.matrix("ee", oj + Qj * geom(model.end_effector))
    rules = _geometric_rules(Q, o, z, links)
    cbar = sum((mk * ck for _, mk, _, ck in links), sp.zeros(3, 1))
    Ybar = sp.zeros(3, n)
    for j in range(n):
        for (jk, mk, _, ck) in links:
            if jk >= j:
                Ybar[:, j] += mk * _cross(z[j], ck - o[j])
    abar = sum((mk * ak for (_, mk, _, _), ak in zip(links, a)), sp.zeros(3, 1))
    I0 = _inertia(0)
    f0 = I0 * a0 + _cross(omega0, I0 * omega0)
    return Chain(model=model, leaves=lv, rules=rules, angles=angles, R0=R0, dR0=dR0, T=T, R0T=R0T, dT=dT,
                 Tadj=Tadj, Tdet=Tdet, a0=a0, omega0=omega0, Q=Q, o=o, z=z, links=links, p_ee=p_ee, cbar=cbar,
                 Ybar=Ybar, abar=abar, a=a, f_rot=f_rot, f0=f0, rotations=rotations, Om_tip=Om,
                 alpha_rel=alpha_rel)


def wrench_sums(ch: Chain, f0, f_rot, F):
    """(top, theta) of sum_b J_b^T f_b = [T^T top; theta] (module docstring): the body-frame
    moment about the quadrotor CoM and the joint components, by a backward pass."""
    n = len(ch.z)
    top = f0 + sum((fr + _cross(ck, Fk) for fr, (_, _, _, ck), Fk in zip(f_rot, ch.links, F)),
                   sp.zeros(3, 1))
    theta = []
    for j in range(n):
        nj, Fj = sp.zeros(3, 1), sp.zeros(3, 1)
        for fr, (jk, _, _, ck), Fk in zip(f_rot, ch.links, F):
            if jk >= j:
                nj += fr + _cross(ck, Fk)
                Fj += Fk
        theta.append(_dot(ch.z[j], nj - _cross(ch.o[j], Fj)))
    return top, sp.Matrix(theta)


def generalized_force(ch: Chain, f0, f_rot, F):
    """sum_b J_b^T f_b (module docstring), zeta coordinates, by a backward pass."""
    top, theta = wrench_sums(ch, f0, f_rot, F)
    return (ch.T.T * top).col_join(theta)


def reduced_mass(ch: Chain):
    """m0 m1 / (m0 + m1) = m1 - w m1^2, for a chain with one massive link."""
    return _sym("m0") * ch.links[0][1] * _sym("w")


def blocks(ch: Chain, relative: bool):
    """(A, B, D) of M_S (relative=True: with the -w Jbar^T Jbar term) or of Mt22."""
    n = len(ch.z)
    w = _sym("w")
    A = _inertia(0)
    B = sp.zeros(3, n)
    D = sp.zeros(n, n)
    # One massive link: the relative terms merge, m1 - w m1^2 = m0 m1 w (the reduced mass).
    single = relative and len(ch.links) == 1
    for (jk, mk, Ib, ck) in ch.links:
        Yw = sp.zeros(3, n)
        Yt = sp.zeros(3, n)
        for i in range(jk + 1):
            Yw[:, i] = ch.z[i]
            Yt[:, i] = _cross(ch.z[i], ck - ch.o[i])
        Hc = _hat(ck)
        mt = reduced_mass(ch) if single else mk
        A += Ib + mt * Hc.T * Hc
        B += Ib * Yw - mt * Hc.T * Yt
        D += Yw.T * Ib * Yw + mt * Yt.T * Yt
    if relative and not single:
        Hb = _hat(ch.cbar)
        A -= w * Hb.T * Hb
        B -= -w * Hb.T * ch.Ybar
        D -= w * ch.Ybar.T * ch.Ybar
    return A, B, D


def fast_blocks(ch: Chain, relative: bool):
    """``blocks`` by the composite A_k = Ib_k + m_k hat(c_k)^T hat(c_k) of each link (its
    inertia about the quadrotor CoM; m_k: the reduced mass for one massive link in the
    relative form) and p_i = o_i x z_i:  B_i = A_k z_i - m_k hat(c_k)^T p_i,
    D_ij = z_i . B_j + m_k p_i . Y_j (Y_j = z_j x (c_k - o_j)); p_i = 0 for a joint at the
    quadrotor CoM.  For the value kernels (M, forward dynamics); the derivatives (C, C_S)
    differentiate ``blocks``.  (Also tried: A_k = Q_j (I_k + m_k hat(r_k)^T hat(r_k)) Q_j^T
    in the link frame, its axes sparse there: more operations after CSE than through Ib_k.)"""
    n = len(ch.z)
    single = relative and len(ch.links) == 1
    if relative and not single:
        return blocks(ch, relative)
    A = _inertia(0)
    B = sp.zeros(3, n)
    D = sp.zeros(n, n)
    for (jk, mk, Ib, ck) in ch.links:
        mt = reduced_mass(ch) if single else mk
        Hc = _hat(ck)
        Ak = Ib + mt * Hc.T * Hc
        A += Ak
        P = [_cross(ch.o[i], ch.z[i]) for i in range(jk + 1)]
        Bk = [Ak * ch.z[i] - mt * Hc.T * P[i] for i in range(jk + 1)]
        Y = [_cross(ch.z[i], ck - ch.o[i]) for i in range(jk + 1)]
        for i in range(jk + 1):
            B[:, i] += Bk[i]
            for j in range(jk + 1):
                D[i, j] += _dot(ch.z[i], Bk[j]) + mt * _dot(P[i], Y[j])
    return A, B, D


def congruence(ch: Chain, A, B, D):
    """[[T^T A T, T^T B], [B^T T, D]]."""
    TB = ch.T.T * B
    return (ch.T.T * A * ch.T).row_join(TB).col_join(TB.T.row_join(D))


def jbar(ch: Chain):
    """Jbar = [-hat(cbar) T, Ybar] (3 x (3 + n))."""
    return (-_hat(ch.cbar) * ch.T).row_join(ch.Ybar)


def christoffel_matrix(Mat, dMats, velocity):
    """C = 1/2 (M' + J - J^T), J_kj = d (M v)_k / d coord_j = (dM_j v)_k,
    M' = sum_j dM_j v_j, from the partial derivatives dM_j of M."""
    n = Mat.shape[0]
    v = sp.Matrix(velocity)
    Mdot = sum((dMats[j] * velocity[j] for j in range(n)), sp.zeros(n, n))
    J = sp.Matrix.hstack(*[dMats[j] * v for j in range(n)])
    return (Mdot + J - J.T) / 2


def _scaled_inverse(lv, name, A):
    """(adj(A), det(A)) of a symmetric A as leaves k_<name>adj.., k_<name>det: A^-1 = adj(A) / det(A)."""
    adj = lv.matrix(f"{name}adj", A.adjugate(), symmetric=True)
    det = lv.matrix(f"{name}det", [sum((A[0, j] * adj[j, 0] for j in range(A.shape[0])), sp.S.Zero)])[0]
    return adj, det


def block_solve(lv: Leaves, name, M, r):
    """x = M^-1 r for a symmetric positive-definite M, by blocks of at most 3: the leading
    block A by its adjugate, the rest through the det(A)-scaled Schur complement
    det(A) (D - B^T A^-1 B) = det(A) D - B^T adj(A) B, recursively.  One reciprocal per
    block (9 coordinates: 3), none of them waits for another's quotient: the chain of
    dependent divisions of a Cholesky factorization (one per pivot) is what costs in a
    kernel this small.  Every intermediate is a leaf named k_<name>...; the result is
    checked, with everything else, by verify.py."""
    n = M.shape[0]
    k = min(3, n)
    A = M[:k, :k]
    adj, det = _scaled_inverse(lv, name, A)
    rdet = lv.matrix(f"{name}rdet", [1 / det])[0]
    if n == k:
        return lv.matrix(f"{name}x", (adj * r) * rdet)
    B, D = M[:k, k:], M[k:, k:]
    G = lv.matrix(f"{name}G", adj * B)
    S = lv.matrix(f"{name}S", det * D - B.T * G, symmetric=True)
    rs = lv.matrix(f"{name}r", det * r[k:, :] - G.T * r[:k, :])
    y = block_solve(lv, name + "s", S, rs)
    x = lv.matrix(f"{name}x", (adj * r[:k, :] - G * y) * rdet)
    return x.col_join(y)


def _T_inverse(ch: Chain):
    """T^-1 = adj(T) / det(T), each entry's quotient cancelled (ZYX: 1/cos(pitch) once); leaves
    made once per chain."""
    if getattr(ch, "_Ti", None) is None:
        lv, recip = ch.leaves, {}

        def over_det(e):
            num, den = sp.fraction(sp.cancel(e / ch.Tdet))
            if den == 1:
                return sp.expand(num)
            if den not in recip:
                recip[den] = lv.matrix(f"Tr{len(recip)}", [1 / den])[0]
            return sp.expand(num) * recip[den]
        ch._Ti = lv.matrix("Ti", ch.Tadj.applyfunc(over_det))
    return ch._Ti


def forward_dynamics(ch: Chain, tau, fast=True, link_sum=True):
    """q'' by the passive decomposition (eqs. (16), (20), (22)) in body coordinates.
    M_S = diag(T, I)^T M_b diag(T, I) with M_b = [[A, B], [B^T, D]] (``fast_blocks``, or
    ``blocks`` if not ``fast``; the leaves k_fd.., k_fr.., k_fy.., k_fz.. name the four
    variants of ``fast`` and ``link_sum``: kernels.py keeps the cheapest), and the
    shape right-hand side N^T tau_L + tau_S - C_S zeta' = diag(T, I)^T r_b with
    r_b = [T^-T tau_Phi - top; tau_theta - theta] (``wrench_sums``, F_k = m_k (a_k - e),
    e = w (abar - R0^T tau_xyz)); so y = M_b^-1 r_b (``block_solve``), Phi'' = T^-1 y_1,
    theta'' = y_2, and the locked system m eta_qm'' = tau_L - m g e3 with
    eta0'' = eta_qm'' - w R0 (Jbar zeta'' + abar), Jbar zeta'' = y_1 x cbar + Ybar y_2."""
    lv = ch.leaves
    name = {(True, True): "fd", (False, True): "fr", (True, False): "fy", (False, False): "fz"}[fast, link_sum]
    n = len(ch.z)
    w, g = _sym("w"), _sym("g")
    tau = sp.Matrix(tau)
    tau_xyz, tau_phi, tau_theta = tau[0:3, :], tau[3:6, :], tau[6:6 + n, :]
    Ti = _T_inverse(ch)
    if len(ch.links) == 1:                        # F_1 = mu a_1 + w m_1 R0^T tau_xyz
        (_, m1, _, _), = ch.links
        e = lv.matrix(f"{name}e", w * m1 * (ch.R0.T * tau_xyz))
        F = [reduced_mass(ch) * ch.a[0] + e]
    else:
        e = lv.matrix(f"{name}e", w * (ch.abar - ch.R0.T * tau_xyz))
        F = [mk * (ak - e) for (_, mk, _, _), ak in zip(ch.links, ch.a)]
    top, theta = wrench_sums(ch, ch.f0, ch.f_rot, F)
    r = (Ti.T * tau_phi - top).col_join(tau_theta - theta)
    A, B, D = fast_blocks(ch, True) if fast else blocks(ch, True)
    Mb = lv.matrix(f"{name}M", A.row_join(B).col_join(B.T.row_join(D)), symmetric=True)
    y = block_solve(lv, name, Mb, lv.matrix(f"{name}b", r))
    y1, y2 = y[0:3, :], y[3:, :]
    # Jbar zeta'' + abar = sum_k m_k (W_k x c_k + sum_j (o_j x z_j) theta_j'') + abar with the
    # link's angular acceleration W_k = y_1 + sum_{j <= j(k)} z_j theta_j'' (= y_1 x cbar + Ybar y_2)
    # (``link_sum``; else the former, cheaper for some chains with several links)
    if link_sum:
        v = ch.abar
        for (jk, mk, _, ck) in ch.links:
            W = y1 + sum((ch.z[j] * y2[j] for j in range(jk + 1)), sp.zeros(3, 1))
            v = v + mk * (_cross(W, ck) + sum((_cross(ch.o[j], ch.z[j]) * y2[j] for j in range(jk + 1)),
                                              sp.zeros(3, 1)))
    else:
        v = _cross(y1, ch.cbar) + ch.Ybar * y2 + ch.abar
    eta0 = w * (tau_xyz - ch.R0 * v) - g * sp.Matrix([0, 0, 1])
    return eta0.col_join(Ti * y1).col_join(y2)


def meets_at_com(ch: Chain) -> bool:
    """True for an arm of at most two joints at the quadrotor CoM (every joint origin and the
    mount zero) carrying one massive link on the last joint: a two-axis (or one-axis) joint at
    the CoM, as the paper's arm.  ``joint_torque_dynamics`` applies then."""
    joints = ch.model.joints
    if not (len(joints) <= 2 and len(ch.links) == 1 and ch.links[0][0] == len(joints) - 1
            and all(x == 0 for j in joints for x in j.origin)):
        return False
    # every Rot(a_j) is orthogonal (unit_axis is exactly unit), Rot^T its inverse; two axes
    # not parallel (else M is singular anyway)
    axes = [_axis(j) for j in joints]
    return len(axes) == 1 or _dot(axes[0], axes[1]) ** 2 != 1


def joint_torque_dynamics(ch: Chain, tau):
    """q'' for a chain that ``meets_at_com``, by the torque tau_c that the quadrotor exerts on
    the link through the joint (Newton-Euler with the joint's reaction as the unknown).  With
    the reduced mass mu (``reduced_mass``) the motion about the system CoM is that of two
    rigid bodies turning about one point (eq. (22) in these coordinates), with absolute
    angular accelerations eps_0 (quadrotor, body frame) and eps_1 (link, its own frame):
        I0 eps_0 = c_0 - tau_c,  c_0 = T^-T tau_Phi - omega0 x I0 omega0,
        A  eps_1 = c_1 + tau_c,  c_1 = -Omega x A Omega - r x w m_1 R0^T tau_xyz,
    A = I_1 + mu hat(r)^T hat(r), constant in the link frame like I_1 and r.  The joint
    transmits tau_c = Z G^-1 tau_theta + N lambda (Z = [z_j], G = Z^T Z constant for at most
    two axes through one point, N spanning Z^T N = 0), and its kinematics
    Z theta'' = eps_1 - eps_0 - (alpha - a0) (``Chain.alpha_rel``) give, through N^T,
        (N^T A^-1 N + N^T I0^-1 N) lambda = N^T (alpha - a0) + N^T I0^-1 c_0' - N^T A^-1 c_1'
    (c' with the actuation Z G^-1 tau_theta moved in): a (3 - n) x (3 - n) system where the
    block solve has (3 + n) x (3 + n).  Then Phi'' = T^-1 (eps_0 - a0), theta'' from Z's
    kinematics, and the locked system m eta_qm'' = tau_xyz - m g e3 with the link CoM's
    acceleration eps_1 x r + Omega x (Omega x r).  The inverses are adjugates over
    determinants (one reciprocal each; lambda's system scaled by det I0 det A); R0 and Q act
    as their factor rotations, one plane rotation per angle (fewer operations than the
    matrices).  Checked against the derivation with every kernel (verify.py)."""
    lv = ch.leaves
    model = ch.model
    joints = model.joints
    n = len(joints)
    w, g = _sym("w"), _sym("g")
    tau = sp.Matrix(tau)
    tau_xyz, tau_phi, tau_theta = tau[0:3, :], tau[3:6, :], tau[6:6 + n, :]
    Ti = _T_inverse(ch)
    axes = [_axis(j) for j in joints]
    zL = [_rotate(ch.rotations[j + 1:], axes[j], True) for j in range(n)]   # z_j in the link frame
    if n == 2:
        Nb, NL = [_cross(ch.z[0], ch.z[1])], [_cross(zL[0], zL[1])]
    else:
        e = sp.Matrix([1, 0, 0]) if axes[0][0] == 0 else sp.Matrix([0, 1, 0])
        u1 = _cross(axes[0], e)
        Nb = [u1, _cross(axes[0], u1)]
        NL = [_rotate(ch.rotations, x, True) for x in Nb]
    (_, m1, _, _), = ch.links
    mu = reduced_mass(ch)
    rL = sp.Matrix([_const(ratio(x, model.length)) * _sym("l") for x in joints[-1].link.com])
    AL = lv.matrix("fcAL", _inertia(1) + mu * _hat(rL).T * _hat(rL), symmetric=True)
    OmL = lv.matrix("fcOmL", _rotate(ch.rotations, ch.Om_tip, True))
    # world <- link: R0 Q = Rz Ry Rx Rot_1 .. Rot_n (R0's factors: EULER_ZYX)
    factors = [_rotation(axis, _sym(f"s_{ch.angles[i]}"), _sym(f"c_{ch.angles[i]}"))
               for axis, i in EULER_ZYX] + ch.rotations
    eL = lv.matrix("fceL", _rotate(factors, tau_xyz, True))              # (R0 Q)^T tau_xyz
    # absolute angular accelerations eps_0 = I0^-1 (c_0 - N lambda), eps_1 = A^-1 (c_1 + N lambda)
    # tau_c = Z G^-1 tau_theta + N lambda (Z^T tau_c = tau_theta), G = Z^T Z: the axes' constant
    # Gram matrix (two axes at one point keep their angle)
    Gi = sp.Matrix(n, n, lambda i, j: _dot(axes[i], axes[j])).inv()
    u = Gi * tau_theta
    c0 = lv.matrix("fcc0", Ti.T * tau_phi - _cross(ch.omega0, _inertia(0) * ch.omega0)
                   - sum((ch.z[j] * u[j] for j in range(n)), sp.zeros(3, 1)))
    c1 = lv.matrix("fcc1", sum((zL[j] * u[j] for j in range(n)), sp.zeros(3, 1))
                   - _cross(OmL, AL * OmL) - (w * m1) * _cross(rL, eL))
    # the parameters' inverses where they are first needed (fewer values live at once)
    adjL, detL = _scaled_inverse(lv, "fcL", AL)
    adj0, det0 = _scaled_inverse(lv, "fc0", _inertia(0))
    r0, r1 = lv.matrix("fcr0", adj0 * c0), lv.matrix("fcr1", adjL * c1)
    n0 = [lv.matrix(f"fcn0{i}", adj0 * x) for i, x in enumerate(Nb)]
    nL = [lv.matrix(f"fcnL{i}", adjL * x) for i, x in enumerate(NL)]
    # N^T (eps_1 - eps_0) = N^T (alpha - a0): the joint's velocity products, in the body frame
    rel = lv.matrix("fcrel", ch.alpha_rel)
    k = len(Nb)
    K = sp.Matrix(k, k, lambda i, j: det0 * _dot(NL[i], nL[j]) + detL * _dot(Nb[i], n0[j]))
    rhs = sp.Matrix(k, 1, lambda i, _: det0 * detL * _dot(Nb[i], rel) + detL * _dot(Nb[i], r0)
                    - det0 * _dot(NL[i], r1))
    # 1/det K depends on the angles and parameters only: it is ready before rhs (the velocity
    # products), so that the division is off the kernel's longest chain
    rK = lv.matrix("fcrK", [1 / (K[0, 0] if k == 1 else K.det())])[0]
    lam = lv.matrix("fclam", [rhs[0] * rK] if k == 1 else (K.adjugate() * rhs) * rK)
    eps0 = lv.matrix("fce0", (r0 - sum((n0[i] * lam[i] for i in range(k)), sp.zeros(3, 1))) / det0)
    eps1 = lv.matrix("fce1", (r1 + sum((nL[i] * lam[i] for i in range(k)), sp.zeros(3, 1))) / detL)
    y1 = eps0 - ch.a0
    # theta'' from Z theta'' = (eps_1 - alpha) - (eps_0 - a0)
    y2 = Gi * sp.Matrix([_dot(zL[j], eps1) - _dot(ch.z[j], eps0 + rel) for j in range(n)])
    # the link CoM's acceleration relative to the quadrotor CoM (= Jbar zeta'' + abar / m_1)
    vL = _cross(eps1, rL) + _cross(OmL, _cross(OmL, rL))
    eta0 = w * tau_xyz - (w * m1) * _rotate(factors, vL) - g * sp.Matrix([0, 0, 1])
    return eta0.col_join(Ti * y1).col_join(y2)


def _d_congruence(ch, blocks, dblocks, dT):
    """d [[T^T A T, T^T B], [B^T T, D]] by the product rule."""
    A, B, D = blocks
    dA, dB, dD = dblocks
    T = ch.T
    tl = dT.T * A * T + T.T * dA * T + T.T * A * dT
    tr = dT.T * B + T.T * dB
    return tl.row_join(tr).col_join(tr.T.row_join(dD))


def _geometric_rules(Q, o, z, links):
    """d/dtheta_i of the Theta-dependent leaves, rigid motion about axis z_i through o_i:
    Q_j -> hat(z_i) Q_j, z_j -> z_i x z_j, o_j -> z_i x (o_j - o_i), c_k -> z_i x (c_k - o_i),
    Ib_k -> hat(z_i) Ib_k - Ib_k hat(z_i) (for the frames beyond joint i).  Checked, with
    everything built on them, against the derivation by verify.py."""
    rules = {}

    def put(d, M, dM):
        for x, dx in zip(M, dM):
            if x.is_Symbol:
                d[x] = dx
    for i in range(len(z)):
        d, Z = {}, _hat(z[i])
        for j in range(i, len(z)):
            put(d, Q[j], Z * Q[j])
            if j > i:
                put(d, z[j], _cross(z[i], z[j]))
                put(d, o[j], _cross(z[i], o[j] - o[i]))
        for (jk, _, Ib, ck) in links:
            if jk >= i:
                put(d, ck, _cross(z[i], ck - o[i]))
                put(d, Ib, Z * Ib - Ib * Z)
        rules[i] = d
    return rules


def partial(expr, x, memo):
    """d expr / d x for a polynomial expression (Add, Mul, integer Pow of symbols and
    numbers: what the structured forms are), by the rules sympy's diff applies, without
    its Derivative machinery (assumption queries per node: most of the time of a long
    chain's generation).  The result is the expression sp.diff gives (the same canonical
    Add and Mul of the same terms; tests/test_codegen.py compares them)."""
    key = (expr, x)
    hit = memo.get(key)
    if hit is not None:
        return hit
    if x not in expr.free_symbols:
        out = sp.S.Zero
    elif expr.is_Symbol:
        out = sp.S.One
    elif expr.is_Add:
        out = sp.Add(*[partial(a, x, memo) for a in expr.args])
    elif expr.is_Mul:
        # binary products left to right, as Mul._eval_derivative (a number times a sum
        # distributes there, so the same association gives the same expression)
        args = list(expr.args)
        terms = []
        for i, a in enumerate(args):
            d = partial(a, x, memo)
            if d != 0:
                terms.append(functools.reduce(operator.mul, args[:i] + [d] + args[i + 1:], sp.S.One))
        out = sp.Add.fromiter(terms)
    elif expr.is_Pow and expr.exp.is_Integer:
        out = expr * (partial(expr.base, x, memo) * expr.exp / expr.base)   # as Pow._eval_derivative
    else:
        out = sp.diff(expr, x)
    memo[key] = out
    return out


def d_theta(expr, rule, partials=None):
    """d expr / d theta_i by the chain rule through the leaves (rule: leaf -> derivative).
    ``partials``: a memo of partial derivatives, shared by the rules of every joint (a leaf
    of frame j is in the rules of joints 1..j, and its partial is the same in each)."""
    memo = {} if partials is None else partials
    fs = expr.free_symbols
    return sum((partial(expr, L, memo) * dL for L, dL in rule.items() if L in fs), sp.S.Zero)


def shape_derivatives(ch, blocks, extra=()):
    """Per zeta coordinate: (dT, d blocks, d extra) -- T depends on Phi only, the
    blocks and ``extra`` (matrices of Theta) on Theta only."""
    out, partials = [], {}
    for i in range(len(ch.angles)):
        if i < 3:
            dT = ch.dT[i]
            zero = [sp.zeros(*b.shape) for b in blocks]
            out.append((dT, zero, [sp.zeros(*x.shape) for x in extra]))
        else:
            dT = sp.zeros(3, 3)
            rule = ch.rules[i - 3]
            def d(e, rule=rule):
                return d_theta(e, rule, partials)
            out.append((dT, [b.applyfunc(d) for b in blocks], [x.applyfunc(d) for x in extra]))
    return out


def forms(model):
    """Every structured quantity the kernels emit (sympy), keyed by name."""
    ch = chain(model)
    n = len(ch.z)
    nq = 6 + n
    m = sum((_sym(f"m{k}") for k in range(len(ch.links) + 1)), sp.S.Zero)
    w, g = _sym("w"), _sym("g")
    qd = [_sym(f"qd{i}") for i in range(nq)]
    tau = [_sym(f"tau{i}") for i in range(nq)]
    e3 = sp.Matrix([0, 0, 1])
    gb = g * ch.R0.T * e3                         # gravity in the body frame, per unit mass
    bS, bM = blocks(ch, True), blocks(ch, False)
    M_S = congruence(ch, *bS)
    Mt22 = congruence(ch, *fast_blocks(ch, False))
    Mt22_ref = congruence(ch, *bM)
    Jb = jbar(ch)
    # R0 Jbar = [-hat(R0 cbar) R0 T, R0 Ybar] (R hat(v) = hat(R v) R): R0 T is sparse
    Mt12 = (-_hat(ch.R0 * ch.cbar) * ch.R0T).row_join(ch.R0 * ch.Ybar)
    M = sp.zeros(nq, nq)
    M[0:3, 0:3] = m * sp.eye(3)
    M[0:3, 3:nq] = Mt12
    M[3:nq, 0:3] = Mt12.T
    M[3:nq, 3:nq] = Mt22
    M_ref = M.copy()                              # the same from ``blocks`` (kernels keeps the cheaper)
    M_ref[3:nq, 3:nq] = Mt22_ref
    masses = [mk for _, mk, _, _ in ch.links]
    h_S = generalized_force(ch, ch.f0, ch.f_rot, [mk * (ak + gb) for mk, ak in zip(masses, ch.a)])
    h = (ch.R0 * ch.abar + m * g * e3).col_join(h_S)
    zero3 = sp.zeros(3, 1)
    G_S = generalized_force(ch, zero3, [zero3] * len(masses), [mk * gb for mk in masses])
    G = (m * g * e3).col_join(G_S)
    # q'' by every algorithm that applies, each with the line its kernel's comment gives
    block = ("the passive decomposition in body coordinates, solved by\n"
             " * blocks (derive/codegen/structured.py: forward_dynamics, block_solve).")
    qdd_forms = [(block, forward_dynamics(ch, tau, fast=fast, link_sum=ls))
                 for fast, ls in ((True, True), (False, True), (True, False), (False, False))]
    if meets_at_com(ch):
        qdd_forms.append(("the joint at the quadrotor CoM by its reaction torque\n"
                          " * (derive/codegen/structured.py: joint_torque_dynamics).", joint_torque_dynamics(ch, tau)))
    N = -w * (ch.R0 * Jb)
    B = sp.eye(nq)
    B[0:3, 3:nq] = N
    eta0 = sp.Matrix([_sym("x"), _sym("y"), _sym("z")])
    eta_qm = eta0 + w * (ch.R0 * ch.cbar)
    eta_ee = eta0 + ch.R0 * ch.p_ee
    chain_points = sp.Matrix.hstack(eta0, *[eta0 + ch.R0 * ch.o[j] for j in range(n)], eta_ee)
    J_ee = sp.eye(3).row_join(sp.Matrix.hstack(*[dR * ch.p_ee for dR in ch.dR0]))
    J_ee = J_ee.row_join(ch.R0 * sp.Matrix.hstack(*[_cross(ch.z[j], ch.p_ee - ch.o[j]) for j in range(n)]))
    J_qm = sp.eye(3).row_join(sp.Matrix.hstack(*[w * (dR * ch.cbar) for dR in ch.dR0]))
    J_qm = J_qm.row_join(w * (ch.R0 * ch.Ybar))
    # Partial derivatives of M and M_S in every coordinate (none in the positions).
    dS = shape_derivatives(ch, [*bS, *bM], [ch.cbar, ch.Ybar])
    dM_S, dM = [], [sp.zeros(nq, nq)] * 3
    for i, (dT, db, (dcbar, dYbar)) in enumerate(dS):
        dM_S.append(_d_congruence(ch, bS, db[:3], dT))
        dR0 = ch.dR0[i] if i < 3 else sp.zeros(3, 3)
        dJb = (-_hat(dcbar) * ch.T - _hat(ch.cbar) * dT).row_join(dYbar)
        d12 = dR0 * Jb + ch.R0 * dJb
        dMi = sp.zeros(nq, nq)
        dMi[0:3, 3:nq] = d12
        dMi[3:nq, 0:3] = d12.T
        dMi[3:nq, 3:nq] = _d_congruence(ch, bM, db[3:], dT)
        dM.append(dMi)
    C = christoffel_matrix(M, dM, qd)
    C_S = christoffel_matrix(M_S, dM_S, qd[3:nq])
    return dict(leaves=tuple(ch.leaves.defs), M=M, C=C, G=G, h=h, N=N, B=B, M_S=M_S, C_S=C_S,
                Ndot_zd=-w * (ch.R0 * ch.abar), R0=ch.R0, T=ch.T, eta_qm=eta_qm, eta_ee=eta_ee, J_ee=J_ee, J_qm=J_qm,
                chain_points=chain_points,
                ee_offset=ch.R0 * (w * ch.cbar - ch.p_ee), M_ref=M_ref, qdd_forms=tuple(qdd_forms))
