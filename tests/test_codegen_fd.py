"""The forward-dynamics kernel (structured.forward_dynamics, block_solve), the joint CSE
over leaves and its schedule, and the generated C's sin/cos (qrm__sincos)."""
from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy as sp

from qrm_toolchain.derive.codegen import verify
from qrm_toolchain.derive.codegen.structured import Leaves, block_solve
from qrm_toolchain.runtime import _cache

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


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


def _hard_angles(rng):
    k = rng.integers(-600000, 600000, 400)
    near = np.array([float(mpmath.mpf(int(j)) * mpmath.pi / 2) for j in k])
    return np.concatenate([
        rng.uniform(-4.0, 4.0, 3000), rng.uniform(-1e6, 1e6, 1000),
        10.0 ** rng.uniform(-300, 0, 300) * rng.choice([-1.0, 1.0], 300),
        near, np.nextafter(near, np.inf), np.nextafter(near, -np.inf),
        [0.0, -0.0, 5e-324, np.pi / 4, -np.pi / 4, np.pi / 2, np.pi, 999999.9999999999,
         1e6, -1e6, 1e22, -3e300, np.inf, -np.inf, np.nan]])


HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include "qrm_model.c"
int main(int argc, char **argv)
{
    long n, i, j;
    int m;
    double *x, *s, *c;
    FILE *f = fopen(argv[1], "rb"), *g;
    if (!f || fread(&n, sizeof n, 1, f) != 1) return 1;
    x = malloc(sizeof(double) * n); s = malloc(sizeof(double) * n); c = malloc(sizeof(double) * n);
    if (fread(x, sizeof(double), n, f) != (size_t)n) return 1;
    fclose(f);
    for (i = 0, j = 0; i < n; i += m, ++j) {      /* every angle count 1 .. QRM_NS */
        m = 1 + (int)(j % QRM_NS);
        if (m > n - i) m = (int)(n - i);
        qrm__sincos(m, x + i, s + i, c + i);
    }
    g = fopen(argv[2], "wb");
    fwrite(s, sizeof(double), n, g); fwrite(c, sizeof(double), n, g); fclose(g);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.parametrize("flags", [[f for f in _cache.CFLAGS if f not in ("-shared", "-fPIC")], ["-O2"]],
                         ids=["runtime", "O2"])
def test_generated_sincos_is_within_one_ulp(flags, tmp_path):
    """qrm__sincos against sin/cos to 200 bits: < 1 ulp on [-1e6, 1e6] (angles next to
    multiples of pi/2 included), libm's NaN beyond; -0 keeps its sign."""
    (tmp_path / "h.c").write_text(HARNESS)
    exe = tmp_path / "h"
    subprocess.run(["gcc", *flags, "-I", str(GEN / "c"), str(tmp_path / "h.c"), "-o", str(exe), "-lm"],
                   check=True, capture_output=True)
    x = _hard_angles(np.random.default_rng(5))
    (tmp_path / "in").write_bytes(np.int64(len(x)).tobytes() + x.tobytes())
    subprocess.run([str(exe), str(tmp_path / "in"), str(tmp_path / "out")], check=True)
    s, c = np.frombuffer((tmp_path / "out").read_bytes()).reshape(2, -1)
    mpmath.mp.prec = 200
    worst = 0.0
    for xi, si, ci in zip(x, s, c):
        if not np.isfinite(xi):
            assert np.isnan(si) and np.isnan(ci), xi
            continue
        for got, f in ((si, mpmath.sin), (ci, mpmath.cos)):
            ref = f(mpmath.mpf(float(xi)))
            ulp = np.spacing(abs(float(ref))) if float(ref) != 0.0 else 5e-324
            worst = max(worst, float(abs(mpmath.mpf(float(got)) - ref)) / ulp)
    assert worst < 1.0, worst
    assert np.signbit(s[x == 0.0]).tolist() == np.signbit(x[x == 0.0]).tolist()
