"""The journal: DIR/runs.csv written as the runs finish (complete lines, fsync), the
finished tasks held as line offsets, and --resume -- the rows that verify kept, every
other line set aside with its reason and its run rerun."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.runtime.sweep.rows import CSV_HEADER, ROW_KEYS, csv_line, parse_row, spec_identity, verify_line
from qrm_toolchain.runtime.sweep.spec import Spec, SweepError, Task, is_task, row_order, task_count

STATE_NAME = "sweep-state.json"
# A --resume notice names this many set-aside lines, then counts the rest.
NOTICE_LINES = 5


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """A SIGINT during the block is held and acted on when it ends (the handler in force
    runs then), in the main thread; elsewhere (no handler can be set) a no-op.  A mask
    would not do: the process-directed signal goes to another thread, and Python still
    raises in the main one."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if caught and old is not signal.SIG_IGN:
            if callable(old):
                old(signal.SIGINT, None)  # default_int_handler: KeyboardInterrupt
            else:
                raise KeyboardInterrupt


class Done:
    """The finished tasks of a journal: one int64 per task of the spec (the offset of its
    line in DIR/runs.csv, -1: not finished), so that a 1e6-run sweep holds 8 bytes per
    task, not its rows.  A container of (scenario index, run, controller) tasks."""

    def __init__(self, spec: Spec) -> None:
        self.spec, self.n_controllers = spec, len(spec.controllers)
        self.controller_index = {c: i for i, c in enumerate(spec.controllers)}
        self.offsets = np.full(task_count(spec), -1, dtype=np.int64)

    def index(self, task: Task) -> int:
        si, r, c = task
        return (si * self.spec.runs + r) * self.n_controllers + self.controller_index[c]

    def task(self, idx: int) -> Task:
        q, ci = divmod(int(idx), self.n_controllers)
        si, r = divmod(q, self.spec.runs)
        return (si, r, self.spec.controllers[ci])

    def __contains__(self, task: object) -> bool:
        return is_task(self.spec, task) and self.offsets[self.index(task)] >= 0

    def __len__(self) -> int:
        return int(np.count_nonzero(self.offsets >= 0))

    def __iter__(self) -> Iterator[Task]:
        return (self.task(i) for i in np.flatnonzero(self.offsets >= 0))

    def add(self, task: Task, offset: int) -> None:
        self.offsets[self.index(task)] = offset


