"""The data flows one way: formats/ at the bottom, derive/ and runtime/ above it,
runtime/ never importing derive/ (nor sympy), derive/ never importing runtime/.
Checked on the import statements of every module (AST), so a lazy import inside a
function counts too.  An import of ``qrm_toolchain.X`` (or ``from qrm_toolchain import X``,
or a relative import climbing out of the package) counts as an import of X."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "qrm_toolchain"
FORBIDDEN = {"formats": {"derive", "runtime", "sympy", "jinja2", "cli"},
             "runtime": {"derive", "sympy", "jinja2", "yourdfpy", "cli"},
             "derive": {"runtime", "cli"}}


def _component(dotted: str, names=()) -> set[str]:
    parts = dotted.split(".") if dotted else []
    if parts[:1] == [PACKAGE]:
        return {parts[1]} if len(parts) > 1 else set(names)
    return {parts[0]} if parts else set(names)


def imported_roots(path: Path, depth: int = 1) -> set[str]:
    """The subpackages (or distributions) a module imports; depth: how deep the module is
    in its subpackage (1 for runtime/x.py), to resolve relative imports."""
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                roots |= _component(a.name)
        elif isinstance(node, ast.ImportFrom):
            names = [a.name for a in node.names]
            if node.level == 0:
                roots |= _component(node.module or "", names)
            elif node.level > depth:                                    # climbs to qrm_toolchain
                roots |= _component(PACKAGE + ("." + node.module if node.module else ""), names)
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_follow_the_data(package):
    bad = {f.relative_to(ROOT).as_posix(): sorted(imported_roots(f, len(f.relative_to(ROOT / package).parts))
                                                 & FORBIDDEN[package])
           for f in sorted((ROOT / package).rglob("*.py"))}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"{package}/ must not import {sorted(FORBIDDEN[package])}: {bad}"


@pytest.mark.parametrize("statement", ["from qrm_toolchain.derive.pipeline import derive",
                                       "from qrm_toolchain import derive",
                                       "import qrm_toolchain.derive.pipeline as p",
                                       "from ..derive import pipeline"])
def test_the_check_sees_a_lazy_import(tmp_path, statement):
    f = tmp_path / "m.py"
    f.write_text(f"def f():\n    {statement}\n")
    assert "derive" in imported_roots(f, depth=1)


def test_a_relative_import_inside_the_subpackage_is_not_a_crossing(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from . import derive\nfrom .derive import x\n")      # runtime/derive.py, say
    assert imported_roots(f, depth=1) == set()
