"""The code generator: structured forms proven in the ring, banners, printers, strict
templates, and the generated C compiling cleanly under both flag sets."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess
import sysconfig
from pathlib import Path

import jinja2
import pytest
import sympy as sp

from qrm_toolchain.derive.codegen import c99, casadi_backend, generate, verify
from qrm_toolchain.derive.codegen.kernels import build_kernels
from qrm_toolchain.derive.codegen.lowering import lower
from qrm_toolchain.derive.codegen.printing import c_code
from qrm_toolchain.formats.model_file import load

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


THREE = ROOT / "models" / "three_joint.toml"


def test_every_kernel_equals_the_derivation(d, lowered):
    """verify.check: every emitted expression (CSE temporaries included) against the
    Lagrangian derivation at random GF(p) points; paper and a 3-joint arm."""
    verify.check(d.model, lowered)
    m3 = load(THREE)
    verify.check(m3, [lower(k) for k in build_kernels(m3)])


@pytest.mark.parametrize(
    "kernel",
    [
        "mass_matrix",
        "coriolis_matrix",
        "bias",
        "mass_matrix_and_bias",
        "shape_coriolis_matrix",
        "fd_terms",
        "end_effector_jacobian",
        "com_reference",
        "inverse_dynamics",
        "inverse_dynamics_derivatives",
        "forward_dynamics_derivatives",
    ],
)
def test_the_verifier_catches_a_wrong_entry(d, lowered, kernel):
    """Perturb one output expression of one kernel: generation must refuse it."""
    bad = []
    for kl in lowered:
        if kl.kernel.name == kernel:
            name, idx, e = kl.assigns[-1]
            wrong = e + sp.Symbol("s_theta2") * sp.Rational(1, 7)
            kl = dataclasses.replace(kl, assigns=kl.assigns[:-1] + ((name, idx, wrong),))
        bad.append(kl)
    with pytest.raises(verify.Mismatch, match=kernel):
        verify.check(d.model, bad)


@pytest.mark.parametrize("output", ["M", "h"])
def test_the_verifier_checks_each_output_of_a_two_output_kernel(d, lowered, output):
    """mass_matrix_and_bias writes M and h: a wrong entry of either is refused."""
    bad = []
    for kl in lowered:
        if kl.kernel.name == "mass_matrix_and_bias":
            k = next(i for i, (name, _, _) in enumerate(kl.assigns) if name == output)
            name, idx, e = kl.assigns[k]
            wrong = ((name, idx, e + sp.Symbol("c_phi_r") * sp.Rational(2, 9)),)
            kl = dataclasses.replace(kl, assigns=kl.assigns[:k] + wrong + kl.assigns[k + 1 :])
        bad.append(kl)
    with pytest.raises(verify.Mismatch, match=rf"mass_matrix_and_bias: {output}\["):
        verify.check(d.model, bad)


@pytest.mark.parametrize(
    ("kernel", "output"),
    [
        ("inverse_dynamics_derivatives", "dtau_dq"),
        ("inverse_dynamics_derivatives", "dtau_dqd"),
        ("forward_dynamics_derivatives", "dqdd_dq"),
        ("forward_dynamics_derivatives", "dqdd_dqd"),
        ("forward_dynamics_derivatives", "Minv"),
        ("forward_dynamics_derivatives", "qdd"),
    ],
)
def test_the_verifier_checks_each_derivative(d, lowered, kernel, output):
    """The derivative kernels' outputs are checked one by one against the dual-number
    derivatives of the checked kernels (verify.derivative_expected): a wrong entry of any is
    refused, and so is a wrong intermediate (a perturbed temporary)."""
    for where in ("output", "temporary"):
        bad = []
        for kl in lowered:
            if kl.kernel.name == kernel:
                k = max(i for i, (name, _, _) in enumerate(kl.assigns) if name == output)
                name, idx, e = kl.assigns[k]
                if where == "output":
                    wrong = ((name, idx, e + sp.Symbol("c_phi_r") * sp.Rational(2, 9)),)
                    kl = dataclasses.replace(kl, assigns=kl.assigns[:k] + wrong + kl.assigns[k + 1 :])
                else:  # the last temporary this entry reads
                    pos = {s: i for i, (s, _) in enumerate(kl.temps)}
                    t = max(pos[x] for x in e.free_symbols if x in pos)
                    s, te = kl.temps[t]
                    temps = kl.temps[:t] + ((s, te + sp.Rational(1, 3)),) + kl.temps[t + 1 :]
                    kl = dataclasses.replace(kl, temps=temps)
            bad.append(kl)
        with pytest.raises(verify.Mismatch, match=rf"{kernel}: "):
            verify.check(d.model, bad)


def test_every_kernel_reads_only_its_arguments(d):
    """A symbol no argument binds would be an undeclared C identifier."""
    for kl in map(lower, build_kernels(d.model)):
        bound = {b[0] for b in kl.bindings} | {str(s) for s, _ in kl.temps}
        for e in [e for _, e in kl.temps] + [e for _, _, e in kl.assigns]:
            assert {s.name for s in e.free_symbols} <= bound, kl.kernel.name


def test_partial_is_sympys_diff_without_its_machinery(d):
    """derivatives.partial gives the expression sp.diff gives (the same canonical Add and Mul),
    on the structured forms it differentiates: the chain's leaves of the paper's model."""
    from qrm_toolchain.derive.codegen.chain import chain
    from qrm_toolchain.derive.codegen.derivatives import partial

    ch = chain(d.model)
    memo = {}
    checked = 0
    for _, e in ch.leaves.defs:
        for x in sorted(e.free_symbols, key=str)[:4]:
            assert partial(e, x, memo) == sp.diff(e, x), (e, x)
            checked += 1
    assert checked > 50


def test_the_structured_forms_stage_is_frozen_and_uses_the_derivations_kinematics(d):
    """forms() returns a frozen StructuredForms; the chain's joint rotations and inertias are
    the derivation's helpers (kinematics.axis_rotation, algebra's inertia) over sympy symbols,
    equal to the derivation's after leaving the ring."""
    from qrm_toolchain.derive.algebra import exact, expressions
    from qrm_toolchain.derive.codegen.chain import chain
    from qrm_toolchain.derive.codegen.structured import StructuredForms, forms
    from qrm_toolchain.derive.kinematics import axis_rotation

    f = forms(d.model)
    assert isinstance(f, StructuredForms)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.M = None
    ch = chain(d.model)
    names, n_links = tuple(d.model.joint_names), len(d.model.links)
    ring, syms = exact(names, n_links), expressions(names, n_links)
    for j, joint in enumerate(d.model.joints):
        R = axis_rotation(joint.axis, 3 + j, ring)
        assert ch.rotations[j] == sp.Matrix(3, 3, [p.as_expr() for p in R.ravel()])
    assert syms.inertia(1) == sp.Matrix(3, 3, [p.as_expr() for p in ring.inertia(1).ravel()])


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
    code = (
        "import sys, importlib.util as u; s = u.spec_from_file_location('m', sys.argv[1]); "
        "m = u.module_from_spec(s); s.loader.exec_module(m); m.functions(); "
        "assert 'sympy' not in sys.modules, 'sympy imported'"
    )
    subprocess.run([str(ROOT / ".venv/bin/python"), "-c", code, str(GEN / "casadi/qrm_casadi.py")], check=True, cwd="/")


