"""The data flows one way: formats/ at the bottom, derive/ and runtime/ above it,
runtime/ never importing derive/ (nor sympy), derive/ never importing runtime/, and none
of the three importing the command package on top (qrm_toolchain itself: its cli, its
__main__, the composition root's wiring in __init__).  Checked on every module (AST), so
a lazy import inside a function counts too.  An import of ``qrm_toolchain.X`` (or ``from
qrm_toolchain import X``, or a relative import climbing out of the package) counts as an
import of X; so does a module named to a subprocess or to importlib as a string
(``[sys.executable, "-m", "qrm_toolchain.derive", ...]``, ``"python -m qrm_toolchain.derive"``,
``importlib.import_module("qrm_toolchain.derive.pipeline")``), and in a shell script or
Makefile inside a package, ``python -m qrm_toolchain.X``.  (.ci/, examples/ and the
top-level Makefile call ``python -m qrm_toolchain ...``: they are above everything.)"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "qrm_toolchain"
SUBPACKAGES = {"formats", "derive", "runtime", "templates"}
TOP = {PACKAGE, "cli", "__main__"}  # the command package's own modules
FORBIDDEN = {
    "formats": {"derive", "runtime", "sympy", "jinja2", *TOP},
    "runtime": {"derive", "sympy", "jinja2", "yourdfpy", *TOP},
    "derive": {"runtime", *TOP},
}
# a submodule named as a string (the bare package name is also formats.resources' anchor
# for importlib.resources, which imports nothing new: the package is every module's parent)
MODULE_STRING = re.compile(rf"{PACKAGE}(\.\w+)+")
MINUS_M = re.compile(rf"-m\s+({PACKAGE}(?:\.\w+)*)")  # ... -m qrm_toolchain.X in a command
SHELL_FILES = ("*.sh", "Makefile", "*.mk")


def _component(dotted: str, names=()) -> set[str]:
    """What an import of module dotted (names: what a from-import takes from it) reaches:
    a subpackage, the command package's top (PACKAGE, cli, __main__), or a distribution."""
    parts = dotted.split(".") if dotted else []
    if parts[:1] != [PACKAGE]:
        return {parts[0]} if parts else set(names)
    if len(parts) > 1:
        return {parts[1]}
    if not names:  # import qrm_toolchain
        return {PACKAGE}
    return {n if n in SUBPACKAGES or n in TOP else PACKAGE for n in names}


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


def _named_in_strings(tree: ast.AST) -> set[str]:
    """Modules a string names to a subprocess or importlib: a string that is a module name
    of the package, or a command line with ``-m`` one (docstrings are prose, not calls)."""
    roots, prose = set(), _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in prose:
            if MODULE_STRING.fullmatch(node.value):
                roots |= _component(node.value)
            for m in MINUS_M.finditer(node.value):
                roots |= _component(m.group(1))
        elif isinstance(node, (ast.List, ast.Tuple)):  # an argv: ..., "-m", "qrm_toolchain"
            words = [e.value if isinstance(e, ast.Constant) else None for e in node.elts]
            roots |= {
                r
                for flag, module in zip(words, words[1:])
                if flag == "-m" and isinstance(module, str) and (module == PACKAGE or MODULE_STRING.fullmatch(module))
                for r in _component(module)
            }
    return roots


