"""The structured forms stage: a model -> ``StructuredForms``, every quantity the kernels
emit as a cheap sympy expression for any serial arm, and the forward-dynamics solvers.

The stage runs beside the derivation (derive/pipeline.py: kinematics -> lagrangian ->
decomposition, in a ring where everything is expanded) and is built from the same
kinematics: the chain (chain.py) is unrolled by the derivation's ``hat``,
``axis_rotation``, ``scaled`` and ``inertia`` over sympy expressions, its derivatives by
derivatives.py.  Nothing is expanded: ``lowering.lower`` shares what recurs by CSE, and
``kernels.build_kernels`` checks every emitted quantity against the derivation
(verify.py) before anything is written: exactly for short chains, at random points of
GF(p) for long ones.  The frames, symbols and recursions: chain.py's docstring.

Forward dynamics (q''): ``forward_dynamics`` solves the passive decomposition in body
coordinates by ``block_solve``; ``joint_torque_dynamics``, for a joint at the quadrotor
CoM (``meets_at_com``), by the joint's reaction torque.  The generated code's comments
name these three functions in this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from qrm_toolchain.formats.model_file import Model

from ..kinematics import EULER_ZYX, axis_rotation, axis_vector, cross, dot, hat, scaled
from .chain import (
    Chain,
    Leaves,
    blocks,
    chain,
    congruence,
    fast_blocks,
    generalized_force,
    jbar,
    reduced_mass,
    wrench_sums,
)
from .derivatives import christoffel_matrix, d_congruence, shape_derivatives
from .dynamics_derivatives import DynamicsDerivatives, dynamics_derivatives


@dataclass(frozen=True)
class StructuredForms:
    """Every structured quantity the kernels emit (sympy; kernels.py names each kernel's
    paper equation), over the model's ``leaves``: (symbol, expression) in dependency order."""

    leaves: tuple
    M: sp.ImmutableMatrix  # nq x nq, the value kernels' form (``fast_blocks``)
    M_ref: sp.ImmutableMatrix  # M from ``blocks`` (kernels keeps the cheaper)
    C: sp.ImmutableMatrix
    G: sp.ImmutableMatrix
    h: sp.ImmutableMatrix  # C q' + G
    N: sp.ImmutableMatrix
    B: sp.ImmutableMatrix
    M_S: sp.ImmutableMatrix
    C_S: sp.ImmutableMatrix
    Ndot_zd: sp.ImmutableMatrix  # N' zeta'
    R0: sp.ImmutableMatrix
    T: sp.ImmutableMatrix
    eta_qm: sp.ImmutableMatrix
    eta_ee: sp.ImmutableMatrix
    J_ee: sp.ImmutableMatrix
    J_qm: sp.ImmutableMatrix
    chain_points: sp.ImmutableMatrix  # 3 x (n + 2): eta0, the joint origins, eta_ee
    ee_offset: sp.ImmutableMatrix  # eta_qm - eta_ee (Algorithm 1)
    qdd_forms: tuple  # (the kernel comment's line, q'') per algorithm that applies
    derivatives: DynamicsDerivatives  # inverse dynamics, its derivatives, M^-1 (and their leaves)


def _rotate(rotations: Sequence[sp.Matrix], v: sp.Matrix, transposed: bool = False) -> sp.Matrix:
    """R_1 R_2 .. R_k v, or with ``transposed`` (R_1 .. R_k)^T v = R_k^T .. R_1^T v: a product
    of rotations applied one factor at a time (one plane rotation per axis-aligned factor)."""
    for R in reversed(rotations) if not transposed else rotations:
        v = (R.T if transposed else R) * v
    return v


def _scaled_inverse(lv: Leaves, name: str, A: sp.Matrix) -> tuple[sp.Matrix, sp.Expr]:
    """(adj(A), det(A)) of a symmetric A as leaves k_<name>adj.., k_<name>det: A^-1 = adj(A) / det(A)."""
    adj = lv.matrix(f"{name}adj", A.adjugate(), symmetric=True)
    det = lv.matrix(f"{name}det", [sum((A[0, j] * adj[j, 0] for j in range(A.shape[0])), sp.S.Zero)])[0]
    return adj, det


def block_solve(lv: Leaves, name: str, M: sp.Matrix, r: sp.Matrix) -> sp.Matrix:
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


