"""The README as a user reads it: its Python runs as written, every `qrm` line in it is a
command the parser accepts, and no document points outside the repository."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from qrm_toolchain.cli import parser

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = sorted((ROOT / "docs").glob("*.md"))


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def _qrm_lines(text: str) -> list[str]:
    lines = []
    for block in _blocks(text, "(?:sh|bash|console)?"):
        for line in block.splitlines():
            cmd = line.split("#", 1)[0].strip()
            if cmd.startswith("qrm "):
                lines.append(cmd)
    return lines


def test_the_python_snippet_runs_as_written(tmp_path):
    (snippet,) = _blocks(README, "python")
    r = subprocess.run([sys.executable, "-c", snippet], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "completed" in r.stdout and "-9.81" in r.stdout


@pytest.mark.parametrize(
    "doc, line", [(d.name, ln) for d in (ROOT / "README.md", *DOCS) for ln in _qrm_lines(d.read_text(encoding="utf-8"))]
)
def test_every_qrm_line_is_a_valid_command(doc, line):
    """Every `qrm ...` line in a shell block of the README or a doc parses (options exist)."""
    try:
        args = parser().parse_args(shlex.split(line)[1:])
    except SystemExit as e:
        pytest.fail(f"{doc}: `{line}` is refused by the parser (status {e.code})")
    assert args.cmd


def test_the_readme_shows_the_commands():
    assert len(_qrm_lines(README)) >= 10


@pytest.mark.parametrize("doc", [ROOT / "README.md", *DOCS], ids=lambda p: p.name)
def test_no_document_points_outside_the_repository(doc):
    text = doc.read_text(encoding="utf-8")
    bad = [m.group(0) for m in re.finditer(r"\.\./shared\S*|/work/\S*|READING-THE-PAPER\S*|paper\.tex", text)]
    assert not bad, f"{doc.name} refers outside the repository: {bad}"