def imported_roots(path: Path, depth: int = 1) -> set[str]:
    """The subpackages (or distributions) a module imports; depth: how deep the module is
    in its subpackage (1 for runtime/x.py), to resolve relative imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    roots = _named_in_strings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                roots |= _component(a.name)
        elif isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names]
            if node.level == 0:
                roots |= _component(node.module or "", names)
            elif node.level > depth:  # climbs to qrm_toolchain
                roots |= _component(PACKAGE + ("." + node.module if node.module else ""), names)
    return roots


def shell_roots(path: Path) -> set[str]:
    """The subpackages a shell script or Makefile runs with ``python -m``."""
    roots = set()
    for m in MINUS_M.finditer(path.read_text(encoding="utf-8", errors="replace")):
        roots |= _component(m.group(1))
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_follow_the_data(package):
    bad = {
        f.relative_to(ROOT).as_posix(): sorted(
            imported_roots(f, len(f.relative_to(ROOT / package).parts)) & FORBIDDEN[package]
        )
        for f in sorted((ROOT / package).rglob("*.py"))
    }
    for pattern in SHELL_FILES:
        for f in sorted((ROOT / package).rglob(pattern)):
            bad[f.relative_to(ROOT).as_posix()] = sorted(shell_roots(f) & FORBIDDEN[package])
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"{package}/ must not import {sorted(FORBIDDEN[package])}: {bad}"


@pytest.mark.parametrize(
    "statement",
    [
        "from qrm_toolchain.derive.pipeline import derive",
        "from qrm_toolchain import derive",
        "import qrm_toolchain.derive.pipeline as p",
        "from ..derive import pipeline",
    ],
)
def test_the_check_sees_a_lazy_import(tmp_path, statement):
    f = tmp_path / "m.py"
    f.write_text(f"def f():\n    {statement}\n")
    assert "derive" in imported_roots(f, depth=1)


@pytest.mark.parametrize(
    "statement",
    [
        'subprocess.run([sys.executable, "-m", "qrm_toolchain.derive", "generate"])',
        'subprocess.run("python3 -m qrm_toolchain.derive generate", shell=True)',
        'os.system(f"{sys.executable} -m qrm_toolchain.derive.commands check")',
        'importlib.import_module("qrm_toolchain.derive.pipeline")',
    ],
)
def test_the_check_sees_a_module_named_to_a_subprocess(tmp_path, statement):
    f = tmp_path / "m.py"
    f.write_text(f'def f():\n    """Runs python -m qrm_toolchain.runtime: prose, not a call."""\n    {statement}\n')
    assert imported_roots(f, depth=1) == {"derive"}


def test_the_check_sees_a_subpackage_in_a_shell_script(tmp_path):
    f = tmp_path / "run.sh"
    f.write_text('#!/bin/sh\nexec python3 -m qrm_toolchain.derive generate "$@"\n')
    assert shell_roots(f) == {"derive"}


@pytest.mark.parametrize(
    "statement, root",
    [
        ("import qrm_toolchain", PACKAGE),
        ("from qrm_toolchain import __version__", PACKAGE),
        ("from qrm_toolchain import cli", "cli"),
        ("from qrm_toolchain.cli import main", "cli"),
        ("from ... import _derived_set", PACKAGE),
        ('subprocess.run(["python", "-m", "qrm_toolchain"])', PACKAGE),
    ],
)
def test_the_check_sees_the_command_package(tmp_path, statement, root):
    f = tmp_path / "m.py"
    f.write_text(f"def f():\n    {statement}\n")
    assert root in imported_roots(f, depth=2)


def test_a_relative_import_inside_the_subpackage_is_not_a_crossing(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from . import derive\nfrom .derive import x\n")  # runtime/derive.py, say
    assert imported_roots(f, depth=1) == set()


def test_the_runtime_derives_only_through_the_deriver_it_is_given(monkeypatch, tmp_path):
    """runtime.model.sets resolves a model file that is not the checked-in set's through the
    deriver the composition root installed (derive.on_demand.derived_set); without one, the
    error names the extra to install."""
    from qrm_toolchain.derive.on_demand import derived_set
    from qrm_toolchain.runtime.model import sets

    assert sets._deriver is not None and sets._deriver.__module__ == PACKAGE
    seen = []
    monkeypatch.setattr(sets, "_deriver", lambda path: seen.append(path) or sets.GENERATED)
    other = tmp_path / "other.toml"
    other.write_text("# not the paper's file\n")
    assert sets.generated_set(other) == sets.GENERATED and seen == [other]
    assert sets.generated_set(ROOT / "models" / "paper.toml") == sets.GENERATED and seen == [other]
    sets.set_deriver(None)
    with pytest.raises(ValueError, match=r"other\.toml'.*needs the derivation .*qrm-toolchain\[derive\]"):
        sets.generated_set(other)
    assert callable(derived_set)
