"""A running dask.distributed cluster (``qrm sweep SPEC --executor dask --scheduler ADDRESS``,
or $DASK_SCHEDULER_ADDRESS): its address, the connection, and a sweep's inputs carried to
workers that share no file system with the client.

The client reads what a worker would otherwise read from its disk -- the mission file, the
model file it names and the model's generated set -- into one ``Inputs`` of bytes with their
SHA-256, scattered once to every worker.  On a worker, the first task of a sweep writes them
into the worker's own cache (formats.cache: verified by manifest, built once under a lock),
checks them against the client's hash, validates the spec's runs with the check every local
run passes (spec.check_runs) and builds the closed loops; the later tasks find it done
(once per worker process, not per task).  A derived set goes to the place in the worker's
cache where its own deriver looks for it, so it is never derived again there; the set the
worker then resolves must have the client's hash, or the task fails in one line naming the
worker (ClusterError)."""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import logging
import os
import re
import socket
import threading
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from qrm_toolchain.formats import cache as store
from qrm_toolchain.formats.resources import data_path, relative_data_path
from qrm_toolchain.formats.validation import FILE_NAME
from qrm_toolchain.runtime.sweep.spec import Spec, SweepError

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"  # dask's own convention (its config key scheduler-address)
CONNECT_TIMEOUT_S = 10.0  # to reach the scheduler, and for it to have a worker
CLOSE_TIMEOUT_S = 2.0  # Ctrl-C stops within 2 s (tests/test_faults.py): the client does not wait longer
_ADDRESS = re.compile(r"[^\s\x00]+")
_SKIPPED = ("__pycache__",)
_NOT_SET = ("__init__.py", store.MANIFEST)  # the package marker; a cache entry's own record


class ClusterError(RuntimeError):
    """The cluster refusing: its scheduler unreachable, or a worker that cannot prepare a
    sweep's inputs (which worker, why).  One line; exit status 1."""


# --------------------------------------------------------------------------- the address
def scheduler_address(scheduler: str | None) -> tuple[str, str] | None:
    """(address, the option or variable it came from): ``scheduler`` (--scheduler) wins,
    else $DASK_SCHEDULER_ADDRESS; None when neither is set (a LocalCluster).  SweepError
    for a value that cannot be an address (empty, blank, a NUL)."""
    field, value = "--scheduler", scheduler
    if value is None:
        field, value = f"${SCHEDULER_ENV}", os.environ.get(SCHEDULER_ENV)
        if not value:
            return None
    if not isinstance(value, str) or not _ADDRESS.fullmatch(value):
        raise SweepError(f"{field} = {value!r}: must be a Dask scheduler's address, e.g. tcp://HOST:8786 (no spaces)")
    try:  # dask's own parser: an unknown scheme is refused here, not by a half-made Client
        from distributed.comm import parse_address
        from distributed.comm.registry import get_backend

        get_backend(parse_address(value)[0])
    except ImportError:
        pass  # dask's absence is check_executor's line
    except (ValueError, TypeError) as e:
        raise SweepError(f"{field} = {value!r}: not a Dask scheduler address ({e})") from None
    return value, field


