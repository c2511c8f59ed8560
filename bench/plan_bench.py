"""`make bench`'s trajectory-optimization section (issue 24); alone: `python bench/plan_bench.py`.

1. `qrm plan pick-and-place` and `qrm plan three-joint-pick-and-place` (runtime.plan, the
   defaults of docs/planning.md), warm: the kernels already in the compile cache, as in every
   plan after the first (target <= 5 s for pick-and-place, converged, every constraint met to
   1e-6): solve time, iterations, ms per iteration, build time, the largest violation.
   Cold: the interval kernels generated and compiled into an empty cache (what the first plan
   of a model pays once).  Then pick-and-place with CasADi's own derivatives in its
   evaluator (`derivatives="casadi"`, the path before the compiled kernels): the same-run ratio.
2. The solvers CasADi ships, on one short mission (the same transcription): ipopt, fatrop
   (structure detection), sqpmethod + qrqp: status, iterations, time.
3. Crocoddyl is measured on the NMPC's OCP (bench/nmpc_bench.py, in its own venv:
   docs/nmpc-anchor.md), where its solvers and ours solve the same problem.

Same-run numbers, printed; nothing is written (the cold compile goes to a temporary cache).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # helpers (as bench/run.py)
from plan_fixtures import SHORT  # noqa: E402 -- after the sys.path line above

from qrm_toolchain import runtime  # noqa: E402
from qrm_toolchain.runtime.planning.options import plan_options
from qrm_toolchain.runtime.simulation.mission import load

MISSION = "pick-and-place"
MISSIONS = (MISSION, "three-joint-pick-and-place")
TARGET_S = 5.0  # issue 24: qrm plan pick-and-place full solve


def ours(mission, **kw) -> dict:
    t0 = time.perf_counter()
    try:
        p = runtime.plan(mission, **kw)
    except (ValueError, RuntimeError) as e:  # RuntimeError: the solver refused the problem (fatrop's structure)
        lines = [x for x in str(e).splitlines() if "structure" in x] or str(e).splitlines()
        return {"status": f"failed: {lines[0][:160]}", "wall": time.perf_counter() - t0}
    r = p.report()
    r["wall"] = time.perf_counter() - t0
    r["per_iteration"] = p.solve_time / max(p.iterations, 1)
    r["plan"] = p
    return r


def cold_compile(mission: str) -> float:
    """Seconds to generate and compile the mission's interval kernels into an empty cache
    (the model itself stays in the user's cache: only the kernels are cold)."""
    from qrm_toolchain.runtime.planning import kernels
    from qrm_toolchain.runtime.planning.plan import _Problem

    m = load(mission)
    pr = _Problem.of(m, plan_options(m.data.get("plan"), src=m.source))
    saved = os.environ.get("QRM_CACHE_DIR")
    with tempfile.TemporaryDirectory() as d:
        os.environ["QRM_CACHE_DIR"] = d
        kernels._LOADED.clear()
        try:
            t0 = time.perf_counter()
            kernels.compiled(pr.model, pr.actuators, pr.p)
            return time.perf_counter() - t0
        finally:
            kernels._LOADED.clear()
            if saved is None:
                del os.environ["QRM_CACHE_DIR"]
            else:
                os.environ["QRM_CACHE_DIR"] = saved


def report_line(r: dict) -> str:
    return (
        f"{r['status']}, {r['iterations']} iterations, solve {r['solve_time_s']:.2f} s "
        f"({r['per_iteration'] * 1e3:.0f} ms/iteration; build {r['build_time_s']:.2f} s), "
        f"{r['intervals']} intervals of {r['step_s']} s, max violation {r['max_constraint_violation']:.2g}"
    )


def warm_and_cold(mission: str) -> dict | None:
    ours(mission)  # the kernels into the user's cache (compiled here if they were not)
    r = ours(mission)
    if "plan" not in r:
        print(f"  qrm plan {mission}: {r['status']}")
        return None
    ok = r["converged"] and r["max_constraint_violation"] <= 1e-6
    target = ""
    if mission == MISSION:
        met = ok and r["solve_time_s"] <= TARGET_S
        target = f" -> target <= {TARGET_S:g} s converged to 1e-6: {'met' if met else 'NOT met'}"
    print(f"  qrm plan {mission} (warm): {report_line(r)}{target}")
    print(f"  qrm plan {mission} (cold): kernels generated and compiled in {cold_compile(mission):.1f} s, once")
    return r


def solvers(path: Path) -> list[tuple]:
    rows = []
    for s in ("ipopt", "fatrop", "sqpmethod"):
        r = ours(path, solver=s)
        rows.append((s, r.get("status"), r.get("iterations"), r.get("solve_time_s"), r.get("max_constraint_violation")))
    return rows


def main() -> int:
    print(f"plan bench ({', '.join(MISSIONS)}; same run)")
    results = {m: warm_and_cold(m) for m in MISSIONS}
    r = results[MISSION]
    if r is None:
        return 1
    v = ours(MISSION, derivatives="casadi")
    if "plan" in v:
        print(
            f"  qrm plan {MISSION}, CasADi's derivatives in its evaluator: {report_line(v)}; "
            f"compiled / evaluator solve time = {r['solve_time_s'] / v['solve_time_s']:.3f}"
        )
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "short.toml"
        path.write_text(SHORT, encoding="utf-8")
        for s, status, it, t, v in solvers(path):
            tt = "-" if t is None else f"{t:.2f} s"
            print(f"  solver {s:9s} (short mission, 60 intervals): {status}, {it} iterations, {tt}, violation {v}")
    # Crocoddyl: the NMPC's OCP, in its own venv (crocoddyl 3.2.1 needs pin 4.0.0's Model
    # layout; .venv's pin 4.1.0 gives it wrong accelerations): bench/nmpc_bench.py
    print("  Crocoddyl: the anchor is the NMPC's OCP, bench/nmpc_bench.py (its own venv, docs/nmpc-anchor.md)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
