"""The data flows one way: formats/ at the bottom, derive/ and runtime/ above it,
runtime/ never importing derive/ (nor sympy), derive/ never importing runtime/.
Checked on the import statements of every module (AST), so a lazy import inside a
function counts too."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {"formats": {"derive", "runtime", "sympy"},
             "runtime": {"derive", "sympy", "jinja2"},
             "derive": {"runtime"}}


def imported_roots(path: Path) -> set[str]:
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_follow_the_data(package):
    bad = {f.relative_to(ROOT).as_posix(): sorted(imported_roots(f) & FORBIDDEN[package])
           for f in sorted((ROOT / package).rglob("*.py"))}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"{package}/ must not import {sorted(FORBIDDEN[package])}: {bad}"


def test_the_check_sees_a_lazy_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from derive.pipeline import derive\n")
    assert "derive" in imported_roots(f)
