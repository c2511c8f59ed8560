"""derive.lemmas: the CLI proves every lemma, in the exact ring and at random points
of GF(p), for the paper's chain and another one, and the proof machinery can fail."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.derive import algebra as AL
from qrm_toolchain.derive import lemmas as L
from qrm_toolchain.derive import residuals as R
from qrm_toolchain.derive.lagrangian import coriolis
from qrm_toolchain.derive.pipeline import default_technique, derive
from qrm_toolchain.formats.model_file import load

ROOT = Path(__file__).resolve().parent.parent
KEYS = [
    "name",
    "statement",
    "paper_ref",
    "status",
    "technique",
    "seconds",
    "parameters",
    "points",
    "degree",
    "failure_bound_log2",
]
TEXT_KEYS = ["name", "statement", "paper_ref", "status", "technique", "parameters"]
# Statements about the paper's chain only (SKIPPED elsewhere), and the lemmas that are
# identities in generic objects (no derivation quantity, so no random points).
PAPER_ONLY = {"claim1_trace_formula", "claim1_norm_bound", "algorithm1_offset_paper"}
GENERIC = {"observer_error_dynamics", "theorem1_locked_lyapunov", "corollary1_thrust", "desired_attitude_inversion"}

# A chain other than the paper's: yaw at a mount below the CoM, then two pitch joints,
# each carrying a link, the second at an origin offset along the first link.
THREE_JOINTS = """\
name = "three_joint_test"
gravity = 9.81

[quadrotor]
mass = 4.0
inertia = [[0.2, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 0.3]]

[arm]
mount = [0.0, 0.0, -0.1]
length = 0.4
end_effector = [0.0, 0.0, -0.2]

[[arm.joints]]
name = "base_yaw"
axis = [0.0, 0.0, 1.0]

[[arm.joints]]
name = "shoulder"
axis = [0.0, 1.0, 0.0]
[arm.joints.link]
mass = 0.5
inertia = [[0.003, 0.0, 0.0], [0.0, 0.003, 0.0], [0.0, 0.0, 0.001]]
com = [0.0, 0.0, -0.1]

[[arm.joints]]
name = "elbow"
axis = [0.0, 1.0, 0.0]
origin = [0.0, 0.0, -0.2]
[arm.joints.link]
mass = 0.3
inertia = [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.001]]
com = [0.0, 0.0, -0.1]

