"""``runtime.plan(mission, ...)``: a mission's trajectory, optimized on the generated model (issue 24).

The mission gives the start (its initial CoM, attitude and joints, at rest), the
end-effector waypoints and their times ([reference]; a setpoint is one waypoint at the
mission's end) and optionally a [plan] table (runtime.planning.options).  The problem and
its transcription: runtime.planning.ocp.  The disturbance is not planned for: the plan is
the nominal trajectory, the tracking law (NDOBC) rejects tau_dL.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.trim import ROTORS, hover_trim
from qrm_toolchain.runtime.model.params import parameters
from qrm_toolchain.runtime.planning import assembly, kernels, ocp
from qrm_toolchain.runtime.planning.options import InfeasiblePlan, PlanError, PlanOptions, plan_options
from qrm_toolchain.runtime.simulation.mission import Mission, load

FEASIBILITY_TOL = 1e-6  # the largest bound or constraint violation a converged plan may have
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# "compiled": IPOPT gets the Jacobian and Hessian assembled from the compiled interval
# kernels (runtime.planning.kernels; CasADi's evaluator runs them without a C compiler);
# "casadi": CasADi's own derivatives of the transcription, in its evaluator.
DERIVATIVES = ("compiled", "casadi")


@dataclass(frozen=True)
class Plan:
    """A planned trajectory: knots t (N+1), states x (N+1, 2 nq), inputs u (N, 4 + n) held
    on [t_k, t_k+1); the solver's report and what the plan was made from."""

    mission: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    status: str
    iterations: int
    solve_time: float  # s, the solver's wall time (building the NLP excluded: build_time)
    build_time: float
    max_violation: float
    cost: float
    options: PlanOptions
    model_sha256: str
    waypoints: np.ndarray  # (k, 3) targets
    waypoint_times: np.ndarray
    waypoint_errors: np.ndarray  # m, |ee - target| at each waypoint's knot
    trim_input: np.ndarray  # u*, the effort's reference
    ee: np.ndarray  # (N+1, 3) the end effector at the knots
    joint_names: tuple
    limits: ocp.Limits = field(repr=False)
    derivatives: str = "compiled"  # what IPOPT's Jacobian and Hessian came from (DERIVATIVES, or "evaluator")

    def report(self) -> dict:
        o = self.options
        return {
            "mission": self.mission,
            "status": self.status,
            "converged": self.status in SUCCESS and self.max_violation <= FEASIBILITY_TOL,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time,
            "build_time_s": self.build_time,
            "max_constraint_violation": self.max_violation,
            "cost": self.cost,
            "weights": {"effort": o.effort, "smoothness": o.smoothness, "velocity": o.velocity},
            "step_s": o.step,
            "intervals": int(self.u.shape[0]),
            "tolerance_m": o.tolerance,
            "solver": o.solver,
            "derivatives": self.derivatives,
            "model_sha256": self.model_sha256,
            "waypoint_times_s": self.waypoint_times.tolist(),
            "waypoint_errors_m": self.waypoint_errors.tolist(),
            "trim_input": self.trim_input.tolist(),
            "max_thrust_N": self.limits.max_thrust,
            "joint_torque_limits_Nm": list(self.limits.joint_torque),
        }


def plan(mission, options: PlanOptions | None = None, *, derivatives: str = "compiled", **overrides) -> Plan:
    """The optimal trajectory of a mission (a Mission, a shipped name or a mission file).

    options: a PlanOptions (None: the mission's [plan] table over the defaults); overrides:
    its fields by name (step=, effort=, smoothness=, velocity=, tolerance=, solver=,
    max_iterations=, horizon=), checked like the file's.  PlanError (a ValueError), one
    line: a bad option, or an infeasible plan naming the constraint and the time where it
    binds.  derivatives: one of DERIVATIVES (the same NLP, its derivatives from compiled
    kernels or from CasADi's graph)."""
    m = load(mission)
    opts = options or plan_options(m.data.get("plan"), src=m.source)
    opts = plan_options(overrides, src="plan()", base=opts) if overrides else opts
    problem = _Problem.of(m, opts)
    return problem.solve(derivatives)


