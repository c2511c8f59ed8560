"""The lint gate (make lint, which CI runs before the tests): ruff check is clean with the
project's configuration (pyproject [tool.ruff]; generated/ is excluded there and checked by
the freshness test instead), vulture finds no dead code ([tool.vulture]), and the type
check's configuration ([tool.mypy]) names modules that exist, strict on formats/ and the
runtime's public API.  mypy itself runs in make lint only (it reads a tree of symlinks)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _tool(name: str) -> str:
    found = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    if found is None:
        pytest.skip(f"{name} is not installed (it is in the [dev] extra)")
    return found


def test_ruff_check_is_clean():
    r = subprocess.run(
        [_tool("ruff"), "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_vulture_finds_no_dead_code():
    r = subprocess.run([_tool("vulture")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_make_lint_runs_every_check_and_ci_runs_it_before_the_tests():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    lint = makefile[makefile.index("\nlint:") :]
    lint = lint[: lint.index("\n\n")]
    assert "## " in lint.splitlines()[1]  # make help lists it
    for check in ("ruff check", "ruff format --check", '"mypy"', '"vulture"'):
        assert check in lint
    steps = [line.strip() for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert steps.index("make lint") < steps.index("make test")


def _module_file(module: str) -> Path | None:
    """The checkout's file of qrm_toolchain.X.Y (pyproject's package-dir), or None."""
    dirs = PYPROJECT["tool"]["setuptools"]["package-dir"]
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in dirs:
            base = ROOT / dirs[".".join(parts[:n])] / Path(*parts[n:])
            for candidate in (base.with_suffix(".py"), base / "__init__.py"):
                if candidate.is_file():
                    return candidate
    return None


def test_the_type_check_is_strict_on_formats_and_the_api_and_names_existing_modules():
    overrides = PYPROJECT["tool"]["mypy"]["overrides"]
    strict = [o for o in overrides if o.get("disallow_untyped_defs")]
    assert {"qrm_toolchain.formats.*", "qrm_toolchain.runtime"} <= {m for o in strict for m in o["module"]}
    ours = [m for o in overrides for m in o["module"] if m.startswith("qrm_toolchain.") and "*" not in m]
    missing = [m for m in ours if _module_file(m) is None]
    assert not missing, f"[tool.mypy] names modules that do not exist: {missing}"
