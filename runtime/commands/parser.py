"""The grammar of the runtime commands: the parser class (errors are one line, status 2),
the argument types (seconds, paths, counts, frame rates: each refusal names the option, the
value and what is allowed), and every subcommand's arguments, in the order ``--help`` lists
them."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .errors import PROG

MAX_COUNT = 4096  # --workers: more than any machine's cores, few enough to refuse a typo


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2 (argparse prints usage too)
        print(f"{PROG}: error: {one_mention(message)}", file=sys.stderr)
        sys.exit(2)


def one_mention(message: str) -> str:
    """argparse's line without its ``argument --x: `` prefix when the argument type's own
    message names the option already (``--x = '0': must be ...``): the option once."""
    head, sep, rest = message.partition(": ")
    if sep and head.startswith("argument "):
        name = head.removeprefix("argument ")
        if any(rest.startswith(f"{n} = ") for n in name.split("/")):
            return rest
    return message


def _seconds(name):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be a positive number of seconds") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be a positive number of seconds")
        return v

    return parse


def _path(name):
    def parse(s):
        if "\0" in s or not s:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be a path (non-empty, no NUL)")
        return Path(s)

    return parse


def _count(name):
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            v = 0
        if not 1 <= v <= MAX_COUNT:  # the same wording whatever is wrong with the value
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be an integer in [1, {MAX_COUNT}]")
        return v

    return parse


def _fps(name):
    def parse(s):
        try:
            v = float(s)
        except ValueError:
            v = math.nan
        if not (math.isfinite(v) and 0 < v <= 4096):
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be a number of frames per second in (0, 4096]")
        return v

    return parse


def _size(name):
    def parse(s):
        w, x, h = s.lower().partition("x")
        if not (x and w.isdigit() and h.isdigit()):
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be WIDTHxHEIGHT in pixels, e.g. 1280x720")
        return int(w), int(h)  # the range and evenness: animate's one-line ValueError

    return parse


def add_commands(sub) -> None:
    """The runtime subcommands on an argparse subparsers object (made with parser_class=_Parser),
    in the order ``--help`` lists them."""
    _add_simulate(sub)
    _add_figures(sub)
    _add_sweep(sub)
    _add_listings(sub)
    _add_model_commands(sub)
    _add_animate(sub)
    _add_export_controller(sub)
    from .plan import add_plan

    add_plan(sub, _path)


def _add_simulate(sub) -> None:
    s = sub.add_parser(
        "simulate",
        help="run a mission, write DIR/<mission>.npz, .json and figures",
        description="Run a mission through the compiled closed loop (the controller, the "
        "observer and the plant) and log every step.",
    )
    s.add_argument("mission", help="a shipped mission's name (`qrm missions` lists them) or a mission .toml path")
    s.add_argument("--out", required=True, type=_path("--out"), help="output directory")
    s.add_argument("--duration", type=_seconds("--duration"), help="simulated time, s (default: the mission's)")
    s.add_argument("--dt", type=_seconds("--dt"), help="integrator step = log interval, s")
    # integrators.METHODS as a literal: importing it loads CasADi for every `qrm --help` (a test ties the two)
    s.add_argument("--method", choices=("rk4", "etd4"), help="integrator (default: the mission's)")
    s.add_argument(
        "--model",
        type=_path("--model"),
        help="a shipped model's name (`qrm models`), a model file or a generated directory the mission runs on "
        "(default: the mission's `model`, or the paper's)",
    )
    s.add_argument(
        "--params", type=_path("--params"), help="model file with the plant's parameters (same chain as the model)"
    )
    s.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    s.add_argument("--no-progress", action="store_true", help="no progress bar (one is drawn on a terminal only)")


def _add_figures(sub) -> None:
    f = sub.add_parser(
        "figures",
        help="re-plot DIR/figures from DIR/*.npz",
        description="Re-plot the figures of every logged run in DIR.",
    )
    f.add_argument("dir", type=_path("dir"), help="a directory written by `qrm simulate --out DIR`")


def _add_sweep(sub) -> None:
    w = sub.add_parser(
        "sweep",
        help="Monte Carlo robustness campaign from a sweep spec",
        description="Draw the spec's runs, execute them on an executor, journal each "
        "finished run in DIR/runs.csv and summarise (docs/robustness.md).",
    )
    w.add_argument("spec", help="a shipped spec's name (`qrm sweeps` lists them) or a sweep spec .toml path")
    w.add_argument("--out", type=_path("--out"), help="output directory (default out/sweeps/<spec name>)")
    w.add_argument(
        "--executor",
        default="processes",
        choices=("processes", "threads", "dask"),
        help="where runs execute (default: local processes)",
    )
    w.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="with --executor dask: a running Dask scheduler (tcp://HOST:PORT) whose workers need no shared "
        "file system (default: $DASK_SCHEDULER_ADDRESS; neither: a Dask cluster on this machine)",
    )
    w.add_argument(
        "--workers",
        type=_count("--workers"),
        default=None,
        help="worker count (default: as many as the CPUs this process may use, its CPU affinity)",
    )
    w.add_argument("--no-progress", action="store_true", help="no progress bar on stderr (shown on a terminal only)")
    w.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted sweep of the same spec and seed in DIR: skip the runs DIR/runs.csv already holds",
    )


def _add_export_controller(sub) -> None:
    e = sub.add_parser(
        "export-controller",
        help="write the controller alone as freestanding C99 (qrm_controller.{h,c} and its CasADi code)",
        description="Write the controller and observer of a mission as freestanding C99 "
        "for a flight computer (docs/c-controller.md).",
    )
    e.add_argument("--out", required=True, type=_path("--out"), help="output directory (created)")
    e.add_argument(
        "--model",
        type=_path("--model"),
        help="a shipped model's name, a model file or a generated directory "
        "(default: the mission's `model`, or the paper's)",
    )
    e.add_argument(
        "--mission",
        default="point-stabilization",
        help="the mission whose [controller] gains are compiled in (default point-stabilization)",
    )
    e.add_argument("--float32", action="store_true", help="float instead of double (microcontrollers)")


def _add_listings(sub) -> None:
    sub.add_parser(
        "missions",
        help="list the shipped missions, one line each",
        description="The shipped missions (name, model, duration, description); `qrm simulate NAME` runs one.",
    )
    sub.add_parser(
        "models",
        help="list the shipped models, one line each",
        description="The shipped models (name, joints, total mass, joint names); `qrm model NAME` summarises one, "
        '`--model NAME` and a mission\'s `model = "NAME"` take the name.',
    )
    sub.add_parser(
        "sweeps",
        help="list the shipped sweep specs, one line each",
        description="The shipped sweep specs (name, mission, runs, description); `qrm sweep NAME` runs one.",
    )


def _add_model_commands(sub) -> None:
    m = sub.add_parser(
        "model",
        help="summarise a model: bodies, joints, parameters, mass, hover thrust",
        description="Read and check a model file (or a generated directory's) and summarise it.",
    )
    m.add_argument(
        "model",
        nargs="?",
        type=_path("model"),
        default=None,
        help="a shipped model's name (`qrm models`), a model file or a generated directory (default: paper)",
    )
    x = sub.add_parser(
        "export-mjcf",
        help="write a MuJoCo model (MJCF) of the robot with visual geometry",
        description="Write an MJCF whose dynamics equal the generated model, with massless "
        "visuals (rotor discs, link capsules, an end-effector site); view it with "
        "`python -m mujoco.viewer --mjcf FILE.xml` (docs/mjcf.md).",
    )
    x.add_argument(
        "model",
        nargs="?",
        type=_path("model"),
        default=None,
        help="a shipped model's name (`qrm models`), a model file or a generated directory (default: paper)",
    )
    x.add_argument("--out", required=True, type=_path("--out"), metavar="FILE.xml", help="the MJCF file to write")


def _add_animate(sub) -> None:
    a = sub.add_parser(
        "animate",
        help="render a logged run as a video (.mp4) or an animated GIF",
        description="Render a run written by `qrm simulate --out DIR` (DIR/<mission>.npz): "
        "the quadrotor, the arm, the end effector's path, the references and "
        "waypoints, a time stamp (docs/visualization.md).",
    )
    a.add_argument("run", type=_path("run"), metavar="RUN.npz", help="a logged run")
    a.add_argument(
        "--out",
        required=True,
        type=_path("--out"),
        metavar="FILE.mp4|FILE.gif",
        help="the video to write (.mp4 needs the [video] extra: imageio-ffmpeg)",
    )
    a.add_argument(
        "--fps",
        type=_fps("--fps"),
        default=None,
        help="frames per simulated second, > 0 (default: runtime.export.animation.DEFAULT_FPS, 30; "
        "at most runtime.export.animation.MAX_FRAMES frames)",
    )
    a.add_argument(
        "--model",
        type=_path("--model"),
        default=None,
        help="the run's model file or generated directory, for its rotor arm (default: the "
        "shipped model the run names; a run naming another file draws 0.25 m)",
    )
    a.add_argument(
        "--size",
        type=_size("--size"),
        default=None,
        metavar="WxH",
        help="frame size in pixels, even numbers (default: 640x480)",
    )
    view = a.add_mutually_exclusive_group()
    view.add_argument(
        "--follow",
        dest="follow",
        action="store_true",
        default=None,
        help="the view follows the vehicle, with a top-view map of the whole path (the default)",
    )
    view.add_argument(
        "--fixed", dest="follow", action="store_false", default=None, help="one fixed view holding the whole run"
    )
    a.add_argument("--no-progress", action="store_true", help="no progress bar (one is drawn on a terminal only)")


def _parser():
    """``python -m qrm_toolchain.runtime``: the runtime commands without the ``qrm`` prefix."""
    p = _Parser(prog="python -m qrm_toolchain.runtime", description="The runtime commands of qrm (see `qrm --help`).")
    add_commands(p.add_subparsers(dest="cmd", required=True, parser_class=_Parser, metavar="COMMAND"))
    return p