[actuators]
thrust_coefficient = 1.0e-5
drag_coefficient = 1.0e-7
rotor_arm = 0.25
max_rotor_speed = 2000.0
max_joint_torque = 10.0
"""


@pytest.fixture(scope="module")
def three_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("three") / "three.toml"
    path.write_text(THREE_JOINTS)
    return path


@pytest.fixture(scope="module")
def three(three_path):
    m = load(three_path)
    assert m.nq == 9 and len(m.links) == 2 and m.joints[2].origin == (0.0, 0.0, -0.2)
    return m


@pytest.fixture(scope="module")
def models(three):
    return {"paper": load(), "three": three}


@pytest.fixture(scope="module")
def field(models):
    """The randomised derivation (seed 0) of each model."""
    return {k: derive(m, "randomised", seed=0) for k, m in models.items()}


@pytest.fixture(scope="module")
def check_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lemmas")
    proc = subprocess.run(
        [sys.executable, "-m", "qrm_toolchain.derive", "check", "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    return proc, out


def test_check_exits_0_and_proves_everything_symbolically(check_run):
    proc, out = check_run
    assert proc.returncode == 0, proc.stdout + proc.stderr
    records = json.loads((out / "lemmas.json").read_text())
    assert len(records) == len(L.LEMMAS) >= 16
    names = [r["name"] for r in records]
    assert len(set(names)) == len(names)
    for r in records:
        assert list(r) == KEYS, r
        assert r["status"] == "PROVED", r
        assert r["parameters"] == "symbolic", r
        assert isinstance(r["seconds"], float) and r["seconds"] >= 0
        assert all(isinstance(r[k], str) and r[k] for k in TEXT_KEYS)
        # exact: no random points, no probability
        assert (r["points"], r["degree"], r["failure_bound_log2"]) == (0, 0, None), r
    assert sum(r["seconds"] for r in records) < 15
    # one line per lemma on stdout: name  PROVED  technique  0.012 s
    lines = [ln for ln in proc.stdout.splitlines() if ln.split()[:1] and ln.split()[0] in names]
    assert len(lines) == len(records)
    assert all(" PROVED " in ln and ln.endswith(" s") for ln in lines)
    assert not list(out.glob("*.tmp")), "atomic write left a temp file"


def test_expected_lemmas_are_registered():
    names = {lem.__name__ for lem in L.LEMMAS}
    assert {
        "kinetic_energy",
        "skew_Mdot_minus_2C",
        "com_coordinates",
        "mass_decoupling",
        "gravity_decoupling",
        "coriolis_decoupling",
        "skew_MSdot_minus_2CS",
        "claim1_trace_formula",
        "claim1_norm_bound",
        "observer_error_dynamics",
        "theorem1_locked_lyapunov",
        "theorem1_shape_lyapunov",
        "corollary1_thrust",
        "desired_attitude_inversion",
        "algorithm1_offset",
        "algorithm1_offset_paper",
    } == names
    assert len(L.LEMMAS) == 16 and PAPER_ONLY | GENERIC <= names


# ---- the randomised technique ------------------------------------------------


def _field_tested(records):
    return [r for r in records if r.name not in GENERIC and r.status != "SKIPPED"]


def test_randomised_proves_what_exact_proves_on_the_paper_model(models, check_run):
    proc, out = check_run  # python -m derive check: exact, paper
    exact = json.loads((out / "lemmas.json").read_text())
    rand = L.run_all(models["paper"], "randomised")
    assert [r.name for r in rand] == [r["name"] for r in exact]
    assert {r["name"]: r["status"] for r in exact} == {r["name"]: "PROVED" for r in exact}
    assert {r.name: r.status for r in rand} == {r["name"]: r["status"] for r in exact}
    tested = _field_tested(rand)
    assert {r.name for r in tested} == {r.name for r in rand} - GENERIC
    for r in tested:
        assert r.technique.startswith(L.FIELD), r
        assert r.points >= 2 and r.degree > 0, r
        assert r.failure_bound_log2 is not None and r.failure_bound_log2 <= L.TARGET_LOG2 <= -64, r
    for r in rand:
        if r.name in GENERIC:  # no GF(p) quantity, nothing to bound
            assert (r.points, r.degree, r.failure_bound_log2) == (0, 0, None), r


def test_randomised_on_a_three_joint_chain(three, three_path, tmp_path):
    """python -m derive check --model THREE --technique randomised: every lemma that
    is not paper-only is PROVED with its bound, the paper-only ones are SKIPPED."""
    assert L.paper_chain(three) is not None and L.paper_chain(load()) is None
    assert default_technique(three) == "randomised" and default_technique(load()) == "exact"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "qrm_toolchain.derive",
            "check",
            "--model",
            str(three_path),
            "--technique",
            "randomised",
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    records = json.loads((tmp_path / "lemmas.json").read_text())
    assert [r["name"] for r in records] == [lem.__name__ for lem in L.LEMMAS]
    for r in records:
        assert list(r) == KEYS, r
        if r["name"] in PAPER_ONLY:
            assert r["status"] == "SKIPPED" and r["technique"].startswith("paper-only"), r
        else:
            assert r["status"] == "PROVED", r
        if r["name"] not in PAPER_ONLY | GENERIC:
            assert r["technique"].startswith(L.FIELD), r
            assert r["points"] >= 2 and r["degree"] > 0 and r["failure_bound_log2"] <= -64, r
    assert re.search(rf"^13/13 lemmas proved \({len(PAPER_ONLY)} paper-only skipped\)", proc.stdout, re.M), proc.stdout
    assert "(3 joints, randomised)" in proc.stdout


def test_run_all_accepts_a_derivation(d):
    assert [r.status for r in L.run_all(d)] == ["PROVED"] * len(L.LEMMAS)


def _at_field_point(p, F) -> int:
    """An exact ring polynomial evaluated mod p at the random point of F (exact arithmetic)."""
    P = AL.PRIME
    val = {f"s_{a}": F.S[k].v for k, a in enumerate(F.angles)}
    val |= {f"c_{a}": F.C[k].v for k, a in enumerate(F.angles)}
    val |= {n: F.GEN[n].v for n in F.params} | {"w": F.W.v}
    val |= {n: F.XYZ[i].v for i, n in enumerate(("x", "y", "z"))}
    val |= {f"qd{i}": F.QD[i].v for i in range(F.nq)} | {f"nu{i}": F.NU[i].v for i in range(F.nq)}
    xs = [val[str(g)] for g in p.ring.gens]
    out = 0
    for mon, cf in p.items():
        term = int(cf.numerator) * pow(int(cf.denominator), -1, P)
        for x, e in zip(xs, mon):
            if e:
                term = term * pow(x, e, P) % P
        out = (out + term) % P
    return out


@pytest.mark.parametrize("name", ["paper", "three"])
def test_exact_and_randomised_algebras_agree(name, models, field):
    """The exact derivation (ring polynomials), evaluated at the GF(p) point of the
    randomised one, gives the randomised values: M, its q-gradient (the jets), C, G, eta_qm."""
    model, F = models[name], field[name]
    E = derive(model, "exact")
    assert E.alg.angles == F.alg.angles and E.alg.params == F.alg.params
    A, FA = E.alg, F.alg
    for X, Y in (
        (E.lag.M, F.lag.M),
        (E.lag.C, F.lag.C),
        (E.lag.G, F.lag.G),
        (E.kin.eta_qm, F.kin.eta_qm),
        (E.dec.M_S, F.dec.M_S),
    ):
        assert X.shape == Y.shape
        assert [_at_field_point(p, FA) for p in X.ravel()] == [j.v for j in Y.ravel()]
    for i in range(A.nq):  # first-order jet parts = exact d/dq_i
        assert [_at_field_point(A.d_q(p, i), FA) for p in E.lag.M.ravel()] == [
            j.g.get(i, 0) for j in F.lag.M.ravel()
        ], i
    # the comparison has teeth: another random point disagrees
    other = derive(model, "randomised", seed=1).alg
    assert [_at_field_point(p, other) for p in E.lag.M.ravel()] != [j.v for j in F.lag.M.ravel()]


def test_schwartz_zippel_bookkeeping(field):
    P = AL.PRIME
    # D = 2 sum(angle degrees) + 2 (other degree); bound (D / p)^points
    deg = (1, 2, 0, 3, 0, 4)
    D, log2 = AL.schwartz_zippel(deg, 3)
    assert D == 2 * (1 + 2 + 0 + 3 + 0) + 2 * 4 == 20
    assert log2 == pytest.approx(3 * (math.log2(20) - math.log2(P)))
    assert AL.schwartz_zippel(deg, 1)[0] == 20  # D does not depend on points
    assert AL.schwartz_zippel((0, 0, 0, 0, 0, 0), 2) == (0, -math.inf)
    # the degrees the jets track: s_0^2 c_1 l w -> (2, 1, 0, 0, 0, 2)
    F = field["paper"].alg
    x = F.S[0] * F.S[0] * F.C[1] * F.GEN["l"] * F.W
    assert x.deg == (2, 1, 0, 0, 0, 2) and (x + F.C[1]).deg == (2, 1, 0, 0, 0, 2)
    assert AL.schwartz_zippel(x.deg, 1)[0] == 2 * 3 + 2 * 2
    # a lemma's record: D of its residuals, the fewest points reaching 2^TARGET_LOG2
    rec = L.mass_decoupling(field["paper"])
    deg = L._degree(L.mass_decoupling.__wrapped__(field["paper"]))
    assert rec.degree == AL.schwartz_zippel(deg, 1)[0] > 0
    assert AL.schwartz_zippel(deg, rec.points)[1] <= L.TARGET_LOG2 < AL.schwartz_zippel(deg, rec.points - 1)[1]
    assert rec.failure_bound_log2 == round(AL.schwartz_zippel(deg, rec.points)[1], 2)


# ---- the machinery can fail -------------------------------------------------


def _christoffel(M, f, A):
    n = A.nq
    dM = [A.d_q_array(M, c) for c in range(n)]
    h = A.const(0.5)
    return np.array(
        [[[A.canonical(h * f(dM, k, j, i)) for i in range(n)] for j in range(n)] for k in range(n)], dtype=object
    )


def _both(d, field):
    """The paper model's exact derivation, and the randomised ones of both models."""
    return [d, field["paper"], field["three"]]


