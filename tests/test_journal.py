"""A sweep's journal (DIR/runs.csv) against tampering, garbage, refusals and a full disk
(docs/robustness.md, "Failure classes"): every row carries row_sha256 over the spec's
identity and its own fields; a line that does not verify is set aside with one notice
line and its run rerun; a refusal leaves --out as it was; a full disk is one line."""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.sweep import campaign, executors
from qrm_toolchain.runtime.sweep.journal import Journal
from qrm_toolchain.runtime.sweep.rows import (
    CSV_KEYS,
    ROW_KEYS,
    _row_digest,
    csv_line,
    parse_row,
    spec_identity,
    verify_line,
)
from qrm_toolchain.runtime.sweep.spec import SWEEP_DIR, iter_tasks, load_spec, task_count

ROOT = Path(__file__).resolve().parent.parent
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _small_spec(tmp_path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text((SWEEP_DIR / "smoke.toml").read_text().replace("duration = 2.0", "duration = 0.1"))
    return p


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A finished 6-run sweep: (spec path, its DIR)."""
    tp = tmp_path_factory.mktemp("clean")
    spec = _small_spec(tp)
    assert main(["sweep", str(spec), "--out", str(tp / "o"), "--executor", "threads", "--no-progress"]) == 0
    return spec, tp / "o"


def _copy(clean, tmp_path) -> Path:
    out = tmp_path / "o"
    shutil.copytree(clean[1], out)
    return out


def _summary(out):
    s = json.loads((out / "summary.json").read_text())
    s.pop("wall_time_s")
    return s


def _resume(spec, out, capsys, monkeypatch):
    """--resume on out; (exit status, stderr lines, the tasks that ran)."""
    real, calls = executors.run_batch, []
    monkeypatch.setattr(executors, "run_batch", lambda spec, tasks: calls.extend(tasks) or real(spec, tasks))
    capsys.readouterr()
    rc = main(["sweep", str(spec), "--out", str(out), "--resume", "--executor", "threads", "--no-progress"])
    return rc, capsys.readouterr().err.strip().splitlines(), calls


def test_rows_carry_a_digest_of_the_spec_and_their_fields(clean):
    spec = load_spec(clean[0])
    ident = spec_identity(spec)
    lines = (clean[1] / "runs.csv").read_text().splitlines()
    assert lines[0].split(",") == list(CSV_KEYS) and lines[0].endswith(",row_sha256")
    for line in lines[1:]:
        row, why = verify_line(line, ident)
        assert row is not None and why == "", why
        assert csv_line(row, ident) == line + "\n"  # the digest is a function of the row
        assert verify_line(line, "another identity")[0] is None  # bound to the spec


def test_an_edited_row_is_rerun_with_a_notice_and_the_summary_is_unchanged(clean, tmp_path, capsys, monkeypatch):
    out = _copy(clean, tmp_path)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    rec = next(csv.reader([lines[3]]))
    rec[CSV_KEYS.index("final_ee_error")] = "0.001"
    rec[CSV_KEYS.index("success")] = "True"
    rec[CSV_KEYS.index("rms_ee_error")] = "0.001"
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(rec)
    lines[3] = buf.getvalue()
    (out / "runs.csv").write_text("".join(lines))
    rc, err, calls = _resume(clean[0], out, capsys, monkeypatch)
    assert rc == 0
    assert len(err) == 1 and "line 4" in err[0] and "row_sha256 does not match" in err[0], err
    assert calls == [(0, int(rec[1]), rec[2])]  # that run only, rerun
    assert (out / "runs.csv").read_bytes() == (clean[1] / "runs.csv").read_bytes()
    assert _summary(out) == _summary(clean[1])


def test_a_garbage_line_is_set_aside_in_one_line_naming_it(clean, tmp_path, capsys, monkeypatch):
    out = _copy(clean, tmp_path)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    dropped = next(csv.reader([lines[2]]))
    lines[2] = "abc\n"
    (out / "runs.csv").write_text("".join(lines))
    rc, err, calls = _resume(clean[0], out, capsys, monkeypatch)
    assert rc == 0
    assert len(err) == 1 and err[0].startswith("qrm: note:") and "line 3: no row_sha256" in err[0], err
    assert calls == [(0, int(dropped[1]), dropped[2])]
    assert (out / "runs.csv").read_bytes() == (clean[1] / "runs.csv").read_bytes()


def test_torn_duplicated_and_foreign_lines_are_set_aside_and_counted(clean, tmp_path, capsys, monkeypatch):
    out = _copy(clean, tmp_path)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    spec = load_spec(clean[0])
    foreign = csv_line(parse_row(dict(zip(ROW_KEYS, next(csv.reader([lines[1]]))))), "x" * 64)
    text = lines[0] + lines[1] + lines[1] + foreign + "".join(lines[2:6]) + lines[6][:40]  # last one torn
    (out / "runs.csv").write_text(text)
    rc, err, calls = _resume(clean[0], out, capsys, monkeypatch)
    assert rc == 0 and len(err) == 1, err
    assert "3 lines set aside" in err[0] and "line 3: duplicates line 2" in err[0], err
    assert "line 4: row_sha256 does not match" in err[0] and "line 9: torn" in err[0], err
    j = Journal(out, spec, resume=True)
    j.close()
    assert len(calls) == 1 and len(j.done) == 6 and not j.rejected
    assert (out / "runs.csv").read_bytes() == (clean[1] / "runs.csv").read_bytes()


@pytest.mark.parametrize(
    "line",
    [
        "",
        "abc",
        ",",
        "\0",
        '"unterminated',
        "a" * 100_000,
        "x," + "0" * 64,
        "everything,0,ndobc" + ",nan" * 15 + "," + "f" * 64,
        "everything,0,ndobc,True,False,,completed" + ",1" * 11 + ",ZZZ",
    ],
)
def test_verify_line_never_raises(line):
    row, why = verify_line(line, "identity")
    assert row is None and why and "\n" not in why


def test_a_row_that_verifies_but_does_not_parse_is_set_aside():
    body = "everything,0,ndobc,maybe,False,,completed" + ",1.0" * 11
    row, why = verify_line(f"{body},{_row_digest('i', body)}", "i")
    assert row is None and why == "fields do not parse"


def test_a_refused_executor_leaves_out_byte_identical(clean, tmp_path, capsys, monkeypatch):
    out = _copy(clean, tmp_path)
    before = {p.relative_to(out): (p.read_bytes(), p.stat().st_mtime_ns) for p in out.rglob("*") if p.is_file()}
    monkeypatch.setitem(sys.modules, "dask", None)  # import dask -> ImportError
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    for extra in ([], ["--resume"]):
        capsys.readouterr()
        assert main(["sweep", str(clean[0]), "--out", str(out), "--executor", "dask", "--no-progress", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "dask.distributed is not installed" in err[0], err
    after = {p.relative_to(out): (p.read_bytes(), p.stat().st_mtime_ns) for p in out.rglob("*") if p.is_file()}
    assert after == before
    fresh = tmp_path / "fresh"
    assert main(["sweep", str(clean[0]), "--out", str(fresh), "--executor", "dask"]) == 2
    assert not fresh.exists()  # not even created


def test_a_full_disk_mid_sweep_is_one_line_and_the_pool_is_shut_down(clean, tmp_path):
    """The journal's write fails with ENOSPC on the second batch (processes executor, 2 s
    runs: workers busy when it fails -- before, the pool was left running and its atexit
    hook printed a 17-line traceback after the one line): exit 1, one line saying what
    is kept, no traceback, no worker left; the kept rows verify on --resume."""
    spec = tmp_path / "mid.toml"
    spec.write_text((SWEEP_DIR / "smoke.toml").read_text().replace("runs = 2", "runs = 20"))
    script = tmp_path / "enospc.py"
    script.write_text(
        textwrap.dedent("""
        import errno, sys
        from qrm_toolchain.runtime.sweep.journal import Journal
        from qrm_toolchain.runtime.__main__ import main
        real, calls = Journal.append, []
        def append(self, rows):
            calls.append(1)
            if len(calls) == 2:
                raise OSError(errno.ENOSPC, "No space left on device")
            real(self, rows)
        Journal.append = append
        sys.exit(main(sys.argv[1:]))
    """)
    )
    out = tmp_path / "o"
    p = subprocess.Popen(
        [
            sys.executable,
            str(script),
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--no-progress",
            "--executor",
            "processes",
            "--workers",
            "2",
        ],
        cwd=ROOT,
        env=ENV,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    _, stderr = p.communicate(timeout=120)
    err = [ln for ln in stderr.splitlines() if ln.strip()]
    assert p.returncode == 1, stderr
    assert len(err) == 1 and "Traceback" not in stderr, stderr
    assert os.strerror(errno.ENOSPC) in err[0] and "--resume" in err[0] and "runs kept" in err[0], err
    assert subprocess.run(["pgrep", "-s", str(p.pid)], capture_output=True).returncode == 1  # no worker left
    kept = int(err[0].split("; ")[1].split(" of")[0])
    rows = (out / "runs.csv").read_text().splitlines()
    assert 0 < kept < 60 and len(rows) == 1 + kept and not (out / "summary.json").exists()
    j = Journal(out, load_spec(spec), resume=True)
    j.close()
    assert len(j.done) == kept and not j.rejected


def test_the_journal_holds_offsets_not_rows(clean, tmp_path):
    """Done: one int64 per task (-1: not finished); the rows are read back from the file
    when summarized, and a million-run spec's journal starts without holding its tasks."""
    out = _copy(clean, tmp_path)
    spec = load_spec(clean[0])
    j = Journal(out, spec, resume=True)
    try:
        assert j.done.offsets.dtype == np.int64 and j.done.offsets.size == task_count(spec)
        assert sorted(j.done) == sorted(iter_tasks(spec)) and len(j.done) == 6
        assert all(j.done.task(j.done.index(t)) == t for t in iter_tasks(spec))
        assert (0, 99, "pd") not in j.done and (5, 0, "pd") not in j.done and (0, 0, "pid") not in j.done
        assert not hasattr(j, "lines")
        assert [r["run"] for r in j.rows()] == [0, 0, 0, 1, 1, 1]
        assert j.csv_text().encode() == (clean[1] / "runs.csv").read_bytes()
    finally:
        j.close()


def test_runs_csv_is_byte_identical_between_executors(clean, tmp_path):
    """The digests are of the rows, never of who ran them: threads, processes and a Dask
    LocalCluster write the same runs.csv."""
    for executor in ("processes", "dask"):
        out = tmp_path / executor
        campaign.main_sweep(clean[0], out, executor, 2, progress=False)
        assert (out / "runs.csv").read_bytes() == (clean[1] / "runs.csv").read_bytes(), executor


def test_a_failing_build_leaves_the_previous_runs_csv(clean, tmp_path, capsys, monkeypatch):
    """The loops are built before the journal is opened: a build that fails (here: no
    compiler) is one line, exit 1, and the previous sweep's runs.csv is as it was."""
    from qrm_toolchain.runtime.model.cache import CompilerNotFound

    out = _copy(clean, tmp_path)
    before = (out / "runs.csv").read_bytes()

    def no_compiler(spec):
        raise CompilerNotFound("no C compiler found (set CC)")

    monkeypatch.setattr(campaign, "warm", no_compiler)
    capsys.readouterr()
    assert main(["sweep", str(clean[0]), "--out", str(out), "--executor", "threads", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "compiler" in err[0], err
    assert (out / "runs.csv").read_bytes() == before
