"""Faults beyond bad input (issue 10, docs/robustness.md "Failure classes"): concurrent
writers, Ctrl-C, a full disk, a corrupt run file, diverged runs, degenerate batches.
Each test fails without the mechanism it names."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain import runtime
from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.run import simulate
from qrm_toolchain.runtime.sweep import campaign, executors, journal
from qrm_toolchain.runtime.sweep.rows import CSV_KEYS, ROW_KEYS
from qrm_toolchain.runtime.sweep.spec import SWEEP_DIR, load_spec

ROOT = Path(__file__).resolve().parent.parent
PS = missions.load("point-stabilization")
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _leftovers(d: Path) -> list[str]:
    """Temporaries or staging directories a writer left behind."""
    return sorted(
        p.name
        for p in d.rglob("*")
        if p.name.startswith((".stage-", "."))
        and p.name != _fs.LOCK_NAME
        and (p.name.endswith(".tmp") or p.name.startswith(".stage-"))
    )


def _strict_json(path: Path):
    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")

    return json.loads(path.read_text(), parse_constant=refuse)


# --------------------------------------------------------------------------- crash-safe output
def test_concurrent_saves_into_one_out_never_mix(tmp_path):
    """Two runs of one mission saved into one DIR, from 6 threads at once: every file is
    whole, the npz and json are of the same run, the manifest verifies, no temp is left
    (a fixed temp name made them overwrite and rename each other's files)."""
    short, long_ = simulate(PS, duration=0.02), simulate(PS, duration=0.04)
    errors = []

    def save(r):
        try:
            for _ in range(4):
                r.save(tmp_path)
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    threads = [threading.Thread(target=save, args=(r,)) for r in (short, long_) * 3]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert _fs.verify_manifest(tmp_path / "point-stabilization.manifest.json") == ""
    with np.load(tmp_path / "point-stabilization.npz") as f:
        steps = f["t"].size
    assert _strict_json(tmp_path / "point-stabilization.json")["steps"] == steps
    assert _leftovers(tmp_path) == []


def test_interrupted_save_leaves_the_previous_run_whole(tmp_path, monkeypatch):
    """Ctrl-C (or any error) while a run is written: nothing of it reaches DIR, the run
    saved before is untouched and still verifies, the staging directory is gone."""
    first = simulate(PS, duration=0.02)
    first.save(tmp_path, figures=True)
    before = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    second = simulate(PS, duration=0.04)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr("qrm_toolchain.formats.outputs.write_json", interrupted)
    with pytest.raises(KeyboardInterrupt):
        second.save(tmp_path, figures=True)
    after = {p.relative_to(tmp_path): p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before
    assert _leftovers(tmp_path) == [] and not list(tmp_path.glob(".stage-*"))
    assert _fs.verify_manifest(tmp_path / "point-stabilization.manifest.json") == ""


def test_a_run_saved_without_figures_removes_the_stale_ones(tmp_path):
    simulate(PS, duration=0.02).save(tmp_path, figures=True)
    assert list((tmp_path / "figures").glob("point-stabilization-*.png"))
    simulate(PS, duration=0.04).save(tmp_path, figures=False)
    assert not list((tmp_path / "figures").glob("point-stabilization-*.png"))
    assert _fs.verify_manifest(tmp_path / "point-stabilization.manifest.json") == ""


def _cli(args, preexec_fn=None, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "qrm_toolchain.runtime", *args],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        preexec_fn=preexec_fn,
        timeout=timeout,
    )


def test_full_disk_exits_1_with_one_line_and_leaves_nothing(tmp_path):
    """A write that fails (RLIMIT_FSIZE: EFBIG, as ENOSPC would) exits 1 with one line;
    no temp file keeps the disk full, no half-written npz is left."""
    simulate(PS, duration=0.02)  # the loop is compiled, in the cache

    def small_files():  # room for the loop's generated source (~0.2 MB), not for the run (~2 MB)
        resource.setrlimit(resource.RLIMIT_FSIZE, (600_000, 600_000))

    r = _cli(["simulate", "point-stabilization", "--out", str(tmp_path / "o"), "--duration", "6"], small_files)
    assert r.returncode == 1, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot write" in r.stderr and "File too large" in r.stderr
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) in ([], [_fs.LOCK_NAME])


def test_sigint_during_a_run_exits_130_with_one_line(tmp_path):
    simulate(PS, duration=0.02)  # compiled
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "qrm_toolchain.runtime",
            "simulate",
            "point-stabilization",
            "--out",
            str(tmp_path / "o"),
            "--duration",
            "400",
        ],
        cwd=ROOT,
        env=ENV,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    time.sleep(3.0)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err and "Traceback" not in err, err
    assert not list((tmp_path / "o").glob("*.npz")) and _leftovers(tmp_path / "o") == []