def test_skew_fails_for_perturbed_M(d, field):
    for x in _both(d, field):
        A = x.alg
        assert L._nonzero(R.skew_from_derivation(x.lag.M, x.lag.C, A)) == 0
        M = x.lag.M.copy()
        M[3, 3] = M[3, 3] + A.S[0] * A.GEN["I0xx"]  # M changes, C does not
        assert L._nonzero(R.skew_from_derivation(M, x.lag.C, A)) > 0, A.technique
        bad = dataclasses.replace(x, lag=dataclasses.replace(x.lag, M=M))
        assert L.skew_Mdot_minus_2C(x).status == "PROVED"
        rec = L.skew_Mdot_minus_2C(bad)
        assert rec.status == "FAILED", rec
        if A.technique == "randomised":
            assert "the identity is false" in rec.technique


def test_skew_fails_for_wrong_christoffel_index_order(d, field):
    # Gamma_kji = 1/2 (dM_ij/dq_k + dM_ki/dq_j - dM_kj/dq_i): i and k exchanged
    for x in _both(d, field):
        A = x.alg
        g = _christoffel(x.lag.M, lambda dM, k, j, i: dM[k][i, j] + dM[j][k, i] - dM[i][k, j], A)
        assert L._nonzero(R.skew_from_derivation(x.lag.M, coriolis(g, A.QD, A), A)) > 0, A.technique


