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
3. The Crocoddyl anchor: the same OCP -- the same model (Pinocchio, built from the model file:
   a free-flyer base, the arm's joints at their origins and axes, the links' inertias), the
   same horizon, step, RK4, effort and velocity weights, the rotor thrusts through the same
   mixer (crocoddyl's thrusters at the rotor arm, drag/thrust torque ratio), the rotor and
   torque bounds (box-FDDP), the waypoints as costs (box-FDDP has no equality constraints:
   weight WAYPOINT_WEIGHT), the same initial guess (hover at the start) -- solved by box-FDDP;
   its time per iteration and per solve, and the waypoint error it reaches.  Crocoddyl has no
   input-rate cost, so both solve the OCP with smoothness = 0 for this comparison.

Same-run numbers, printed; nothing is written (the cold compile goes to a temporary cache).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from qrm_toolchain import runtime
from qrm_toolchain.runtime.model.params import load_model_file
from qrm_toolchain.runtime.planning.options import plan_options
from qrm_toolchain.runtime.simulation.mission import load

MISSION = "pick-and-place"
MISSIONS = (MISSION, "three-joint-pick-and-place")
TARGET_S = 5.0  # issue 24: qrm plan pick-and-place full solve
WAYPOINT_WEIGHT = 1e6  # Crocoddyl's waypoint cost weight (a penalty for the OCP's equality)
SHORT = """
name = "short"
duration = 3.0
[initial]
com = [0.0, 0.0, 1.0]
attitude = [0.0, 0.0, 0.2]
joints = [0.0, 0.5]
[disturbance]
locked = [0.0, 0.0, 0.0]
[reference]
kind = "waypoints"
end_effector = [[0.5, 0.0, 1.0], [0.5, 0.5, 1.2]]
times = [1.5, 3.0]
yaw = [0.0]
theta1 = [0.0]
theta2 = [0.0]
[plan]
step = 0.05
"""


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


# --------------------------------------------------------------------------- Crocoddyl


def pinocchio_model(m):
    """The model file m (formats Model) as a Pinocchio model with a free-flyer base and the
    end effector as frame "ee" (conventions of runtime/export/mjcf.py, as bench/run.py's)."""
    import pinocchio as pin

    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -m.gravity])
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(j, pin.Inertia(m.mass, np.zeros(3), np.asarray(m.inertia, float)), pin.SE3.Identity())
    for k, joint in enumerate(m.joints):
        origin = np.asarray(m.mount if k == 0 else joint.origin, float)
        placement = pin.SE3(np.eye(3), origin)
        j = model.addJoint(j, pin.JointModelRevoluteUnaligned(np.asarray(joint.axis, float)), placement, joint.name)
        if joint.link is not None:
            link = joint.link
            inertia = pin.Inertia(link.mass, np.asarray(link.com, float), np.asarray(link.inertia, float))
            model.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    for jid in range(1, model.njoints):
        model.addJointFrame(jid)
    last = model.getFrameId(m.joints[-1].name)
    frame = pin.Frame("ee", j, last, pin.SE3(np.eye(3), np.asarray(m.end_effector, float)), pin.FrameType.OP_FRAME)
    model.addFrame(frame)
    return model


def thrusters(act):
    """Remark 2's mixer as crocoddyl thrusters: rotor i at the arm on +y, +x, -y, -x (the rows
    [a arm, 0, -a arm, 0] and [0, -a arm, 0, a arm] of runtime.control.mixer.mixer_matrix), its
    yaw torque +-b/a per N (the row [b, -b, b, -b])."""
    import crocoddyl
    import pinocchio as pin

    fmax = act.thrust_coefficient * act.max_rotor_speed**2
    where = [(0.0, act.rotor_arm), (act.rotor_arm, 0.0), (0.0, -act.rotor_arm), (-act.rotor_arm, 0.0)]
    kinds = [crocoddyl.ThrusterType.CCW, crocoddyl.ThrusterType.CW] * 2
    ratio = act.drag_coefficient / act.thrust_coefficient
    return [
        crocoddyl.Thruster(pin.SE3(np.eye(3), np.array([x, y, 0.0])), ratio, kind, 0.0, fmax)
        for (x, y), kind in zip(where, kinds, strict=True)
    ]


