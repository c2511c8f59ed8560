"""No source file points outside the repository: code and comments name only what a clone
has (test_readme.py checks the documents the same way).  The sources are the files git
tracks or would track (untracked, not ignored): Python, Jinja templates, TOML, Makefiles,
the CI scripts and the C example; generated/ is rendered from these and checked by the
freshness test.  Lines that spell the pattern itself (the tests that check it) are exempt."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUTSIDE = r"\.\./shared\S*|/work/\S*|READING-THE-PAPER\S*|paper\.tex"
SUFFIXES = (".py", ".jinja", ".toml")
SKIP_DIRS = {".git", ".venv", "build", "generated", "__pycache__", "out"}


def _listed() -> list[str]:
    try:
        r = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
        return r.stdout.splitlines()
    except (OSError, subprocess.SubprocessError):  # not a git checkout: every file but the skipped
        return [
            p.relative_to(ROOT).as_posix()
            for p in ROOT.rglob("*")
            if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts)
        ]


def _is_source(rel: str) -> bool:
    parts = rel.split("/")
    if parts[0] == "generated" or SKIP_DIRS & set(parts) or any(p.endswith(".egg-info") for p in parts):
        return False
    name = parts[-1]
    return (
        name.endswith(SUFFIXES)
        or name == "Makefile"
        or parts[0] == ".ci"
        or (parts[0] == "examples" and name.endswith((".c", ".h")))
    )


def sources() -> list[Path]:
    return [ROOT / rel for rel in sorted(set(_listed())) if _is_source(rel) and (ROOT / rel).is_file()]


def test_the_sources_are_found():
    rels = {p.relative_to(ROOT).as_posix() for p in sources()}
    assert {"pyproject.toml", "Makefile", ".ci/run", "formats/files.py", "tests/test_readme.py"} <= rels
    assert any(r.startswith("templates/") and r.endswith(".jinja") for r in rels)
    assert any(r.startswith("examples/") and r.endswith(".c") for r in rels)
    assert not any(r.startswith("generated/") for r in rels)


def test_no_source_points_outside_the_repository():
    bad = []
    for path in sources():
        for no, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if OUTSIDE in line:  # the pattern itself, where a test builds it
                continue
            bad += [f"{path.relative_to(ROOT)}:{no}: {m.group(0)}" for m in re.finditer(OUTSIDE, line)]
    assert not bad, "sources refer outside the repository:\n" + "\n".join(bad)
