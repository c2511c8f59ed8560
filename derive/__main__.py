"""python -m derive {check,generate} [--model FILE]

check     prove the paper's lemmas (derive.lemmas), print one line each, write
          generated/lemmas.json, exit 1 if any fails.
generate  render templates/ into generated/ (derive.codegen).
from-urdf convert a URDF into a model file (derive.urdf):
          python -m derive from-urdf ROBOT.urdf --end-effector LINK --out MODEL.toml
"""
from __future__ import annotations

import argparse
import os
import sys

from qrm_toolchain.formats.model_file import ModelFileError


def main(argv=None) -> int:
    """Every failure is one line on stderr: exit 2 for bad input (a model file, a URDF),
    1 for a failure of the run or the system (a lemma, a full disk), 130 on SIGINT."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("error: interrupted (SIGINT); nothing half-written is left", file=sys.stderr)
        return 130
    except MemoryError:
        print("error: out of memory", file=sys.stderr)
        return 1
    except OSError as e:
        where = f": {e.filename!r}" if getattr(e, "filename", None) else ""
        print(f"error: cannot complete ({e.strerror or e}{where}); nothing half-written is left", file=sys.stderr)
        return 1
    except Exception as e:            # noqa: BLE001 -- an internal error is one line too
        if os.environ.get("QRM_DEBUG"):
            raise
        print(f"error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
              "QRM_DEBUG=1 shows the traceback", file=sys.stderr)
        return 1


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("check", "generate"):
        sp = sub.add_parser(name)
        sp.add_argument("--model", default=None, help="model file (default models/paper.toml)")
        sp.add_argument("--out", default=None, help="output directory (default generated/)")
        if name == "check":
            sp.add_argument("--technique", choices=("exact", "randomised"), default=None,
                            help="exact normal form or the randomised identity test "
                                 "(default: exact up to 2 joints)")
        if name == "generate":
            sp.add_argument("--if-stale", action="store_true",
                            help="only rewrite when generated/ differs from a fresh render")
    fu = sub.add_parser("from-urdf", help="convert a URDF into a model file (derive/urdf.py)")
    fu.add_argument("urdf", help="the URDF (root link: the quadrotor body)")
    fu.add_argument("--end-effector", required=True, metavar="LINK",
                    help="the link whose frame origin is the end effector")
    fu.add_argument("--out", required=True, metavar="MODEL.toml", help="model file to write")
    fu.add_argument("--name", default=None, help="model name (default: the URDF robot name)")
    fu.add_argument("--actuators", default=None, metavar="FILE",
                    help="TOML file whose [actuators] table to copy (default: paper.toml's placeholders)")
    args = ap.parse_args(argv)
    if args.cmd == "from-urdf":
        from .urdf import UrdfError, main as from_urdf
        try:
            return from_urdf(args.urdf, args.end_effector, args.out, name=args.name,
                             actuators=args.actuators)
        except UrdfError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    try:
        if args.cmd == "check":
            from .lemmas import main as check
            return check(model=args.model, out=args.out, technique=args.technique)
        from .codegen import main as generate
        return generate(model=args.model, out=args.out, if_stale=args.if_stale)
    except ModelFileError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
