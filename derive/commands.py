"""The derive commands: ``qrm derive check|generate|from-urdf|from-mjcf`` (also ``python -m
qrm_toolchain.derive``).

check      prove the model's lemmas (derive.lemmas), one line each, write lemmas.json
           (generated/ or --out), exit 1 if any fails.
generate   render templates/ into generated/ or --out DIR (derive.codegen).
from-urdf  convert a URDF into a model file (derive.urdf, derive.conversion).
from-mjcf  convert an MJCF into a model file (derive.mjcf, derive.conversion).

Every failure is one line on stderr: exit 2 for bad input (a model file, a URDF, a default
output that would write into the installed package or into another model's generated set:
pass --out), 1 for a failure of the run or the system (a lemma, any OSError in writing, a
full disk), 130 on SIGINT.  Every write is atomic (formats.files): a failed one leaves the
output as it was.
"""

from __future__ import annotations

import argparse
import os
import sys

from qrm_toolchain.formats.model_file import ModelFileError
from qrm_toolchain.formats.resources import OutputRefused

from .conversion.tree import UrdfError  # stdlib and numpy: yourdfpy and mujoco are imported only to read

PROG = "qrm derive"


def add_commands(sub) -> None:
    """The derive subcommands on an argparse subparsers object."""
    common = dict(formatter_class=argparse.RawDescriptionHelpFormatter)
    c = sub.add_parser(
        "check",
        help="prove the model's lemmas symbolically, write lemmas.json",
        description="Derive the model with symbolic masses, inertias and lengths and prove "
        "each structural lemma (docs/verification.md); one line per lemma; "
        "exit 1 if any fails.",
        **common,
    )
    g = sub.add_parser(
        "generate",
        help="derive the model and write its generated set (C, CasADi, layout)",
        description="Derive the model, check every kernel against the derivation, and "
        "render templates/ into the generated set (generated/ by default).",
        **common,
    )
    for p, what in ((c, "lemmas.json"), (g, "the generated set")):
        p.add_argument(
            "--model", default=None, metavar="MODEL", help="a shipped model's name or a model file (default: paper)"
        )
        p.add_argument(
            "--out",
            default=None,
            metavar="DIR",
            help=f"directory for {what} (default: the package's generated/, in a checkout and for "
            "the model it belongs to only)",
        )
        p.add_argument("--no-progress", action="store_true", help="no progress bar (one is drawn on a terminal only)")
    c.add_argument(
        "--technique",
        choices=("exact", "randomised"),
        default=None,
        help="exact normal form or the randomised identity test (default: exact up to 2 joints whose "
        "structure is short rationals, docs/verification.md)",
    )
    g.add_argument("--if-stale", action="store_true", help="only rewrite the files that differ from a fresh render")
    for cmd, kind, reader in (("from-urdf", "URDF", "yourdfpy"), ("from-mjcf", "MJCF", "MuJoCo's loader")):
        u = sub.add_parser(
            cmd,
            help=f"convert a {kind} (root link/body: the quadrotor) into a model file",
            description=f"Read a {kind} with {reader} and write the equivalent model file "
            + ("(docs/model-file.md, 'From a URDF')." if kind == "URDF" else "(docs/model-file.md, 'From an MJCF')."),
            **common,
        )
        _conversion_options(u, kind)


def _conversion_options(u, kind) -> None:
    u.add_argument(
        "description",
        metavar=f"{kind}_FILE",
        help="the arm's description (its root is the quadrotor body unless --base/--base-mass)",
    )
    u.add_argument(
        "--end-effector",
        required=True,
        metavar="LINK[:x,y,z]",
        help="the link whose frame origin (or the point x,y,z in its frame, m) is the end effector",
    )
    u.add_argument("--out", required=True, metavar="MODEL.toml", help="model file to write")
    u.add_argument("--name", default=None, help="model name (default: the description's robot name)")
    u.add_argument(
        "--actuators",
        default=None,
        metavar="FILE",
        help="TOML file whose [actuators] table to copy (default: paper.toml's placeholders)",
    )
    u.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="make a joint fixed at VALUE (rad, m if prismatic; repeatable); joints off the arm "
        "are locked at 0 by default",
    )
    u.add_argument(
        "--base",
        default=None,
        metavar="VEHICLE_FILE",
        help="the quadrotor as its own description (.urdf, .xml): the arm hangs from its root",
    )
    u.add_argument(
        "--base-mass",
        type=float,
        default=None,
        metavar="KG",
        help="the quadrotor as numbers: its mass (with --base-inertia)",
    )
    u.add_argument(
        "--base-inertia",
        default=None,
        metavar="'IXX IYY IZZ [IXY IXZ IYZ]'",
        help="the quadrotor's inertia about its CoM, kg m^2 (with --base-mass)",
    )
    u.add_argument(
        "--mount",
        default=None,
        metavar="'X Y Z [R P Y]'",
        help="the arm root's pose on the vehicle's root frame (m, rad; URDF rpy; default 0)",
    )
    u.add_argument(
        "--snap-angles",
        type=float,
        default=None,
        metavar="TOL",
        help="fixed rotations within TOL rad of a multiple of pi/2 about each axis become exact "
        "(e.g. 1e-8 for 1.570796325; default: only the doubles' own rounding, 1e-14)",
    )


