"""The NMPC's Crocoddyl anchor (issue 24, "Anchors"): the bench OCP of a spec file, solved by Crocoddyl.

Run with the Crocoddyl venv (bench/crocoddyl_env.sh), never the project's: it imports neither
qrm_toolchain nor .venv's pin 4.1.0 (crocoddyl 3.2.1 needs pin 4.0.0's ABI)::

    $(bash bench/crocoddyl_env.sh | cut -d' ' -f1) bench/crocoddyl_ocp.py SPEC.json [--threads 1]

Prints one JSON object: the equivalence errors against the spec's "check" point, the cost of
the same trajectories under the spec's and Crocoddyl's conventions, and per solver (BoxFDDP,
FDDP without the bounds, mim-solvers' CSQP) the time per iteration, the iterations and time
to converge, the final cost, bound violation and terminal errors, and the warm-started
one-iteration MPC step.  docs/nmpc-anchor.md reports the numbers and the mapping.

The model and the coordinate maps: bench/crocoddyl_spec.py.  The cost: the end-effector and
input residuals are the spec's exactly; the state residual is Pinocchio's difference (the
tangent-space log, ordered [p, R, theta, v_lin, omega, thetadot] like our x) with the spec's
weights index by index -- equal to the spec's (x - xbar) to first order at a level reference,
not beyond -- and Crocoddyl's RK4 integrates the running cost over the four stages
(h/6 (l1 + 2 l2 + 2 l3 + l4)) where the spec takes h l(x_k, u_k): the JSON's "cost_*" entries
price one trajectory both ways.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from crocoddyl_spec import (
    accel_ours,
    from_pin,
    pinocchio_model,
    read_model_file,
    rk4_ours,
    thruster_geometry,
    to_pin,
    validate_spec,
)

CONVERGE_MAXITER = 500
FIXED_ITERATIONS = 10
REFERENCE_TH_STOP = 1e-14  # the reference solution: BoxFDDP converged as far as it goes
CHECK_TOL = 1e-10  # --check-only: x' (relative), our-coordinate RK4 and ee (absolute) must agree to this
DU_TOLERANCES = (1e-2, 1e-4, 1e-6)  # max |u - u*| over the horizon, N and N m, descending
DU_MAXITER = {"boxfddp": 100, "fddp": 100, "csqp": 40}  # CSQP's inexact QPs stall above 1e-2
NEVER = 1e-300  # a stop tolerance never met (crocoddyl refuses 0)


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", type=Path, help="the OCP spec (JSON)")
    ap.add_argument("--model-file", type=Path, help="default: models/<spec model>.toml")
    ap.add_argument("--threads", type=int, default=1, help="OMP_NUM_THREADS and the problem's nthreads")
    ap.add_argument("--repeats", type=int, default=200, help="repeats of the fixed-iteration and MPC-step solves")
    ap.add_argument("--converge-repeats", type=int, default=50, help="repeats of the solves to convergence")
    ap.add_argument("--th-stop", type=float, default=1e-9, help="(Box)FDDP's stop: sum |Q_u|^2 below this")
    ap.add_argument("--kkt-tol", type=float, default=1e-4, help="CSQP's termination_tolerance (KKT inf-norm)")
    ap.add_argument("--solutions-out", type=Path, help="write the solutions in our coordinates (JSON) here")
    ap.add_argument("--check-only", action="store_true", help="the equivalence errors only; exit 1 above CHECK_TOL")
    args = ap.parse_args(argv)
    for name in ("threads", "repeats", "converge_repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')}: {getattr(args, name)}: must be >= 1")
    for name in ("th_stop", "kkt_tol"):
        if not getattr(args, name) > 0:
            ap.error(f"--{name.replace('_', '-')}: {getattr(args, name)}: must be > 0")
    return args


class Anchor:
    """The spec's OCP in Crocoddyl: state, actuation, the differential models, the problems."""

    def __init__(self, croc, pin, spec, mf, threads):
        self.croc, self.pin, self.spec, self.threads = croc, pin, spec, threads
        self.model, self.fid = pinocchio_model(pin, mf)
        self.state = croc.StateMultibody(self.model)
        self.actuation = croc.ActuationModelFloatingBaseThrusters(self.state, self.thrusters())
        self.nu = self.actuation.nu
        self.h, self.N = spec["horizon"]["step"], spec["horizon"]["steps"]
        self.lb, self.ub = np.array(spec["bounds"]["u_lower"]), np.array(spec["bounds"]["u_upper"])
        self.phi_ref = np.array(spec["state_reference"][3:6])

    def thrusters(self):
        out = []
        for x, y, c in thruster_geometry(self.spec["thrust_map"]):
            kind = self.croc.ThrusterType.CW if c >= 0 else self.croc.ThrusterType.CCW
            out.append(self.croc.Thruster(self.pin.SE3(np.eye(3), np.array([x, y, 0.0])), abs(c), kind))
        return out  # crocoddyl: CW adds +c f_i e3 to the body torque, CCW -c f_i e3

    def costs(self, terminal):
        c, s, w = self.croc, self.spec, self.spec["weights"]
        wee, wx = (w["terminal_ee"], w["terminal_state"]) if terminal else (w["ee"], w["state"])
        costs = c.CostModelSum(self.state, self.nu)
        ee = c.ResidualModelFrameTranslation(self.state, self.fid, np.array(s["ee_reference"]), self.nu)
        costs.addCost("ee", c.CostModelResidual(self.state, c.ActivationModelWeightedQuad(np.array(wee)), ee), 1.0)
        xbar = to_pin(np.array(s["state_reference"]))
        xres = c.ResidualModelState(self.state, xbar, self.nu)
        costs.addCost("state", c.CostModelResidual(self.state, c.ActivationModelWeightedQuad(np.array(wx)), xres), 1.0)
        if not terminal:
            ures = c.ResidualModelControl(self.state, np.array(s["input_reference"]))
            wu = c.ActivationModelWeightedQuad(np.array(w["input"]))
            costs.addCost("input", c.CostModelResidual(self.state, wu, ures), 1.0)
        return costs

    def differential(self, terminal=False, constrained=False):
        c = self.croc
        if not constrained:
            return c.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, self.costs(terminal))
        cons = c.ConstraintModelManager(self.state, self.nu)
        ures = c.ResidualModelControl(self.state, self.nu)
        cons.addConstraint("u_bounds", c.ConstraintModelResidual(self.state, ures, self.lb, self.ub))
        return c.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, self.costs(terminal), cons)

    def integrated(self, dam, step, euler=False):
        c = self.croc
        if euler:
            return c.IntegratedActionModelEuler(dam, step)
        return c.IntegratedActionModelRK(dam, c.RKType.four, step)

    def problem(self, bounds=True, constrained=False, euler=False):
        """The shooting problem: N RK4 intervals (Euler for the cost comparison), the terminal cost."""
        running = self.integrated(self.differential(constrained=constrained), self.h, euler)
        if bounds:
            running.u_lb, running.u_ub = self.lb, self.ub
        terminal = self.integrated(self.differential(terminal=True), 0.0, euler)
        x0 = to_pin(np.array(self.spec["x0"]))
        p = self.croc.ShootingProblem(x0, [running] * self.N, terminal)
        if p.nthreads != self.threads:  # the setter warns once a Python model has switched threads off
            p.nthreads = self.threads
        return p

    def guess(self):
        g = self.spec["initial_guess"]
        return [to_pin(np.array(x)) for x in g["X"]], [np.array(u, float) for u in g["U"]]

    def ee(self, x_ours):
        pin, data = self.pin, self.model.createData()
        pin.framesForwardKinematics(self.model, data, to_pin(x_ours)[: self.model.nq])
        return data.oMf[self.fid].translation.copy()