def T_inverse(ch: Chain) -> sp.Matrix:
    """T^-1 = adj(T) / det(T), each entry's quotient cancelled (ZYX: 1/cos(pitch) once); leaves
    made once per chain."""
    if ch.Ti is None:
        lv, recip = ch.leaves, {}

        def over_det(e):
            num, den = sp.fraction(sp.cancel(e / ch.Tdet))
            if den == 1:
                return sp.expand(num)
            if den not in recip:
                recip[den] = lv.matrix(f"Tr{len(recip)}", [1 / den])[0]
            return sp.expand(num) * recip[den]

        ch.Ti = lv.matrix("Ti", ch.Tadj.applyfunc(over_det))
    return ch.Ti


def forward_dynamics(ch: Chain, tau: Sequence[sp.Expr], fast: bool = True, link_sum: bool = True) -> sp.Matrix:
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
    alg = ch.alg
    w, g = alg.W, alg.GEN["g"]
    tau = sp.Matrix(tau)
    tau_xyz, tau_phi, tau_theta = tau[0:3, :], tau[3:6, :], tau[6 : 6 + n, :]
    Ti = T_inverse(ch)
    if len(ch.links) == 1:  # F_1 = mu a_1 + w m_1 R0^T tau_xyz
        ((_, m1, _, _),) = ch.links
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
        for jk, mk, _, ck in ch.links:
            W = y1 + sum((ch.z[j] * y2[j] for j in range(jk + 1)), sp.zeros(3, 1))
            v = v + mk * (
                cross(W, ck, alg) + sum((cross(ch.o[j], ch.z[j], alg) * y2[j] for j in range(jk + 1)), sp.zeros(3, 1))
            )
    else:
        v = cross(y1, ch.cbar, alg) + ch.Ybar * y2 + ch.abar
    eta0 = w * (tau_xyz - ch.R0 * v) - g * sp.Matrix([0, 0, 1])
    return eta0.col_join(Ti * y1).col_join(y2)


def meets_at_com(ch: Chain) -> bool:
    """True for an arm of at most two joints at the quadrotor CoM (every joint origin and the
    mount zero) carrying one massive link on the last joint: a two-axis (or one-axis) joint at
    the CoM, as the paper's arm.  ``joint_torque_dynamics`` applies then."""
    alg = ch.alg
    joints = ch.model.joints
    if not (
        len(joints) <= 2
        and len(ch.links) == 1
        and ch.links[0][0] == len(joints) - 1
        and all(x == 0 for j in joints for x in j.origin)
    ):
        return False
    # every Rot(a_j) is orthogonal (unit_axis is exactly unit), Rot^T its inverse; two axes
    # not parallel (else M is singular anyway)
    axes = [axis_vector(j.axis, alg) for j in joints]
    return len(axes) == 1 or dot(axes[0], axes[1], alg) ** 2 != 1


def _joint_directions(ch: Chain, axes: list[sp.Matrix]) -> tuple[list, list, list]:
    """(z_j in the link frame, N in the body frame, N in the link frame): the joint's axes and
    the directions N (Z^T N = 0) its reaction torque has free, for ``joint_torque_dynamics``."""
    alg = ch.alg
    n = len(axes)
    zL = [_rotate(ch.rotations[j + 1 :], axes[j], True) for j in range(n)]
    if n == 2:
        return zL, [cross(ch.z[0], ch.z[1], alg)], [cross(zL[0], zL[1], alg)]
    e = sp.Matrix([1, 0, 0]) if axes[0][0] == 0 else sp.Matrix([0, 1, 0])
    u1 = cross(axes[0], e, alg)
    Nb = [u1, cross(axes[0], u1, alg)]
    return zL, Nb, [_rotate(ch.rotations, x, True) for x in Nb]


