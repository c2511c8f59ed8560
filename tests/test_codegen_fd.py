"""The forward-dynamics kernel (structured.forward_dynamics, block_solve), the joint CSE
over leaves and its schedule, and the generated C's sin/cos (qrm__sincos)."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
import tomllib
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest
import sympy as sp

from qrm_toolchain.derive.codegen import structured, verify
from qrm_toolchain.derive.codegen.chain import Leaves, chain
from qrm_toolchain.derive.codegen.structured import block_solve
from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.model import cache as _cache

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


@pytest.mark.parametrize("n", range(1, 10))
def test_block_solve_is_the_inverse_for_every_size(n):
    """3 + joints coordinates, 1 to 6 joints (and the 1- to 3-block ends of the recursion):
    the leaves of block_solve, substituted exactly, give M^-1 r."""
    rng = np.random.default_rng(n)
    X = sp.Matrix(n, n, [Fraction(int(v), 7) for v in rng.integers(-9, 10, n * n)])
    M = X * X.T + sp.eye(n)  # symmetric positive-definite
    r = sp.Matrix([Fraction(int(v), 3) for v in rng.integers(-9, 10, n)])
    Ms = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"M{min(i, j)}{max(i, j)}"))
    rs = sp.Matrix([sp.Symbol(f"r{i}") for i in range(n)])
    lv = Leaves()
    x = block_solve(lv, "t", Ms, rs)
    vals = {Ms[i, j]: M[i, j] for i in range(n) for j in range(n)} | {rs[i]: r[i] for i in range(n)}
    for sym, e in lv.defs:
        vals[sym] = e.xreplace(vals)
    assert x.xreplace(vals) == M.LUsolve(r)
    assert sum(1 for sym, _ in lv.defs if "rdet" in sym.name) == (n + 2) // 3  # one reciprocal per block


@pytest.mark.parametrize("name", ["k_fclam_0", "k_fcr1_1", "k_fcn00_2"])
def test_the_verifier_catches_a_wrong_intermediate(d, lowered, name):
    """A wrong intermediate of the paper's forward dynamics (the constraint torque lambda, an
    inverse-inertia product; not an output entry) must also be refused."""
    bad = []
    for kl in lowered:
        if kl.kernel.name == "fd_terms":
            temps = tuple((s, e * sp.Rational(8, 7) if s.name == name else e) for s, e in kl.temps)
            assert temps != kl.temps, name
            kl = dataclasses.replace(kl, temps=temps)
        bad.append(kl)
    with pytest.raises(verify.Mismatch, match="fd_terms"):
        verify.check(d.model, bad)


def _model_at_com(axes, inertia, com):
    """The paper's model file with other joint axes (each joint at the quadrotor CoM), link
    inertia and link CoM."""
    data = tomllib.loads((ROOT / "models/paper.toml").read_text())
    template = data["arm"]["joints"][-1]
    joints = [{"name": f"j{i}", "axis": list(a)} for i, a in enumerate(axes)]
    joints[-1]["link"] = dict(template["link"], inertia=inertia, com=com)
    data["arm"]["joints"] = joints
    return model_file.parse(data)


def _circle_point(rng):
    """(sin, cos) of an angle, exact: the rational parametrisation of the circle."""
    t = Fraction(int(rng.integers(-40, 41)), int(rng.integers(1, 17)))
    return 2 * t / (1 + t * t), (1 - t * t) / (1 + t * t)


AT_COM = {
    "paper": None,
    "one axis, tilted": (
        [(0.6, 0.0, 0.8)],
        [[0.03, 0.004, -0.002], [0.004, 0.025, 0.001], [-0.002, 0.001, 0.02]],
        [0.02, -0.01, -0.2],
    ),
    "two axes, not orthogonal": (
        [(0.0, 0.0, 1.0), (0.0, 0.6, 0.8)],
        [[0.03, 0.004, -0.002], [0.004, 0.025, 0.001], [-0.002, 0.001, 0.02]],
        [0.01, 0.0, -0.2],
    ),
}


@pytest.mark.parametrize("case", AT_COM)
def test_joint_torque_dynamics_equals_the_block_solve(case):
    """Two algorithms for q'' of joints at the quadrotor CoM -- the constraint torque
    (joint_torque_dynamics) and the (3 + n) x (3 + n) block solve (forward_dynamics) --
    agree exactly at random rational states (angles on the circle, so s^2 + c^2 = 1
    holds exactly), with full link inertias and tilted axes."""
    model = model_file.load(ROOT / "models/paper.toml") if AT_COM[case] is None else _model_at_com(*AT_COM[case])
    ch = chain(model)
    assert structured.meets_at_com(ch)
    nq = 6 + len(ch.z)
    tau = [sp.Symbol(f"tau{i}") for i in range(nq)]
    ref = structured.forward_dynamics(ch, tau)
    got = structured.joint_torque_dynamics(ch, tau)
    rng = np.random.default_rng(len(case))
    params = model.parameters
    for _ in range(3):
        vals = {}
        for a in ch.angles:
            s, c = _circle_point(rng)
            vals[sp.Symbol(f"s_{a}")], vals[sp.Symbol(f"c_{a}")] = sp.Rational(s), sp.Rational(c)
        for i in range(nq):
            vals[sp.Symbol(f"qd{i}")] = sp.Rational(int(rng.integers(-9, 10)), 4)
            vals[tau[i]] = sp.Rational(int(rng.integers(-9, 10)), 3)
        for name, v in params.items():
            vals[sp.Symbol(name)] = sp.Rational(Fraction(v).limit_denominator(10**6))
        vals[sp.Symbol("w")] = 1 / (vals[sp.Symbol("m0")] + vals[sp.Symbol("m1")])
        for sym, e in ch.leaves.defs:
            vals[sym] = e.xreplace(vals)
        assert [sp.nsimplify(x.xreplace(vals)) for x in got] == [sp.nsimplify(x.xreplace(vals)) for x in ref]


def test_joint_torque_dynamics_needs_joints_at_the_com():
    """An offset mount keeps the block solve; an axis whose double is unit only to rounding
    (1/sqrt 2) is made exactly unit (formats.exact.unit_axis), so the fast path applies and
    its Rodrigues rotation is orthogonal exactly."""
    offset = model_file.load(ROOT / "models/one_joint.toml")
    assert not structured.meets_at_com(chain(offset))
    r = 1 / np.sqrt(2)
    tilted = _model_at_com([(r, 0.0, r)], [[0.03, 0, 0], [0, 0.02, 0], [0, 0, 0.01]], [0.0, 0.0, -0.2])
    ch = chain(tilted)
    assert structured.meets_at_com(ch)
    R = ch.rotations[-1].subs({sp.Symbol("s_j0"): sp.Rational(3, 5), sp.Symbol("c_j0"): sp.Rational(4, 5)})
    assert R.T * R == sp.eye(3)


def test_temporaries_follow_what_they_read(lowered):
    """The schedule of the joint CSE over leaves: each temporary after the ones it reads."""
    for kl in lowered:
        known = {b[0] for b in kl.bindings}
        for s, e in kl.temps:
            assert {x.name for x in e.free_symbols} <= known, (kl.kernel.name, s)
            known.add(s.name)


def test_forward_dynamics_divides_once_per_body():
    """The paper's forward dynamics (joint_torque_dynamics): the reciprocals of det I0,
    det A (the link's inertia about the joint with the reduced mass), cos(pitch) of T^-1
    and m0 + m1, and one quotient for the constraint torque; no square root."""
    source = (GEN / "c/qrm_model.c").read_text()
    body = source[source.index("static void qrm__fd_terms(") :]
    body = body[: body.index("\n}\n")]
    assert "sqrt" not in body
    assert len(re.findall(r"/ ?[A-Za-z_(]", body)) == 5


def _hard_angles(rng):
    k = rng.integers(-600000, 600000, 400)
    near = np.array([float(mpmath.mpf(int(j)) * mpmath.pi / 2) for j in k])
    return np.concatenate(
        [
            rng.uniform(-4.0, 4.0, 3000),
            rng.uniform(-1e6, 1e6, 1000),
            10.0 ** rng.uniform(-300, 0, 300) * rng.choice([-1.0, 1.0], 300),
            near,
            np.nextafter(near, np.inf),
            np.nextafter(near, -np.inf),
            [
                0.0,
                -0.0,
                5e-324,
                np.pi / 4,
                -np.pi / 4,
                np.pi / 2,
                np.pi,
                999999.9999999999,
                1e6,
                -1e6,
                1e22,
                -3e300,
                np.inf,
                -np.inf,
                np.nan,
            ],
        ]
    )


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
@pytest.mark.parametrize(
    "flags", [[f for f in _cache.model_cflags("gcc") if f not in ("-shared", "-fPIC")], ["-O2"]], ids=["runtime", "O2"]
)
def test_generated_sincos_is_within_one_ulp(flags, tmp_path):
    """qrm__sincos against sin/cos to 200 bits: < 1 ulp on [-1e6, 1e6] (angles next to
    multiples of pi/2 included), libm's NaN beyond; -0 keeps its sign."""
    (tmp_path / "h.c").write_text(HARNESS)
    exe = tmp_path / "h"
    subprocess.run(
        ["gcc", *flags, "-I", str(GEN / "c"), str(tmp_path / "h.c"), "-o", str(exe), "-lm"],
        check=True,
        capture_output=True,
    )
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
