"""generated/ is what `make derive` renders today: byte-identical, whatever PYTHONHASHSEED."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from qrm_toolchain.derive.codegen import generate

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"
SEEDS = ("0", "4242")


def _render(out: Path, seed: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONHASHSEED=seed, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "qrm_toolchain.derive", "generate", "--out", str(out)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """Two renders in parallel subprocesses with different hash seeds."""
    outs = {s: tmp_path_factory.mktemp(f"seed{s}") for s in SEEDS}
    procs = {s: _render(o, s) for s, o in outs.items()}
    for _s, p in procs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    return {s: generate.existing_files(o) for s, o in outs.items()}, outs


def test_generated_is_fresh(fresh):
    files, _ = fresh
    delta = generate.diff(files[SEEDS[0]], generate.existing_files(GEN))
    assert not delta, (
        "generated/ is stale or has extra files; run `make derive` "
        "(or `qrm derive generate`) and commit:\n" + delta[:20000]
    )


def test_render_is_independent_of_hash_seed(fresh):
    files, _ = fresh
    assert files[SEEDS[0]] == files[SEEDS[1]], generate.diff(files[SEEDS[0]], files[SEEDS[1]])[:5000]


def test_lemmas_json_is_not_compared(fresh, tmp_path):
    """generated/lemmas.json (derive check, with timings) lives outside the owned sub-directories."""
    _, outs = fresh
    out = tmp_path / "gen"
    shutil.copytree(outs[SEEDS[0]], out)
    (out / "lemmas.json").write_text('{"timings": 1}')
    assert generate.diff(generate.existing_files(outs[SEEDS[0]]), generate.existing_files(out)) == ""


def test_extra_files_are_reported(fresh, tmp_path):
    _, outs = fresh
    out = tmp_path / "gen"
    shutil.copytree(outs[SEEDS[0]], out)
    (out / "c" / "stray.c").write_text("int x;\n")
    assert "extra file (not generated): c/stray.c" in generate.diff(
        generate.existing_files(outs[SEEDS[0]]), generate.existing_files(out)
    )


def test_if_stale_rewrites_only_changed_files(fresh, tmp_path, capsys):
    _, outs = fresh
    out = tmp_path / "gen"
    shutil.copytree(outs[SEEDS[0]], out)
    header, source = out / "c" / "qrm_model.h", out / "c" / "qrm_model.c"
    source.write_text(source.read_text() + "/* hand edit */\n")
    (out / "c" / "stray.c").write_text("int x;\n")
    before = header.stat().st_mtime_ns
    assert generate.main(out=out, if_stale=True) == 0
    assert header.stat().st_mtime_ns == before, "an unchanged file was rewritten"
    # stray.c is not in the manifest: the user's file, kept (formats.files.write_tree)
    assert "hand edit" not in source.read_text() and (out / "c" / "stray.c").read_text() == "int x;\n"
    (out / "c" / "stray.c").unlink()
    assert generate.existing_files(out) == generate.existing_files(outs[SEEDS[0]])
    assert generate.main(out=out, if_stale=True) == 0
    assert "fresh" in capsys.readouterr().out