def test_a_diverged_run_writes_strict_json_with_null_and_its_status(tmp_path, capsys):
    """NaN metrics are written as null (strict parsers refuse NaN); the status names the
    time and the component; the CLI exits 1 with one line."""
    import dataclasses

    g = PS.controller.gains
    bad = dataclasses.replace(
        PS,
        controller=dataclasses.replace(
            PS.controller, gains=dataclasses.replace(g, K_s_bar=(*g.K_s_bar[:3], 100 * g.K_s_bar[3], g.K_s_bar[4]))
        ),
        method="rk4",
        dt=8e-4,
    )
    r = simulate(bad, duration=0.2)
    assert r.metrics["status"].startswith("diverged")
    assert any(isinstance(v, float) and not np.isfinite(v) for v in r.metrics.values())  # there is a NaN
    r.save(tmp_path)
    m = _strict_json(tmp_path / "point-stabilization.json")
    assert m["status"] == r.metrics["status"] and None in m.values()


# --------------------------------------------------------------------------- sweeps: Ctrl-C, resume
def test_ctrl_c_stops_a_million_run_sweep_within_2_s_and_keeps_the_finished_runs(tmp_path):
    spec = tmp_path / "million.toml"
    spec.write_text(
        (SWEEP_DIR / "smoke.toml")
        .read_text()
        .replace("runs = 2", "runs = 1000000")
        .replace("duration = 2.0", "duration = 0.2")
    )
    out = tmp_path / "o"
    p = subprocess.Popen(
        [sys.executable, "-m", "qrm_toolchain.runtime", "sweep", str(spec), "--out", str(out)],
        cwd=ROOT,
        env=ENV,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not (
        (out / "runs.csv").exists() and (out / "runs.csv").read_text().count("\n") > 20
    ):
        time.sleep(0.1)
    t0 = time.perf_counter()
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C does: the whole process group
    _, err = p.communicate(timeout=30)
    stop = time.perf_counter() - t0
    assert p.returncode == 130, err
    assert stop <= 2.0, stop
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "--resume" in lines[0] and "of 3000000 runs" in lines[0], err
    rows = (out / "runs.csv").read_text().splitlines()
    assert rows[0] == ",".join(CSV_KEYS) and len(rows) > 20
    kept = int(lines[0].split("interrupted (SIGINT): ")[1].split(" of")[0])
    assert kept == len(rows) - 1
    assert all(len(r.split(",")) == len(CSV_KEYS) for r in rows[1:])
    time.sleep(0.5)
    assert subprocess.run(["pgrep", "-s", str(p.pid)], capture_output=True).returncode == 1  # no worker left


def _small_spec(tmp_path) -> Path:
    d = tomllib.loads((SWEEP_DIR / "smoke.toml").read_text())
    p = tmp_path / "small.toml"
    p.write_text((SWEEP_DIR / "smoke.toml").read_text().replace("duration = 2.0", "duration = 0.1"))
    assert d["runs"] == 2
    return p


def test_resume_finishes_an_interrupted_sweep_with_identical_rows(tmp_path, monkeypatch):
    spec = _small_spec(tmp_path)
    campaign.main_sweep(spec, tmp_path / "full", "threads", 1, progress=False)
    real = executors.run_batch

    def interrupted(spec_, tasks):
        if any(run == 1 for _, run, _ in tasks):
            raise KeyboardInterrupt
        return real(spec_, tasks)

    monkeypatch.setattr(executors, "run_batch", interrupted)
    with pytest.raises(campaign.SweepInterrupted, match=r"3 of 6 runs finished"):
        campaign.main_sweep(spec, tmp_path / "part", "threads", 1, progress=False)
    assert len((tmp_path / "part" / "runs.csv").read_text().splitlines()) == 4
    monkeypatch.setattr(executors, "run_batch", real)
    calls = []
    monkeypatch.setattr(executors, "run_batch", lambda s, tasks: calls.extend(t[1] for t in tasks) or real(s, tasks))
    campaign.main_sweep(spec, tmp_path / "part", "threads", 1, progress=False, resume=True)
    assert set(calls) == {1}  # only the unfinished runs ran
    a, b = ((tmp_path / d / "runs.csv").read_bytes() for d in ("full", "part"))
    assert a == b
    sa, sb = (_strict_json(tmp_path / d / "summary.json") for d in ("full", "part"))
    assert {k: v for k, v in sa.items() if k != "wall_time_s"} == {k: v for k, v in sb.items() if k != "wall_time_s"}
    assert _fs.verify_manifest(tmp_path / "part" / "sweep.manifest.json") == ""


def test_resume_refuses_the_rows_of_another_spec(tmp_path, capsys):
    spec = _small_spec(tmp_path)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--executor", "threads"]) == 0
    other = tmp_path / "other.toml"
    other.write_text(spec.read_text().replace("seed = 7", "seed = 8"))
    capsys.readouterr()
    assert main(["sweep", str(other), "--out", str(tmp_path / "o"), "--resume", "--executor", "threads"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--resume" in err and "another spec, seed" in err, err


# --------------------------------------------------------------------------- figures on a bad run file
@pytest.fixture(scope="module")
def good_npz(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    simulate(PS, duration=0.05).save(d)
    return d / "point-stabilization.npz"


def _garbage(src, d):
    (d / "x.npz").write_bytes(b"not a zip file at all")


def _truncated(src, d):
    (d / "x.npz").write_bytes(src.read_bytes()[: src.stat().st_size // 2])


def _empty(src, d):
    (d / "x.npz").write_bytes(b"")


def _resaved(src, d, drop=(), **changes):
    with np.load(src) as f:
        a = {k: f[k] for k in f.files if k not in drop}
    a.update(changes)
    np.savez(d / "x.npz", **a)


BAD_RUN_FILES = [
    ("garbage", _garbage, "not a readable run file"),
    ("truncated", _truncated, "not a readable run file"),
    ("empty", _empty, "not a readable run file"),
    ("missing-array", lambda s, d: _resaved(s, d, drop=("q",)), "array 'q' is missing"),
    ("wrong-shape", lambda s, d: _resaved(s, d, tau_hat=np.zeros((3, 2))), "array 'tau_hat' has shape"),
    ("string-array", lambda s, d: _resaved(s, d, t=np.array(["a", "b"])), "array 't' has dtype"),
    (
        "one-step",
        lambda s, d: _resaved(s, d, **{k: v[:1] for k, v in np.load(s).items() if v.ndim and v.shape[0] > 3}),
        "at least 2",
    ),
    ("mission-escapes", lambda s, d: _resaved(s, d, mission=np.array("../../escape")), "mission = '../../escape'"),
    ("bad-layout", lambda s, d: _resaved(s, d, layout=np.array("{not json")), "array 'layout'"),
    ("pickled-object", lambda s, d: _resaved(s, d, extra=np.array([{}], dtype=object)), "not a readable run file"),
]


@pytest.mark.parametrize("make, needle", [c[1:] for c in BAD_RUN_FILES], ids=[c[0] for c in BAD_RUN_FILES])
def test_figures_on_a_bad_run_file_is_one_line(make, needle, good_npz, tmp_path, capsys):
    make(good_npz, tmp_path)
    assert main(["figures", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "figures").exists() and not Path("/escape-path3d.png").exists()


def test_figures_refuses_a_run_whose_npz_is_not_its_manifests(good_npz, tmp_path, capsys):
    """A run file replaced after it was written (another run's, or half of an
    interrupted copy) does not match its manifest: refused, not plotted."""
    for p in good_npz.parent.iterdir():
        if p.is_file():
            shutil.copy(p, tmp_path / p.name)
    other = simulate(PS, duration=0.03)
    other.save(tmp_path / "other")
    shutil.copy(tmp_path / "other" / "point-stabilization.npz", tmp_path / "point-stabilization.npz")
    assert main(["figures", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a complete run" in err and ("sha256" in err or "bytes" in err), err


# --------------------------------------------------------------------------- the model's batches
@pytest.mark.parametrize("backend", ("c", "casadi"))
def test_zero_row_batches_return_empty_arrays(backend):
    m = runtime.load_model(backend=backend)
    assert m.mass_matrix(np.zeros((0, 8))).shape == (0, 8, 8)
    assert m.bias(np.zeros((0, 8)), np.zeros((0, 8))).shape == (0, 8)
    assert m.forward_dynamics(np.zeros((0, 8)), np.zeros(8), np.zeros((0, 8))).shape == (0, 8)


def test_c_backend_copies_a_non_contiguous_row_like_casadi():
    c, ca_ = runtime.load_model(backend="c"), runtime.load_model(backend="casadi")
    big = np.random.default_rng(3).normal(size=(8, 3))
    q = big[:, 1]  # a strided view
    assert not q.flags.c_contiguous
    assert np.allclose(c.mass_matrix(q), ca_.mass_matrix(q), rtol=1e-12, atol=1e-12)
    assert np.allclose(c.mass_matrix(q), c.mass_matrix(q.copy()), rtol=0, atol=0)


def test_a_sigint_while_a_batch_is_written_is_held_until_it_is_counted(tmp_path, monkeypatch):
    """The journal writes and counts a batch as one unit: a SIGINT arriving during its
    fsync is delivered after the rows are counted, so "N runs kept" is the rows on disk
    (it once reported 0 of 25 written rows)."""
    spec = load_spec(_small_spec(tmp_path))
    j = journal.Journal(tmp_path, spec, resume=False)
    real_fsync = os.fsync

    def fsync_with_sigint(fd):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C lands mid-write
        real_fsync(fd)

    monkeypatch.setattr(journal.os, "fsync", fsync_with_sigint)
    rows = [dict(zip(ROW_KEYS, ["everything", 0, "ndobc", *([0] * (len(ROW_KEYS) - 3))]))]
    rows[0].update(run=0, controller="ndobc", scenario="everything")
    with pytest.raises(KeyboardInterrupt):
        j.append(rows)
    j.close()
    assert len(j.done) == 1 and len((tmp_path / "runs.csv").read_text().splitlines()) == 2
