"""The runtime commands: ``qrm simulate|figures|sweep|missions|model|export-mjcf|animate|
export-controller`` (also ``python -m qrm_toolchain.runtime``; the grammar is in
qrm_toolchain/cli.py).

Exit status and stderr (docs/robustness.md, "Failure classes"):
  0    done;
  2    bad input: one line naming the field, the value and what is allowed, nothing written;
  1    a run that fails on its own (diverged: the time and the state component), or the
       system refusing (disk full, no compiler, out of memory): one line;
  130  interrupted (SIGINT): one line; a sweep keeps its finished runs (--resume);
  141  stdout closed (``qrm missions | head -1``): quietly.
Never a traceback (QRM_DEBUG=1 shows one for an internal error).

The modules: parser.py (the parser class, the argument types, every command's arguments),
runs.py (simulate, figures, sweep, animate), inspection.py (missions, model, export-mjcf,
export-controller), errors.py (the bad-input exceptions, a failure's line and status); here,
the dispatch (run) and ``python -m qrm_toolchain.runtime`` (main).
"""

from __future__ import annotations

import os
import sys

from .errors import _failure
from .inspection import (
    _export_controller,
    _export_mjcf,
    _missions,
    _model,
    _models,
    _sweeps,
    joint_limits_text,
    model_summary,
)
from .parser import PROG, _Parser, _parser, add_commands
from .plan import _plan
from .runs import _animate, _figures, _simulate, _sweep

__all__ = ["PROG", "_Parser", "add_commands", "joint_limits_text", "main", "model_summary", "run"]


def run(a) -> int:
    """Run one parsed runtime command; every failure is one line and a status (module docstring)."""
    try:
        return {
            "simulate": _simulate,
            "figures": _figures,
            "sweep": _sweep,
            "missions": _missions,
            "models": _models,
            "sweeps": _sweeps,
            "model": _model,
            "export-mjcf": _export_mjcf,
            "animate": _animate,
            "export-controller": _export_controller,
            "plan": _plan,
        }[a.cmd](a)
    except BrokenPipeError:
        raise  # the caller exits quietly
    except BaseException:
        if os.environ.get("QRM_DEBUG"):
            raise
        return _failure(sys.exc_info()[1])


def main(argv=None) -> int:
    """``python -m qrm_toolchain.runtime``: the same commands as ``qrm``."""
    from qrm_toolchain.formats.terminal import run_guarded

    def go():
        try:
            a = _parser().parse_args(argv)
        except SystemExit as e:  # argparse: its line is printed already
            return e.code if isinstance(e.code, int) else 2
        return run(a)

    return run_guarded(go)
