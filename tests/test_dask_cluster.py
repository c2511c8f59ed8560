"""A sweep on a running Dask cluster (``qrm sweep --executor dask --scheduler ADDRESS``,
runtime/sweep/cluster.py): a real scheduler and two worker processes, each with its own
HOME, cache and working directory (none the checkout's), so that nothing of the client's
files or cache is where a worker looks.  The cluster writes the runs.csv the local
processes executor writes, byte for byte, for a shipped mission and for a mission and
model file that exist only on the client; Ctrl-C and --resume keep the local contracts
(tests/test_faults.py); a scheduler that cannot be reached and a worker whose set differs
from the client's are one line each."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from qrm_toolchain.formats.resources import data_path  # noqa: E402
from qrm_toolchain.runtime.__main__ import main  # noqa: E402
from qrm_toolchain.runtime.sweep import cluster  # noqa: E402
from qrm_toolchain.runtime.sweep.rows import CSV_KEYS  # noqa: E402
from qrm_toolchain.runtime.sweep.spec import SWEEP_DIR, load_spec  # noqa: E402

QRM = [sys.executable, "-m", "qrm_toolchain.runtime"]
WAIT_S = 60


def _spec(directory: Path, runs: int, mission: str = "point-stabilization") -> Path:
    """smoke.toml with one controller (one closed loop for each worker to build), short runs."""
    text = (SWEEP_DIR / "smoke.toml").read_text()
    text = text.replace("runs = 2", f"runs = {runs}").replace("duration = 2.0", "duration = 0.2")
    text = text.replace('controllers = ["ndobc", "no-observer", "pd"]', 'controllers = ["ndobc"]')
    text = text.replace('mission = "point-stabilization"', f"mission = {json.dumps(mission)}")
    path = directory / f"spec-{runs}.toml"
    path.write_text(text)
    return path


def _env(home: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("QRM_CACHE_DIR", cluster.SCHEDULER_ENV)}
    if home is not None:
        env |= {"HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache")}
    return env


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.time() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.time()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A real scheduler (port 0, --scheduler-file) and two workers of one thread each, every
    process in its own session, its own HOME and cache, its own working directory."""
    from dask.distributed import Client

    root = tmp_path_factory.mktemp("cluster")
    file = root / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0"]
                + ["--no-dashboard", "--scheduler-file", str(file)],
                cwd=root,
                env=_env(root / "scheduler-home"),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )
        deadline = time.time() + WAIT_S
        while not (file.exists() and file.read_text().strip().endswith("}")) and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        homes = []
        for name in ("worker-a", "worker-b"):
            home, cwd = root / name / "home", root / name / "cwd"
            cwd.mkdir(parents=True)
            home.mkdir()
            homes.append(home)
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1"]
                    + ["--nthreads", "1", "--no-dashboard"],
                    cwd=cwd,
                    env=_env(home),
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
        with Client(address, timeout=WAIT_S) as client:
            client.wait_for_workers(2, timeout=WAIT_S)
        yield address, homes
    finally:
        _stop(procs)


def _qrm(args, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*QRM, *args], cwd=cwd, env=env or _env(), text=True, capture_output=True, timeout=WAIT_S * 2)


def test_a_running_cluster_writes_the_local_runs_csv(scheduler, tmp_path):
    """8 runs of a shipped mission, then of a mission and model file known to the client only
    (given through $DASK_SCHEDULER_ADDRESS): the cluster's runs.csv is the local one's."""
    address, homes = scheduler
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    own = tmp_path / "own"  # a mission and its model: files of the client's, not shipped
    own.mkdir()
    (own / "arm.toml").write_bytes(data_path("models/paper.toml").read_bytes())
    (own / "m.toml").write_text('model = "arm.toml"\n' + data_path("missions/point-stabilization.toml").read_text())
    for spec, how in ((_spec(tmp_path, 8), ["--scheduler", address]), (_spec(own, 8, str(own / "m.toml")), [])):
        local, remote = tmp_path / f"local-{spec.parent.name}", tmp_path / f"remote-{spec.parent.name}"
        assert main(["sweep", str(spec), "--out", str(local), "--executor", "processes", "--workers", "2"]) == 0
        env = _env() if how else _env() | {cluster.SCHEDULER_ENV: address}
        r = _qrm(
            ["sweep", str(spec), "--out", str(remote), "--executor", "dask", "--no-progress", *how], client_dir, env
        )
        assert r.returncode == 0, r.stderr
        assert f"scheduler {address}" in r.stdout and not r.stderr.strip(), (r.stdout, r.stderr)
        assert (remote / "runs.csv").read_bytes() == (local / "runs.csv").read_bytes()
    # the workers wrote both sweeps' inputs into their own caches (each into the one of a
    # worker that ran a task of it)
    entries = {e.parent.name for h in homes for e in (h / ".cache/qrm-toolchain/sweep-inputs").glob("*/manifest.json")}
    assert len(entries) == 2, entries


