"""python -m runtime simulate MISSION --out DIR [--model FILE|DIR] [--duration S] [--dt S] [--method rk4|etd4]
                                  [--params FILE] [--no-figures]
python -m runtime figures DIR
python -m runtime sweep SPEC [--out DIR] [--executor processes|threads|dask] [--workers N]

Bad input: one line on stderr naming the field, the value and what is allowed;
exit status 2; no traceback.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # one line, status 2 (argparse prints usage too)
        print(f"python -m runtime: error: {message}", file=sys.stderr)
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


def _parser():
    p = _Parser(prog="python -m runtime", description="Closed-loop simulations of the paper's missions.")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    s = sub.add_parser("simulate", help="run a mission, write DIR/<mission>.npz, .json and figures")
    s.add_argument("mission", help="point-stabilization, pick-and-place, or a mission .toml path")
    s.add_argument("--out", required=True, type=Path, help="output directory")
    s.add_argument("--duration", type=_seconds("--duration"), help="simulated time, s (default: the mission's)")
    s.add_argument("--dt", type=_seconds("--dt"), help="integrator step = log interval, s")
    s.add_argument("--method", choices=("rk4", "etd4"), help="integrator (default: the mission's)")
    s.add_argument("--model", type=Path, help="model file or generated directory the mission runs on "
                   "(default: the mission's `model`, or models/paper.toml)")
    s.add_argument("--params", type=Path, help="model file with the plant's parameters (same chain as the model)")
    s.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    f = sub.add_parser("figures", help="re-plot DIR/figures from DIR/*.npz")
    f.add_argument("dir", type=Path)
    w = sub.add_parser("sweep", help="Monte Carlo robustness campaign from a sweeps/*.toml spec")
    w.add_argument("spec", help="a sweep spec path or a name in sweeps/ (e.g. mission1-mc)")
    w.add_argument("--out", type=Path, help="output directory (default out/sweeps/<spec name>)")
    w.add_argument("--executor", default="processes", choices=("processes", "threads", "dask"),
                   help="where runs execute (default: 2 local processes)")
    w.add_argument("--workers", type=_count("--workers"), default=2, help="worker count (default 2)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return p


def _count(name):
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be an integer >= 1") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} = {s!r}: must be an integer >= 1")
        return v
    return parse


def _simulate(a) -> int:
    import numpy as np
    from formats.model_file import ModelFileError
    from .controller import ControllerConfigError
    from .missions import MissionError, check_step, load
    from .simulation import resolve_params, simulate
    from .sweep import MAX_STEPS, SweepError, check_output_dir
    from .system import system
    try:
        mission = load(a.mission)
        if a.model is not None:
            if not a.model.exists():
                raise MissionError(f"--model = {str(a.model)!r}: no such model file or generated directory")
            mission = mission.for_model(a.model)
        if a.params is not None and not a.params.is_file():
            raise MissionError(f"--params = {str(a.params)!r}: no such model file")
        method = a.method or mission.method
        check_step(method, a.dt or mission.dt, "--dt" if a.dt is not None else "--dt (the mission's)")
        steps = (a.duration or mission.duration) / (a.dt or mission.dt)
        if steps > MAX_STEPS:
            raise MissionError(f"--duration = {a.duration or mission.duration!r}: duration / dt must be "
                               f"<= {MAX_STEPS} steps (the log holds every step)")
        try:
            S = system(mission.model)
        except ValueError as e:
            raise MissionError(str(e)) from None
        resolve_params(a.params, S)    # the model file is validated before DIR is created
        check_output_dir(a.out)        # fail before simulating, not after
        res = simulate(mission, duration=a.duration, dt=a.dt, params=a.params, method=a.method, progress=True)
    except (MissionError, ModelFileError, ControllerConfigError, SweepError) as e:

        print(f"python -m runtime: error: {e}", file=sys.stderr)
        return 2
    paths = res.save(a.out, figures=not a.no_figures)
    m = res.metrics
    lim = res["limits"]
    print(f"{res.mission}: {m['status']}, final CoM error {m.get('final_com_error', float('nan')):.4f} m, "
          f"EE error {m.get('final_ee_error', float('nan')):.4f} m, wall {m['wall_time_s']:.3f} s, "
          f"rotor limits exceeded {np.count_nonzero(lim[:, 0]) * m['dt']:.3f} s, "
          f"joint limits {np.count_nonzero(lim[:, 1]) * m['dt']:.3f} s"
          f"{' (saturated)' if mission.controller.saturation else ' (not applied: saturation = false)'}")
    for pth in paths:
        print(f"  wrote {pth}")
    return 0 if m["status"] == "completed" else 1


def _figures(a) -> int:
    from .figures import plot_run
    runs = sorted(Path(a.dir).glob("*.npz"))
    if not a.dir.is_dir() or not runs:
        print(f"python -m runtime: error: dir = {str(a.dir)!r}: no <mission>.npz runs there "
              f"(write them with `python -m runtime simulate MISSION --out DIR`)", file=sys.stderr)
        return 2
    for npz in runs:
        for pth in plot_run(npz, a.dir / "figures"):
            print(f"  wrote {pth}")
    return 0


def _sweep(a) -> int:
    from .sweep import SweepError, main_sweep
    try:
        summary, paths, wall = main_sweep(a.spec, a.out, a.executor, a.workers, progress=not a.no_progress)
    except SweepError as e:
        print(f"python -m runtime: error: {e}", file=sys.stderr)
        return 2
    n = sum(g["runs"] for g in summary["groups"])
    crashes = sum(g["crashes"] for g in summary["groups"])
    print(f"{summary['spec']}: {n} runs in {wall:.1f} s ({a.executor}, {a.workers} workers), {crashes} crashed")
    for g in summary["groups"]:
        f = g["final_ee_error"]
        print(f"  {g['scenario']:>16} {g['controller']:>12}: success {100 * g['success_rate']:5.1f} %, "
              f"final EE error p50 {f['p50']:.3f} m, p95 {f['p95']:.3f} m, crashes {g['crashes']}")
    for pth in paths:
        print(f"  wrote {pth}")
    return 0


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    return {"simulate": _simulate, "figures": _figures, "sweep": _sweep}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
