"""Running a spec's tasks: serially, in a process pool, in threads, on a Dask LocalCluster
or on a running Dask cluster (runtime.sweep.cluster), in batches, with bounded submission so
that Ctrl-C leaves nothing queued."""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import logging
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from functools import cache, partial

from qrm_toolchain.formats.terminal import bar
from qrm_toolchain.runtime.simulation.batch_c import LANES
from qrm_toolchain.runtime.simulation.mission import MissionError
from qrm_toolchain.runtime.simulation.mission import load as load_mission
from qrm_toolchain.runtime.sweep.cluster import connect, scheduler_address
from qrm_toolchain.runtime.sweep.draws import draw
from qrm_toolchain.runtime.sweep.one_run import controller_options, run_batch
from qrm_toolchain.runtime.sweep.spec import Spec, SweepError, Task, is_task, iter_tasks, row_order, task_count

EXECUTORS = ("processes", "threads", "dask")
# tasks per submission: <= 24, >= 16 submissions, a multiple of the batched loop's LANES
# (a partial group of lanes costs a full one)
MAX_CHUNK, CHUNKS_PER_RUN = 24, 16
# closer(cancel=False) waits for the work, closer(cancel=True) stops it now
Closer = Callable[..., None]
_NO_DASK = "--executor = 'dask': dask.distributed is not installed (pip install \"dask[distributed]\")"


def default_workers() -> int:
    """The sweep's default worker count: as many as this process may run on at once -- its
    CPU affinity (a container's or ``taskset``'s limit), else the machine's CPU count, else 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # macOS and Windows have no sched_getaffinity
        return max(1, os.cpu_count() or 1)


_WARM_LOCK = threading.Lock()
_WARM: set = set()

# glibc's malloc gives a freed block of more than its thresholds back to the kernel, and the
# next run's rows (the same ~7 MB each run: disturbance and noise rows, the log) fault it
# in again: 1,762 page faults and 4-5 ms of system time per 20-s mission of mission1-mc,
# measured (docs/sweep-speed.md).  A worker keeps its freed memory for the next run.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (malloc.h)
_MMAP_THRESHOLD = 32 << 20  # glibc's ceiling on 64 bits: larger blocks are still mapped
_TRIM_THRESHOLD = 1 << 30


@cache
def keep_freed_memory() -> bool:
    """Once per process: malloc serves blocks up to 32 MiB from its heap and keeps what is
    freed (glibc's mallopt); False where there is no mallopt (another C library)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)) & bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))


def warm(spec: Spec) -> None:
    """Build (or load from the compile cache) every closed loop the spec needs, once per
    process: a worker then only runs simulations."""
    key = (
        spec.mission,
        spec.controllers,
        tuple(s.saturation for s in spec.scenarios),
        tuple(repr(s) for s in spec.scenarios),
    )
    with _WARM_LOCK:
        if key in _WARM:
            return
        from qrm_toolchain.runtime.model.params import resolve_params
        from qrm_toolchain.runtime.model.shared import shared_model
        from qrm_toolchain.runtime.simulation.run import closed_loop_for

        mission = load_mission(spec.mission)
        model = shared_model(mission.model)
        nominal, _, described = resolve_params(None, model, error=MissionError)
        # one loop per saturation flag, plant options compiled in (runtime.plant.options.Features)
        # and controller; the options' values are run-time inputs
        needs = {}
        for si, sc in enumerate(spec.scenarios):
            options = draw(spec, si, 0, mission).plant_options or mission.plant_options
            needs.setdefault((sc.saturation, options.features), options)
        for (saturation, _), options in needs.items():
            for c in spec.controllers:
                as_run = replace(
                    mission,
                    controller=controller_options(c, mission.controller, saturation),
                    method=spec.method or mission.method,
                    dt=spec.dt or mission.dt,
                    plant_options=options,
                )
                closed_loop_for(as_run, model, nominal, described.actuators, described.joint_torque_limits)
        _WARM.add(key)


# Set on Ctrl-C in the parent: a thread worker stops after its current run (a process
# worker is terminated; it ignores SIGINT, which the terminal sends to the whole group).
_CANCEL = threading.Event()


def run_chunk(spec: Spec, tasks: list[Task]) -> list[dict]:
    """A batch of (scenario, run, controller) tasks: one submission per batch amortizes
    the executor's per-task overhead."""
    keep_freed_memory()
    warm(spec)
    # the batched closed loop's lanes (one_run.run_batch), LANES tasks at a time; the
    # tasks of one controller and scenario share a compiled loop: grouped, their lanes are full
    tasks = sorted(tasks, key=lambda t: (t[2], t[0]))
    rows = []
    for g in range(0, len(tasks), LANES):
        if _CANCEL.is_set():
            break
        rows.extend(run_batch(spec, tasks[g : g + LANES]))
    return rows


def check_executor(kind: str, scheduler: str | None = None) -> tuple[str, str] | None:
    """The executor exists and can be made here (dask importable; a scheduler address
    only for dask): checked with the spec, before --out is touched.  Returns the running
    cluster's (address, where it came from) -- scheduler, else $DASK_SCHEDULER_ADDRESS --
    or None (a local executor, a LocalCluster for dask)."""
    if kind not in EXECUTORS:
        raise SweepError(f"--executor = {kind!r}: must be one of {', '.join(EXECUTORS)}")
    if kind != "dask":
        if scheduler is not None:
            raise SweepError(f"--scheduler = {scheduler!r}: needs --executor dask (a Dask cluster's scheduler)")
        return None
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise SweepError(_NO_DASK) from None
    return scheduler_address(scheduler)


def make_executor(kind: str, workers: int | None = None, scheduler: str | None = None) -> tuple[cf.Executor, Closer]:
    """(executor, closer), not cancelled, with ``workers`` workers (default_workers() if
    None).  processes: ProcessPoolExecutor (workers ignore SIGINT: the parent decides);
    threads; dask: the running cluster at ``scheduler`` (else $DASK_SCHEDULER_ADDRESS;
    runtime.sweep.cluster.connect: its workers, ``workers`` unused), else a LocalCluster's
    client.get_executor() (dask[distributed] must be installed).  closer(cancel=False)
    waits for the work; closer(cancel=True) stops now: queued work cancelled, worker
    processes terminated (a running cluster's are left running), threads stopped after
    their current run."""
    address = check_executor(kind, scheduler)
    _CANCEL.clear()
    if address is not None:
        return connect(*address)
    makers = {"processes": _process_pool, "threads": _thread_pool, "dask": _dask_cluster}
    return makers[kind](default_workers() if workers is None else workers)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _process_pool(workers: int) -> tuple[cf.Executor, Closer]:
    ex = cf.ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)

    def close(cancel: bool = False) -> None:
        if not cancel:
            ex.shutdown()
            return
        procs = list((getattr(ex, "_processes", None) or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=1.0)
            if proc.is_alive():
                proc.kill()

    return ex, close


def _thread_pool(workers: int) -> tuple[cf.Executor, Closer]:
    ex = cf.ThreadPoolExecutor(max_workers=workers)

    def close(cancel: bool = False) -> None:
        if cancel:
            _CANCEL.set()
        ex.shutdown(wait=not cancel, cancel_futures=cancel)

    return ex, close


def _dask_cluster(workers: int) -> tuple[cf.Executor, Closer]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SweepError(_NO_DASK) from None
    # The cluster's processes are started with SIGINT ignored (an ignored signal stays
    # ignored across exec, and Python then installs no handler): Ctrl-C reaches the
    # parent only, which cancels and closes the cluster -- no worker tracebacks.
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    try:
        with warnings.catch_warnings():
            # the scheduler's HTTP server (health, metrics) binds 8787 even without the dashboard,
            # and says so when another cluster holds the port: a second stderr line, not ours
            warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, old)
    client = Client(cluster)
    ex = client.get_executor()

    def close(cancel: bool = False) -> None:
        if cancel:
            ex.shutdown(wait=False)
        client.close()
        cluster.close()

    return ex, close


