"""python -m runtime simulate MISSION --out DIR [--duration S] [--dt S] [--params FILE] [--no-figures]
python -m runtime figures DIR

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
    s.add_argument("--params", type=Path, help="model file of the plant (default models/paper.toml)")
    s.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    f = sub.add_parser("figures", help="re-plot DIR/figures from DIR/*.npz")
    f.add_argument("dir", type=Path)
    return p


def _simulate(a) -> int:
    from derive.model_file import ModelFileError
    from .missions import MissionError, load
    from .simulation import simulate
    try:
        mission = load(a.mission)
        if a.params is not None and not a.params.is_file():
            raise MissionError(f"--params = {str(a.params)!r}: no such model file")
        if a.dt is not None and a.dt > 1e-3:
            raise MissionError(f"--dt = {a.dt!r}: must be <= 0.001 s (the log interval; RK4 is unstable above ~0.87 ms)")
        res = simulate(mission, duration=a.duration, dt=a.dt, params=a.params, progress=True)
    except (MissionError, ModelFileError) as e:
        print(f"python -m runtime: error: {e}", file=sys.stderr)
        return 2
    paths = res.save(a.out, figures=not a.no_figures)
    m = res.metrics
    print(f"{res.mission}: {m['status']}, final CoM error {m['final_com_error']:.4f} m, "
          f"EE error {m['final_ee_error']:.4f} m, wall {m['wall_time_s']:.3f} s")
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


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    return _simulate(a) if a.cmd == "simulate" else _figures(a)


if __name__ == "__main__":
    sys.exit(main())