FLAG_SETS = (["-O2"], ["-O3", "-march=native"])


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
@pytest.mark.parametrize("flags", FLAG_SETS, ids=" ".join)
def test_generated_c_compiles_warning_free(flags, tmp_path):
    base = ["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", *flags, "-c"]
    inc = sysconfig.get_paths()["include"]
    for src, extra in (("qrm_model.c", []), ("qrm_pyext.c", ["-fPIC", "-I", inc])):
        r = subprocess.run(
            [*base, *extra, "-I", str(GEN / "c"), str(GEN / "c" / src), "-o", str(tmp_path / (src + ".o"))],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr


def test_generated_c_has_required_entry_points():
    header = (GEN / "c/qrm_model.h").read_text()
    for proto in (
        "int qrm_param_count(void);",
        "void qrm_default_params(double *p);",
        "void qrm_mass_matrix(const double *q, const double *p, double *M);",
        "void qrm_bias(const double *q, const double *qd, const double *p, double *h);",
        "void qrm_forward_dynamics(const double *q, const double *qd, const double *tau, "
        "const double *p, double *qdd);",
    ):
        assert proto in header, proto
    source = (GEN / "c/qrm_model.c").read_text()
    assert "malloc" not in source and not re.search(r"^(static )?double [a-zA-Z_]+\[", source, re.M)