class _CancelRace(logging.Filter):
    """Drops the traceback dask's client has tornado log when a future that an interrupted
    sweep cancelled is cancelled again inside distributed (InvalidStateError: CANCELLED, a
    harmless race): after Ctrl-C the interruption's one line is the contract."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, cf.InvalidStateError) and "CANCELLED" in str(exc))


def _drop_cancel_races() -> None:
    for name in ("tornado.application", "asyncio"):
        log = logging.getLogger(name)
        if not any(isinstance(f, _CancelRace) for f in log.filters):
            log.addFilter(_CancelRace())


def connect(address: str, field: str) -> tuple[cf.Executor, object]:
    """(executor, closer) on the running cluster at ``address``: a client.get_executor() that
    carries the sweep's inputs (``ShippingExecutor``).  ClusterError when the scheduler
    cannot be reached within CONNECT_TIMEOUT_S or has no worker by then (the address was
    checked by scheduler_address)."""
    from dask.distributed import Client

    try:
        _drop_cancel_races()
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise ClusterError(
            f"{field} = {address!r}: cannot reach the Dask scheduler within {CONNECT_TIMEOUT_S:g} s "
            f"({' '.join(str(e).split()) or type(e).__name__})"
        ) from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError):
        client.close(timeout=CLOSE_TIMEOUT_S)
        raise ClusterError(
            f"{field} = {address!r}: the Dask scheduler has no worker (waited {CONNECT_TIMEOUT_S:g} s); "
            f"start some with `dask worker {address}`"
        ) from None
    ex = ShippingExecutor(client)

    def close(cancel: bool = False) -> None:
        try:
            ex.shutdown(wait=not cancel)
        finally:
            client.close(timeout=CLOSE_TIMEOUT_S)

    return ex, close


def as_cluster_error(e: BaseException) -> BaseException:
    """A lost worker or scheduler (dask's KilledWorker, a closed connection) as one
    ClusterError line; any other exception as it is."""
    kind = type(e).__name__
    if kind in ("KilledWorker", "CommClosedError", "FutureCancelledError") or (
        kind == "CancelledError" and type(e).__module__.startswith("distributed")
    ):
        return ClusterError(f"the Dask cluster lost the work ({kind}: {' '.join(str(e).split())[:200]})")
    return e


class ShippingExecutor(cf.Executor):
    """client.get_executor(pure=False) whose tasks carry the spec's ``Inputs``: submit(fn,
    spec, *args) runs fn(spec on the worker's copies, *args) on a worker.  _max_workers:
    the cluster's threads when it was connected (the executors' window)."""

    def __init__(self, client) -> None:
        self.client, self.inner = client, client.get_executor(pure=False)
        self._max_workers = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))
        self._scattered: dict = {}

    def submit(self, fn, /, spec, *args, **kwargs):
        key = id(spec)
        if key not in self._scattered:  # once per spec: every worker receives it once
            inputs = gather_inputs(spec)
            self._scattered[key] = (spec, self.client.scatter(inputs, broadcast=True, hash=False))
        return self.inner.submit(on_worker, self._scattered[key][1], fn, spec, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self.inner.shutdown(wait=wait and not cancel_futures)  # ClientExecutor: no wait = cancel


# --------------------------------------------------------------------------- the inputs, client side
@dataclass(frozen=True)
class Inputs:
    """A spec's files as bytes: the mission file (its name, its bytes), the model file it
    names (None: it names none) and where a worker finds that model (``model_data``: its
    shipped path, e.g. 'models/paper.toml', else None: the copy), the generated set
    (relative names and bytes) and where it lives in a cache ('models/<key>'; None: the
    package's generated/).  key: sha256 of all of it."""

    key: str
    mission: tuple[str, bytes]
    model: tuple[str, bytes] | None
    model_data: str | None
    set_files: tuple[tuple[str, bytes], ...]
    set_sha256: str
    set_place: str | None


def set_files(directory: Path) -> tuple[tuple[str, bytes], ...]:
    """A generated set's files (relative POSIX names, bytes), sorted; without __pycache__,
    the package's __init__.py and a cache entry's manifest (each cache writes its own)."""
    out = []
    for p in sorted(Path(directory).rglob("*")):
        rel = p.relative_to(directory)
        if p.is_file() and not any(part in _SKIPPED for part in rel.parts) and rel.as_posix() not in _NOT_SET:
            out.append((rel.as_posix(), p.read_bytes()))
    return tuple(out)


def digest(files) -> str:
    """sha256 of (name, bytes) pairs, each length-prefixed: no two sets share one."""
    h = hashlib.sha256()
    for name, data in files:
        h.update(f"{len(name)}:{name}:{len(data)}:".encode() + data)
    return h.hexdigest()


def gather_inputs(spec: Spec) -> Inputs:
    """The client's side: the files spec's tasks read, as bytes (Inputs)."""
    from qrm_toolchain.runtime.model.sets import GENERATED, generated_set
    from qrm_toolchain.runtime.simulation.mission import load as load_mission
    from qrm_toolchain.runtime.simulation.mission import mission_path

    path = mission_path(spec.mission)
    mission = load_mission(spec.mission)
    model, model_data = None, None
    if mission.model is not None:
        model_file = Path(mission.model)
        model, model_data = (model_file.name, model_file.read_bytes()), relative_data_path(model_file)
    directory = generated_set(mission.model, who="").resolve()
    files = set_files(directory)
    place = None if directory == GENERATED.resolve() else _cache_place(directory)
    everything = [("mission/" + path.name, path.read_bytes()), *files]
    if model is not None:
        everything.append(("model/" + model[0], model[1]))
    return Inputs(
        key=digest([*everything, ("place", str(place).encode()), ("data", str(model_data).encode())]),
        mission=(path.name, path.read_bytes()),
        model=model,
        model_data=model_data,
        set_files=files,
        set_sha256=digest(files),
        set_place=place,
    )


def _cache_place(directory: Path) -> str:
    """Where a derived set lies under the client's cache root ('models/<key>'): the worker
    puts it at the same place in its own."""
    try:
        return directory.relative_to(Path(os.path.realpath(store.cache_root()))).as_posix()
    except ValueError:  # a refused cache: this process's private one, laid out alike
        return "/".join(directory.parts[-2:])


# --------------------------------------------------------------------------- the inputs, worker side
_LOCK = threading.Lock()
_PREPARED: dict[str, str] = {}  # Inputs.key -> the worker's mission file


def on_worker(inputs: Inputs, fn, spec: Spec, *args, **kwargs):
    """A task on a worker: fn(spec on this worker's copies of the inputs, *args)."""
    return fn(prepare(inputs, spec), *args, **kwargs)


def prepare(inputs: Inputs, spec: Spec) -> Spec:
    """spec with its mission on this worker's copy, once per process: the inputs written to
    the worker's cache and checked against the client's hash, the runs validated as the
    local path validates them (spec.check_runs), the closed loops built.  ClusterError (one
    line naming this worker and why) if any of it fails."""
    from qrm_toolchain.runtime.sweep.executors import warm
    from qrm_toolchain.runtime.sweep.spec import check_runs

    with _LOCK:
        if inputs.key not in _PREPARED:
            try:
                local = replace(spec, mission=_materialise(inputs))
                _check_set(inputs, local)
                check_runs(local)
                warm(local)
            except Exception as e:
                why = " ".join(str(e).split()) or type(e).__name__
                raise ClusterError(f"dask worker {worker_name()}: cannot prepare sweep {spec.name!r}: {why}") from None
            _PREPARED[inputs.key] = local.mission
        return replace(spec, mission=_PREPARED[inputs.key])


def worker_name() -> str:
    """This worker's address (dask's), else host and process id."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()} pid {os.getpid()}"


def _materialise(inputs: Inputs) -> str:
    """Write the inputs into this worker's cache (sweep-inputs/<key>; a derived set also at
    its own place), check them against the client's bytes, and return the path of the
    mission file there, its ``model =`` naming the worker's copy (or its shipped file)."""
    for name in (inputs.mission[0], *([inputs.model[0]] if inputs.model else [])):
        if not FILE_NAME.fullmatch(name):
            raise ValueError(f"input file name {name!r}: not a plain file name")
    if inputs.set_place is not None:
        _entry(inputs.set_place, inputs.set_files)
    files = _local_files(inputs)
    base = _entry(f"sweep-inputs/{inputs.key[: store.KEY_CHARS]}", files)
    if digest([(rel, base.joinpath(*rel.split("/")).read_bytes()) for rel, _ in files]) != digest(files):
        raise ValueError(f"{base}: differs from the client's inputs (sha256)")
    return str(base / "mission" / inputs.mission[0])