def _batches(spec: Spec, chunk: int, skip) -> Iterator[list[Task]]:
    batch = []
    for task in iter_tasks(spec):
        if task in skip:
            continue
        batch.append(task)
        if len(batch) == chunk:
            yield batch
            batch = []
    if batch:
        yield batch


def execute(
    spec: Spec,
    executor: cf.Executor | None,
    sink: Callable[[list[dict]], object],
    *,
    chunk: int | None = None,
    skip: Iterable[Task] = frozenset(),
    progress: bool = False,
    window: int | None = None,
) -> int:
    """Run every task not in ``skip``, feeding each finished batch's rows to sink(rows)
    (completion order), with at most ``window`` batches submitted at a time -- so that
    Ctrl-C leaves nothing queued: on KeyboardInterrupt the submitted batches are
    cancelled and it propagates (the caller stops the workers).  Returns the rows run.
    progress: a bar of finished runs on a terminal (qrm_toolchain.formats.terminal)."""
    total = task_count(spec) - sum(1 for t in skip if is_task(spec, t))
    size = min(MAX_CHUNK, total // CHUNKS_PER_RUN or 1)
    chunk = chunk or size // LANES * LANES or size
    batches = _batches(spec, chunk, skip)
    with bar(total, spec.name, "run", requested=progress) as meter:
        if executor is None:
            done = 0
            for batch in batches:
                rows = run_chunk(spec, batch)
                sink(rows)
                done += len(rows)
                meter.update(len(rows))
            return done
        window = window or max(2, 2 * int(getattr(executor, "_max_workers", 2) or 2))
        return _windowed(spec, executor, batches, window, sink, meter.update)


def _windowed(
    spec: Spec,
    executor: cf.Executor,
    batches: Iterator[list[Task]],
    window: int,
    sink: Callable[[list[dict]], object],
    tick: Callable[[int], object],
) -> int:
    """At most ``window`` batches submitted; each finished one's rows go to sink(rows)
    and tick(count), and the next batch takes its place."""
    done = 0
    pending = {}
    try:
        for batch in batches:
            pending[executor.submit(run_chunk, spec, batch)] = len(batch)
            if len(pending) >= window:
                break
        while pending:
            ready, _ = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            failed = None
            for fut in ready:  # every finished batch is kept before a failure is raised
                pending.pop(fut)
                if fut.exception() is not None:
                    failed = failed or fut
                    continue
                rows = fut.result()
                sink(rows)
                done += len(rows)
                tick(len(rows))
                nxt = next(batches, None)
                if nxt is not None:
                    pending[executor.submit(run_chunk, spec, nxt)] = len(nxt)
            if failed is not None:
                failed.result()
    except BaseException:
        for fut in pending:
            if not fut.cancel() and fut.done() and not fut.cancelled() and fut.exception() is None:
                sink(fut.result())  # finished meanwhile: kept
        raise
    return done


def run_all(
    spec: Spec, executor: cf.Executor | None = None, chunk: int | None = None, progress: bool = False
) -> list[dict]:
    """All per-run rows, ordered by (scenario, run, controller) whatever ran them."""
    rows = []
    execute(spec, executor, rows.extend, chunk=chunk, progress=progress)
    return sorted(rows, key=partial(row_order, spec))
