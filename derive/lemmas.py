"""The paper's lemmas, machine-checked: ``qrm derive check``.

Every lemma below is an exact identity, proved with SYMBOLIC masses, full
symmetric inertia tensors, l and g:

* identities of the derived model (M, C, G, N, B, M_S, C_S, ...) are reduced to
  the canonical form of ``derive.algebra`` (division by the Groebner basis
  <s_k^2 + c_k^2 - 1, (m0+m1) w - 1>): a quantity vanishes on the model iff its
  canonical form is the zero polynomial;
* identities of the control laws (observer, Lyapunov derivatives) hold for
  arbitrary vectors and matrices, so they are checked in a polynomial ring over
  QQ whose generators are the entries of generic vectors/matrices; equality of
  polynomials there is exact;
* the attitude inversion lives in a field of rational functions; its numerators
  are reduced modulo a Groebner basis of the defining relations.

No simplify/trigsimp is used anywhere.  A lemma returns a ``LemmaRecord``;
PROVED means every residual polynomial is exactly zero.  Paper references
(M. Pandey and S. Gajbhiye, "Observer-Based Robust Control for an Aerial Manipulator
System under Unknown External Disturbances") use the LaTeX labels of the paper's
source, e.g. eq. (bar_C) (docs/conventions.md).

The check bodies (``skew_defect``, ``mass_decoupling_defect``, ...: derive/residuals.py)
take the matrices they check as arguments, so tests can feed them perturbed inputs and
watch them fail.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from qrm_toolchain.formats import files
from qrm_toolchain.formats.resources import data_dir, shipped_set_target

from . import algebra as AL
from .residuals import (
    attitude_inversion_defect,
    claim1_certificate,
    claim1_sos_defect,
    claim1_trace_defect,
    column,
    com_velocity_defect,
    coriolis_decoupling_defect,
    ee_offset_defect,
    gravity_decoupling_defect,
    locked_lyapunov_defect,
    mass_decoupling_defect,
    observer_defect,
    shape_lyapunov_defect,
    skew_from_derivation,
    thrust_projection_defect,
)

if TYPE_CHECKING:
    from qrm_toolchain.formats.model_file import Model

    from .pipeline import Derivation

GENERATED = data_dir("generated")

RING = "canonical form mod <s_k^2+c_k^2-1, m w-1> (derive.algebra)"
FIELD = (
    "randomised identity test: exact GF(p) evaluation, p = 2^61-1, angles on the circle "
    "s = 2t/(1+t^2), c = (1-t^2)/(1+t^2), Schwartz-Zippel bound from tracked degrees"
)
GENERIC = "polynomial identity over QQ in generic vector/matrix entries"


@dataclass(frozen=True)
class LemmaRecord:
    name: str
    statement: str
    paper_ref: str
    status: str  # "PROVED" or "FAILED"
    technique: str
    seconds: float
    parameters: str  # "symbolic" (masses, inertias, l, g) or "numeric"
    # randomised technique only: points tested, the degree bound D, log2 of the failure bound
    points: int = 0
    degree: int = 0
    failure_bound_log2: float | None = None


# --------------------------------------------------------------------------
# Helpers


def _nonzero(residuals) -> int:
    """How many residuals are not zero on the model (derive.algebra.is_zero_element)."""
    return sum(not AL.is_zero_element(p) for p in np.asarray(residuals, dtype=object).ravel())


def _degree(residuals) -> tuple | None:
    """The elementwise max of the degree bounds of the GF(p) residuals (None: none)."""
    degs = [p.deg for p in np.asarray(residuals, dtype=object).ravel() if isinstance(p, AL.Jet)]
    return tuple(map(max, *degs)) if len(degs) > 1 else (degs[0] if degs else None)


LEMMAS: list[Callable] = []
TARGET_LOG2 = -64  # the randomised test's failure bound per lemma
MAX_POINTS = 8


class Points:
    """The derivations a lemma is checked on: one exact derivation, or random points
    of GF(p) derived on demand (derive.algebra.FieldAlgebra).  ``first``: a given
    derivation used as point 0 (tests call a lemma on a Derivation directly)."""

    def __init__(self, model: Model, technique: str, first: Derivation | None = None) -> None:
        self.model, self.technique = model, technique
        self._cache: dict[int, Derivation] = {} if first is None else {0: first}

    @classmethod
    def of(cls, d: Derivation) -> Points:
        return cls(d.model, d.alg.technique, first=d)

    def __getitem__(self, i: int) -> Derivation:
        if self.technique == "exact":
            i = 0
        if i not in self._cache:
            from .pipeline import derive

            self._cache[i] = derive(self.model, self.technique, seed=i)
        return self._cache[i]


def lemma(
    name: str, statement: str, paper_ref: str, technique: str, applies: Callable[[Model], str | None] | None = None
) -> Callable[[Callable], Callable]:
    """Register a check body ``fn(d) -> residuals`` as a lemma returning a LemmaRecord.

    Exact derivation: PROVED iff every residual reduces to zero.  Randomised: every
    residual vanishes at as many independent points as the Schwartz-Zippel bound of
    its degree needs for <= 2^TARGET_LOG2 (derive.algebra.schwartz_zippel).  A body
    that raises gives a FAILED record carrying the error (the run goes on).
    ``applies(model) -> reason or None``: a lemma that holds only for some chains is
    SKIPPED with the reason."""

    def wrap(fn):
        @functools.wraps(fn)
        def run(points) -> LemmaRecord:
            if not isinstance(points, Points):
                points = Points.of(points)
            t0 = time.perf_counter()
            extra = {}
            reason = applies(points.model) if applies else None
            if reason:
                status, tech = "SKIPPED", reason
            else:
                try:
                    status, tech, extra = _check(fn, points, technique)
                except Exception as e:  # noqa: BLE001 -- reported, not raised
                    status, tech = "FAILED", f"{technique}; raised {type(e).__name__}: {e}"
            return LemmaRecord(
                name=name,
                statement=statement,
                paper_ref=paper_ref,
                status=status,
                technique=tech,
                seconds=round(time.perf_counter() - t0, 4),
                parameters="symbolic",
                **extra,
            )

        LEMMAS.append(run)
        return run

    return wrap


def _check(fn, points, technique):
    res = fn(points[0])
    bad, total = _nonzero(res), np.asarray(res, dtype=object).size
    deg = _degree(res)
    if deg is None:
        status = "PROVED" if bad == 0 else "FAILED"
        tech = technique if bad == 0 else f"{technique}; {bad} of {total} residuals do not reduce to 0"
        return status, tech, {}
    D, _ = AL.schwartz_zippel(deg, 1)
    n = 1
    while AL.schwartz_zippel(deg, n)[1] > TARGET_LOG2 and n < MAX_POINTS:
        n += 1
    for i in range(1, n):
        if bad:
            break
        bad = _nonzero(fn(points[i]))
    _, log2 = AL.schwartz_zippel(deg, n)
    tech = FIELD + (
        f"; D = {D}, {n} points, failure <= 2^{log2:.1f}"
        if not bad
        else f"; {bad} residuals nonzero at a random point: the identity is false"
    )
    if not bad and log2 > TARGET_LOG2:
        return "FAILED", tech + f" (above the target 2^{TARGET_LOG2})", {}
    return ("PROVED" if not bad else "FAILED"), tech, {"points": n, "degree": D, "failure_bound_log2": round(log2, 2)}


# --------------------------------------------------------------------------
# The lemmas.


def paper_chain(model: Model) -> str | None:
    """None for the paper's chain (Rz then Ry at the quadrotor CoM, one link on the
    second joint, CoM at l/2 and end effector at l along -z), else why a paper-only
    lemma does not apply."""
    g = model.geometry
    if (
        g["axes"] == ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
        and g["links_on"] == (1,)
        and g["mount"] == (0.0, 0.0, 0.0)
        and g["origins"] == ((0.0, 0.0, 0.0),)
        and g["coms"] == ((0.0, 0.0, -0.5),)
        and g["end_effector"] == (0.0, 0.0, -1.0)
    ):
        return None
    return (
        "paper-only: the statement uses the paper's chain (Rz(theta1) Ry(theta2) at the "
        "quadrotor CoM, one link, CoM l/2 and end effector l along the link)"
    )


@lemma(
    "kinetic_energy",
    "KE = 1/2 q'^T M q', KE = sum_b 1/2 (m_b |eta_b'|^2 + omega_b^T I_b omega_b) over the "
    "quadrotor and every link: M is the Hessian of KE",
    "eqs. (5), (6), (8)",
    RING,
)
def kinetic_energy(d: Derivation) -> np.ndarray:
    A = d.alg
    qd = column(A.QD)
    return column([d.lag.KE - A.const(0.5) * (qd @ d.lag.M @ qd)])


@lemma(
    "skew_Mdot_minus_2C",
    "M'(q, q') - 2 C(q, q') is skew-symmetric, C_kj = sum_i Gamma_kji q'_i, "
    "Gamma_kji = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k), M' = sum_i dM/dq_i q'_i",
    "eq. (dynamics), bullet on C(q, q')",
    RING,
)
def skew_Mdot_minus_2C(d: Derivation) -> np.ndarray:
    return skew_from_derivation(d.lag.M, d.lag.C, d.alg)


@lemma(
    "com_coordinates",
    "eta_qm' = eta0' - N(zeta) zeta' for every q': (eta_qm, zeta) are coordinates "
    "and q' = B(zeta) nu, nu = [eta_qm', zeta']",
    "eqs. (QRM pose), (eq:momentum), (N and M12), (Decomposition)",
    RING,
)
def com_coordinates(d: Derivation) -> np.ndarray:
    return com_velocity_defect(d.kin.eta_qm, d.dec.N, d.alg)


@lemma(
    "mass_decoupling",
    "B^T M B = blockdiag(m I3, M_S), M_S = Mt22 + N^T Mt12 symmetric, m = m0 + sum_k m_k",
    "eqs. (M_bar), Appendix 'Calculation of bar M'",
    RING,
)
def mass_decoupling(d: Derivation) -> np.ndarray:
    return mass_decoupling_defect(d.lag.M, d.dec.B, d.dec.M_S, d.alg)


@lemma(
    "gravity_decoupling",
    "B^T G = [m g e3; 0] with G = dU/dq, U = g sum_b m_b <eta_b, e3> (z up)",
    "eq. (G_bar), Appendix 'Calculation of bar G'",
    RING,
)
def gravity_decoupling(d: Derivation) -> np.ndarray:
    return gravity_decoupling_defect(d.lag.G, d.dec.B, d.alg)


@lemma(
    "coriolis_decoupling",
    "B^T (M B' + C(q, B nu) B) = blockdiag(0_3, C_S(zeta, zeta')), C_S the Christoffel "
    "matrix of M_S in zeta: no Coriolis coupling between locked and shape systems",
    "Lemma 1 (barM - 2C skew symmetric), eqs. (new dynamics), (bar_C)",
    RING + "; q' = B nu with nu generic, C linear in q'",
)
def coriolis_decoupling(d: Derivation) -> np.ndarray:
    return coriolis_decoupling_defect(d.lag.M, d.lag.gamma, d.dec.B, d.dec.gamma_S, d.alg)


@lemma(
    "skew_MSdot_minus_2CS",
    "M_S'(zeta, zeta') - 2 C_S(zeta, zeta') is skew-symmetric",
    "Appendix 'Skew symmetry of dot M_S - 2 C_S'",
    RING,
)
def skew_MSdot_minus_2CS(d: Derivation) -> np.ndarray:
    return skew_from_derivation(d.dec.M_S, d.dec.C_S, d.alg)


@lemma(
    "claim1_trace_formula",
    "trace(N^T N) = (m1/m)^2 (5 l^2/4 - |T^T eta1b|^2 - l^2 cos(theta2)^2 / 4), "
    "using |eta1b| = l/2 and trace(T^T T) = 3",
    "Claim 1 (Norm of N), eq. (trace NT N)",
    RING,
    applies=paper_chain,
)
def claim1_trace_formula(d: Derivation) -> np.ndarray:
    return claim1_trace_defect(d.dec.N, d.kin.T, d.kin.eta1b, d.alg)


@lemma(
    "claim1_norm_bound",
    "||N||_2^2 <= trace(N^T N) <= 5 m1^2 l^2 / (4 m^2): bound - trace(N^T N) = "
    "(m1/m)^2 (|T^T eta1b|^2 + (l cos(theta2)/2)^2), a sum of squares; "
    "||N||_2^2 = lambda_max(N^T N) <= trace(N^T N) since N^T N >= 0",
    "Claim 1 (Norm of N), eq. (norm N2)",
    RING + "; explicit sum-of-squares certificate",
    applies=paper_chain,
)
def claim1_norm_bound(d: Derivation) -> np.ndarray:
    A = d.alg
    return claim1_sos_defect(d.dec.N, 1.25, claim1_certificate(d.kin.T, d.kin.eta1b, A), A)


@lemma(
    "observer_error_dynamics",
    "tau_tilde' = -gamma tau_tilde for tau_hat = z + gamma m S_l, "
    "z' = -gamma (tau_L - G_L - m x1d'' + tau_hat + m lambda_l e_x1'), "
    "m x1'' = tau_L + tau_d - m g e3, G_L = +m g e3, tau_d' = 0",
    "eqs. (error estimation), (OB dynamics), (eqn:dist_extimator)",
    GENERIC + " (3x3 lambda_l)",
)
def observer_error_dynamics(d: Derivation) -> np.ndarray:
    return observer_defect()


@lemma(
    "theorem1_locked_lyapunov",
    "V_l = 1/2 (m S_l^T S_l + tau_tilde^T tau_tilde): under tau_L = u_ct = "
    "G_L - tau_hat + m x1d'' - m lambda_l e_x1' - K_l S_l (G_L = +m g e3), "
    "V_l' = -S_l^T K_l S_l + tau_tilde^T S_l - gamma tau_tilde^T tau_tilde",
    "Theorem 1 proof, eqs. (eq:Lyapunov_trans), (vl_dot), (eq:ps_locked_ctrl)",
    GENERIC + " (3x3 K_l, lambda_l)",
)
def theorem1_locked_lyapunov(d: Derivation) -> np.ndarray:
    return locked_lyapunov_defect()


@lemma(
    "theorem1_shape_lyapunov",
    "V_s = 1/2 S_s^T M_S S_s: under tau_S of eq. (ps_shape_ctrl), V_s' = S_s^T (N^T tau_tilde - K_s S_s)",
    "Theorem 1 proof, eqs. (eq:lyapunov_shape), (eq:deri_lya_sha), (eq:ps_shape_ctrl)",
    GENERIC + " (shape dimension 3 + n): V_s' - S^T(N^T tau_tilde - K_s S) = 1/2 S^T "
    "(M_S' - 2 C_S) S; closed by the skew-symmetry of the derived M_S' - 2 C_S "
    "(as skew_MSdot_minus_2CS)",
)
def theorem1_shape_lyapunov(d: Derivation) -> np.ndarray:
    A = d.alg
    field = A if A.technique == "randomised" else None
    return np.concatenate(
        [shape_lyapunov_defect(ns=A.nq - 3, A=field), skew_from_derivation(d.dec.M_S, d.dec.C_S, A).ravel()]
    )


@lemma(
    "corollary1_thrust",
    "tau_L = <u_ct, R0 e3> R0 e3 = u_ct when R0 e3 = u_ct / |u_ct| (u_ct != 0)",
    "Corollary 1 (tauL = uct)",
    "numerators in Q(n, u) reduced modulo n^2 - |u|^2",
)
def corollary1_thrust(d: Derivation) -> np.ndarray:
    return thrust_projection_defect()


@lemma(
    "desired_attitude_inversion",
    "for u3 = <u_ct, e3> > 0: phi_p = atan((cy u1 + sy u2)/u3), "
    "phi_r = atan(cos(phi_p)(sy u1 - cy u2)/u3) give R0(phi_r, phi_p, phi_y) e3 = u/|u|; "
    "i.e. sp = a/rho, cp = u3/rho, sr = b/n, cr = rho/n (cp, cr > 0, so atan's branch)",
    "eqs. (eq:pitch desired), (eq:roll desired)",
    "derived R0 e3 at rational-function angles; numerators reduced modulo the Groebner "
    "basis {n^2 - |u|^2, rho^2 - a^2 - u3^2, sy^2 + cy^2 - 1}",
)
def desired_attitude_inversion(d: Derivation) -> np.ndarray:
    from .algebra import exact
    from .kinematics import euler_zyx

    # The attitude is the same map for every arm: checked on the exact Euler ring.
    E = exact((), 1)
    return attitude_inversion_defect(E.canon(euler_zyx(E))[:, 2])


@lemma(
    "algorithm1_offset",
    "eta_qm - eta_ee = R0 xi(Theta): R0^T (eta_qm - eta_ee) depends on the joint angles "
    "and parameters only, so Algorithm 1's eta_qm^d = eta_ee^d + R0(Phi^d) xi(Theta^d) "
    "needs no position or attitude of the current state",
    "Algorithm 1 (alg:task_execution), line 7",
    RING,
)
def algorithm1_offset(d: Derivation) -> np.ndarray:
    A = d.alg
    xi = A.canon(d.kin.R0.T @ d.dec.ee_offset)
    return np.concatenate([A.d_q_array(xi, i) for i in range(6)])


@lemma(
    "algorithm1_offset_paper",
    "eta_qm - eta_ee = R0 R1b (m1/(2m) - 1) r_ee, r_ee = [0, 0, -l] (paper geometry): "
    "xi(m0, m1, zeta) = R0 R1b (m1/(2m) - 1)",
    "Algorithm 1 (alg:task_execution), line 7",
    RING,
    applies=paper_chain,
)
def algorithm1_offset_paper(d: Derivation) -> np.ndarray:
    return ee_offset_defect(d.dec.ee_offset, d.kin.R0, d.kin.R1b, d.alg)


def run_all(model: Model | Derivation, technique: str | None = None) -> list[LemmaRecord]:
    """Every lemma on a model (a Model or a Derivation), exact or randomised."""
    from .pipeline import default_technique

    if hasattr(model, "alg"):
        points = Points.of(model)
    else:
        points = Points(model, technique or default_technique(model))
    return [lem(points) for lem in LEMMAS]


def main(
    model: str | Path | None = None, out: str | Path | None = None, technique: str | None = None, progress: bool = False
) -> int:
    """Derive the model, prove every lemma, write <out or generated/>/lemmas.json
    (a progress bar over the derivation and the lemmas on a terminal, if asked)."""
    from qrm_toolchain.formats.model_file import load
    from qrm_toolchain.formats.terminal import bar

    from .pipeline import default_technique

    t0 = time.perf_counter()
    mdl = load(model)
    # Where lemmas.json goes is settled before the work: --out, or generated/ only in a
    # checkout and for the model generated/ belongs to (resources.shipped_set_target).
    path = (
        Path(out)
        if out is not None
        else shipped_set_target("check", GENERATED, mdl.source if model else None, mdl.digest, what="lemmas.json")
    )
    technique = technique or default_technique(mdl)
    with bar(1 + len(LEMMAS), f"check {mdl.name}", "step", requested=progress) as b:
        b.set_postfix_str("deriving")
        points = Points(mdl, technique)
        points[0]
        b.update()
        records = []
        for lem in LEMMAS:
            b.set_postfix_str(lem.__name__)
            records.append(lem(points))
            b.update()
    print(
        f"derived {mdl.name} ({len(mdl.joints)} joints, {technique}) in "
        f"{time.perf_counter() - t0 - sum(r.seconds for r in records):.3f} s"
    )
    width = max(len(r.name) for r in records)
    for r in records:
        print(f"{r.name:<{width}}  {r.status}  {r.technique}  {r.seconds:.3f} s")
    failed = sum(r.status == "FAILED" for r in records)
    total = sum(r.seconds for r in records)
    skipped = sum(r.status == "SKIPPED" for r in records)
    print(
        f"{len(records) - failed - skipped}/{len(records) - skipped} lemmas proved"
        + (f" ({skipped} paper-only skipped)" if skipped else "")
        + f" in {total:.3f} s"
    )
    path.mkdir(parents=True, exist_ok=True)
    files.write_text(path / "lemmas.json", json.dumps([asdict(r) for r in records], indent=2) + "\n")
    return 1 if failed else 0
