"""The terminal: progress bars for the long jobs and how a command ends when its output
goes away.

Progress (simulate, sweep, derive, animate): tqdm on a terminal only.  On a pipe or a file
nothing is drawn -- the jobs' own result lines stay plain lines with no carriage returns --
and ``QRM_PROGRESS=0`` turns the bars off everywhere (a derivation run in a subprocess for
the cache, say).

Pipes: ``qrm derive check | head`` closes the pipe after ten lines; the command then stops
quietly (no traceback, no message) with status 141, 128 + SIGPIPE, as a C tool killed by the
signal would (``run_guarded``)."""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from tqdm import tqdm


def wanted(requested: bool | None = True) -> bool:
    """Whether to draw: asked for (None: yes), stderr is a terminal, QRM_PROGRESS != 0."""
    if requested is False or os.environ.get("QRM_PROGRESS", "1") == "0":
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stderr
        return False


def bar(total: float, desc: str, unit: str = "it", requested: bool | None = True) -> tqdm[NoReturn]:
    """A tqdm bar on stderr, or a disabled one (same methods: update, close, set_postfix_str).
    Use as a context manager; ``leave=False``: the job's result line replaces it."""
    from tqdm import tqdm

    fmt = None
    if isinstance(total, float):  # simulated seconds: "t = 12.3/20.0 s"
        fmt = "{desc}: {percentage:3.0f}%|{bar}| t = {n:.1f}/{total:.1f} " + unit + " [{elapsed}<{remaining}]"
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
        disable=not wanted(requested),
        bar_format=fmt,
        mininterval=0.2,
    )


@contextmanager
def activity(desc: str, requested: bool | None = True, delay: float = 1.0) -> Iterator[None]:
    """A line with the elapsed time for a step of unknown length (a first-use derivation or
    compilation), shown on a terminal only and only once it has lasted ``delay`` seconds,
    so a warm (cached) step draws nothing."""
    if not wanted(requested):
        yield
        return
    from tqdm import tqdm

    line = tqdm(
        total=None, desc=desc, bar_format="{desc} {elapsed}", file=sys.stderr, leave=False, delay=delay, mininterval=0.5
    )
    stop = threading.Event()

    def refresh() -> None:  # tqdm redraws only on update(); time passes without one
        while not stop.wait(0.5):
            if line.format_dict["elapsed"] >= delay:
                # update(0), not refresh(): refresh() does not record that it drew, so close()
                # took the line for never shown and left it on the terminal, under the result
                line.update(0)

    ticker = threading.Thread(target=refresh, daemon=True)
    ticker.start()
    try:
        yield
    finally:
        stop.set()
        ticker.join()
        line.close()


SIGPIPE_STATUS = 141


def run_guarded(fn: Callable[[], int]) -> int:
    """fn() -> exit status, with a closed stdout turned into a quiet exit."""
    try:
        code = fn()
        if sys.stdout is not None:  # None: started with stdout closed (`qrm missions >&-`)
            sys.stdout.flush()  # a broken pipe shows up here for buffered output
        return code
    except BrokenPipeError:
        # Python flushes stdout again at exit; point it at /dev/null so that flush is silent.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return SIGPIPE_STATUS
