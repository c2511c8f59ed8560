"""derive.lemmas: the CLI proves every lemma, and the proof machinery can fail."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive import algebra as A
from derive import lemmas as L
from derive.lagrangian import coriolis
from derive.pipeline import derive_file

ROOT = Path(__file__).resolve().parent.parent
KEYS = ["name", "statement", "paper_ref", "status", "technique", "seconds", "parameters"]


@pytest.fixture(scope="module")
def d():
    return derive_file()


@pytest.fixture(scope="module")
def check_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lemmas")
    proc = subprocess.run([sys.executable, "-m", "derive", "check", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    return proc, out


def test_check_exits_0_and_proves_everything_symbolically(check_run):
    proc, out = check_run
    assert proc.returncode == 0, proc.stdout + proc.stderr
    records = json.loads((out / "lemmas.json").read_text())
    assert len(records) == len(L.LEMMAS) >= 14
    names = [r["name"] for r in records]
    assert len(set(names)) == len(names)
    for r in records:
        assert list(r) == KEYS, r
        assert r["status"] == "PROVED", r
        assert r["parameters"] == "symbolic", r
        assert isinstance(r["seconds"], float) and r["seconds"] >= 0
        assert all(isinstance(r[k], str) and r[k] for k in KEYS if k != "seconds")
    assert sum(r["seconds"] for r in records) < 15
    # one line per lemma on stdout: name  PROVED  technique  0.012 s
    lines = [ln for ln in proc.stdout.splitlines() if ln.split()[:1] and ln.split()[0] in names]
    assert len(lines) == len(records)
    assert all(" PROVED " in ln and ln.endswith(" s") for ln in lines)
    assert not list(out.glob("*.tmp")), "atomic write left a temp file"


def test_expected_lemmas_are_registered():
    names = {lem.__name__ for lem in L.LEMMAS}
    assert {"skew_Mdot_minus_2C", "mass_decoupling", "gravity_decoupling", "coriolis_decoupling",
            "skew_MSdot_minus_2CS", "claim1_trace_formula", "claim1_norm_bound",
            "observer_error_dynamics", "theorem1_locked_lyapunov", "theorem1_shape_lyapunov",
            "corollary1_thrust", "desired_attitude_inversion", "algorithm1_offset"} <= names


# ---- the machinery can fail -------------------------------------------------

def _christoffel(M, f):
    dM = [A.d_q_array(M, c) for c in range(A.NQ)]
    h = A.const(0.5)
    n = A.NQ
    return np.array([[[A.canonical(h * f(dM, k, j, i)) for i in range(n)] for j in range(n)]
                     for k in range(n)], dtype=object)


def test_skew_fails_for_perturbed_M(d):
    assert L._nonzero(L.skew_from_derivation(d.lag.M, d.lag.C)) == 0
    M = d.lag.M.copy()
    M[3, 3] = M[3, 3] + A.S[0] * A.GEN["I0xx"]          # M changes, C does not
    assert L._nonzero(L.skew_from_derivation(M, d.lag.C)) > 0


def test_skew_fails_for_wrong_christoffel_index_order(d):
    # Gamma_kji = 1/2 (dM_ij/dq_k + dM_ki/dq_j - dM_kj/dq_i): i and k exchanged
    g = _christoffel(d.lag.M, lambda dM, k, j, i: dM[k][i, j] + dM[j][k, i] - dM[i][k, j])
    assert L._nonzero(L.skew_from_derivation(d.lag.M, coriolis(g, A.QD))) > 0


def test_skew_fails_without_the_velocity_factor(d):
    # the paper's printed C_kj = sum_i Gamma_kji (no q'_i): not even homogeneous in q'
    n = A.NQ
    C = np.array([[sum((d.lag.gamma[k, j, i] for i in range(n)), A.ZERO) for j in range(n)]
                  for k in range(n)], dtype=object)
    assert L._nonzero(L.skew_from_derivation(d.lag.M, C)) > 0


def test_skewness_does_not_determine_C_but_the_decoupling_lemma_does(d):
    # C^T and a non-symmetric "Christoffel" also make M' - 2C skew (M' = C + C^T) ...
    wrong = [np.transpose(d.lag.gamma, (1, 0, 2)).copy(),
             _christoffel(d.lag.M, lambda dM, k, j, i: dM[i][k, j] + dM[k][i, j] - dM[j][k, i])]
    for g in wrong:
        assert L._nonzero(L.skew_from_derivation(d.lag.M, coriolis(g, A.QD))) == 0
        # ... but they do not transform into blockdiag(0, C_S)
        assert L._nonzero(L.coriolis_decoupling_defect(d.lag.M, g, d.dec.B, d.dec.gamma_S)) > 0
    assert L._nonzero(L.coriolis_decoupling_defect(d.lag.M, d.lag.gamma, d.dec.B, d.dec.gamma_S)) == 0


def test_skew_MS_fails_for_perturbed_MS(d):
    MS = d.dec.M_S.copy()
    MS[0, 1] = MS[1, 0] = MS[0, 1] + A.C[3] * A.GEN["m1"]
    assert L._nonzero(L.skew_from_derivation(MS, d.dec.C_S)) > 0


def test_claim1_fails_for_a_wrong_bound_or_certificate(d):
    cert = L.claim1_certificate(d.kin.T, d.kin.eta1b)
    assert L._nonzero(L.claim1_sos_defect(d.dec.N, 1.25, cert)) == 0
    for c in (1.0, 0.75, 1.5):
        assert L._nonzero(L.claim1_sos_defect(d.dec.N, c, cert)) > 0
    assert L._nonzero(L.claim1_sos_defect(d.dec.N, 1.25, cert[:-1])) > 0
    N = d.dec.N.copy()
    N[0, 0] = N[0, 0] * 2
    assert L._nonzero(L.claim1_trace_defect(N, d.kin.T, d.kin.eta1b)) > 0


def test_mass_gravity_decoupling_fail_for_perturbed_inputs(d):
    B = d.dec.B.copy()
    B[2, 3] = B[2, 3] + A.S[3] * A.GEN["l"]          # G only has a z-row to see it
    assert L._nonzero(L.mass_decoupling_defect(d.lag.M, B, d.dec.M_S)) > 0
    assert L._nonzero(L.gravity_decoupling_defect(d.lag.G, B)) > 0
    assert L._nonzero(L.com_velocity_defect(d.kin.eta_qm, B[0:3, 3:8])) > 0
    G = d.lag.G.copy()
    G[2] = -G[2]
    assert L._nonzero(L.gravity_decoupling_defect(G, d.dec.B)) > 0


def test_control_identities_fail_when_perturbed():
    assert L._nonzero(L.observer_defect(-1, 1)) > 0        # observer with the opposite G_L
    assert L._nonzero(L.shape_lyapunov_defect(1)) > 0      # the paper's S^T M' S factor


def test_algorithm1_fails_for_a_guessed_xi(d):
    l = A.GEN["l"]
    r_ee = np.array([A.ZERO, A.ZERO, -l], dtype=object)
    assert L._nonzero(L.ee_offset_defect(d.dec.ee_offset, d.kin.R0, d.kin.R1b)) == 0
    guess = d.kin.R0 @ d.kin.R1b @ r_ee * (A.GEN["m1"] * A.W)       # xi = m1/m
    assert L._nonzero(d.dec.ee_offset - guess) > 0


def test_attitude_inversion_fails_for_a_wrong_column(d):
    col = d.kin.R0[:, 2].copy()
    col[0] = col[0] + A.S[2] * A.S[0]
    assert L._nonzero(L.attitude_inversion_defect(col)) > 0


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
    failing = L.lemma("always_fails", "1 = 0", "none", "none")(lambda _: [A.ONE])
    try:
        assert L.main(out=tmp_path) == 1
    finally:
        L.LEMMAS.remove(failing)
    records = json.loads((tmp_path / "lemmas.json").read_text())
    assert [r["status"] for r in records if r["name"] == "always_fails"] == ["FAILED"]
    assert re.search(r"^always_fails +FAILED ", capsys.readouterr().out, re.M)