def run(args) -> int:
    """Run one parsed derive command; every failure becomes one line and a status."""
    try:
        return _run(args)
    except BrokenPipeError:
        raise  # the caller exits quietly
    except KeyboardInterrupt:
        print(f"{PROG}: error: interrupted (SIGINT); nothing half-written is left", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"{PROG}: error: out of memory", file=sys.stderr)
        return 1
    except OSError as e:
        where = f": {e.filename!r}" if getattr(e, "filename", None) else ""
        print(
            f"{PROG}: error: cannot complete ({e.strerror or e}{where}); nothing half-written is left", file=sys.stderr
        )
        return 1
    except Exception as e:  # noqa: BLE001 -- an internal error is one line too
        if os.environ.get("QRM_DEBUG"):
            raise
        print(
            f"{PROG}: error: internal error ({type(e).__name__}: {' '.join(str(e).split())}); "
            "QRM_DEBUG=1 shows the traceback",
            file=sys.stderr,
        )
        return 1


def _run(args) -> int:
    try:
        if args.cmd in ("from-urdf", "from-mjcf"):
            bad = _bad_out_file(args.out)
            if bad:
                print(f"{PROG}: error: --out = {args.out!r}: {bad}", file=sys.stderr)
                return 2
            from .conversion.command import ConversionOptions, read_any
            from .conversion.command import main as convert

            options = ConversionOptions(
                name=args.name,
                actuators=args.actuators,
                lock=args.lock,
                base=args.base,
                base_mass=args.base_mass,
                base_inertia=args.base_inertia,
                mount=args.mount,
                snap_angles=args.snap_angles,
            )
            return convert(read_any, args.description, args.end_effector, args.out, options)
        if args.model is not None:  # a shipped model's name or a path (formats.resources.shipped)
            from qrm_toolchain.formats.resources import shipped

            args.model = str(shipped("model", args.model, field="--model", error=ModelFileError))
        if args.out is not None:  # the runtime's one refusal of an --out directory, before the derivation
            from qrm_toolchain.formats.outputs import OutputError, check_output_dir

            try:
                check_output_dir(args.out, create=False)
            except OutputError as e:
                print(f"{PROG}: error: {e}", file=sys.stderr)
                return 2
        if args.cmd == "check":
            from .lemmas import main as check

            return check(model=args.model, out=args.out, technique=args.technique, progress=not args.no_progress)
        from .codegen import main as generate

        return generate(model=args.model, out=args.out, if_stale=args.if_stale, progress=not args.no_progress)
    except ModuleNotFoundError as e:
        if e.name in ("sympy", "jinja2", "yourdfpy", "mujoco"):
            print(
                f"{PROG}: error: {e.name} is not installed: the derivation needs the [derive] extra "
                "(pip install 'qrm-toolchain[derive]')",
                file=sys.stderr,
            )
            return 2
        raise
    except ModelFileError as e:
        print(f"{PROG}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except (UrdfError, OutputRefused) as e:
        print(f"{PROG}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2


def _bad_out_file(out) -> str:
    """Why --out cannot name a file to write ('' if it can): bad input (status 2), told
    before any work; a write that fails later (a full disk) is a failure of the system (1)."""
    from pathlib import Path

    p = Path(out)
    if p.is_dir():
        return "is a directory (name the model file to write)"
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        return f"its directory {str(parent)!r} does not exist"
    return ""


def main(argv=None) -> int:
    """``python -m qrm_toolchain.derive``: the same commands as ``qrm derive``."""
    from qrm_toolchain.formats.terminal import run_guarded

    ap = argparse.ArgumentParser(prog="python -m qrm_toolchain.derive", description=__doc__.splitlines()[0])
    add_commands(ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND"))
    return run_guarded(lambda: run(ap.parse_args(argv)))
