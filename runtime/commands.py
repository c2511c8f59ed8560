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
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

PROG = "qrm"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2 (argparse prints usage too)
        print(f"{PROG}: error: {message}", file=sys.stderr)
        sys.exit(2)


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


def add_commands(sub) -> None:
    """The runtime subcommands on an argparse subparsers object (made with parser_class=_Parser),
    in the order ``--help`` lists them."""
    _add_simulate(sub)
    _add_figures(sub)
    _add_sweep(sub)
    _add_inspection_commands(sub)
    _add_export_controller(sub)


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
    s.add_argument("--method", choices=("rk4", "etd4"), help="integrator (default: the mission's)")
    s.add_argument(
        "--model",
        type=_path("--model"),
        help="model file or generated directory the mission runs on "
        "(default: the mission's `model`, or models/paper.toml)",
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
    w.add_argument("spec", help="a sweep spec .toml path or a shipped spec's name (e.g. mission1-mc)")
    w.add_argument("--out", type=_path("--out"), help="output directory (default out/sweeps/<spec name>)")
    w.add_argument(
        "--executor",
        default="processes",
        choices=("processes", "threads", "dask"),
        help="where runs execute (default: 2 local processes)",
    )
    w.add_argument("--workers", type=_count("--workers"), default=2, help="worker count (default 2)")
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
        help="model file or generated directory (default: the mission's `model`, or models/paper.toml)",
    )
    e.add_argument(
        "--mission",
        default="point-stabilization",
        help="the mission whose [controller] gains are compiled in (default point-stabilization)",
    )
    e.add_argument("--float32", action="store_true", help="float instead of double (microcontrollers)")


def _add_inspection_commands(sub) -> None:
    sub.add_parser(
        "missions",
        help="list the shipped missions, one line each",
        description="The shipped missions (name, model, duration, description); `qrm simulate NAME` runs one.",
    )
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
        help="model file or generated directory (default: the shipped models/paper.toml)",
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
        help="model file or generated directory (default: the shipped models/paper.toml)",
    )
    x.add_argument("--out", required=True, type=_path("--out"), metavar="FILE.xml", help="the MJCF file to write")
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
    a.add_argument("--no-progress", action="store_true", help="no progress bar (one is drawn on a terminal only)")


def _parser():
    """``python -m qrm_toolchain.runtime``: the runtime commands without the ``qrm`` prefix."""
    p = _Parser(prog="python -m qrm_toolchain.runtime", description="The runtime commands of qrm (see `qrm --help`).")
    add_commands(p.add_subparsers(dest="cmd", required=True, parser_class=_Parser, metavar="COMMAND"))
    return p


def _export_controller(a) -> int:
    from qrm_toolchain.runtime.export.controller_c import ExportError, export

    try:
        if a.out.exists() and not a.out.is_dir():
            from qrm_toolchain.formats.outputs import OutputError

            raise OutputError(f"--out = {str(a.out)!r}: exists and is not a directory")
        paths = export(a.out, mission=a.mission, model=a.model, float32=a.float32)
    except _input_errors() as e:
        _error(e)
        return 2
    except (ExportError, FileNotFoundError) as e:
        _error(e)
        return 1
    for pth in paths:
        print(f"  wrote {pth}")
    return 0


def _count(name):
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be an integer >= 1") from None
        if v < 1 or v > 4096:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be an integer in [1, 4096]")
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


def _error(msg: str) -> None:
    print(f"{PROG}: error: {' '.join(str(msg).split())}", file=sys.stderr)


def _input_errors():
    """The exception classes that mean bad input (exit 2)."""
    from qrm_toolchain.formats.model_file import ModelFileError
    from qrm_toolchain.formats.outputs import OutputError
    from qrm_toolchain.runtime.control.options import ControllerConfigError
    from qrm_toolchain.runtime.export.run_file import RunFileError
    from qrm_toolchain.runtime.simulation.mission import MissionError
    from qrm_toolchain.runtime.sweep.spec import SweepError

    return (MissionError, ModelFileError, ControllerConfigError, SweepError, OutputError, RunFileError)