def check_mixer(act, state, actuation, u) -> float:
    """|crocoddyl's generalized force - ours| at u: the body wrench [0 0 u_t; tau_b] and the
    joint torques of runtime.control.trim.thrust_map (the mapping checked, not assumed)."""
    from qrm_toolchain.runtime.control.trim import thrust_map

    data = actuation.createData()
    x = state.zero()
    actuation.calc(data, x, u)
    v = thrust_map(act) @ u[:4]
    want = np.r_[0.0, 0.0, v[0], v[1:4], u[4:]]
    return float(np.abs(np.asarray(data.tau) - want).max())


def dynamics_mismatch(model, state, actuation) -> float:
    """|crocoddyl's free forward dynamics - pinocchio.aba| at rest with a lopsided input: a
    crocoddyl wheel built against another Pinocchio ABI returns garbage (and crashes in solve)."""
    import crocoddyl
    import pinocchio as pin

    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
        state, actuation, crocoddyl.CostModelSum(state, actuation.nu)
    )
    d, x = dam.createData(), state.zero()
    u = np.r_[10.0, 12.0, 14.0, 16.0, np.full(actuation.nu - 4, 0.1)]
    dam.calc(d, x, u)
    ad = actuation.createData()
    actuation.calc(ad, x, u)
    data = model.createData()
    a = pin.aba(model, data, x[: model.nq], np.zeros(model.nv), np.asarray(ad.tau))
    return float(np.abs(np.asarray(d.xout) - a).max())


