"""The paper's printed formulas against the derivation (docs/paper-errata.md).

Everything is exact: the paper's formulas are typed into the ring of
derive.algebra (symbolic masses, full symmetric inertias, l, g) and compared
with the derived quantities by canonical-form reduction.  Each test asserts an
equality or a difference that a wrong derivation (or a wrong reading of the
paper) would break.  Test names carry the errata item numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from sympy import QQ

from qrm_toolchain.derive import lemmas as L
from qrm_toolchain.derive import residuals
from qrm_toolchain.derive.algebra import exact
from qrm_toolchain.derive.kinematics import hat, vee
from qrm_toolchain.derive.pipeline import derive_file

# The exact ring of the paper's chain (two joints, one link): the one derive_file() uses.
A = exact(("theta1", "theta2"), 1)
g_ = A.GEN
l, m0, m1, w, grav = g_["l"], g_["m0"], g_["m1"], A.W, g_["g"]
m = m0 + m1
sr, sp, sy, s1, s2 = A.S
cr, cp, cy, c1, c2 = A.C
Z, ONE = A.ZERO, A.ONE
half = A.const(0.5)
QD = np.array(A.QD, dtype=object)
PHID, THD = QD[3:6], QD[6:8]


def arr(rows):
    return np.array(rows, dtype=object)


def same(X, Y) -> bool:
    return A.is_zero(np.asarray(X, dtype=object) - np.asarray(Y, dtype=object))


def _iso_pairs():
    pairs = []
    for b in ("I0", "I1"):
        pairs += [(g_[f"{b}{k}"], Z) for k in ("xy", "xz", "yz")]
        pairs += [(g_[f"{b}{k}"], g_[f"{b}xx"]) for k in ("yy", "zz")]
    return pairs


def iso(X):
    """Substitute isotropic inertias I = I_xx * identity (the paper's Table I shape)."""
    pairs = _iso_pairs()
    return A.canon(np.vectorize(lambda p: p.compose(pairs), otypes=[object])(np.asarray(X, dtype=object)))


def at(X, angles):
    """Substitute exact angle values given as {index: (sin, cos)}."""
    pairs = []
    for k, (s, c) in angles.items():
        pairs += [(A.S[k], A.const(s)), (A.C[k], A.const(c))]
    return A.canon(np.vectorize(lambda p: p.compose(pairs), otypes=[object])(np.asarray(X, dtype=object)))


# ---- the paper's formulas, as printed ------------------------------------

T_PAPER = arr([[ONE, Z, -sp], [Z, cr, sr * cp], [Z, -sr, cr * cp]])  # eq. (equ:angu_velocity)
R0_PAPER = arr(
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],  # Appendix, R0
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
)
R1B_PAPER = arr([[c1 * c2, -s1, c1 * s2], [s1 * c2, c1, s1 * s2], [-s2, Z, c2]])  # Appendix, R1^b
JV1_PAPER = arr(
    [
        [half * l * s1 * s2, -half * l * c1 * c2],  # eq. (eq:trans_jac)
        [-half * l * c1 * s2, -half * l * s1 * c2],
        [Z, half * l * s2],
    ]
)
JW1_PAPER = arr([[Z, -s1], [Z, c1], [ONE, Z]])  # eq. (eq:rot_jac)
I0, I1 = A.inertia(0), A.inertia(1)
R_EE = arr([Z, Z, -l])


@pytest.fixture(scope="module")
def d():
    d = derive_file()
    assert d.alg is A and d.alg.angles == ("phi_r", "phi_p", "phi_y", "theta1", "theta2")
    return d


def paper_blocks(Tmap, R1, eta1b):
    """The blocks of eq. (eq:mass_matrix) as printed (M23 without its stray comma)."""
    R0 = R0_PAPER
    H = hat(R0 @ eta1b, A)
    Jv, Jw = JV1_PAPER, JW1_PAPER
    return {
        "M12": -(H @ Tmap) * m1,
        "M13": (R0 @ Jv) * m1,
        "M22": Tmap.T @ R0 @ I0 @ R0.T @ Tmap
        + (Tmap.T @ H.T @ H @ Tmap) * m1
        + Tmap.T @ R0 @ R1 @ I1 @ R1.T @ R0.T @ Tmap,
        "M23": -(Tmap.T @ H.T @ R0 @ Jv) * m1 + Tmap.T @ R0 @ R1 @ I1 @ R1.T @ Jw,
        "M33": (Jv.T @ Jv) * m1 + Jw.T @ R1 @ I1 @ R1.T @ Jw,
    }