@dataclass
class _Problem:
    mission: Mission
    opts: PlanOptions
    model: object
    p: np.ndarray
    actuators: object
    limits: ocp.Limits
    horizon: ocp.Horizon
    targets: np.ndarray
    times: np.ndarray
    x0: np.ndarray
    u_trim: np.ndarray
    sha256: str

    @classmethod
    def of(cls, m: Mission, opts: PlanOptions) -> _Problem:
        from qrm_toolchain.runtime.model.loading import load_model
        from qrm_toolchain.runtime.simulation.linearization import mission_trim_point

        model = load_model(m.model, backend="casadi")
        resolved = parameters(None, model)
        p, described = np.asarray(resolved.vector, dtype=float), resolved.model
        if described.actuators is None:
            raise PlanError(f"{m.source}: model {model.name!r} has no [actuators]: no rotor thrusts to plan")
        act = described.actuators
        limits = ocp.Limits(
            max_thrust=act.thrust_coefficient * act.max_rotor_speed**2,
            joint_torque=tuple(described.joint_torque_limits),
            joint_position=tuple(described.joint_position_limits),
        )
        targets, times = _waypoints(m)
        horizon = _horizon(m, opts, times)
        u_trim = hover_trim(model, act, p, mission_trim_point(m, model, p)).u
        sha = str(model.layout.get("model_sha256", ""))
        return cls(m, opts, model, p, act, limits, horizon, targets, times, _start(m, model, p), u_trim, sha)

    def _kernels(self, derivatives: str):
        if derivatives not in DERIVATIVES:
            raise PlanError(f"derivatives = {derivatives!r}: must be one of {', '.join(DERIVATIVES)}")
        if derivatives == "casadi" or self.opts.solver != "ipopt":
            return None
        return kernels.compiled(self.model, self.actuators, self.p)

    def solve(self, derivatives: str = "compiled") -> Plan:
        t0 = time.perf_counter()
        costs = ocp.Costs(self.opts.effort, self.opts.smoothness, self.opts.velocity)
        tr = ocp.transcribe(self.model, self.actuators, self.p, self.limits, self.horizon, costs, self.opts.tolerance)
        k = self._kernels(derivatives)
        solver = _solver(tr, self.opts, k)
        build = time.perf_counter() - t0
        ee0 = np.asarray(ocp.ee_function(self.model, self.p)(self.x0[: self.model.nq])).ravel()
        w0 = _initial_guess(tr, self.x0, self.u_trim, ee0, self.targets)
        pv = np.concatenate([self.x0, self.targets.ravel(), self.u_trim])
        t1 = time.perf_counter()
        sol = solver(x0=w0, p=pv, lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
        solve_time = time.perf_counter() - t1
        stats = solver.stats()
        w, gv = np.asarray(sol["x"]).ravel(), np.asarray(sol["g"]).ravel()
        violation, where = _violation(tr, w, gv)
        status = str(stats.get("return_status", "success" if stats.get("success") else "failed"))
        if not (stats.get("success") or status in SUCCESS) or violation > FEASIBILITY_TOL:
            raise InfeasiblePlan(self._infeasible(tr, where, violation, status))
        X, U = tr.unpack(w)
        h = self.horizon.step
        ee = ocp.ee_function(self.model, self.p)
        ee_path = np.asarray(ee.map(X.shape[0])(X[:, : self.model.nq].T)).T
        err = np.linalg.norm(ee_path[list(self.horizon.knots)] - self.targets, axis=1)
        return Plan(
            mission=self.mission.name,
            t=np.arange(self.horizon.steps + 1) * h,
            x=X,
            u=U,
            status=status,
            iterations=int(stats.get("iter_count", -1)),
            solve_time=solve_time,
            build_time=build,
            max_violation=violation,
            cost=float(sol["f"]),
            options=self.opts,
            model_sha256=self.sha256,
            waypoints=self.targets,
            waypoint_times=self.times,
            waypoint_errors=err,
            trim_input=self.u_trim,
            ee=ee_path,
            joint_names=tuple(self.model.joint_names),
            limits=self.limits,
            derivatives=_derived_by(k),
        )

    def _infeasible(self, tr: ocp.Transcription, where: tuple, violation: float, status: str) -> str:
        what, knot = where
        if violation <= FEASIBILITY_TOL:  # feasible, not optimal: not an infeasibility
            return (
                f"{self.mission.source}: plan not converged: {status} after {self.opts.max_iterations} iterations "
                f"at most (every constraint met to {violation:.2g}, the optimum not reached; solver "
                f"{self.opts.solver}): raise plan.max_iterations or try another plan.solver"
            )
        return (
            f"{self.mission.source}: infeasible plan: {what} cannot be met at t = {knot * self.horizon.step:.6g} s "
            f"(violated by {violation:.3g} after {self.opts.max_iterations} iterations at most; solver "
            f"{self.opts.solver}: {status})"
        )


def _derived_by(k) -> str:
    """ "compiled" (the kernels' library), "evaluator" (the kernels in CasADi's evaluator: no
    C compiler) or "casadi" (CasADi's derivatives of the transcription)."""
    if k is None:
        return "casadi"
    return "compiled" if k.library is not None else "evaluator"


def _start(m: Mission, model, p) -> np.ndarray:
    """x(0) = [q0, 0]: the base placed so that the system CoM is the mission's initial CoM
    (the closed loop's start, runtime.simulation.state.initial_state)."""
    zeta0 = np.concatenate([m.attitude0, m.joints0])
    offset = np.asarray(model.functions["system_com"](np.r_[0.0, 0.0, 0.0, zeta0], p)).ravel()
    return np.r_[m.com0 - offset, zeta0, np.zeros(model.nq)]


def _waypoints(m: Mission) -> tuple[np.ndarray, np.ndarray]:
    """(targets (k, 3), times (k,)): the waypoints after the start (start = "initial": p0 is
    where the plan starts, not a target); a setpoint at the mission's end."""
    if m.reference_kind == "setpoint":
        return np.asarray(m.ee_points, dtype=float), np.array([m.duration])
    times = np.asarray(m.times, dtype=float)
    if m.start == "initial":
        times = times[1:]
    return np.asarray(m.ee_points, dtype=float), times


def _horizon(m: Mission, opts: PlanOptions, times: np.ndarray) -> ocp.Horizon:
    end = m.duration if opts.horizon == "mission" else float(times[-1])
    if times[-1] > end + 1e-12:
        raise PlanError(f"{m.source}: reference.times = {times.tolist()}: after duration = {m.duration} s")
    N = round(end / opts.step)
    if N < 1 or abs(N * opts.step - end) > 1e-9 * max(1.0, end):
        raise PlanError(f"{m.source}: plan.step = {opts.step!r}: must divide the horizon ({end:g} s) into whole steps")
    knots = []
    for i, ti in enumerate(times):
        k = round(ti / opts.step)
        if abs(k * opts.step - ti) > 1e-9 * max(1.0, ti) or k < 1:
            raise PlanError(
                f"{m.source}: reference.times[{i}] = {ti!r}: must be a positive multiple of plan.step = {opts.step!r} s"
            )
        knots.append(k)
    return ocp.Horizon(steps=N, step=opts.step, knots=tuple(knots))


def _initial_guess(tr: ocp.Transcription, x0: np.ndarray, u_trim: np.ndarray, ee0=None, targets=None) -> np.ndarray:
    """Hover at u* with the base carried rigidly along the waypoints (straight lines in time
    between them, the attitude and joints of the start), or with ee0 None at the start for
    the whole horizon (the Crocoddyl anchor's guess)."""
    N, h = tr.horizon.steps, tr.horizon.step
    X = np.tile(x0, (N + 1, 1))
    if ee0 is not None:
        nq = x0.size // 2
        t = np.arange(N + 1) * h
        kt = np.r_[0.0, np.asarray(tr.horizon.knots, dtype=float) * h]
        pts = np.vstack([ee0, targets])
        for i in range(3):
            X[:, i] += np.interp(t, kt, pts[:, i]) - ee0[i]
            X[:, nq + i] = np.gradient(X[:, i], h)
    return tr.pack(X, np.tile(u_trim, (N, 1)))


def _solver(tr: ocp.Transcription, opts: PlanOptions, k: kernels.Kernels | None = None) -> ca.Function:
    """The NLP solver of opts.solver; with kernels k (IPOPT only), the constraint Jacobian and
    the Lagrangian's Hessian assembled from them (runtime.planning.assembly), else CasADi's
    own derivatives of the transcription."""
    nlp, extra = (tr.nlp, {}) if k is None else assembly.ipopt_functions(tr, k, tr.nx // 2)
    if opts.solver == "ipopt":
        so = {
            "ipopt.max_iter": opts.max_iterations,
            "ipopt.tol": 1e-8,
            "ipopt.constr_viol_tol": 1e-8,
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            # the bounds' multipliers from mu and a small initial mu (the initial guess is
            # close): pick-and-place 28 -> 12 iterations, the same optimum (docs/planning.md)
            "ipopt.bound_mult_init_method": "mu-based",
            "ipopt.mu_init": 1e-3,
        }
    elif opts.solver == "fatrop":
        so = {
            "structure_detection": "auto",
            "fatrop.max_iter": opts.max_iterations,
            "fatrop.tol": 1e-8,
            "fatrop.print_level": 0,
            "print_time": False,
            "equality": [bool(lo == hi) for lo, hi in zip(tr.lbg, tr.ubg, strict=True)],
        }
    else:
        so = {
            "qpsol": "qrqp",
            "max_iter": opts.max_iterations,
            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
        }
    return ca.nlpsol("qrm_plan", opts.solver, nlp, so | extra)


def _violation(tr: ocp.Transcription, w: np.ndarray, g: np.ndarray) -> tuple[float, tuple]:
    """The largest bound or constraint violation and (what, knot) it is at."""
    gv = np.maximum(tr.lbg - g, g - tr.ubg)
    wv = np.maximum(tr.lbw - w, w - tr.ubw)
    wv[~np.isfinite(wv)] = 0.0
    gi, wi = int(np.argmax(gv)), int(np.argmax(wv))
    if not np.isfinite(gv).all():
        gi = int(np.flatnonzero(~np.isfinite(gv))[0])
        return math.inf, tr.rows[gi]
    if gv[gi] >= wv[wi]:
        return max(float(gv[gi]), 0.0), tr.rows[gi]
    return max(float(wv[wi]), 0.0), _bound_name(tr, wi)


def _bound_name(tr: ocp.Transcription, i: int) -> tuple:
    nx, nu = tr.nx, tr.nu
    k, j = divmod(i, nx + nu)
    if j < nx:
        return (f"state bound x[{j}]", k)
    j -= nx
    return ((f"rotor {j + 1} thrust limit" if j < ROTORS else f"joint {j - ROTORS + 1} torque limit"), k)