# ---------------------------------------------------------------- equivalence and costs


def vector_field(an, dam, data, x, u):
    """Our x' = [qd; qdd] from Crocoddyl's differential model at our x."""
    dam.calc(data, to_pin(x), u)
    return np.r_[x[x.size // 2 :], accel_ours(x, np.array(data.xout))]


def equivalence(an):
    """Crocoddyl's model at the spec's check point against the spec's x', RK4 step and ee."""
    chk = an.spec["check"]
    x, u = np.array(chk["x"]), np.array(chk["u"])
    dam = an.differential()
    data = dam.createData()
    xdot = vector_field(an, dam, data, x, u)
    iam = an.integrated(an.differential(), an.h)
    idata = iam.createData()
    iam.calc(idata, to_pin(x), u)
    lie = from_pin(np.array(idata.xnext), x[3:6])
    euler = rk4_ours(lambda y, v: vector_field(an, dam, data, y, v), x, u, an.h)
    rk4, xd = np.array(chk["rk4"]), np.array(chk["xdot"])
    return {
        "xdot_max_abs_error": float(np.abs(xdot - xd).max()),
        "xdot_max_rel_error": float(np.abs(xdot - xd).max() / np.abs(xd).max()),
        "roundtrip_max_abs_error": float(np.abs(from_pin(to_pin(x), x[3:6]) - x).max()),
        "ee_max_abs_error": float(np.abs(an.ee(x) - np.array(chk["ee"])).max()),
        "rk4_our_coordinates_max_abs_error": float(np.abs(euler - rk4).max()),
        "rk4_crocoddyl_lie_group_max_abs_difference": float(np.abs(lie - rk4).max()),
        "rk4_step_max_abs_change": float(np.abs(rk4 - x).max()),
    }


def spec_cost(an, X, U):
    """The spec's J on a trajectory in our coordinates (rectangle rule, Euler-coordinate residual)."""
    s, w = an.spec, an.spec["weights"]
    xbar, ubar, pee = (np.array(s[k]) for k in ("state_reference", "input_reference", "ee_reference"))

    def stage(x, wee, wx):
        return np.dot(wee, (an.ee(x) - pee) ** 2) + np.dot(wx, (x - xbar) ** 2)

    run = sum(stage(x, w["ee"], w["state"]) + np.dot(w["input"], (u - ubar) ** 2) for x, u in zip(X[:-1], U))
    return float(an.h * 0.5 * run + 0.5 * stage(X[-1], w["terminal_ee"], w["terminal_state"]))


def costs(an, xs, us):
    """One trajectory's cost: the spec's, Crocoddyl's with Euler steps (the state residual alone
    differs) and Crocoddyl's with RK4 (also the running cost integrated over the RK stages)."""
    X = [from_pin(np.array(x), an.phi_ref) for x in xs]
    return {
        "spec": spec_cost(an, X, [np.array(u) for u in us]),
        "crocoddyl_euler": float(an.problem(euler=True).calc(xs, us)),
        "crocoddyl_rk4": float(an.problem().calc(xs, us)),
    }


# ---------------------------------------------------------------- solvers


def make_solver(an, kind, args):
    c = an.croc
    if kind == "boxfddp":
        s = c.SolverBoxFDDP(an.problem())
    elif kind == "fddp":
        s = c.SolverFDDP(an.problem(bounds=False))
    else:
        import mim_solvers

        s = mim_solvers.SolverCSQP(an.problem(bounds=False, constrained=True))
    set_tolerance(s, kind, args)
    return s


def set_tolerance(s, kind, args, off=False):
    """The stop test; off: never met, for solves of a fixed iteration count."""
    if kind == "csqp":
        s.termination_tolerance = NEVER if off else args.kkt_tol
    else:
        s.th_stop = NEVER if off else args.th_stop


def timed(out, key, fn, repeats, per=1):
    """out[key_s] and out[key_min_s]: the median and the fastest of ``repeats`` calls of fn, over
    ``per`` (the median is what a loaded machine gives; the fastest what the code costs)."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    out[f"{key}_s"], out[f"{key}_min_s"] = statistics.median(ts) / per, min(ts) / per


def summary(an, s, kind):
    """Final cost, stop value, bounds, gaps and terminal errors of a solver's last solution."""
    us = np.array(s.us)
    xN = from_pin(np.array(s.xs[-1]), an.phi_ref)
    viol = np.maximum(np.maximum(an.lb - us, us - an.ub), 0.0).max()
    return {
        "iterations": int(s.iter),
        "cost": float(s.cost),
        "stop": float(s.stop) if kind != "csqp" else float(s.KKT),
        "max_bound_violation": float(viol),
        "max_gap": float(s.ffeas),
        "terminal_ee_error": float(np.linalg.norm(an.ee(xN) - np.array(an.spec["ee_reference"]))),
        "terminal_state_max_abs_error": float(np.abs(xN - np.array(an.spec["state_reference"])).max()),
    }


def reference_solution(an, bounded=True):
    """The solution every solver is measured from: BoxFDDP (bounded) or FDDP (the problem without
    bounds, FDDP's) at REFERENCE_TH_STOP."""
    c = an.croc
    s = c.SolverBoxFDDP(an.problem()) if bounded else c.SolverFDDP(an.problem(bounds=False))
    s.th_stop = REFERENCE_TH_STOP
    xs0, us0 = an.guess()
    s.solve(xs0, us0, CONVERGE_MAXITER, False)
    return {"iterations": int(s.iter), "stop": float(s.stop), "cost": float(s.cost)}, np.array(s.us)


def to_tolerance(s, xs0, us0, u_star, repeats, maxiter):
    """Per tolerance on max |u - u*| (u* the reference of the same problem, a measure no solver's
    own stop test defines): the first iteration count from the initial guess that reaches it
    and that solve's time; None if not within maxiter.  The solver's stop must be off."""
    need, out = list(DU_TOLERANCES), {}
    for k in range(1, maxiter + 1):
        s.solve(xs0, us0, k, False)
        du = float(np.abs(np.array(s.us) - u_star).max())
        while need and du <= need[0]:
            entry = {"iterations": k}
            timed(entry, "solve", lambda k=k: s.solve(xs0, us0, k, False), repeats)
            out[f"{need.pop(0):g}"] = entry
        if not need:
            break
    return {**out, **{f"{tol:g}": None for tol in need}}


def measure(an, kind, args, u_ref):
    """Converge (time, iterations, the solution's numbers), fixed-count iterations and the MPC step."""
    s = make_solver(an, kind, args)
    xs0, us0 = an.guess()
    converged = bool(s.solve(xs0, us0, CONVERGE_MAXITER, False))
    out = {"converged": converged, **summary(an, s, kind)}
    out["max_abs_du_from_reference"] = float(np.abs(np.array(s.us) - u_ref).max())
    if kind == "csqp":
        out.update(qp_iterations_last=int(s.qp_iters), eps_abs=float(s.eps_abs), eps_rel=float(s.eps_rel))
        out["termination_tolerance"] = float(s.termination_tolerance)
    sol_xs, sol_us = [np.array(x) for x in s.xs], [np.array(u) for u in s.us]
    timed(out, "solve", lambda: s.solve(xs0, us0, CONVERGE_MAXITER, False), args.converge_repeats)
    out["solve_per_iteration_s"] = out["solve_s"] / max(out["iterations"], 1)
    set_tolerance(s, kind, args, off=True)
    s.solve(xs0, us0, FIXED_ITERATIONS, False)
    out["fixed_iterations"] = int(s.iter)  # FIXED_ITERATIONS unless a step failed
    per = max(int(s.iter), 1)
    timed(out, "per_iteration", lambda: s.solve(xs0, us0, FIXED_ITERATIONS, False), args.repeats, per)
    out["to_du_tolerance"] = to_tolerance(s, xs0, us0, u_ref, args.converge_repeats, DU_MAXITER[kind])
    x0 = np.array(s.problem.x0)
    s.problem.x0 = sol_xs[1]
    warm_x, warm_u = sol_xs[1:] + [sol_xs[-1]], sol_us[1:] + [sol_us[-1]]
    timed(out, "mpc_step_1iter", lambda: s.solve(warm_x, warm_u, 1, False), args.repeats)
    s.problem.x0 = x0
    return out, (sol_xs, sol_us)


def rectangle_rule_model(an):
    """A running model with the spec's cost quadrature h l(x_k, u_k): the RK4 step of a cost-free
    differential model and the cost of an Euler model, both C++, glued in Python (so never timed).
    A Python model turns crocoddyl's multithreading off for the whole process: build it last."""
    c = an.croc
    free = c.DifferentialActionModelFreeFwdDynamics(an.state, an.actuation, c.CostModelSum(an.state, an.nu))
    dyn, cost = an.integrated(free, an.h), an.integrated(an.differential(), an.h, euler=True)

    class Data(c.ActionDataAbstract):
        def __init__(self, model):
            super().__init__(model)
            self.dd, self.cd = dyn.createData(), cost.createData()

    class Model(c.ActionModelAbstract):
        def __init__(self):
            super().__init__(an.state, an.nu, cost.nr)

        def calc(self, data, x, u=None):
            if u is None:
                cost.calc(data.cd, x)
                data.xnext, data.cost = x, data.cd.cost
                return
            dyn.calc(data.dd, x, u)
            cost.calc(data.cd, x, u)
            data.xnext, data.cost = data.dd.xnext, data.cd.cost

        def calcDiff(self, data, x, u=None):
            if u is None:
                cost.calcDiff(data.cd, x)
                data.Lx, data.Lxx = data.cd.Lx, data.cd.Lxx
                return
            dyn.calcDiff(data.dd, x, u)
            cost.calcDiff(data.cd, x, u)
            data.Fx, data.Fu = data.dd.Fx, data.dd.Fu
            data.Lx, data.Lu, data.Lxx, data.Luu, data.Lxu = (
                data.cd.Lx,
                data.cd.Lu,
                data.cd.Lxx,
                data.cd.Luu,
                data.cd.Lxu,
            )

        def createData(self):
            return Data(self)

    model = Model()
    model.u_lb, model.u_ub = an.lb, an.ub
    return model


def rectangle_rule_solution(an, args, rk4_solution):
    """BoxFDDP on the spec's cost quadrature (the state residual still the tangent-space one): how
    far the OCP Crocoddyl solves (RK4-stage cost) moves the optimum; untimed."""
    running = rectangle_rule_model(an)
    terminal = an.integrated(an.differential(terminal=True), 0.0)
    problem = an.croc.ShootingProblem(to_pin(np.array(an.spec["x0"])), [running] * an.N, terminal)
    s = an.croc.SolverBoxFDDP(problem)
    s.th_stop = args.th_stop
    converged = bool(s.solve(*an.guess(), CONVERGE_MAXITER, False))
    xs, us = [np.array(x) for x in s.xs], [np.array(u) for u in s.us]
    out = {"converged": converged, **summary(an, s, "boxfddp"), "cost_of_solution": costs(an, xs, us)}
    out["max_abs_du_from_rk4_cost_solution"] = float(np.abs(np.array(us) - np.array(rk4_solution[1])).max())
    return out, (xs, us)


def write_solutions(path, an, solutions):
    """Each solution in our coordinates: {name: {"X": (N+1) x 2n, "U": N x nu}} as JSON."""
    ours = {
        name: {"X": [from_pin(x, an.phi_ref).tolist() for x in xs], "U": [u.tolist() for u in us]}
        for name, (xs, us) in solutions.items()
    }
    path.write_text(json.dumps(ours))


def problem_times(an, repeats):
    """One calc (the rollout's cost and dynamics) and one calcDiff (all derivatives) of the problem."""
    p, (xs, us), out = an.problem(), an.guess(), {}
    timed(out, "calc", lambda: p.calc(xs, us), repeats)
    timed(out, "calcDiff", lambda: p.calcDiff(xs, us), repeats)
    # one node, where the time goes: the differential model (aba and its derivatives, the costs)
    # and the RK4 node around it (four of those and the chain rule through the stages)
    x, u = xs[0], us[0]
    for key, m in (("differential", an.differential()), ("rk4_node", an.integrated(an.differential(), an.h))):
        d = m.createData()
        timed(out, f"{key}_calc", lambda m=m, d=d: m.calc(d, x, u), 10 * repeats)
        timed(out, f"{key}_calcDiff", lambda m=m, d=d: m.calcDiff(d, x, u), 10 * repeats)
    return out


def versions(croc, pin):
    from importlib.metadata import PackageNotFoundError, version

    out = {"crocoddyl": croc.__version__, "pinocchio": pin.__version__, "python": sys.version.split()[0]}
    try:
        out["mim_solvers"] = version("mim-solvers")
    except PackageNotFoundError:
        out["mim_solvers"] = None
    return out


def check_only(an) -> int:
    """--check-only: the equivalence errors; 1 if one is above CHECK_TOL."""
    eq = equivalence(an)
    json.dump(eq, sys.stdout, indent=1)
    print()
    keys = ("xdot_max_rel_error", "rk4_our_coordinates_max_abs_error", "ee_max_abs_error")
    return 1 if max(eq[k] for k in keys) > CHECK_TOL else 0


def header(an, args, model_path):
    """What was run: the files, versions, threads, sizes and settings."""
    return {
        "spec": str(args.spec),
        "model_file": str(model_path),
        "versions": versions(an.croc, an.pin),
        "threads": {
            "OMP_NUM_THREADS": os.environ["OMP_NUM_THREADS"],
            "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
            "problem_nthreads": an.problem().nthreads,
        },
        "horizon": {"steps": an.N, "step": an.h, "nx_pin": an.state.nx, "ndx": an.state.ndx, "nu": an.nu},
        "settings": {
            "th_stop": args.th_stop,
            "kkt_tol": args.kkt_tol,
            "repeats": args.repeats,
            "converge_repeats": args.converge_repeats,
            "fixed_iterations": FIXED_ITERATIONS,
        },
    }


def full_report(an, args, model_path) -> dict:
    """The equivalence, the costs, the problem's and each solver's times, the spec-quadrature
    solution (last: its Python model turns multithreading off)."""
    report = {**header(an, args, model_path), "equivalence": equivalence(an), "solvers": {}}
    report["cost_initial_guess"] = costs(an, *an.guess())
    report["problem"] = problem_times(an, args.repeats)
    report["reference_solution"], u_ref = reference_solution(an)
    report["reference_solution_unbounded"], u_free = reference_solution(an, bounded=False)
    kinds = ["boxfddp", "fddp"] + (["csqp"] if report["versions"]["mim_solvers"] else [])
    solutions = {}
    for kind in kinds:
        report["solvers"][kind], solutions[kind] = measure(an, kind, args, u_free if kind == "fddp" else u_ref)
        report["solvers"][kind]["cost_of_solution"] = costs(an, *solutions[kind])
    report["rectangle_rule"], solutions["rectangle_rule"] = rectangle_rule_solution(an, args, solutions["boxfddp"])
    if args.solutions_out:
        write_solutions(args.solutions_out, an, solutions)
    return report


def main(argv=None):
    args = parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)  # before libgomp starts (crocoddyl's import)
    import crocoddyl
    import pinocchio

    load0 = list(os.getloadavg())
    try:
        spec = json.loads(args.spec.read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f"crocoddyl_ocp: spec {args.spec}: {e}") from None
    if not isinstance(spec, dict):
        raise SystemExit(f"crocoddyl_ocp: spec {args.spec}: must be a JSON object")
    model_path, mf = read_model_file(spec, args.model_file)
    validate_spec(spec, mf)
    an = Anchor(crocoddyl, pinocchio, spec, mf, args.threads)
    if args.check_only:
        return check_only(an)
    report = full_report(an, args, model_path)
    report["load_average"] = {"start": load0, "end": list(os.getloadavg()), "cpus": os.cpu_count()}
    json.dump(report, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