def derived_blocks(M):
    return {"M12": M[0:3, 3:6], "M13": M[0:3, 6:8], "M22": M[3:6, 3:6], "M23": M[3:6, 6:8], "M33": M[6:8, 6:8]}


# ---- conventions: Appendix A, eqs. (2), (3), eta_ee ------------------------


def test_E1_appendix_rotations_and_positions_match_the_derivation(d):
    assert same(R0_PAPER, d.kin.R0)
    assert same(R1B_PAPER, d.kin.R1b)
    assert same(d.kin.eta1b, R1B_PAPER @ arr([Z, Z, -half * l]))  # eq. (body_mani)
    assert same(d.kin.eta_qm, d.kin.eta0 + R0_PAPER @ d.kin.eta1b * (m1 * w))  # eq. (QRM pose)
    assert same(d.kin.eta_ee, d.kin.eta0 + R0_PAPER @ R1B_PAPER @ R_EE)
    assert not same(R0_PAPER, R0_PAPER.T)  # the comparisons can tell matrices apart


# ---- item 1: gravity sign ----------------------------------------------------


def test_item1_potential_sign(d):
    # derived: U = g sum m_i <eta_i, e3>, z up -> G = dU/dq has +m g in the z-row
    assert same(d.lag.G[0:3], arr([Z, Z, m * grav]))
    # eq. (G(q)) as printed agrees with the derived G ...
    eta1z = d.kin.eta_links[0][2]
    printed_G = arr([Z, Z, m * grav] + [A.d_q(eta1z, i) * (m1 * grav) for i in range(3, 8)])
    assert same(d.lag.G, printed_G)
    # ... but eq. (potential energy), U = -sum m_i g <eta_i, e3>, gives its negative
    U_paper = -(m0 * d.kin.eta0[2] + m1 * eta1z) * grav
    G_paper = arr([A.d_q(U_paper, i) for i in range(8)])
    assert same(G_paper, -d.lag.G) and not same(G_paper, d.lag.G)


def test_item1_locked_gravity_term_and_observer(d):
    GL = (d.dec.B.T @ d.lag.G)[0:3]
    assert same(GL, arr([Z, Z, m * grav]))  # = eq. (G_bar), not G_L = -[0 0 m g]
    assert not same(GL, arr([Z, Z, -m * grav]))
    # the observer built with the printed G_L = -m g e3 on the physical plant:
    # tau_tilde' = -gamma tau_tilde + 2 gamma m g e3, i.e. the estimate settles 2 m g e3 off
    Rg, o, _ = residuals.locked_closed_loop()
    res = L.observer_defect(G_L_observer_sign=-1, G_L_plant_sign=1)
    assert list(res) == [Rg.zero, Rg.zero, 2 * o["gamma"] * o["m"] * o["g"]]
    assert all(p == Rg.zero for p in L.observer_defect(1, 1))


# ---- item 2: the frame of omega0 ----------------------------------------------


def test_item2_T_is_the_body_rate_map(d):
    assert same(T_PAPER, d.kin.T)
    assert same(d.kin.omega0, T_PAPER @ PHID)  # body: hat(w) = R0^T R0'
    R0dot = A.time_derivative(d.kin.R0)
    omega_inertial = A.canon(vee(R0dot @ d.kin.R0.T))  # inertial: hat(w) = R0' R0^T
    assert same(omega_inertial, d.kin.R0 @ T_PAPER @ PHID)
    assert not same(omega_inertial, T_PAPER @ PHID)  # the paper's eq. (equ:angu_velocity)
    # a body torque tau_b does the work omega0_b . tau_b = Phi'^T (T^T tau_b): u_Phi = T^T tau_b
    assert same(np.array([[p.diff(q) for q in PHID] for p in d.kin.omega0], dtype=object), T_PAPER)


def test_item2_link_velocity_needs_the_inertial_omega0(d):
    eta1dot = A.time_derivative(d.kin.eta_links[0])
    H = hat(d.kin.R0 @ d.kin.eta1b, A)

    def printed(omega0):  # eq. (manipulator translation)
        return QD[0:3] - H @ omega0 + d.kin.R0 @ JV1_PAPER @ THD

    assert same(eta1dot, printed(d.kin.R0 @ T_PAPER @ PHID))
    assert not same(eta1dot, printed(T_PAPER @ PHID))


