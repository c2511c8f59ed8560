"""The forward-dynamics kernel (structured.forward_dynamics, block_solve), the joint CSE
over leaves and its schedule."""
from __future__ import annotations

import dataclasses
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derive.codegen import verify
from derive.codegen.kernels import build_kernels, lower
from derive.codegen.structured import Leaves, block_solve
from derive.pipeline import derive_file

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


@pytest.fixture(scope="module")
def d():
    return derive_file()


@pytest.fixture(scope="module")
def lowered(d):
    return [lower(k) for k in build_kernels(d.model)]


@pytest.mark.parametrize("n", range(1, 10))
def test_block_solve_is_the_inverse_for_every_size(n):
    """3 + joints coordinates, 1 to 6 joints (and the 1- to 3-block ends of the recursion):
    the leaves of block_solve, substituted exactly, give M^-1 r."""
    rng = np.random.default_rng(n)
    X = sp.Matrix(n, n, [Fraction(int(v), 7) for v in rng.integers(-9, 10, n * n)])
    M = X * X.T + sp.eye(n)                                    # symmetric positive-definite
    r = sp.Matrix([Fraction(int(v), 3) for v in rng.integers(-9, 10, n)])
    Ms = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"M{min(i, j)}{max(i, j)}"))
    rs = sp.Matrix([sp.Symbol(f"r{i}") for i in range(n)])
    lv = Leaves()
    x = block_solve(lv, "t", Ms, rs)
    vals = {Ms[i, j]: M[i, j] for i in range(n) for j in range(n)} | {rs[i]: r[i] for i in range(n)}
    for sym, e in lv.defs:
        vals[sym] = e.xreplace(vals)
    assert x.xreplace(vals) == M.LUsolve(r)
    assert sum(1 for sym, _ in lv.defs if "rdet" in sym.name) == (n + 2) // 3   # one reciprocal per block


@pytest.mark.parametrize("which", ["reciprocal", "schur"])
def test_the_verifier_catches_a_wrong_block_solve_step(d, lowered, which):
    """A wrong intermediate of the solve (not an output entry) must also be refused."""
    name = {"reciprocal": "k_fdsrdet_0", "schur": "k_fdS_01"}[which]
    bad = []
    for kl in lowered:
        if kl.kernel.name == "fd_terms":
            temps = tuple((s, e * sp.Rational(8, 7) if s.name == name else e) for s, e in kl.temps)
            assert temps != kl.temps, name
            kl = dataclasses.replace(kl, temps=temps)
        bad.append(kl)
    with pytest.raises(verify.Mismatch, match="fd_terms"):
        verify.check(d.model, bad)


def test_temporaries_follow_what_they_read(lowered):
    """The schedule of the joint CSE over leaves: each temporary after the ones it reads."""
    for kl in lowered:
        known = {b[0] for b in kl.bindings}
        for s, e in kl.temps:
            assert {x.name for x in e.free_symbols} <= known, (kl.kernel.name, s)
            known.add(s.name)


def test_forward_dynamics_divides_once_per_block():
    """The paper's 5 shape coordinates: 1/det of 2 blocks (3 + 2) and 1/cos(pitch) of
    T^-1; no square root."""
    source = (GEN / "c/qrm_model.c").read_text()
    body = source[source.index("static void qrm__fd_terms("):]
    body = body[:body.index("\n}\n")]
    assert "sqrt" not in body
    assert len(re.findall(r"\(1\.0/[A-Za-z_]", body)) == 3