def crocoddyl_anchor(mission: str, h: float, weights: dict, plan) -> dict:
    import crocoddyl
    import pinocchio as pin

    m_ = load(mission)
    qm = runtime.load_model(m_.model, backend="casadi")
    mf = load_model_file(qm.model_file)
    act = mf.actuators
    model = pinocchio_model(mf)
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFloatingBaseThrusters(state, thrusters(act))
    nu = actuation.nu
    broken = dynamics_mismatch(model, state, actuation)
    if broken > 1e-9:
        return {
            "skipped": f"Crocoddyl's forward dynamics disagree with Pinocchio's aba by {broken:.3g} at "
            f"rest (pin {pin.__version__}, crocoddyl {crocoddyl.__version__}: its binary is not built "
            "for this Pinocchio); anchor skipped"
        }
    u_trim = plan.trim_input
    mixer_error = check_mixer(act, state, actuation, u_trim)
    fmax = act.thrust_coefficient * act.max_rotor_speed**2
    tmax = np.asarray(mf.joint_torque_limits, float)
    scale2 = np.r_[np.full(4, 1 / fmax**2), 1 / tmax**2]
    ee_id = model.getFrameId("ee")
    knots = {int(round(t / h)): p for t, p in zip(plan.waypoint_times, plan.waypoints, strict=True)}
    N = plan.u.shape[0]

    def action(k, terminal=False):
        costs = crocoddyl.CostModelSum(state, nu)
        if not terminal:
            r = crocoddyl.ResidualModelControl(state, u_trim)
            costs.addCost(
                "effort",
                crocoddyl.CostModelResidual(
                    state, crocoddyl.ActivationModelWeightedQuad(2 * weights["effort"] * scale2), r
                ),
                1.0,
            )
        vel = np.r_[np.zeros(model.nv), np.full(model.nv, 2 * weights["velocity"])]
        costs.addCost(
            "velocity",
            crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelWeightedQuad(vel), crocoddyl.ResidualModelState(state, state.zero(), nu)
            ),
            1.0,
        )
        if k in knots:
            r = crocoddyl.ResidualModelFrameTranslation(state, ee_id, np.asarray(knots[k]), nu)
            costs.addCost("waypoint", crocoddyl.CostModelResidual(state, r), WAYPOINT_WEIGHT / (1.0 if terminal else h))
        if terminal:
            rest = np.r_[np.zeros(model.nv), np.full(model.nv, WAYPOINT_WEIGHT)]
            costs.addCost(
                "rest",
                crocoddyl.CostModelResidual(
                    state,
                    crocoddyl.ActivationModelWeightedQuad(rest),
                    crocoddyl.ResidualModelState(state, state.zero(), nu),
                ),
                1.0,
            )
        diff = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
        if terminal:  # no step: the cost at x_N, unscaled
            return crocoddyl.IntegratedActionModelEuler(diff, 0.0)
        a = crocoddyl.IntegratedActionModelRK(diff, crocoddyl.RKType.four, h)
        a.u_lb, a.u_ub = np.r_[np.zeros(4), -tmax], np.r_[np.full(4, fmax), tmax]
        return a

    x0q = plan.x[0]
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(*x0q[3:6])).coeffs()  # ZYX Euler (roll, pitch, yaw)
    x0 = np.r_[x0q[0:3], quat, x0q[6 : qm.nq], np.zeros(model.nv)]
    # running model k holds the cost at x_k; a waypoint at the last knot is the terminal model's
    problem = crocoddyl.ShootingProblem(x0, [action(k) for k in range(N)], action(N, True))
    solver = crocoddyl.SolverBoxFDDP(problem)
    solver.th_stop = 1e-9
    xs, us = [x0] * (N + 1), [u_trim] * N
    t0 = time.perf_counter()
    solver.solve(xs, us, 500, False)
    wall = time.perf_counter() - t0
    data = model.createData()
    errs = []
    for k, target in knots.items():
        pin.framesForwardKinematics(model, data, solver.xs[k][: model.nq])
        errs.append(float(np.linalg.norm(data.oMf[ee_id].translation - target)))
    us_arr = np.array(solver.us)
    bound = max(0.0, float(-us_arr[:, :4].min()), float(us_arr[:, :4].max() - fmax))
    return {
        "iterations": solver.iter,
        "wall": wall,
        "per_iteration": wall / max(solver.iter, 1),
        "stop": solver.stop,
        "gap": solver.ffeas,
        "waypoint_error": max(errs),
        "bound_violation": bound,
        "mixer_error": mixer_error,
        "cost": solver.cost,
    }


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
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        print("  Crocoddyl: not installed (pip install crocoddyl): anchor skipped")
        return 0
    o = plan_options(load(MISSION).data.get("plan"), src=MISSION)
    w = {"effort": o.effort, "velocity": o.velocity}
    c = crocoddyl_anchor(MISSION, o.step, w, r["plan"])  # its start, trim, waypoints and horizon
    if "skipped" in c:
        print(f"  Crocoddyl: {c['skipped']}")
        return 0
    r0 = ours(MISSION, smoothness=0.0)
    print(
        f"  same OCP, smoothness 0: ours (ipopt) {r0['iterations']} iterations, {r0['solve_time_s']:.2f} s "
        f"({r0['per_iteration'] * 1e3:.0f} ms/iteration), waypoint error {max(r0['waypoint_errors_m']):.1e} m"
    )
    print(
        f"  Crocoddyl box-FDDP: {c['iterations']} iterations, {c['wall']:.2f} s ({c['per_iteration'] * 1e3:.1f} "
        f"ms/iteration), stop {c['stop']:.1e}, dynamics gap {c['gap']:.1e}, waypoint error "
        f"{c['waypoint_error']:.1e} m (penalty {WAYPOINT_WEIGHT:g}), thrust bound violation "
        f"{c['bound_violation']:.1e}; "
        f"mixer vs ours {c['mixer_error']:.1e}"
    )
    ratio = c["per_iteration"] / r0["per_iteration"]
    print(f"  per iteration: Crocoddyl / ours = {ratio:.3g}; per solve: {c['wall'] / r0['solve_time_s']:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