def joint_torque_dynamics(ch: Chain, tau: Sequence[sp.Expr]) -> sp.Matrix:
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
    alg = ch.alg
    w, g = alg.W, alg.GEN["g"]
    tau = sp.Matrix(tau)
    tau_xyz, tau_phi, tau_theta = tau[0:3, :], tau[3:6, :], tau[6 : 6 + n, :]
    Ti = T_inverse(ch)
    axes = [axis_vector(j.axis, alg) for j in joints]
    zL, Nb, NL = _joint_directions(ch, axes)
    ((_, m1, _, _),) = ch.links
    mu = reduced_mass(ch)
    rL = scaled(joints[-1].link.com, model.length, alg)
    AL = lv.matrix("fcAL", alg.inertia(1) + mu * hat(rL, alg).T * hat(rL, alg), symmetric=True)
    OmL = lv.matrix("fcOmL", _rotate(ch.rotations, ch.Om_tip, True))
    # world <- link: R0 Q = Rz Ry Rx Rot_1 .. Rot_n (R0's factors: EULER_ZYX)
    factors = [axis_rotation(axis, i, alg) for axis, i in EULER_ZYX] + ch.rotations
    eL = lv.matrix("fceL", _rotate(factors, tau_xyz, True))  # (R0 Q)^T tau_xyz
    # absolute angular accelerations eps_0 = I0^-1 (c_0 - N lambda), eps_1 = A^-1 (c_1 + N lambda)
    # tau_c = Z G^-1 tau_theta + N lambda (Z^T tau_c = tau_theta), G = Z^T Z: the axes' constant
    # Gram matrix (two axes at one point keep their angle)
    Gi = sp.Matrix(n, n, lambda i, j: dot(axes[i], axes[j], alg)).inv()
    u = Gi * tau_theta
    c0 = lv.matrix(
        "fcc0",
        Ti.T * tau_phi
        - cross(ch.omega0, alg.inertia(0) * ch.omega0, alg)
        - sum((ch.z[j] * u[j] for j in range(n)), sp.zeros(3, 1)),
    )
    c1 = lv.matrix(
        "fcc1",
        sum((zL[j] * u[j] for j in range(n)), sp.zeros(3, 1))
        - cross(OmL, AL * OmL, alg)
        - (w * m1) * cross(rL, eL, alg),
    )
    # the parameters' inverses where they are first needed (fewer values live at once)
    adjL, detL = _scaled_inverse(lv, "fcL", AL)
    adj0, det0 = _scaled_inverse(lv, "fc0", alg.inertia(0))
    r0, r1 = lv.matrix("fcr0", adj0 * c0), lv.matrix("fcr1", adjL * c1)
    n0 = [lv.matrix(f"fcn0{i}", adj0 * x) for i, x in enumerate(Nb)]
    nL = [lv.matrix(f"fcnL{i}", adjL * x) for i, x in enumerate(NL)]
    # N^T (eps_1 - eps_0) = N^T (alpha - a0): the joint's velocity products, in the body frame
    rel = lv.matrix("fcrel", ch.alpha_rel)
    k = len(Nb)
    K = sp.Matrix(k, k, lambda i, j: det0 * dot(NL[i], nL[j], alg) + detL * dot(Nb[i], n0[j], alg))
    rhs = sp.Matrix(
        k, 1, lambda i, _: det0 * detL * dot(Nb[i], rel, alg) + detL * dot(Nb[i], r0, alg) - det0 * dot(NL[i], r1, alg)
    )
    # 1/det K depends on the angles and parameters only: it is ready before rhs (the velocity
    # products), so that the division is off the kernel's longest chain
    rK = lv.matrix("fcrK", [1 / (K[0, 0] if k == 1 else K.det())])[0]
    lam = lv.matrix("fclam", [rhs[0] * rK] if k == 1 else (K.adjugate() * rhs) * rK)
    eps0 = lv.matrix("fce0", (r0 - sum((n0[i] * lam[i] for i in range(k)), sp.zeros(3, 1))) / det0)
    eps1 = lv.matrix("fce1", (r1 + sum((nL[i] * lam[i] for i in range(k)), sp.zeros(3, 1))) / detL)
    y1 = eps0 - ch.a0
    # theta'' from Z theta'' = (eps_1 - alpha) - (eps_0 - a0)
    y2 = Gi * sp.Matrix([dot(zL[j], eps1, alg) - dot(ch.z[j], eps0 + rel, alg) for j in range(n)])
    # the link CoM's acceleration relative to the quadrotor CoM (= Jbar zeta'' + abar / m_1)
    vL = cross(eps1, rL, alg) + cross(OmL, cross(OmL, rL, alg), alg)
    eta0 = w * tau_xyz - (w * m1) * _rotate(factors, vL) - g * sp.Matrix([0, 0, 1])
    return eta0.col_join(Ti * y1).col_join(y2)


