"""The residuals the lemmas check (derive/lemmas.py): pure functions of the matrices they
check, so tests feed them perturbed inputs and watch them fail, and the generic objects
(vectors and matrices of free entries over QQ, or at a random point of GF(p)) the control
laws' identities are stated in.  Each returns an array that is all zero iff the identity
holds (on the model: derive.algebra.is_zero_element)."""

from __future__ import annotations

import functools
import random
from collections.abc import Iterable
from fractions import Fraction

import numpy as np
from sympy import QQ
from sympy.polys.fields import field
from sympy.polys.rings import PolyRing, ring

from . import algebra as AL
from .algebra import DerivationAlgebra, FieldAlgebra
from .lagrangian import coriolis


def column(values: Iterable) -> np.ndarray:
    """An object array of the values (a column of residuals or of generators)."""
    return np.array(list(values), dtype=object)


@functools.cache
def generic_ring(spec: tuple) -> tuple[PolyRing, dict]:
    """A polynomial ring over QQ for generic objects.

    spec: ((name, shape, symmetric), ...) with shape () for a scalar.  Returns
    (ring, {name: scalar generator or object array of generators})."""
    names, layout = [], []
    for name, shape, sym in spec:
        if shape == ():
            layout.append((name, shape, sym, [name]))
            names.append(name)
            continue
        idx = list(np.ndindex(*shape))
        if sym:
            idx = [ij for ij in idx if ij[0] <= ij[1]]
        gn = [f"{name}_{'_'.join(map(str, ij))}" for ij in idx]
        names += gn
        layout.append((name, shape, sym, gn))
    Rg, *gens = ring(",".join(names), QQ)
    g = dict(zip(names, gens))
    out = {}
    for name, shape, sym, _gn in layout:
        if shape == ():
            out[name] = g[name]
            continue
        arr = np.full(shape, Rg.zero, dtype=object)
        for ij in np.ndindex(*shape):
            key = tuple(sorted(ij)) if sym else ij
            arr[ij] = g[f"{name}_{'_'.join(map(str, key))}"]
        out[name] = arr
    return Rg, out


