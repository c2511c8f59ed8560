"""``qrm``: one command for the toolchain.  Grammar: ``qrm COMMAND [ARGS] [--OPTIONS]``,
where a COMMAND names what it does to what its first argument names:

  qrm derive generate|check|from-urdf   derive, prove, generate (needs the [derive] extra)
  qrm simulate MISSION --out DIR        a closed-loop run, logged, with figures
  qrm figures DIR                       re-plot logged runs
  qrm sweep SPEC                        a Monte Carlo campaign
  qrm missions                          the shipped missions, one line each
  qrm models | sweeps                   the shipped models, sweep specs, one line each
  qrm model [MODEL]                     a model's bodies, joints, parameters, mass, hover thrust
  qrm export-mjcf [MODEL] --out F.xml   a MuJoCo model of the robot, to view
  qrm animate RUN.npz --out F.mp4|.gif  a video of a logged run
  qrm export-controller --out DIR       the controller as freestanding C99

``python -m qrm_toolchain.derive`` and ``python -m qrm_toolchain.runtime`` are aliases.
Exit status: 0 done, 2 bad input, 1 a failed run or a refusing system, 130 SIGINT,
141 stdout closed (quietly); every failure is one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

from . import __version__
from .formats.terminal import run_guarded
from .runtime import commands as runtime_commands

# The documentation site (mkdocs.yml; pyproject's Project-URLs name the same address).
DOCS_URL = "https://qrm-toolchain.readthedocs.io/"


class _UnbrokenURLs(argparse.HelpFormatter):
    """argparse's wrapping, without breaking a line inside an address at its hyphens."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        text = " ".join(text.split())
        return textwrap.fill(
            text, width, initial_indent=indent, subsequent_indent=indent, break_on_hyphens=False, break_long_words=False
        )


def parser() -> argparse.ArgumentParser:
    Parser = runtime_commands._Parser
    p = Parser(
        prog="qrm",
        description=__doc__.split("\n\n")[0].replace("``", "`"),
        epilog=f"`qrm COMMAND --help` describes each command. The documentation: {DOCS_URL} (built from docs/).",
        formatter_class=_UnbrokenURLs,
    )
    p.add_argument("--version", action="version", version=f"qrm {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser, metavar="COMMAND")
    d = sub.add_parser(
        "derive",
        help="derive, prove and generate a model (needs the [derive] extra)",
        description="The symbolic pipeline: derive a model's dynamics from its Lagrangian, "
        "prove its lemmas, generate its C and CasADi code, read a URDF.",
    )
    from .derive import commands as derive_commands  # imports no sympy until a command runs

    derive_commands.add_commands(
        d.add_subparsers(dest="derive_cmd", required=True, parser_class=Parser, metavar="COMMAND")
    )
    runtime_commands.add_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """The console script ``qrm``."""

    def go() -> int:
        try:
            a = parser().parse_args(argv)
        except SystemExit as e:  # --help, --version, or argparse's one-line error
            return e.code if isinstance(e.code, int) else 2
        if a.cmd == "derive":
            from .derive import commands as derive_commands

            a.cmd = a.derive_cmd
            return derive_commands.run(a)
        return runtime_commands.run(a)

    return run_guarded(go)


if __name__ == "__main__":
    sys.exit(main())