def _entry(place: str, files) -> Path:
    def make(tmp: Path) -> None:
        for rel, data in files:
            target = tmp.joinpath(*rel.split("/"))
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)

    return store.entry(place, make)


def _local_files(inputs: Inputs) -> list[tuple[str, bytes]]:
    """The worker's copies: the mission file, its ``model =`` re-pointed, and the model file."""
    if inputs.model is None:
        return [("mission/" + inputs.mission[0], inputs.mission[1])]
    # a shipped model: the worker's own file (its set is checked by hash); else the copy,
    # named relative to the mission file as a mission's model may be
    ref = str(data_path(inputs.model_data)) if inputs.model_data is not None else f"../model/{inputs.model[0]}"
    return [
        ("mission/" + inputs.mission[0], _with_model(inputs.mission[1], ref)),
        ("model/" + inputs.model[0], inputs.model[1]),
    ]


def _with_model(raw: bytes, model: str) -> bytes:
    """A mission file's bytes with its top-level ``model = ...`` naming ``model``, checked to
    parse to the same document but that key (a model line this cannot rewrite is an error, never a guess)."""
    text = raw.decode("utf-8")
    lines = text.splitlines(keepends=True)
    for i, line in enumerate(lines):
        if re.match(r"\s*\[", line):
            break
        if re.match(r"\s*model\s*=", line):
            lines[i] = f"model = {json.dumps(model)}\n"
            break
    new = "".join(lines)
    if tomllib.loads(new) != {**tomllib.loads(text), "model": model}:
        raise ValueError("the mission file's `model = ...` is not one line at its top: it cannot be re-pointed")
    return new.encode("utf-8")


def _check_set(inputs: Inputs, spec: Spec) -> None:
    """The set this worker resolves for the mission's model has the client's hash."""
    from qrm_toolchain.runtime.model.sets import generated_set
    from qrm_toolchain.runtime.simulation.mission import load as load_mission

    directory = generated_set(load_mission(spec.mission).model, who="").resolve()
    got = digest(set_files(directory))
    if got != inputs.set_sha256:
        raise ValueError(
            f"its generated set {directory} differs from the client's (sha256 {got[:12]} vs "
            f"{inputs.set_sha256[:12]}): run the workers on the client's qrm-toolchain version"
        )
