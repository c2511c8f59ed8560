"""The paper's law, the NMPC and a planned reference side by side (issue 24, part 3): each
mission run under each law, one markdown table row per (mission, law) (docs/nmpc.md quotes it).

    .venv/bin/python bench/laws_compare.py [--plans DIR] [--missions a,b,...]

Laws: "ndobc" (the paper's, on the mission's reference), "nmpc" (law = "nmpc", same reference),
"planned + ndobc" and "planned + nmpc" (the mission's waypoints planned by `qrm plan` first, then
tracked; the NMPC takes the plan's states and inputs as its references, the feed-forward).
Metrics:
  final EE      |ee(T) - ee_ref(T)|, m
  peak EE       max |ee - ee_ref| over t >= SETTLE s (mission 1 starts 7.8 m away), m
  rotor limit   time any rotor's commanded speed is outside [0, w_max], s
  effort        RMS over time of the rotor thrusts over the hover thrust (1: hovering)
  CPU/step      NDOBC: the run's wall time over its 2-ms steps; NMPC: the median time of one
                control step (one real-time iteration and its measurement) per period
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from qrm_toolchain import runtime
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime.model.loading import load_model
from qrm_toolchain.runtime.model.params import parameters
from qrm_toolchain.runtime.planning.output import write_plan
from qrm_toolchain.runtime.simulation.mission import load as load_mission

MISSIONS = ("point-stabilization", "pick-and-place", "pick-and-place-payload", "three-joint-pick-and-place")
SETTLE = 5.0  # s


def planned_mission(name: str, plans: Path, out: Path) -> Path:
    """The mission file with its [reference] replaced by its plan (planned once into plans/)."""
    plan_dir = plans.resolve() / name
    if not (plan_dir / "plan.json").is_file():
        t0 = time.perf_counter()
        write_plan(runtime.plan(name), plan_dir, figures=False)
        print(f"# planned {name} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    text = data_path(f"missions/{name}.toml").read_text(encoding="utf-8")
    ref = re.search(r"^\[reference\]\n(.*?)(?=^\[)", text, flags=re.S | re.M)
    assert ref, name
    text = text.replace(ref.group(0), f'[reference]\nkind = "planned"\nplan = "{plan_dir}"\n\n')
    path = out / f"{name}-planned.toml"
    path.write_text(text, encoding="utf-8")
    return path


def metrics(r, hover_thrust: float, a: float) -> dict:
    A = r.arrays
    t = A["t"]
    e = np.linalg.norm(A["eta_ee"] - A["eta_ee_ref"], axis=1)
    dt = float(t[1] - t[0])
    f = a * A["rotor_speed_sq"]
    m = r.metrics
    if "nmpc_step_ms_median" in m:
        cpu = f"{m['nmpc_step_ms_median']:.2f} ms / period"
    else:
        cpu = f"{1e3 * m['wall_time_s'] / len(t):.3f} ms / step"
    return {
        "final EE (m)": f"{e[-1]:.4f}",
        "peak EE (m)": f"{e[t >= SETTLE].max():.4f}",
        "rotor limit (s)": f"{dt * np.count_nonzero(A['limits'][:, 0] > 0):.2f}",
        "effort": f"{np.sqrt(np.mean(np.sum(f**2, axis=1)) / (4 * hover_thrust**2)):.3f}",
        "CPU": cpu,
        "status": m["status"].split(" (")[0],
    }


def run(missions, plans: Path) -> list[tuple]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in missions:
            m = load_mission(name)
            model = load_model(m.model, backend="casadi")
            act = parameters(None, model).model.actuators
            hover = runtime.hover(m).u[:4].mean()
            variants = [("ndobc", m), ("nmpc", m)]
            try:
                pm = load_mission(planned_mission(name, plans, Path(tmp)))
                variants += [("planned + ndobc", pm), ("planned + nmpc", pm)]
            except Exception as e:  # noqa: BLE001 -- a plan that fails is reported, not fatal
                print(f"# {name}: no plan ({e})", file=sys.stderr)
            for law, mission in variants:
                ctrl = replace(mission.controller, law="nmpc" if law.endswith("nmpc") else "ndobc")
                r = runtime.simulate(mission, controller=ctrl)
                rows.append((name, law, metrics(r, hover, act.thrust_coefficient)))
                print(f"# {name:28s} {law:16s} {rows[-1][2]}", file=sys.stderr)
    return rows


def table(rows) -> str:
    keys = list(rows[0][2])
    out = ["| mission | law | " + " | ".join(keys) + " |", "|---|---|" + "---|" * len(keys)]
    out += [f"| {n} | {law} | " + " | ".join(v[k] for k in keys) + " |" for n, law, v in rows]
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=Path, default=Path("build/plans"))
    ap.add_argument("--missions", default=",".join(MISSIONS))
    args = ap.parse_args()
    print(table(run(args.missions.split(","), args.plans)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