def _simulate(a) -> int:
    from qrm_toolchain.formats.terminal import activity
    from qrm_toolchain.runtime.simulation.overrides import prepare
    from qrm_toolchain.runtime.simulation.run import simulate
    from qrm_toolchain.runtime.sweep.output import check_output_dir

    fields = {
        "duration": "--duration",
        "dt": "--dt",
        "method": "--method",
        "params": "--params",
        "model": "--model",
        "name": "mission name",
    }
    try:
        kw = dict(duration=a.duration, dt=a.dt, params=a.params, method=a.method, model=a.model)
        if a.params is not None and not a.params.is_file():
            from qrm_toolchain.runtime.simulation.mission import MissionError

            raise MissionError(f"--params = {str(a.params)!r}: no such model file")
        with activity("checking the mission (a new model is derived once, then cached)", not a.no_progress):
            P = prepare(a.mission, fields=fields, **kw)  # every check, before DIR is created
        mission = P.mission
        check_output_dir(a.out)  # fail before simulating, not after
        res = simulate(a.mission, progress=not a.no_progress, **kw)
    except _input_errors() as e:
        _error(e)
        return 2
    try:
        paths = res.save(a.out, figures=not a.no_figures)
    except OSError as e:
        _error(
            f"--out = {str(a.out)!r}: cannot write the run's files ({e.strerror or e}); nothing of this run was written"
        )
        return 1
    m = res.metrics
    print(_run_line(res, mission.controller.saturation))
    for line in m.get("joint_limit_violations", ()):
        print(f"  joint limits: {line}")
    for pth in paths:
        print(f"  wrote {pth}")
    if m["status"] != "completed":
        where = "the run" if str(m["status"]).startswith("missed") else "the partial run"
        _error(f"{res.mission}: {m['status']} ({where} is in {a.out})")
        return 1
    return 0


def _run_line(res, saturation: bool) -> str:
    """`qrm simulate`'s summary: status, final errors, wall time, time spent over the limits."""
    import numpy as np

    m = res.metrics
    lim = res["limits"]

    def num(k):
        v = m.get(k)
        return float("nan") if v is None else v

    return (
        f"{res.mission}: {m['status']}, final CoM error {num('final_com_error'):.4f} m, "
        f"EE error {num('final_ee_error'):.4f} m, wall {m['wall_time_s']:.3f} s, "
        f"rotor limits exceeded {np.count_nonzero(lim[:, 0]) * m['dt']:.3f} s, "
        f"joint limits {np.count_nonzero(lim[:, 1]) * m['dt']:.3f} s"
        f"{' (saturated)' if saturation else ' (not applied: saturation = false)'}"
    )


def _figures(a) -> int:
    from qrm_toolchain.formats import outputs as _fs
    from qrm_toolchain.runtime.export.figures import plot_run
    from qrm_toolchain.runtime.export.run_file import RunFileError, load_run

    if not a.dir.is_dir() or not (runs := sorted(Path(a.dir).glob("*.npz"))):
        _error(f"dir = {str(a.dir)!r}: no <mission>.npz runs there (write them with `qrm simulate MISSION --out DIR`)")
        return 2
    try:
        names = []
        for npz in runs:  # every run checked before anything is plotted
            manifest = npz.with_name(npz.stem + _fs.MANIFEST_SUFFIX)
            # the data must be one complete run; its figures are what is re-plotted here.
            # verify_manifest refuses members outside DIR or not regular files, unread.
            if os.path.lexists(manifest) and (
                why := _fs.verify_manifest(manifest, skip=lambda r: r.startswith("figures/"))
            ):
                raise RunFileError(f"{npz}: not a complete run ({why}; rerun the mission)")
            arrays = load_run(npz)
            names.append(str(arrays["mission"]) if "mission" in arrays else npz.stem)
            _fs.output_path(a.dir, names[-1], ".npz", f"{npz}: mission")
        for npz, name in zip(runs, names):
            with _fs.Unit(a.dir, name, field="mission", keep_others=True) as u:
                for p in plot_run(npz, u.stage_dir("figures")):
                    u.add(f"figures/{p.name}")
            for pth in u.paths:
                print(f"  wrote {pth}")
    except _input_errors() as e:
        _error(e)
        return 2
    return 0


def _sweep(a) -> int:
    from qrm_toolchain.runtime.sweep.campaign import SweepInterrupted, main_sweep

    try:
        summary, paths, wall = main_sweep(
            a.spec, a.out, a.executor, a.workers, progress=not a.no_progress, resume=a.resume
        )
    except SweepInterrupted as e:
        _error(e)
        return 130
    except _input_errors() as e:
        _error(e)
        return 2
    n = sum(g["runs"] for g in summary["groups"])
    crashes = sum(g["crashes"] for g in summary["groups"])
    print(f"{summary['spec']}: {n} runs in {wall:.1f} s ({a.executor}, {a.workers} workers), {crashes} crashed")
    for g in summary["groups"]:
        f = g["final_ee_error"]
        print(
            f"  {g['scenario']:>16} {g['controller']:>12}: success {100 * g['success_rate']:5.1f} %, "
            f"final EE error p50 {_metres(f['p50'])} m, p95 {_metres(f['p95'])} m, crashes {g['crashes']}"
        )
    for pth in paths:
        print(f"  wrote {pth}")
    return 0