def test_skew_fails_without_the_velocity_factor(d):
    # the paper's printed C_kj = sum_i Gamma_kji (no q'_i): not even homogeneous in q'
    A = d.alg
    n = A.nq
    C = np.array(
        [[sum((d.lag.gamma[k, j, i] for i in range(n)), A.ZERO) for j in range(n)] for k in range(n)], dtype=object
    )
    assert L._nonzero(R.skew_from_derivation(d.lag.M, C, A)) > 0


def test_skewness_does_not_determine_C_but_the_decoupling_lemma_does(d, field):
    # C^T and a non-symmetric "Christoffel" also make M' - 2C skew (M' = C + C^T) ...
    for x in _both(d, field):
        A = x.alg
        wrong = [
            np.transpose(x.lag.gamma, (1, 0, 2)).copy(),
            _christoffel(x.lag.M, lambda dM, k, j, i: dM[i][k, j] + dM[k][i, j] - dM[j][k, i], A),
        ]
        for g in wrong:
            assert L._nonzero(R.skew_from_derivation(x.lag.M, coriolis(g, A.QD, A), A)) == 0
            # ... but they do not transform into blockdiag(0, C_S)
            assert L._nonzero(R.coriolis_decoupling_defect(x.lag.M, g, x.dec.B, x.dec.gamma_S, A)) > 0
        assert L._nonzero(R.coriolis_decoupling_defect(x.lag.M, x.lag.gamma, x.dec.B, x.dec.gamma_S, A)) == 0


def test_skew_MS_fails_for_perturbed_MS(d, field):
    for x in _both(d, field):
        A = x.alg
        MS = x.dec.M_S.copy()
        MS[0, 1] = MS[1, 0] = MS[0, 1] + A.C[3] * A.GEN["m1"]
        assert L._nonzero(R.skew_from_derivation(MS, x.dec.C_S, A)) > 0, A.technique


def test_claim1_fails_for_a_wrong_bound_or_certificate(d, field):
    for x in (d, field["paper"]):
        A = x.alg
        cert = R.claim1_certificate(x.kin.T, x.kin.eta1b, A)
        assert L._nonzero(R.claim1_sos_defect(x.dec.N, 1.25, cert, A)) == 0
        for c in (1.0, 0.75, 1.5):
            assert L._nonzero(R.claim1_sos_defect(x.dec.N, c, cert, A)) > 0
        assert L._nonzero(R.claim1_sos_defect(x.dec.N, 1.25, cert[:-1], A)) > 0
        N = x.dec.N.copy()
        N[0, 0] = N[0, 0] * 2
        assert L._nonzero(R.claim1_trace_defect(N, x.kin.T, x.kin.eta1b, A)) > 0


def test_mass_gravity_decoupling_fail_for_perturbed_inputs(d, field):
    for x in _both(d, field):
        A = x.alg
        B = x.dec.B.copy()
        B[2, 3] = B[2, 3] + A.S[3] * A.GEN["l"]  # G only has a z-row to see it
        assert L._nonzero(R.mass_decoupling_defect(x.lag.M, B, x.dec.M_S, A)) > 0
        assert L._nonzero(R.gravity_decoupling_defect(x.lag.G, B, A)) > 0
        assert L._nonzero(R.com_velocity_defect(x.kin.eta_qm, B[0:3, 3:], A)) > 0
        G = x.lag.G.copy()
        G[2] = -G[2]
        assert L._nonzero(R.gravity_decoupling_defect(G, x.dec.B, A)) > 0


