"""A plan's options: the [plan] table of a mission file, or the same keys from the API/CLI.

  step = 0.1            s, the shooting interval (the waypoint times must be multiples of it)
  effort = 1.0          weight of |S (u - u*)|^2 (u* the hover trim; S: 1 / each input's limit)
  smoothness = 0.1      weight of |S du/dt|^2 (s^2)
  velocity = 0.01       weight of |qd|^2 (s^2 / m^2, per coordinate)
  tolerance = 0.0       m, each waypoint within this box half-width (0: equality)
  solver = "ipopt"      one of SOLVERS (docs/planning.md: measured)
  max_iterations = 300
  horizon = "mission"   "mission": up to the mission's duration; "waypoints": to the last waypoint

One validation function (``plan_options``) for the API, the CLI and the mission file: one
line naming the field, the value and what is allowed (PlanError).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from qrm_toolchain.formats import validation as V

SOLVERS = ("ipopt", "fatrop", "sqpmethod")
HORIZONS = ("mission", "waypoints")
MAX_STEP = 1.0  # s: RK4 on the attitude loop (periods of ~1 s) is no longer a model of it beyond
MIN_STEP = 1e-3  # s
MAX_WEIGHT = 1e6


class PlanError(ValueError):
    """A bad plan option or an infeasible plan: one line naming what, its value (or time) and why."""


class InfeasiblePlan(PlanError):
    """The solver found no trajectory meeting every constraint: the line names the constraint
    and the time where it binds (the command's exit status 1; a bad option is 2)."""


@dataclass(frozen=True)
class PlanOptions:
    step: float = 0.1
    effort: float = 1.0
    smoothness: float = 0.1
    velocity: float = 0.01
    tolerance: float = 0.0
    solver: str = "ipopt"
    max_iterations: int = 300
    horizon: str = "mission"


DEFAULTS = PlanOptions()


def plan_options(table: dict | None, src: str = "plan", base: PlanOptions = DEFAULTS) -> PlanOptions:
    """base with the keys of table (a mission's [plan], the CLI's or the API's overrides) checked."""
    table = {} if table is None else table
    names = tuple(f.name for f in fields(PlanOptions))
    V.check_keys(PlanError, src, "plan", table, (), names)
    out = {}
    for k in ("effort", "smoothness", "velocity"):
        if k in table:
            out[k] = V.number(PlanError, src, f"plan.{k}", table[k], nonneg=True, hi=MAX_WEIGHT, terse=True)
    if "step" in table:
        out["step"] = V.number(PlanError, src, "plan.step", table["step"], lo=MIN_STEP, hi=MAX_STEP, terse=True)
    if "tolerance" in table:
        out["tolerance"] = V.number(PlanError, src, "plan.tolerance", table["tolerance"], lo=0.0, hi=1.0, terse=True)
    for k, allowed in (("solver", SOLVERS), ("horizon", HORIZONS)):
        if k in table and table[k] not in allowed:
            V.fail(PlanError, src, f"plan.{k}", table[k], f"must be one of {', '.join(allowed)}")
        if k in table:
            out[k] = table[k]
    if "max_iterations" in table:
        it = table["max_iterations"]
        if isinstance(it, bool) or not isinstance(it, int) or not 1 <= it <= 10000:
            V.fail(PlanError, src, "plan.max_iterations", it, "must be an integer in [1, 10000]")
        out["max_iterations"] = it
    opts = replace(base, **out)
    if opts.effort == opts.smoothness == opts.velocity == 0:
        V.fail(PlanError, src, "plan.effort", 0.0, "effort, smoothness and velocity cannot all be 0 (no cost)")
    return opts
