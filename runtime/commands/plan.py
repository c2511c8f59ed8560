"""``qrm plan MISSION --out DIR``: a mission's trajectory optimized (runtime.planning), written as
DIR/plan.npz, plan.json and figures.  A bad option is one line and exit 2; an infeasible plan
one line naming the constraint and the time where it binds, exit 1; nothing written then."""

from __future__ import annotations

from .errors import _error


def _plan(a) -> int:
    from qrm_toolchain.formats.outputs import OutputError, check_output_dir
    from qrm_toolchain.runtime.planning.options import InfeasiblePlan, PlanError, plan_options
    from qrm_toolchain.runtime.planning.output import write_plan
    from qrm_toolchain.runtime.planning.plan import plan
    from qrm_toolchain.runtime.simulation.mission import MissionError, load

    overrides = {k: v for k in OPTIONS if (v := getattr(a, k, None)) is not None}
    try:
        check_output_dir(a.out, create=False)  # refused before the solve, nothing made
        m = load(a.mission)
        opts = plan_options(m.data.get("plan"), src=m.source)
        opts = plan_options(overrides, src="qrm plan", base=opts)
        result = plan(m, opts)
    except InfeasiblePlan as e:
        _error(e)
        return 1
    except (PlanError, MissionError, OutputError) as e:
        _error(e)
        return 2
    paths = write_plan(result, a.out, figures=not a.no_figures)
    r = result.report()
    print(
        f"{r['mission']}: {r['status']} in {r['iterations']} iterations, {r['solve_time_s']:.2f} s "
        f"(build {r['build_time_s']:.2f} s), max violation {r['max_constraint_violation']:.2g}, "
        f"waypoint errors <= {max(r['waypoint_errors_m']):.2g} m -> {a.out} ({len(paths)} files)"
    )
    return 0


OPTIONS = ("step", "effort", "smoothness", "velocity", "tolerance", "solver", "max_iterations", "horizon")


def add_plan(sub, path_type) -> None:
    """The ``plan`` subcommand's arguments (values are checked by runtime.planning.options)."""
    s = sub.add_parser(
        "plan",
        help="optimize a mission's trajectory under the rotor and joint limits, write DIR/plan.npz, .json",
        description="Direct multiple shooting on the generated model: the mission's end-effector waypoints "
        "at their times, rotor speeds in [0, max], joint and torque limits; cost: effort and input rates "
        "(docs/planning.md). Options override the mission's [plan] table.",
    )
    s.add_argument("mission", help="a shipped mission's name or a mission .toml path")
    s.add_argument("--out", required=True, type=path_type("--out"), help="output directory")
    for k in ("step", "effort", "smoothness", "velocity", "tolerance"):
        s.add_argument(f"--{k}", type=float, help=f"plan.{k} (docs/planning.md)")
    s.add_argument("--solver", help="plan.solver: ipopt (default), fatrop, sqpmethod")
    s.add_argument("--max-iterations", dest="max_iterations", type=int, help="plan.max_iterations")
    s.add_argument("--horizon", help='plan.horizon: "mission" (its duration, default) or "waypoints"')
    s.add_argument("--no-figures", action="store_true", help="skip the PNGs")