def skew_defect(Mdot: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(Mdot - 2C) + (Mdot - 2C)^T; all zero iff Mdot - 2C is skew-symmetric."""
    D = np.asarray(Mdot, dtype=object) - 2 * np.asarray(C, dtype=object)
    return D + D.T


def com_velocity_defect(eta_qm: np.ndarray, N: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """d/dt eta_qm - (eta0' - N zeta') along an arbitrary q' (q' = B nu inverted)."""
    qd = column(A.QD)
    return A.time_derivative(eta_qm) - (qd[0:3] - N @ qd[3:])


def mass_decoupling_defect(M: np.ndarray, B: np.ndarray, M_S: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """B^T M B - blockdiag(m I3, M_S), and M_S - M_S^T."""
    target = A.zeros(A.nq, A.nq)
    target[0:3, 0:3] = A.eye(3) * A.total_mass()
    target[3:, 3:] = M_S
    return np.concatenate([(B.T @ M @ B - target).ravel(), (M_S - M_S.T).ravel()])


def gravity_decoupling_defect(G: np.ndarray, B: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """B^T G - [m g e3; 0]  (z up)."""
    target = column([A.ZERO, A.ZERO, A.total_mass() * A.GEN["g"]] + [A.ZERO] * (A.nq - 3))
    return B.T @ G - target


def coriolis_decoupling_defect(
    M: np.ndarray, gamma: np.ndarray, B: np.ndarray, gamma_S: np.ndarray, A: DerivationAlgebra
) -> np.ndarray:
    """B^T (M B' + C(q, B nu) B) - blockdiag(0_3, C_S(zeta, nu_S)).

    q' = B nu with nu = [eta_qm', zeta'] the ring generators NU; C is linear in
    q': C(q, B nu) = sum_i gamma[:, :, i] (B nu)_i; B' is taken along zeta' =
    nu[3:]; C_S is the Christoffel matrix of M_S in zeta, along nu[3:]."""
    nu = column(A.NU)
    qd = A.canon(B @ nu)
    Bdot = A.time_derivative(B, [A.ZERO] * 3 + list(A.NU[3:]))
    Cq = coriolis(gamma, list(qd), A)
    target = A.zeros(A.nq, A.nq)
    target[3:, 3:] = coriolis(gamma_S, list(A.NU[3:]), A)
    return B.T @ (M @ Bdot + Cq @ B) - target


def claim1_certificate(T: np.ndarray, eta1b: np.ndarray, A: DerivationAlgebra) -> object:
    """The polynomials whose squares, times (m1/m)^2, make bound - trace(N^T N)."""
    return list(T.T @ eta1b) + [A.GEN["l"] * A.C[4] * A.const(0.5)]


def claim1_trace_defect(N: np.ndarray, T: np.ndarray, eta1b: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """trace(N^T N) - (m1/m)^2 (5 l^2/4 - |T^T eta1b|^2 - l^2 c_theta2^2 / 4),
    plus the two facts it rests on: |eta1b|^2 - l^2/4 and trace(T^T T) - 3."""
    l, m1w = A.GEN["l"], A.GEN["m1"] * A.W
    v = T.T @ eta1b
    tr = sum((p * p for p in N.ravel()), A.ZERO)
    formula = m1w**2 * (A.const(1.25) * l**2 - v @ v - A.const(0.25) * l**2 * A.C[4] ** 2)
    return column([tr - formula, eta1b @ eta1b - A.const(0.25) * l**2, sum((p * p for p in T.ravel()), A.ZERO) - 3])


def claim1_sos_defect(N: np.ndarray, bound_coefficient: float, certificate: object, A: DerivationAlgebra) -> np.ndarray:
    """bound - trace(N^T N) - (m1/m)^2 sum(c^2 for c in certificate), where
    bound = bound_coefficient m1^2 l^2 / m^2 (the paper: 5/4)."""
    l, m1w = A.GEN["l"], A.GEN["m1"] * A.W
    tr = sum((p * p for p in N.ravel()), A.ZERO)
    sos = sum((c * c for c in certificate), A.ZERO)
    return column([A.const(bound_coefficient) * m1w**2 * l**2 - tr - m1w**2 * sos])


def skew_from_derivation(M: np.ndarray, C: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """skew_defect(M', C) with M' = time_derivative(M) along q' = qd."""
    return skew_defect(A.time_derivative(M), C)


_LOCKED_SPEC = (
    ("m", (), False),
    ("g", (), False),
    ("gamma", (), False),
    ("x1", (3,), False),
    ("x2", (3,), False),
    ("xd", (3,), False),
    ("xd1", (3,), False),
    ("xd2", (3,), False),
    ("z", (3,), False),
    ("tau_d", (3,), False),
    ("tau_L", (3,), False),
    ("lam", (3, 3), False),
    ("K", (3, 3), False),
)


def locked_closed_loop(
    G_L_observer_sign: int = 1, G_L_plant_sign: int = 1, tau_L: np.ndarray | None = None
) -> tuple[PolyRing, dict, dict]:
    """The locked system, its filter variable and the observer, symbolically.

    Plant (z up): m x1'' = tau_L + tau_d - G_L,  G_L = sign * m g e3 (derived: +).
    S_l = e_x2 + lam e_x1;  tau_hat = z + gamma m S_l;
    z' = -gamma (tau_L - G_L - m x1d'' + tau_hat + m lam e_x1');  tau_d' = 0.
    ``tau_L=None`` leaves tau_L a free vector; pass "u_ct" to close the loop.
    Returns (ring, generic objects, dict with S, mSdot, tau_tilde, tau_tilde_dot)."""
    Rg, o = generic_ring(_LOCKED_SPEC)
    m, g, gam = o["m"], o["g"], o["gamma"]
    e3 = column([Rg.zero, Rg.zero, m * g])
    GL_obs, GL_plant = e3 * G_L_observer_sign, e3 * G_L_plant_sign
    ex1, ex1dot = o["x1"] - o["xd"], o["x2"] - o["xd1"]
    S = ex1dot + o["lam"] @ ex1
    tau_hat = o["z"] + S * (gam * m)
    if tau_L == "u_ct":
        tauL = GL_obs - tau_hat + o["xd2"] * m - (o["lam"] @ ex1dot) * m - o["K"] @ S
    else:
        tauL = o["tau_L"]
    mSdot = tauL + o["tau_d"] - GL_plant - o["xd2"] * m + (o["lam"] @ ex1dot) * m
    zdot = (tauL - GL_obs - o["xd2"] * m + tau_hat + (o["lam"] @ ex1dot) * m) * (-gam)
    tau_hat_dot = zdot + mSdot * gam
    return Rg, o, {"S": S, "mSdot": mSdot, "tau_tilde": o["tau_d"] - tau_hat, "tau_tilde_dot": -tau_hat_dot}


def observer_defect(G_L_observer_sign: int = 1, G_L_plant_sign: int = 1) -> np.ndarray:
    """tau_tilde' + gamma tau_tilde (zero iff the estimation error obeys tau_tilde' = -gamma tau_tilde)."""
    Rg, o, cl = locked_closed_loop(G_L_observer_sign, G_L_plant_sign)
    return cl["tau_tilde_dot"] + cl["tau_tilde"] * o["gamma"]


def locked_lyapunov_defect() -> np.ndarray:
    """V_l' - (-S^T K S + tau_tilde^T S - gamma tau_tilde^T tau_tilde) under tau_L = u_ct,
    V_l = 1/2 (m S^T S + tau_tilde^T tau_tilde)."""
    Rg, o, cl = locked_closed_loop(tau_L="u_ct")
    S, tt = cl["S"], cl["tau_tilde"]
    Vdot = S @ cl["mSdot"] + tt @ cl["tau_tilde_dot"]
    claim = -(S @ o["K"] @ S) + tt @ S - o["gamma"] * (tt @ tt)
    return column([Vdot - claim])


def shape_spec(ns: int) -> tuple:
    """Generic objects of the shape system of dimension ns = 3 + n."""
    v, m = (ns,), (ns, ns)
    return (
        ("y1", v, False),
        ("y2", v, False),
        ("yd", v, False),
        ("yd1", v, False),
        ("yd2", v, False),
        ("M", m, True),
        ("Mdot", m, True),
        ("C", m, False),
        ("N", (3, ns), False),
        ("K", m, False),
        ("lam", m, False),
        ("tau_hat", (3,), False),
        ("tau_d", (3,), False),
    )


def _generic_point(spec: tuple, A):
    """The generic objects of ``spec`` at one random point of GF(p) (A: a FieldAlgebra,
    whose seed fixes the point): each entry a Jet of degree 1 in the non-angle
    variables, so the lemma's degree bound covers them.  (const, {name: object})."""
    rng = random.Random(f"generic-{A.seed}")
    deg = (0,) * len(A.angles) + (1,)
    out = {}
    for name, shape, sym in spec:
        if shape == ():
            out[name] = AL.Jet(rng.randrange(AL.PRIME), o=0, deg=deg)
            continue
        arr = np.empty(shape, dtype=object)
        for ij in np.ndindex(*shape):
            key = tuple(sorted(ij)) if sym else ij
            arr[ij] = arr[key] if key != ij else AL.Jet(rng.randrange(AL.PRIME), o=0, deg=deg)
        out[name] = arr
    return A.const, out


def shape_lyapunov_defect(
    mdot_factor: object = QQ(1, 2),
    ns: int = 5,  # noqa: B008 -- an immutable rational
    A: FieldAlgebra | None = None,
) -> np.ndarray:
    """V_s' - S^T (N^T tau_tilde - K S) - 1/2 S^T (M' - 2C) S for generic symmetric
    M = M_S, M' = M_S', and generic C = C_S, N, K_s, lam_s, under tau_S of eq.
    (ps_shape_ctrl).  V_s = 1/2 S^T M S, so V_s' = S^T M S' + mdot_factor S^T M' S
    with mdot_factor = 1/2 (the paper prints 1).  A: a FieldAlgebra evaluates the
    identity at its random point (a degree-4 polynomial: the randomised proof of a long
    chain, where the exact expansion in 3 (3 + n)^2 generic entries takes seconds);
    None: exactly, in the polynomial ring."""
    if A is None:
        Rg, o = generic_ring(shape_spec(ns))
    else:
        Rg, o = _generic_point(shape_spec(ns), A)
    M, Md, C, N, K, lam = o["M"], o["Mdot"], o["C"], o["N"], o["K"], o["lam"]
    e1, e1dot = o["y1"] - o["yd"], o["y2"] - o["yd1"]
    S = e1dot + lam @ e1
    tau_S = C @ (-(lam @ e1) + o["yd1"]) - N.T @ o["tau_hat"] + M @ o["yd2"] - M @ (lam @ e1dot) - K @ S
    # M_S y2' = tau_S - C_S y2 + N^T tau_d  (eq. (eq:shape_ss)), so
    MSdot = tau_S - C @ o["y2"] + N.T @ o["tau_d"] - M @ o["yd2"] + M @ (lam @ e1dot)
    half, factor = (
        (Rg(QQ(1, 2)), Rg(mdot_factor)) if A is None else (Rg(Fraction(1, 2)), Rg(Fraction(str(QQ(mdot_factor)))))
    )
    Vdot = S @ MSdot + factor * (S @ Md @ S)
    claim = S @ (N.T @ (o["tau_d"] - o["tau_hat"]) - K @ S)
    return column([Vdot - claim - half * (S @ (Md - 2 * C) @ S)])


def _to_field(p, values):
    """Evaluate a ring polynomial at field elements given per generator name."""
    Kf = next(iter(values.values())).field
    out = Kf.zero
    names = [str(g) for g in p.ring.gens]
    for mon, cf in p.items():
        term = Kf(cf)
        for name, e in zip(names, mon):
            if e:
                term *= values[name] ** e
        out += term
    return out


@functools.cache
def _attitude_field():
    """Q(n, rho, s_y, c_y, u1, u2, u3) and the Groebner basis (lex, leading
    monomials n^2, rho^2, s_y^2 pairwise coprime) of
    n^2 = |u|^2, rho^2 = a^2 + u3^2, s_y^2 + c_y^2 = 1, a = c_y u1 + s_y u2."""
    Kf, n, rho, sy, cy, u1, u2, u3 = field("n,rho,s_y,c_y,u1,u2,u3", QQ)
    Rf = Kf.ring
    N_, RHO, SY, CY, U1, U2, U3 = Rf.gens
    a = CY * U1 + SY * U2
    basis = [N_**2 - (U1**2 + U2**2 + U3**2), RHO**2 - (a**2 + U3**2), SY**2 + CY**2 - 1]
    return Kf, (n, rho, sy, cy, u1, u2, u3), basis


def _field_residuals(exprs, basis):
    """Numerators of field elements reduced modulo the Groebner basis."""
    return column(e.numer.rem(basis) for e in exprs)


def thrust_projection_defect() -> np.ndarray:
    """<u, r> r - u with r = u / n, numerators reduced modulo n^2 = |u|^2."""
    Kf, (n, rho, sy, cy, u1, u2, u3), basis = _attitude_field()
    u = [u1, u2, u3]
    r = [x / n for x in u]
    dot = sum((x * y for x, y in zip(u, r)), Kf.zero)
    return _field_residuals([dot * ri - ui for ri, ui in zip(r, u)], basis[:1])


def attitude_inversion_defect(R0_e3: np.ndarray) -> np.ndarray:
    """R0(phi_r, phi_p, phi_y) e3 - u/|u| and the paper's tan formulas, at
    sp = a/rho, cp = u3/rho, sr = b/n, cr = rho/n (a = cy u1 + sy u2,
    b = sy u1 - cy u2).  R0_e3: the derived third column of R0 (ring R)."""
    Kf, (n, rho, sy, cy, u1, u2, u3), basis = _attitude_field()
    a, b = cy * u1 + sy * u2, sy * u1 - cy * u2
    sp, cp, sr, cr = a / rho, u3 / rho, b / n, rho / n
    vals = {"s_phi_r": sr, "c_phi_r": cr, "s_phi_p": sp, "c_phi_p": cp, "s_phi_y": sy, "c_phi_y": cy}
    col = [_to_field(p, vals) for p in R0_e3]
    exprs = [c - ui / n for c, ui in zip(col, (u1, u2, u3))]
    exprs += [
        sp**2 + cp**2 - 1,
        sr**2 + cr**2 - 1,
        sp / cp - a / u3,  # eq. (eq:pitch desired)
        sr / cr - cp * b / u3,
    ]  # eq. (eq:roll desired)
    return _field_residuals(exprs, basis)


def ee_offset_defect(ee_offset: np.ndarray, R0: np.ndarray, R1b: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """eta_qm - eta_ee - R0 R1b (m1/(2m) - 1) r_ee, r_ee = [0, 0, -l]."""
    r_ee = column([A.ZERO, A.ZERO, -A.GEN["l"]])
    xi = A.GEN["m1"] * A.W * A.const(0.5) - A.ONE
    return ee_offset - R0 @ R1b @ r_ee * xi