def test_item2_jacobians(d):
    # J_v1 = d eta1b / d Theta: correct as printed
    dE = arr([[A.d_q(p, i) for i in (6, 7)] for p in d.kin.eta1b])
    assert same(JV1_PAPER, dE)
    # J_w1 is the arm's rate relative to the quadrotor in the QUADROTOR body frame ...
    R1bdot = A.time_derivative(d.kin.R1b)
    rel_quad = A.canon(vee(R1bdot @ d.kin.R1b.T))
    rel_link = A.canon(vee(d.kin.R1b.T @ R1bdot))
    assert same(rel_quad, JW1_PAPER @ THD)
    assert not same(rel_link, JW1_PAPER @ THD)  # not the link frame
    # ... so the link's own angular velocity is R1b^T (T Phi' + J_w1 Theta')
    assert same(d.kin.omega_links[0], d.kin.R1b.T @ (T_PAPER @ PHID + JW1_PAPER @ THD))


# ---- items 2-4: the printed M(q) blocks -----------------------------------------


def test_items2to4_printed_blocks_hold_with_the_inertial_rate_map(d):
    """With T read as the inertial map R0 T and R1 as R1^b, every printed block is right
    (full symmetric inertias, symbolic masses)."""
    P = paper_blocks(R0_PAPER @ T_PAPER, R1B_PAPER, d.kin.eta1b)
    D = derived_blocks(d.lag.M)
    for k in P:
        assert same(P[k], D[k]), k
    assert same(d.lag.M[0:3, 0:3], A.eye(3) * m)  # M11 = m_qm I3


def test_items2to4_printed_blocks_with_the_body_T_are_wrong(d):
    P = paper_blocks(T_PAPER, R1B_PAPER, d.kin.eta1b)
    D = derived_blocks(d.lag.M)
    assert same(P["M13"], D["M13"]) and same(P["M33"], D["M33"])  # no T in them
    for k in ("M12", "M22", "M23"):
        assert not same(P[k], D[k]), k
        # isotropic inertias (Table I) do not rescue them: the m1 terms carry the slip
        assert not same(iso(P[k]), iso(D[k])), k


def test_item3_rotated_inertia_slips_cancel_only_for_isotropic_inertia(d):
    Tb, R0 = T_PAPER, R0_PAPER
    quad_printed, quad_body = Tb.T @ R0 @ I0 @ R0.T @ Tb, Tb.T @ I0 @ Tb  # eq. (K.E.), 2nd term
    assert not same(quad_printed, quad_body)
    assert same(iso(quad_printed), iso(quad_body))
    # link: omega1^T R1^T I1 R1 omega1 (printed) vs omega1^T R1 I1 R1^T omega1, R1 = R0 R1b
    R1 = R0 @ R1B_PAPER
    omega1 = R0 @ (Tb @ PHID + JW1_PAPER @ THD)  # inertial
    ke_printed = omega1 @ R1.T @ I1 @ R1 @ omega1 * half
    ke_right = omega1 @ R1 @ I1 @ R1.T @ omega1 * half
    omega1_derived = d.kin.omega_links[0]
    ke_derived = omega1_derived @ I1 @ omega1_derived * half
    assert same(ke_right, ke_derived)
    assert not same(ke_printed, ke_derived)
    assert same(iso(ke_printed), iso(ke_derived))
    # M33 with the paper's own R1 = R0 R1b (instead of R1b): same story
    Jw = JW1_PAPER
    assert not same(Jw.T @ R1 @ I1 @ R1.T @ Jw, Jw.T @ R1B_PAPER @ I1 @ R1B_PAPER.T @ Jw)
    assert same(iso(Jw.T @ R1 @ I1 @ R1.T @ Jw), iso(Jw.T @ R1B_PAPER @ I1 @ R1B_PAPER.T @ Jw))


# ---- item 5: Algorithm 1 -------------------------------------------------------


def test_item5_xi_depends_on_the_attitude(d):
    assert L.algorithm1_offset_paper(d).status == "PROVED"
    assert L.algorithm1_offset(d).status == "PROVED"  # R0^T offset: joints only
    # xi r_ee is not a fixed vector: it turns with R0 R1b (desired attitude and joints)
    off = d.dec.ee_offset
    assert any(A.canonical(A.d_q(p, 3)) != Z for p in off)  # roll
    assert any(A.canonical(A.d_q(p, 6)) != Z for p in off)  # theta1
    level = at(off, {0: (0, 1), 1: (0, 1), 2: (0, 1), 3: (0, 1), 4: (0, 1)})
    assert same(level, R_EE * (m1 * w * half - ONE))


# ---- item 7: underactuation --------------------------------------------------


def test_item7_applied_force_is_the_projection(d):
    u = np.array(A.NU[0:3], dtype=object)
    r = d.kin.R0[:, 2]
    assert A.canonical(r @ r - ONE) == Z
    tau_L = r * (u @ r)
    miss = u - tau_L
    assert A.canonical(miss @ miss - (u @ u - (u @ r) ** 2)) == Z  # |u - tau_L|^2 = |u|^2 - <u,r>^2
    assert not same(tau_L, u)  # equal only once r = u/|u|
    assert L.corollary1_thrust(d).status == "PROVED"