# The line each q'' algorithm's kernel comment gives (generated/: the comments name this module).
_BLOCK_SOLVE = (
    "the passive decomposition in body coordinates, solved by\n"
    " * blocks (derive/codegen/structured.py: forward_dynamics, block_solve)."
)
_JOINT_TORQUE = (
    "the joint at the quadrotor CoM by its reaction torque\n * (derive/codegen/structured.py: joint_torque_dynamics)."
)


def _mass_matrix(ch: Chain, Mt12: sp.Matrix, Mt22: sp.Matrix) -> sp.Matrix:
    """[[m I3, Mt12], [Mt12^T, Mt22]] (eq. (10))."""
    nq = 6 + len(ch.z)
    m = sum((ch.alg.GEN[f"m{k}"] for k in range(len(ch.links) + 1)), sp.S.Zero)
    M = sp.zeros(nq, nq)
    M[0:3, 0:3] = m * sp.eye(3)
    M[0:3, 3:nq] = Mt12
    M[3:nq, 0:3] = Mt12.T
    M[3:nq, 3:nq] = Mt22
    return M


def _positions(ch: Chain) -> dict:
    """eta_qm, eta_ee, the chain's points, their Jacobians and Algorithm 1's offset."""
    n = len(ch.z)
    alg = ch.alg
    w = alg.W
    eta0 = sp.Matrix(alg.XYZ)
    J_ee = sp.eye(3).row_join(sp.Matrix.hstack(*[dR * ch.p_ee for dR in ch.dR0]))
    J_ee = J_ee.row_join(ch.R0 * sp.Matrix.hstack(*[cross(ch.z[j], ch.p_ee - ch.o[j], alg) for j in range(n)]))
    J_qm = sp.eye(3).row_join(sp.Matrix.hstack(*[w * (dR * ch.cbar) for dR in ch.dR0]))
    J_qm = J_qm.row_join(w * (ch.R0 * ch.Ybar))
    return dict(
        eta_qm=eta0 + w * (ch.R0 * ch.cbar),
        eta_ee=eta0 + ch.R0 * ch.p_ee,
        chain_points=sp.Matrix.hstack(eta0, *[eta0 + ch.R0 * ch.o[j] for j in range(n)], eta0 + ch.R0 * ch.p_ee),
        J_ee=J_ee,
        J_qm=J_qm,
        ee_offset=ch.R0 * (w * ch.cbar - ch.p_ee),
    )


def _christoffel_matrices(ch: Chain, M: sp.Matrix, M_S: sp.Matrix, bS, bM) -> tuple[sp.Matrix, sp.Matrix]:
    """(C, C_S) from the partial derivatives of M and M_S in every coordinate (none in the
    positions), through ``blocks`` (bS: M_S's, bM: Mt22's) and Jbar's pieces cbar, Ybar."""
    nq = 6 + len(ch.z)
    Jb = jbar(ch)
    dM_S, dM = [], [sp.zeros(nq, nq)] * 3
    for i, (dT, db, (dcbar, dYbar)) in enumerate(shape_derivatives(ch, [*bS, *bM], [ch.cbar, ch.Ybar])):
        dM_S.append(d_congruence(ch, bS, db[:3], dT))
        dR0 = ch.dR0[i] if i < 3 else sp.zeros(3, 3)
        dJb = (-hat(dcbar, ch.alg) * ch.T - hat(ch.cbar, ch.alg) * dT).row_join(dYbar)
        d12 = dR0 * Jb + ch.R0 * dJb
        dMi = sp.zeros(nq, nq)
        dMi[0:3, 3:nq] = d12
        dMi[3:nq, 0:3] = d12.T
        dMi[3:nq, 3:nq] = d_congruence(ch, bM, db[3:], dT)
        dM.append(dMi)
    qd = ch.alg.QD
    return christoffel_matrix(M, dM, qd), christoffel_matrix(M_S, dM_S, qd[3:nq])


def _qdd_forms(ch: Chain) -> tuple:
    """q'' by every algorithm that applies, each with the line its kernel's comment gives."""
    tau = [sp.Symbol(f"tau{i}") for i in range(6 + len(ch.z))]
    out = [
        (_BLOCK_SOLVE, forward_dynamics(ch, tau, fast=fast, link_sum=ls))
        for fast, ls in ((True, True), (False, True), (True, False), (False, False))
    ]
    if meets_at_com(ch):
        out.append((_JOINT_TORQUE, joint_torque_dynamics(ch, tau)))
    return tuple(out)


