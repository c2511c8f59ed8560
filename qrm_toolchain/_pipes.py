"""How every command ends when its output goes away: ``qrm derive check | head`` closes
the pipe after ten lines; the command then stops quietly (no traceback, no message) with
status 141, 128 + SIGPIPE, as a C tool killed by the signal would."""
from __future__ import annotations

import os
import sys

SIGPIPE_STATUS = 141


def run_guarded(fn) -> int:
    """fn() -> exit status, with a closed stdout turned into a quiet exit."""
    try:
        code = fn()
        if sys.stdout is not None:    # None: started with stdout closed (`qrm missions >&-`)
            sys.stdout.flush()        # a broken pipe shows up here for buffered output
        return code
    except BrokenPipeError:
        # Python flushes stdout again at exit; point it at /dev/null so that flush is silent.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return SIGPIPE_STATUS