# ---- item 8 / extras: decoupling needs the derived N ----------------------------


def test_item8_printed_M12_would_not_decouple(d):
    P = paper_blocks(T_PAPER, R1B_PAPER, d.kin.eta1b)
    Mt12 = np.concatenate([P["M12"], P["M13"]], axis=1)
    N_paper = A.canon(-Mt12 * w)
    assert L._nonzero(L.com_velocity_defect(d.kin.eta_qm, N_paper, A)) > 0
    B = A.eye(8)
    B[0:3, 3:8] = N_paper
    assert L._nonzero(L.mass_decoupling_defect(d.lag.M, B, d.dec.M_S, A)) > 0
    assert L._nonzero(L.com_velocity_defect(d.kin.eta_qm, d.dec.N, A)) == 0


def test_E2_eta_qm_velocity_is_not_eta0_velocity(d):
    # "with eta_qm' = eta0'" (locked system) holds only on D_q (zeta' = 0)
    diff = A.canon(A.time_derivative(d.kin.eta_qm) - QD[0:3])
    assert not same(diff, A.zeros(3))
    assert same(diff, -d.dec.N @ QD[3:8])


def test_E3_C_depends_on_zeta_and_zeta_dot_only(d):
    # the paper's C(zeta, zeta') is right: the eta0'-terms of the Christoffel symbols are
    # d_j Mt12[i, k] - d_k Mt12[i, j] = 0, Mt12[i, :] = m1 grad_zeta (R0 eta1b)_i
    C = d.lag.C
    assert all(A.canonical(p.diff(A.QD[i])) == Z for p in C.ravel() for i in range(3))
    assert any(A.canonical(p.diff(A.QD[i])) != Z for p in C.ravel() for i in range(3, 8))
    assert same(
        d.lag.M[0:3, 3:8],
        np.array([[A.d_q(p, i) for i in range(3, 8)] for p in d.kin.R0 @ d.kin.eta1b], dtype=object) * m1,
    )


# ---- item 10: Lyapunov details ------------------------------------------------


def test_item10_Vs_factor(d):
    Rg, o = residuals.generic_ring(residuals.shape_spec(5))
    res = L.shape_lyapunov_defect(mdot_factor=1)[0]  # the paper's S^T M' S
    M = o["Mdot"]
    e1, e1dot = o["y1"] - o["yd"], o["y2"] - o["yd1"]
    S = e1dot + o["lam"] @ e1
    assert res == (S @ M @ S) * Rg(QQ(1, 2))
    assert L.shape_lyapunov_defect()[0] == Rg.zero
    # and for the derived M_S the extra 1/2 S^T M_S' S is not identically zero
    Ss = np.array(A.NU[3:8], dtype=object)
    assert A.canonical(Ss @ A.time_derivative(d.dec.M_S) @ Ss) != Z


def test_item10_claim1_bound_is_tight_and_trace_is_state_dependent(d):
    tr = sum((p * p for p in d.dec.N.ravel()), Z)
    bound = A.const(1.25) * (m1 * w) ** 2 * l**2
    # attained at the gimbal-lock configuration phi_r = phi_p = theta1 = theta2 = pi/2
    assert A.canonical(at(bound - tr, {0: (1, 0), 1: (1, 0), 3: (1, 0), 4: (1, 0)})) == Z
    # at zeta = 0: (m1/m)^2 3 l^2 / 4 < bound
    zero = at(tr, {k: (0, 1) for k in range(5)})
    assert A.canonical(zero - A.const(0.75) * (m1 * w) ** 2 * l**2) == Z


def test_item10_claim1_trace_of_squared_hat(d):
    # the paper's "-3 <= trace(T^T hat(v)^2 T) <= 3": in fact trace = |T^T v|^2 - 3 in [-3, 0]
    v = d.kin.R0 @ d.kin.R1b @ arr([Z, Z, ONE])
    X = sum(np.diag(T_PAPER.T @ hat(v, A) @ hat(v, A) @ T_PAPER), Z)
    Tv = T_PAPER.T @ v
    assert A.canonical(v @ v - ONE) == Z
    assert A.canonical(X - (Tv @ Tv - 3)) == Z
    # and |T^T v|^2 <= trace(T^T T) |v|^2 = 3: -X = 3 - |T^T v|^2 is a sum of squares
    # (the Frobenius norm of hat(v) T), hence trace(M12^T M12) >= 0, never negative
    F = hat(v, A) @ T_PAPER
    assert A.canonical(-X - sum((p * p for p in F.ravel()), Z)) == Z