def test_ctrl_c_keeps_the_finished_runs_and_resume_finishes_on_the_cluster(scheduler, tmp_path):
    """SIGINT to the client: exit 130 within 2 s, one line counting the runs kept (the rows
    on disk); the cluster's workers keep running; --resume on the cluster then writes the
    local executor's runs.csv."""
    from dask.distributed import Client

    address, _ = scheduler
    spec = _spec(tmp_path, 100)
    out = tmp_path / "o"
    p = subprocess.Popen(
        [*QRM, "sweep", str(spec), "--out", str(out), "--executor", "dask", "--scheduler", address, "--no-progress"],
        cwd=tmp_path,
        env=_env(),
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    csv = out / "runs.csv"
    deadline = time.time() + WAIT_S
    while time.time() < deadline and not (csv.exists() and csv.read_text().count("\n") > 10):
        time.sleep(0.05)
    t0 = time.perf_counter()
    os.kill(p.pid, signal.SIGINT)  # Ctrl-C to the client (the workers are not in its session)
    _, err = p.communicate(timeout=30)
    stop = time.perf_counter() - t0
    assert p.returncode == 130, err
    assert stop <= 2.0, stop
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "interrupted (SIGINT)" in lines[0] and "of 100 runs" in lines[0], err
    rows = csv.read_text().splitlines()
    kept = int(lines[0].split("interrupted (SIGINT): ")[1].split(" of")[0])
    assert rows[0] == ",".join(CSV_KEYS) and kept == len(rows) - 1 and 10 <= kept < 100
    with Client(address, timeout=WAIT_S) as client:
        assert len(client.scheduler_info()["workers"]) == 2  # the user's cluster: left running
    r = _qrm(
        ["sweep", str(spec), "--out", str(out), "--executor", "dask", "--scheduler", address, "--resume"], tmp_path
    )
    assert r.returncode == 0 and "100 runs" in r.stdout, r.stderr
    local = tmp_path / "local"
    assert main(["sweep", str(spec), "--out", str(local), "--executor", "processes", "--workers", "2"]) == 0
    assert csv.read_bytes() == (local / "runs.csv").read_bytes()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_and_leaves_runs_csv(tmp_path, capsys, monkeypatch):
    """Nothing listens at the address: exit 1 within the timeout, one line naming the
    address and the timeout; a previous sweep's runs.csv in DIR is as it was."""
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "o"
    out.mkdir()
    (out / "runs.csv").write_text("before\n")
    address = f"tcp://127.0.0.1:{_free_port()}"
    rc = main(["sweep", str(_spec(tmp_path, 2)), "--out", str(out), "--executor", "dask", "--scheduler", address])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1, err
    assert f"--scheduler = '{address}': cannot reach the Dask scheduler within 1 s" in err[0], err
    assert (out / "runs.csv").read_text() == "before\n"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--executor", "dask", "--scheduler", "tcp://a b"], "--scheduler = 'tcp://a b': must be a Dask scheduler"),
        (["--executor", "dask", "--scheduler", "xyz://h:1"], "unknown address scheme 'xyz'"),
        (["--executor", "threads", "--scheduler", "tcp://h:1"], "needs --executor dask"),
    ],
)
def test_a_bad_scheduler_address_is_bad_input_before_out_is_made(tmp_path, capsys, args, needle):
    out = tmp_path / "o"
    assert main(["sweep", str(_spec(tmp_path, 2)), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_a_worker_whose_set_differs_names_itself_and_why(tmp_path, monkeypatch):
    """The worker's side in this process (its cache in tmp_path, the loops not built): inputs
    whose generated set does not hash to what the worker resolves are refused in one line
    naming the worker."""
    from qrm_toolchain.runtime.sweep import executors

    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(executors, "warm", lambda spec: None)
    spec = load_spec(_spec(tmp_path, 2))
    inputs = cluster.gather_inputs(spec)
    local = cluster.prepare(inputs, spec)  # the client's own inputs: prepared, the mission a copy
    assert Path(local.mission).read_bytes() == data_path("missions/point-stabilization.toml").read_bytes()
    assert str(tmp_path / "cache") in local.mission
    tampered = cluster.Inputs(**{**inputs.__dict__, "key": "0" * 64, "set_sha256": "f" * 64})
    with pytest.raises(
        cluster.ClusterError, match=r"dask worker .* pid \d+: cannot prepare sweep 'smoke': its generated"
    ):
        cluster.prepare(tampered, spec)


def test_a_model_line_that_cannot_be_repointed_is_refused():
    raw = b'"model" = "arm.toml"\nname = "x"\n'
    with pytest.raises(ValueError, match="cannot be re-pointed"):
        cluster._with_model(raw, "../model/arm.toml")
    assert (
        cluster._with_model(b'model = "a.toml"  # c\n[t]\nmodel = 1\n', "b.toml")
        == b'model = "b.toml"\n[t]\nmodel = 1\n'
    )


def test_the_cancel_race_traceback_is_dropped_and_other_errors_are_not(caplog):
    """dask's client logs (through tornado) an InvalidStateError when an interrupted sweep's
    cancelled future is cancelled again: dropped, so Ctrl-C stays one line; any other error
    logged there still shows."""
    import concurrent.futures as cf
    import logging

    from qrm_toolchain.runtime.sweep import cluster

    cluster._drop_cancel_races()
    log = logging.getLogger("tornado.application")
    for exc in (cf.InvalidStateError("CANCELLED: <Future state=cancelled>"), RuntimeError("a real failure")):
        try:
            raise exc
        except Exception:
            log.error("Exception in callback", exc_info=True)
    shown = [r.exc_info[1] for r in caplog.records if r.name == "tornado.application"]
    assert [type(e) for e in shown] == [RuntimeError]