def test_kinetic_energy_fails_for_a_perturbed_KE(d, field):
    for x in _both(d, field):
        A = x.alg
        assert L.kinetic_energy(x).status == "PROVED"
        KE = x.lag.KE + A.QD[0] * A.QD[3] * A.GEN["I0xx"]  # still quadratic in q'
        rec = L.kinetic_energy(dataclasses.replace(x, lag=dataclasses.replace(x.lag, KE=KE)))
        assert rec.status == "FAILED", rec


def test_control_identities_fail_when_perturbed():
    assert L._nonzero(R.observer_defect(-1, 1)) > 0  # observer with the opposite G_L
    assert L._nonzero(R.shape_lyapunov_defect(1)) > 0  # the paper's S^T M' S factor


def test_algorithm1_fails_for_a_guessed_xi(d, field):
    for x in (d, field["paper"]):
        A = x.alg
        l = A.GEN["l"]
        r_ee = np.array([A.ZERO, A.ZERO, -l], dtype=object)
        assert L._nonzero(R.ee_offset_defect(x.dec.ee_offset, x.kin.R0, x.kin.R1b, A)) == 0
        guess = x.kin.R0 @ x.kin.R1b @ r_ee * (A.GEN["m1"] * A.W)  # xi = m1/m
        assert L._nonzero(x.dec.ee_offset - guess) > 0


def test_general_algorithm1_fails_for_a_state_dependent_offset(d, field):
    """R0^T (eta_qm - eta_ee) must not depend on position or attitude: an offset with
    a position term, or one not turned by R0, fails the general lemma."""
    for x in _both(d, field):
        A = x.alg
        assert L.algorithm1_offset(x).status == "PROVED"
        off = x.dec.ee_offset.copy()
        off[0] = off[0] + A.XYZ[0] * A.GEN["l"]
        unturned = A.canon(x.kin.R0.T @ x.dec.ee_offset)  # R0^T xi instead of xi
        for bad in (off, unturned):
            rec = L.algorithm1_offset(dataclasses.replace(x, dec=dataclasses.replace(x.dec, ee_offset=bad)))
            assert rec.status == "FAILED", (A.technique, rec)


def test_attitude_inversion_fails_for_a_wrong_column(d):
    A = d.alg
    col = d.kin.R0[:, 2].copy()
    col[0] = col[0] + A.S[2] * A.S[0]
    assert L._nonzero(R.attitude_inversion_defect(col)) > 0


def test_a_raising_lemma_is_failed_not_fatal(d):
    @L.lemma("raises", "never", "none", "none")
    def raises(_):
        raise RuntimeError("boom")

    try:
        rec = raises(d)
    finally:
        L.LEMMAS.remove(raises)
    assert rec.status == "FAILED" and "boom" in rec.technique


def test_main_reports_a_failure(tmp_path, capsys):
    failing = L.lemma("always_fails", "1 = 0", "none", "none")(lambda x: [x.alg.ONE])
    try:
        assert L.main(out=tmp_path) == 1
    finally:
        L.LEMMAS.remove(failing)
    records = json.loads((tmp_path / "lemmas.json").read_text())
    assert [r["status"] for r in records if r["name"] == "always_fails"] == ["FAILED"]
    assert re.search(r"^always_fails +FAILED ", capsys.readouterr().out, re.M)


def test_the_default_technique_follows_the_structures_size():
    """Two joints of long rationals (a real arm's 17-digit geometry) are randomised by
    default; the paper's short ones exact."""
    import dataclasses

    from qrm_toolchain.derive.pipeline import EXACT_MAX_BITS, structure_bits

    paper = load()
    assert structure_bits(paper) == 5 and default_technique(paper) == "exact"
    j0, j1 = paper.joints
    # the mount and link CoM of a Unitree Z1 truncated to two joints (a converted file), a tool point
    mount = (0.0006401339302342175, -2.6017432056870985e-05, -0.09417590261024812)
    com = (-0.07891080890043627, -0.00035506756855255316, -0.036435574520996356)
    ee = (0.1047982637450271, 0.0012233869823104, -0.2730982749901827)
    noisy = dataclasses.replace(
        paper,
        mount=mount,
        end_effector=ee,
        joints=(j0, dataclasses.replace(j1, link=dataclasses.replace(j1.link, com=com))),
    )
    assert structure_bits(noisy) > EXACT_MAX_BITS and default_technique(noisy) == "randomised"
