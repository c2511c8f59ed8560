"""The code generator: structured forms proven in the ring, banners, printers, strict
templates, and the generated C compiling cleanly under both flag sets."""
from __future__ import annotations

import re
import shutil
import subprocess
import sysconfig
from pathlib import Path

import jinja2
import numpy as np
import pytest
import sympy as sp

from derive import algebra as A
from derive.codegen import c99, casadi_backend, generate
from derive.codegen.kernels import build_kernels, collected, lower
from derive.codegen.printing import c_code
from derive.codegen.structured import forms
from derive.pipeline import derive_file

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


@pytest.fixture(scope="module")
def d():
    return derive_file()


@pytest.fixture(scope="module")
def f(d):
    return forms(d, collected)


def _ring_equal(expr_matrix, ring_array):
    """Exact equality on the model (canonical normal form of the difference is 0)."""
    ring_array = np.asarray(ring_array, dtype=object).reshape(expr_matrix.shape)
    bad = [(i, j) for i in range(expr_matrix.rows) for j in range(expr_matrix.cols)
           if A.canonical(A.R.from_expr(sp.expand(expr_matrix[i, j])) - ring_array[i, j]) != A.ZERO]
    return bad


def test_structured_mass_matrix_is_the_hessian(d, f):
    assert _ring_equal(f["M"], d.lag.M) == []


def test_structured_shape_terms_equal_the_derivation(d, f):
    zd = np.array(A.QD[3:8], dtype=object)
    assert _ring_equal(f["M_S"], d.dec.M_S) == []
    assert _ring_equal(f["N"], d.dec.N) == []
    assert _ring_equal(f["Ndot_zd"], d.dec.Ndot_zd) == []
    assert _ring_equal(f["cs_zd"], A.canon(d.dec.C_S @ zd)) == []


def test_structured_bias_equals_C_qd_plus_G(d, f):
    qd = np.array(A.QD, dtype=object)
    assert _ring_equal(f["h"], A.canon(d.lag.C @ qd + d.lag.G)) == []


def test_every_kernel_reads_only_its_arguments(d):
    """A symbol no argument binds would be an undeclared C identifier."""
    for kl in map(lower, build_kernels(d)):
        bound = {b[0] for b in kl.bindings} | {str(s) for s, _ in kl.temps}
        for e in [e for _, e in kl.temps] + [e for _, _, e in kl.assigns]:
            assert {s.name for s in e.free_symbols} <= bound, kl.kernel.name


def test_c_printer_writes_exact_rationals_and_no_pow():
    x, y = sp.symbols("x y")
    code = c_code(sp.Rational(1, 3) * x**2 + y**3 / 7)
    assert "pow" not in code and "1.0/3.0" in code and "x*x" in code


def test_templates_fail_on_undefined_variables():
    env = generate.environment()
    with pytest.raises(jinja2.UndefinedError):
        env.from_string("{{ not_defined }}").render()


@pytest.mark.parametrize("name", sorted(set(c99.TEMPLATES.values()) | set(casadi_backend.TEMPLATES.values())))
def test_banner_names_template_and_model_digest(name, d):
    text = (GEN / name).read_text()
    head = "\n".join(text.splitlines()[:6])
    template = {v: k for k, v in {**c99.TEMPLATES, **casadi_backend.TEMPLATES}.items()}[name]
    assert "GENERATED FILE -- DO NOT EDIT" in head
    assert f"templates/{template}" in head
    assert d.model.digest in head and "models/paper.toml" in head
    assert not re.search(r"\d{4}-\d\d-\d\d|\d\d:\d\d:\d\d", text), "timestamps make files irreproducible"


def test_casadi_module_imports_without_sympy():
    code = ("import sys, importlib.util as u; s = u.spec_from_file_location('m', sys.argv[1]); "
            "m = u.module_from_spec(s); s.loader.exec_module(m); m.functions(); "
            "assert 'sympy' not in sys.modules, 'sympy imported'")
    subprocess.run([str(ROOT / ".venv/bin/python"), "-c", code, str(GEN / "casadi/qrm_casadi.py")],
                   check=True, cwd="/")


FLAG_SETS = (["-O2"], ["-O3", "-march=native"])


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.parametrize("flags", FLAG_SETS, ids=" ".join)
def test_generated_c_compiles_warning_free(flags, tmp_path):
    base = ["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", *flags, "-c"]
    inc = sysconfig.get_paths()["include"]
    for src, extra in (("qrm_model.c", []), ("qrm_pyext.c", ["-fPIC", "-I", inc])):
        r = subprocess.run([*base, *extra, "-I", str(GEN / "c"), str(GEN / "c" / src),
                            "-o", str(tmp_path / (src + ".o"))], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


def test_generated_c_has_required_entry_points():
    header = (GEN / "c/qrm_model.h").read_text()
    for proto in ("int qrm_param_count(void);",
                  "void qrm_default_params(double *p);",
                  "void qrm_mass_matrix(const double *q, const double *p, double *M);",
                  "void qrm_bias(const double *q, const double *qd, const double *p, double *h);",
                  "void qrm_forward_dynamics(const double *q, const double *qd, const double *tau, "
                  "const double *p, double *qdd);"):
        assert proto in header, proto
    source = (GEN / "c/qrm_model.c").read_text()
    assert "malloc" not in source and not re.search(r"^(static )?double [a-zA-Z_]+\[", source, re.M)
