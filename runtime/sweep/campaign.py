"""One campaign end to end, the work of ``qrm sweep SPEC [--out DIR] [--executor ...]``:
validate (the spec, its runs, the executor), check DIR, build the loops, run the tasks
journalled in DIR/runs.csv, summarize, write -- and what Ctrl-C or a full disk leaves."""

from __future__ import annotations

import contextlib
import sys
import time
from os import PathLike
from pathlib import Path

from qrm_toolchain.runtime.sweep.cluster import ClusterError, as_cluster_error
from qrm_toolchain.runtime.sweep.executors import (
    Closer,
    check_executor,
    default_workers,
    execute,
    make_executor,
    warm,
)
from qrm_toolchain.runtime.sweep.journal import Journal
from qrm_toolchain.runtime.sweep.output import check_output_dir, write_outputs
from qrm_toolchain.runtime.sweep.spec import Spec, check_runs, load_spec, task_count
from qrm_toolchain.runtime.sweep.summary import collect, summarize


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the pending runs were cancelled, the finished ones are in
    DIR/runs.csv (the message says how many and how to resume)."""


def _notice(message: str) -> None:
    if message:
        print(f"qrm: note: {' '.join(message.split())}", file=sys.stderr, flush=True)


def _stop(close: Closer | None) -> None:
    """Stop the workers now, on an error path: whatever the stop itself raises, the
    error that got here is the one reported."""
    if close is not None:
        with contextlib.suppress(Exception):
            close(cancel=True)


def main_sweep(
    spec_path: str | PathLike[str],
    out: str | PathLike[str] | None = None,
    executor: str = "processes",
    workers: int | None = None,
    progress: bool = True,
    resume: bool = False,
    scheduler: str | None = None,
) -> tuple[dict, list[Path], float]:
    """The CLI's work: validate (the spec, its runs, the executor), then check DIR, run
    (journalled in DIR/runs.csv), summarize, write.  Returns (summary, paths, wall).
    workers: executors.default_workers() (the CPUs this process may use) if None.
    scheduler: with executor="dask", a running cluster's address (else
    $DASK_SCHEDULER_ADDRESS; neither: a LocalCluster), runtime.sweep.cluster.
    Ctrl-C: the workers are stopped at once and SweepInterrupted says how many runs are
    kept (rerun with resume=True to finish).  Any other error (a full disk) stops the
    workers too and propagates, the journal closed."""
    spec = load_spec(spec_path)
    workers = default_workers() if workers is None else workers
    check_runs(spec, workers=workers if executor != "dask" else 1)
    remote = check_executor(executor, scheduler)  # every refusal before --out is opened
    out_dir = check_output_dir(out if out is not None else Path("out") / "sweeps" / spec.name)
    t0 = time.perf_counter()
    # Compile every loop once here, so that the workers load them from the cache instead
    # of each running gcc on the same source -- before the journal is opened: a compiler
    # that fails leaves the previous sweep's runs.csv as it was.  A running cluster's
    # workers build their own (runtime.sweep.cluster.prepare).
    if remote is None:
        warm(spec)
    # the executor before the journal: an unreachable scheduler leaves runs.csv as it was
    ex, close = make_executor(executor, workers, scheduler)
    try:
        journal = Journal(out_dir, spec, resume)
    except BaseException:
        _stop(close)
        raise
    _notice(journal.notice())
    _run_journalled(spec, journal, ex, close, progress)
    wall = time.perf_counter() - t0
    groups = collect(spec, journal.rows)  # a few passes over the file, no row held
    summary = summarize(spec, groups)
    return summary, write_outputs(out_dir, summary, groups, journal.write_csv, wall), wall


def _run_journalled(spec: Spec, journal: Journal, ex, close: Closer | None, progress: bool) -> None:
    """Every task the journal has not done on ``ex``, its rows appended as they finish; the
    journal closed whatever happens.  On any error the workers are stopped first (close);
    Ctrl-C becomes SweepInterrupted, and an OSError (a full disk) or a ClusterError (a
    worker lost or unprepared) says how many runs are kept."""
    try:
        execute(spec, ex, journal.append, skip=journal.done, progress=progress)
        close()
        close = None
    except BaseException as e:
        _stop(close)
        with contextlib.suppress(OSError):
            journal.close()
        kept = f"{len(journal.done)} of {task_count(spec)} runs"
        lost = as_cluster_error(e)
        if isinstance(e, KeyboardInterrupt) and not isinstance(e, SweepInterrupted):
            raise SweepInterrupted(
                f"interrupted (SIGINT): {kept} finished and kept in {journal.path}; rerun with --resume to finish"
            ) from None
        if isinstance(lost, ClusterError):
            raise ClusterError(f"{lost}; {kept} kept in {journal.path}; rerun with --resume to finish") from None
        if isinstance(e, OSError):
            raise type(e)(
                e.errno, f"{e.strerror or e}; {kept} kept in {journal.path}; rerun with --resume to finish", e.filename
            ) from None
        raise
    journal.close()
