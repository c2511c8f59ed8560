"""The NMPC law in the closed loop (issue 24, part 2): the compiled loop (driver.ClosedLoop, the
same plant, options, disturbance and noise rows as every law) run one control period at a
time; before each period runtime.control.nmpc computes the inputs from the measurement, and
the loop holds them (they travel in pc after the model's parameters, loop.held_inputs).

  measurement  x + noise at the period's start (the dist row's noise columns), and the
               observer's estimate tau_hat = z + gamma_l m S_l (eq. error estimation) there
  targets      at each node t_j + i h: the end effector's reference, the state reference and
               trim input of runtime.control.input_law (Algorithm 1's rows on the node grid);
               each moved by the same vector so that the end effector's target is within
               nmpc_position_limit of the measured end effector (nmpc_options)
  weights      Bryson's rule on the nmpc_* tolerances (runtime.control.lqr.bryson at the
               mission's end-point trim), the end effector 1 / nmpc_end_effector^2
  start        nmpc_start_iterations SQP iterations from the hover guess at t = 0; then
               nmpc_iterations per period, warm-started from the shifted solution
The controller and its compiled functions are built once per model, parameters and options.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from qrm_toolchain.formats.terminal import bar, wanted
from qrm_toolchain.runtime.control.gains import gain_matrix
from qrm_toolchain.runtime.control.input_law import reference_state, trim_input
from qrm_toolchain.runtime.control.lqr import bryson
from qrm_toolchain.runtime.control.nmpc import Bounds, Buffers, Guess, Solver, Targets, Weights
from qrm_toolchain.runtime.control.observer import disturbance_estimate
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
from qrm_toolchain.runtime.control.trim import hover_trim, thrust_map
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.simulation.driver import ClosedLoop, LoopInputs
from qrm_toolchain.runtime.simulation.loop import COM_COLUMNS, n_refs
from qrm_toolchain.runtime.simulation.signals import alg1_rows_on_grid


@dataclass(frozen=True)
class Setup:
    """What one NMPC run needs besides the loop: the solver, the steps per period, the
    node-grid targets of the whole run, the estimate function."""

    solver: Solver
    period_steps: int
    P: np.ndarray  # (periods + N + 1, 3)
    XR: np.ndarray  # (periods + N + 1, nx)
    UR: np.ndarray  # (periods + N + 1, nu)
    estimate: Buffers


def period_steps(opts: ControllerOptions, dt: float) -> int:
    """The loop steps per control period: nmpc_step must be a whole number of dt."""
    k = opts.nmpc.step / dt
    if abs(k - round(k)) > 1e-9 * k or round(k) < 1:
        raise ControllerConfigError(
            f"controller.nmpc_step = {opts.nmpc.step:g}: must be a whole multiple of the integrator's dt = {dt:g} s"
        )
    return int(round(k))


def solver_for(model: QRMModel, pc, plant_model, opts: ControllerOptions, trim_at) -> Solver:
    """The NMPC solver of one run: a model, its controller parameters, the plant's limits and
    the options.  A new one per run (its line search's penalty is state: a run must not depend
    on the runs before it, nor share buffers with a sweep's other threads); the compiled
    functions it calls are built once per model and horizon (nmpc.model_functions)."""
    act = plant_model.actuators
    if act is None:
        raise ControllerConfigError("law = 'nmpc': needs the model file's [actuators] (its inputs are rotor thrusts)")
    return Solver(model, act, pc, opts.nmpc, _bounds(model, plant_model), _weights(model, act, pc, opts, trim_at))


def _bounds(model: QRMModel, plant_model) -> Bounds:
    act = plant_model.actuators
    tmax = np.asarray(plant_model.joint_torque_limits, dtype=float)
    joints = tuple(
        (model.nq - model.n_joints + j, lim[0], lim[1])
        for j, lim in enumerate(plant_model.joint_position_limits)
        if lim is not None
    )
    f_max = act.thrust_coefficient * act.max_rotor_speed**2
    return Bounds(np.r_[np.zeros(4), -tmax], np.r_[np.full(4, f_max), tmax], joints)


def _weights(model: QRMModel, act, p, opts: ControllerOptions, trim_at) -> Weights:
    trim = hover_trim(model, act, p, trim_at)
    Minv = np.linalg.inv(np.asarray(model.mass_matrix(trim.q, params=p), dtype=np.float64))
    Q, R = bryson(model, opts.nmpc.tolerances, trim.u, Minv)
    return Weights(
        np.full(3, 1.0 / opts.nmpc.end_effector**2), np.diag(Q).copy(), np.diag(R).copy(), opts.nmpc.terminal
    )


def targets_function(model: QRMModel, act) -> ca.Function:
    """(derived reference row, pc) -> (end-effector target, x_ref, u_ref) (input_law's)."""
    nd = COM_COLUMNS + 3 * n_refs(model)
    row, p = ca.SX.sym("dref", nd + 3), ca.SX.sym("p", model.n_params)
    q_ref, qd_ref, _ = reference_state(model, row[0:nd], p, (0.0, 0.0))
    u_ref = trim_input(model, q_ref, p, thrust_map(act))
    return ca.Function("nmpc_targets", [row, p], [row[nd : nd + 3], ca.vertcat(q_ref, qd_ref), u_ref])


def estimate_function(model: QRMModel, opts: ControllerOptions) -> ca.Function:
    """(q, qd, z, derived reference row, pc) -> tau_hat = z + gamma_l m S_l (observer.py)."""
    q, qd, z = ca.SX.sym("q", model.nq), ca.SX.sym("qd", model.nq), ca.SX.sym("z", 3)
    row, p = ca.SX.sym("dref", COM_COLUMNS + 3 * n_refs(model) + 3), ca.SX.sym("p", model.n_params)
    F = model.functions
    S_l = (
        F["system_com_jacobian"](q, p) @ qd
        - row[3:6]
        + gain_matrix(opts.gains.lambda_l) @ (F["system_com"](q, p) - row[0:3])
    )
    return ca.Function("nmpc_estimate", [q, qd, z, row, p], [disturbance_estimate(z, S_l, model.mass(p), opts)])


def check_mission(mission) -> int:
    """What the NMPC needs of a run, checked before anything is built: the coupled plant, a
    period of whole steps.  Returns the steps per period."""
    if mission.plant != "coupled":
        raise ControllerConfigError(f"law = 'nmpc': needs plant = 'coupled' (got {mission.plant!r})")
    return period_steps(mission.controller, mission.dt)


def setup(loop: ClosedLoop, mission, reference, pc, plant_model, trim_at) -> Setup:
    """The NMPC's part of a run (module docstring)."""
    model, opts = loop.model, loop.options
    k = check_mission(mission)
    solver = solver_for(model, pc, plant_model, opts, trim_at)
    periods = int(np.ceil(round(mission.duration / mission.dt) / k)) + 1
    rows = alg1_rows_on_grid(loop, reference, periods + solver.N + 1, opts.nmpc.step, pc)
    P, XR, UR = (
        np.asarray(v, dtype=float).T for v in targets_function(model, plant_model.actuators).map(len(rows))(rows.T, pc)
    )
    if mission.reference_kind == "planned":
        XR, UR = planned_targets(mission, np.arange(len(rows)) * opts.nmpc.step)
    return Setup(solver, k, P, XR, UR, Buffers(estimate_function(model, opts)))


def planned_targets(mission, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A planned mission's state and input references at the nodes t: the plan's x (linear
    between its knots) and u (held over each of its intervals: the feed-forward the plan
    computed under the same limits); after its horizon, its last knot and input."""
    from qrm_toolchain.runtime.planning.output import read_plan

    arrays, _ = read_plan(mission.plan.directory, "reference.plan", ControllerConfigError)
    tp, x, u = arrays["t"], arrays["x"], arrays["u"]
    XR = np.column_stack([np.interp(t, tp, c) for c in x.T])
    UR = u[np.clip(np.searchsorted(tp, t, side="right") - 1, 0, len(u) - 1)]
    return XR, UR


def integrate(loop: ClosedLoop, mission, s: Setup, inputs: LoopInputs, x, progress: bool) -> tuple:
    """The run's log (one row per step from t = 0), its status and the NMPC's counts."""
    solver = s.solver
    n = int(round(mission.duration / mission.dt))
    rows = loop.rows_per_step
    log = np.empty((loop.nlog, n + 1)).T
    pc = np.asarray(inputs.controller_params, dtype=float)
    guess: Guess | None = None
    done, status, j = 0, "completed", 0
    failures, times = 0, []
    with bar(float(mission.duration), mission.name, "s", requested=wanted(bool(progress))) as meter:
        while done < n + 1 and status == "completed":
            t0 = time.perf_counter()
            xm, tau_hat = _measure(loop, s, inputs, x, rows * done, pc)
            targets = _targets(s, j, xm, solver)
            if guess is None:
                guess = solver.hover_guess(xm, targets.UR[0])
                for _ in range(solver.opts.start_iterations):
                    solver.iterate(guess, xm, tau_hat, targets, line_search=True)
            u, ok = solver.control(guess, xm, tau_hat, targets, solver.opts.iterations)
            failures += not ok
            times.append(time.perf_counter() - t0)
            k = min(s.period_steps, n + 1 - done)
            run_inputs = replace(inputs, controller_params=np.r_[pc, u]).rows(rows * done, rows * k + 1)
            _, x, ran = loop.run(x, run_inputs, mission.dt, k, out=log[done : done + k])
            if ran < k:
                status = f"diverged (non-finite state) at t = {(done + ran) * mission.dt:.4f} s"
            done += ran
            guess.shift()
            j += 1
            meter.update(min(done * mission.dt, mission.duration) - meter.n)
    counts = {
        "nmpc_periods": j,
        "nmpc_failures": failures,
        "nmpc_step_ms_median": 1e3 * float(np.median(times)) if times else 0.0,
        "nmpc_step_ms_max": 1e3 * float(np.max(times[1:])) if len(times) > 1 else 0.0,
        "nmpc_start_ms": 1e3 * times[0] if times else 0.0,
    }
    return log[:done], status, counts


def _measure(loop: ClosedLoop, s: Setup, inputs: LoopInputs, x, row: int, pc) -> tuple[np.ndarray, np.ndarray]:
    """The controller's x (with the noise of that row) and tau_hat at a period's start."""
    nq = loop.model.nq
    d = inputs.dist if inputs.dist.ndim == 1 else inputs.dist[row]
    noise = d[3 : 3 + 2 * nq] if d.shape[0] >= 3 + 2 * nq else np.zeros(2 * nq)
    xm = x[: 2 * nq] + noise
    z = x[2 * nq : 2 * nq + 3]
    tau_hat = s.estimate(xm[:nq], xm[nq:], z, inputs.alg1[row], pc[: loop.model.n_params])[0][0].copy()
    return xm, tau_hat


def _targets(s: Setup, j: int, xm: np.ndarray, solver: Solver) -> Targets:
    """The horizon's targets from node j, moved within the position limit (module docstring)."""
    N = solver.N
    P, XR, UR = s.P[j : j + N + 1].copy(), s.XR[j : j + N + 1].copy(), s.UR[j : j + N].copy()
    ee_now = np.asarray(solver.model.end_effector(xm[: solver.model.nq], params=solver.p), dtype=np.float64).ravel()
    gap = P[0] - ee_now
    limit = solver.opts.tolerances.position_limit
    dist = float(np.linalg.norm(gap))
    if dist > limit:
        shift = gap * (limit / dist) - gap
        P += shift
        XR[:, 0:3] += shift
    return Targets(P, XR, UR)