def mass_matrix_inverse(ch: Chain, N: sp.Matrix) -> sp.Matrix:
    """M^-1 = B diag(I3 / m, M_S^-1) B^T (B^T M B = diag(m I3, M_S), eqs. (20), (22)), with
    M_S^-1 = D Mb^-1 D^T, D = diag(T^-1, I) (body coordinates, as ``forward_dynamics``), Mb^-1 by
    ``block_solve``; leaves k_inv..., k_iv..."""
    lv = ch.leaves
    n, ns = len(ch.z), 3 + len(ch.z)
    A, B, D = fast_blocks(ch, True)
    Mb = lv.matrix("invMb", A.row_join(B).col_join(B.T.row_join(D)), symmetric=True)
    Mbi = block_solve(lv, "iv", Mb, sp.eye(ns))
    Dm = sp.diag(T_inverse(ch), sp.eye(n))
    S = lv.matrix("invS", Dm * Mbi * Dm.T, symmetric=True)
    NS = lv.matrix("invNS", N * S)
    top = lv.matrix("invL", ch.alg.W * sp.eye(3) + NS * N.T, symmetric=True)
    return top.row_join(NS).col_join(NS.T.row_join(S))


def forms(model: Model) -> StructuredForms:
    """The stage: every structured quantity the kernels emit, for one model."""
    ch = chain(model)
    alg = ch.alg
    nq = 6 + len(ch.z)
    w, g = alg.W, alg.GEN["g"]
    m = sum((alg.GEN[f"m{k}"] for k in range(len(ch.links) + 1)), sp.S.Zero)
    e3 = sp.Matrix([0, 0, 1])
    gb = g * ch.R0.T * e3  # gravity in the body frame, per unit mass
    bS, bM = blocks(ch, True), blocks(ch, False)
    M_S = congruence(ch, *bS)
    # R0 Jbar = [-hat(R0 cbar) R0 T, R0 Ybar] (R hat(v) = hat(R v) R): R0 T is sparse
    Mt12 = (-hat(ch.R0 * ch.cbar, alg) * ch.R0T).row_join(ch.R0 * ch.Ybar)
    M = _mass_matrix(ch, Mt12, congruence(ch, *fast_blocks(ch, False)))
    M_ref = _mass_matrix(ch, Mt12, congruence(ch, *bM))  # from ``blocks`` (kernels keeps the cheaper)
    masses = [mk for _, mk, _, _ in ch.links]
    h_S = generalized_force(ch, ch.f0, ch.f_rot, [mk * (ak + gb) for mk, ak in zip(masses, ch.a)])
    zero3 = sp.zeros(3, 1)
    G_S = generalized_force(ch, zero3, [zero3] * len(masses), [mk * gb for mk in masses])
    qdd_forms = _qdd_forms(ch)
    N = -w * (ch.R0 * jbar(ch))
    B = sp.eye(nq)
    B[0:3, 3:nq] = N
    C, C_S = _christoffel_matrices(ch, M, M_S, bS, bM)
    Minv = mass_matrix_inverse(ch, N)
    h = (ch.R0 * ch.abar + m * g * e3).col_join(h_S)
    frozen = {k: sp.ImmutableMatrix(v) for k, v in _positions(ch).items()}
    return StructuredForms(
        leaves=tuple(ch.leaves.defs),
        M=sp.ImmutableMatrix(M),
        M_ref=sp.ImmutableMatrix(M_ref),
        C=sp.ImmutableMatrix(C),
        G=sp.ImmutableMatrix((m * g * e3).col_join(G_S)),
        h=sp.ImmutableMatrix(h),
        N=sp.ImmutableMatrix(N),
        B=sp.ImmutableMatrix(B),
        M_S=sp.ImmutableMatrix(M_S),
        C_S=sp.ImmutableMatrix(C_S),
        Ndot_zd=sp.ImmutableMatrix(-w * (ch.R0 * ch.abar)),
        R0=sp.ImmutableMatrix(ch.R0),
        T=sp.ImmutableMatrix(ch.T),
        qdd_forms=qdd_forms,
        derivatives=dynamics_derivatives(ch, tuple(ch.leaves.defs), Minv),
        **frozen,
    )