class Journal:
    """DIR/runs.csv while a sweep runs: the header, then each finished batch's rows
    appended as complete lines (each with its row_sha256), flushed and fsync'ed -- an
    interrupted sweep keeps every finished run.  DIR/sweep-state.json names the spec the
    rows are for (spec_identity); rows of another spec are refused.  resume=True keeps
    the rows of this spec that verify; every other line -- torn (a hard kill), edited,
    garbage, a duplicate -- is set aside (``rejected``: its line number and why) and its
    run is rerun, and the journal is rewritten (atomically) with the kept lines only.
    Only the lines' offsets are held (Done); the rows are read back from the file."""

    def __init__(self, out: Path, spec: Spec, resume: bool) -> None:
        self.spec, self.path, self.state = spec, out / "runs.csv", out / STATE_NAME
        self.identity = spec_identity(spec)
        self.done = Done(spec)
        self.rejected: list = []  # (line number, reason)
        if resume and self.path.exists():
            self._load()
        else:
            _fs.write_json(self.state, {"spec": spec.name, "seed": spec.seed, "identity": self.identity})
            _fs.write_text(self.path, CSV_HEADER)
        self.f = open(self.path, "ab")

    def _load(self) -> None:
        src = f"--resume: {self.path}"
        try:
            state = json.loads(self.state.read_text(encoding="utf-8"))
            same = state.get("identity") == self.identity
        except (OSError, ValueError, AttributeError, RecursionError):
            same = False
        if not same:
            raise SweepError(
                f"{src}: holds runs of another spec, seed, mission or model ({STATE_NAME} "
                f"differs or is missing); use another --out, or drop --resume to start afresh"
            )
        with open(self.path, "rb") as old:
            if old.readline() != CSV_HEADER.encode():
                raise SweepError(f"{src}: not a runs.csv of this version (header differs); drop --resume")
            with _fs.atomic_file(self.path) as kept:  # the kept lines only, in their order
                kept.write(CSV_HEADER.encode())
                self._keep_verified(old, kept)

    def _keep_verified(self, old: BinaryIO, kept: BinaryIO) -> None:
        """Copy the lines of ``old`` (after its header) that verify onto ``kept``,
        recording their offsets in done and every other line in rejected."""
        scenarios = {sc.name: i for i, sc in enumerate(self.spec.scenarios)}
        first = np.zeros_like(self.done.offsets)  # task index -> line number of its kept row
        pos = len(CSV_HEADER.encode())
        for n, raw in enumerate(old, start=2):
            why, task = self._check(raw, scenarios)
            if task is not None and not is_task(self.spec, task):
                continue  # a run beyond a reduced run count
            if task is not None and task in self.done:
                why = f"duplicates line {first[self.done.index(task)]}"
            if why:
                self.rejected.append((n, why))
                continue
            self.done.add(task, pos)
            first[self.done.index(task)] = n
            kept.write(raw)
            pos += len(raw)

    def _check(self, raw: bytes, scenarios: dict) -> tuple[str, Task | None]:
        """(why, task): why '' for a line that verifies; task None when it does not."""
        if not raw.endswith(b"\n"):
            return "torn: no end of line (killed while writing it)", None
        try:
            line = raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            return "not UTF-8", None
        row, why = verify_line(line, self.identity)
        if row is None:
            return why, None
        if row["scenario"] not in scenarios or row["controller"] not in self.spec.controllers:
            return "not a run of this spec", None
        return "", (scenarios[row["scenario"]], row["run"], row["controller"])

    def notice(self, shown: int = NOTICE_LINES) -> str:
        """One line: the lines set aside on --resume and why ('' when none)."""
        if not self.rejected:
            return ""
        parts = [f"line {n}: {why}" for n, why in self.rejected[:shown]]
        more = len(self.rejected) - shown
        tail = f"; and {more} more" if more > 0 else ""
        n = len(self.rejected)
        return (
            f"--resume: {self.path}: {n} line{'s' if n != 1 else ''} set aside, runs without a verified "
            f"row are rerun ({'; '.join(parts)}{tail})"
        )

    def append(self, rows: list[dict]) -> None:
        if not rows:
            return
        lines = [csv_line(r, self.identity).encode("utf-8") for r in rows]
        # Ctrl-C is held back while a batch is written and counted: the interrupt's
        # "N runs finished and kept" is then always the rows on disk (a SIGINT landing
        # during the fsync left a written batch uncounted).
        with _sigint_deferred():
            pos = self.f.tell()
            self.f.write(b"".join(lines))
            self.f.flush()
            os.fsync(self.f.fileno())
            for r, line in zip(rows, lines):
                self.done.add((row_order(self.spec, r)[0], int(r["run"]), r["controller"]), pos)
                pos += len(line)

    def close(self) -> None:
        self.f.close()

    def _lines(self) -> Iterator[bytes]:
        """The kept lines (bytes), in (scenario, run, controller) order, read back
        (append flushes every batch)."""
        with open(self.path, "rb") as f:
            for off in self.done.offsets[self.done.offsets >= 0]:
                f.seek(int(off))
                yield f.readline()

    def rows(self) -> Iterator[dict]:
        """The finished rows, parsed, in (scenario, run, controller) order."""
        for raw in self._lines():
            body = raw.decode("utf-8")[:-1].rpartition(",")[0]
            yield parse_row(dict(zip(ROW_KEYS, next(csv.reader([body])))))

    def write_csv(self, f: BinaryIO) -> None:
        """runs.csv in (scenario, run, controller) order onto a binary file, streamed."""
        f.write(CSV_HEADER.encode())
        for raw in self._lines():
            f.write(raw)

    def csv_text(self) -> str:
        buf = io.BytesIO()
        self.write_csv(buf)
        return buf.getvalue().decode("utf-8")