def _missions(a) -> int:
    from qrm_toolchain.runtime.simulation import mission as missions

    try:
        rows = [missions.load(name) for name in missions.names()]  # each checked as `simulate` would
    except _input_errors() as e:
        _error(e)
        return 2
    width = max(len(m.name) for m in rows)
    for m in rows:
        model = Path(m.model).stem if m.model else "paper"
        print(f"{m.name:<{width}}  {model:<12} {m.duration:6.1f} s  {m.description}")
    return 0


def _model(a) -> int:
    from qrm_toolchain.formats import model_file as MF

    try:
        mdl = MF.load(_model_file(a.model))
    except _input_errors() as e:
        _error(e)
        return 2
    for line in model_summary(mdl):
        print(line)
    return 0


def _model_file(model) -> Path | None:
    """The model file behind a `model` argument: a file, or a generated directory's."""
    if model is not None and Path(model).is_dir():
        from qrm_toolchain.runtime.model.shared import shared_model

        return shared_model(model).model_file
    return model


def model_summary(mdl) -> list[str]:
    """`qrm model`: the bodies, joints and parameters of a model, its mass and hover thrust."""
    links = [j for j in mdl.joints if j.link is not None]
    total = mdl.mass + sum(j.link.mass for j in links)
    hover = total * mdl.gravity
    act = mdl.actuators
    w_hover = math.sqrt(hover / (4 * act.thrust_coefficient))
    out = [
        f"model {mdl.name} ({mdl.source})",
        f"  coordinates ({mdl.nq}): {', '.join(mdl.coordinate_names)}",
        f"  bodies ({1 + len(links)}): quadrotor {mdl.mass:g} kg"
        + "".join(f", link on {j.name} {j.link.mass:g} kg" for j in links),
    ]
    out.append(f"  joints ({len(mdl.joints)}):")
    for j in mdl.joints:
        carried = f"link {j.link.mass:g} kg, CoM {list(j.link.com)} m" if j.link else "massless frame"
        out.append(f"    {j.name:<12} axis {list(j.axis)}, origin {list(j.origin)} m, {carried}")
        if j.limits is not None:
            out.append(f"    {'':<12} limits: {joint_limits_text(j.limits, act.max_joint_torque)}")
    out += [
        f"  end effector: {list(mdl.end_effector)} m in the last joint's frame",
        f"  parameters ({len(mdl.param_names)}): {', '.join(mdl.param_names)}",
        f"  total mass: {total:g} kg; hover thrust m g = {hover:.4g} N "
        f"({hover / 4:.4g} N per rotor, {w_hover:.4g} rad/s of {act.max_rotor_speed:g} max)",
    ]
    return out


def joint_limits_text(lim, default_torque: float) -> str:
    """A joint's [arm.joints.limits] on one line; without an effort, the torque limit in force."""
    parts = []
    if lim.lower is not None:
        parts.append(f"position [{lim.lower:g}, {lim.upper:g}] rad")
    parts.append(
        f"effort {lim.effort:g} N m"
        if lim.effort is not None
        else f"effort {default_torque:g} N m ([actuators] max_joint_torque)"
    )
    if lim.velocity is not None:
        parts.append(f"velocity {lim.velocity:g} rad/s")
    return ", ".join(parts)


def _export_mjcf(a) -> int:
    from qrm_toolchain.runtime.export.mjcf import write_mjcf

    try:
        path = write_mjcf(a.model, out=a.out)
    except (*_input_errors(), ValueError) as e:
        _error(e)
        return 2
    print(f"  wrote {path}")
    print(f"  view it: python -m mujoco.viewer --mjcf {path}")
    return 0


def _animate(a) -> int:
    from qrm_toolchain.formats.terminal import bar
    from qrm_toolchain.runtime.export.animation import animate

    try:
        with bar(0, "animate", "frame", requested=not a.no_progress) as b:

            def tick(done, total):
                b.total = total
                b.update(done - b.n)

            fps = {} if a.fps is None else {"fps": a.fps}
            path = animate(
                a.run,
                a.out,
                progress=tick,
                model=a.model,
                notice=lambda line: print(f"{PROG}: note: {line}", file=sys.stderr),
                **fps,
            )
    except (*_input_errors(), ValueError) as e:
        _error(e)
        return 2
    print(f"  wrote {path}")
    return 0


def _metres(v) -> str:
    return "  n/a" if v is None else f"{v:.3f}"


def run(a) -> int:
    """Run one parsed runtime command; every failure is one line and a status (module docstring)."""
    try:
        return {
            "simulate": _simulate,
            "figures": _figures,
            "sweep": _sweep,
            "missions": _missions,
            "model": _model,
            "export-mjcf": _export_mjcf,
            "animate": _animate,
            "export-controller": _export_controller,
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


if __name__ == "__main__":
    sys.exit(main())
