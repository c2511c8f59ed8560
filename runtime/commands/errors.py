"""The failure convention of the runtime commands: one line on stderr (``qrm: error: ...``)
and an exit status (the package docstring lists them): the exceptions that mean bad input
(2), and the mapping of a failure no command handled to its line and status."""

from __future__ import annotations

import sys

PROG = "qrm"


def _error(msg: str) -> None:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)


def _as_options(e: BaseException, options: dict[str, str]) -> str:
    """A library's bad-argument line with its parameter named as the command's option
    (``out = 'x.txt': ...`` from write_mjcf is ``--out = 'x.txt': ...`` at the command line)."""
    msg = str(e)
    for param, option in options.items():
        if msg.startswith(f"{param} = "):
            return option + msg[len(param) :]
    return msg


def _input_errors():
    """The exception classes that mean bad input (exit 2)."""
    from qrm_toolchain.formats.model_file import ModelFileError
    from qrm_toolchain.formats.outputs import OutputError
    from qrm_toolchain.runtime.control.options import ControllerConfigError
    from qrm_toolchain.runtime.export.run_file import RunFileError
    from qrm_toolchain.runtime.simulation.mission import MissionError
    from qrm_toolchain.runtime.sweep.spec import SweepError

    return (MissionError, ModelFileError, ControllerConfigError, SweepError, OutputError, RunFileError)


def _failure(e: BaseException) -> int:
    """One line for a failure no subcommand handled, and its exit status."""
    from qrm_toolchain.runtime.model.cache import CompileError, CompilerNotFound

    if isinstance(e, SystemExit):  # argparse: its line is printed already
        return e.code if isinstance(e.code, int) else 2
    if isinstance(e, KeyboardInterrupt):
        _error("interrupted (SIGINT); nothing half-written is left")
        return 130
    if isinstance(e, MemoryError):
        _error("out of memory (try a shorter --duration or fewer --workers)")
        return 1
    if isinstance(e, (CompilerNotFound, CompileError)):  # the system refusing: one line, exit 1
        _error(e)
        return 1
    if isinstance(e, OSError):
        where = f": {e.filename!r}" if getattr(e, "filename", None) else ""
        _error(f"cannot complete ({e.strerror or e}{where}); nothing half-written is left")
        return 1
    if isinstance(e, Exception):  # an internal error is one line too
        _error(f"internal error ({type(e).__name__}: {e}); QRM_DEBUG=1 shows the traceback")
        return 1
    raise e
