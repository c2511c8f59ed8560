"""runtime.simulate: a mission through the compiled closed loop, logged every step.

simulate(mission, duration=, dt=, params=, model=) -> Result (arrays, metrics, .save(dir)).
The model is the mission's (its ``model`` key; the paper's arm without one) unless
``model=`` names another (a model file or a generated directory); every size is the
model's (runtime.model.shared).  Beyond those, keywords let a caller (a robustness
sweep) vary what the mission file fixes (overrides.RunOptions).  A run: prepare (every
check, the overrides applied) -> the compiled loop (built once per model and options)
-> etd4's refined startup -> chunks of the C loop -> Result.
Metric definitions: docs/reproduction.md ("Metrics").
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.formats.terminal import activity, bar, wanted
from qrm_toolchain.runtime.control.gains import resolve_gains
from qrm_toolchain.runtime.control.references import Reference
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation import nmpc_run
from qrm_toolchain.runtime.simulation.driver import ClosedLoop, LoopInputs, build
from qrm_toolchain.runtime.simulation.integrators import Integrator, stiff_axes
from qrm_toolchain.runtime.simulation.linearization import lqr_for_mission, mission_trim_point
from qrm_toolchain.runtime.simulation.metrics import run_metrics, stiffness_metrics, waypoint_metrics
from qrm_toolchain.runtime.simulation.mission import Mission
from qrm_toolchain.runtime.simulation.overrides import Prepared, RunOptions, prepare_run
from qrm_toolchain.runtime.simulation.result import Result
from qrm_toolchain.runtime.simulation.signals import alg1_rows_on_grid, grid, reference_rows, signal_rows
from qrm_toolchain.runtime.simulation.state import ee_start, initial_rotor_speeds, initial_state, state_names

CHUNK_STEPS = 2048  # steps per call of the compiled loop (Ctrl-C between calls)
STARTUP_S = 0.01  # etd4: the first 10 ms at h = dt / STARTUP_REFINE
STARTUP_REFINE = 16


def simulate(
    mission: str | Path | Mission,
    *,
    duration: float | None = None,
    dt: float | None = None,
    params: Any = None,
    controller_params: Any = None,
    disturbance: Any = None,
    noise: Any = None,
    observer: bool | None = None,
    plant: str | None = None,
    controller: Any = None,
    method: str | None = None,
    progress: bool = False,
    model: str | Path | None = None,
    plant_options: physics.PlantOptions | None = None,
) -> Result:
    """Run a mission through the compiled closed loop, logged every step.

    Every argument is checked first (overrides.prepare, checks.check_run); bad input is
    one MissionError / ModelFileError / ControllerConfigError line.

    Parameters
    ----------
    mission : str, Path or Mission
        A shipped mission's name, a mission file, or a Mission.
    duration, dt : float, optional
        Run length and step [s] (default: the mission's).  A duration shorter than the
        mission's is not judged against its [success] tolerance.
    params : optional
        The plant's parameters: None (the model file's), a model file of the same chain,
        a dict of overrides by parameter name, or a full vector.
    controller_params : optional
        The controller's model, in the same forms (default: the plant's).
    disturbance : optional
        tau_dL [N], the force on the locked system in the inertial frame: a 3-vector
        (constant), or a callable of time in either form: vectorised, t[n] -> (n, 3)
        (``lambda t: np.c_[0 * t, 0 * t, np.sin(t)]``, one call), or per sample,
        t -> (3,) (``lambda t: [0, 0, np.sin(t)]``).  The rule: the callable is called on
        the whole times array first; if that raises or returns another shape than (n, 3),
        it is called once per time (signals.sampled).  Both forms give the same run; a
        callable fitting neither is one MissionError naming the shapes it returned.
    noise : optional
        Measurement noise [noise_q (nq), noise_qd (nq)]: None (zeros, bit-for-bit the
        noise-free loop), a 2 nq-vector (constant bias), a callable of time (by the
        disturbance's rule: vectorised t[n] -> (n, 2 nq), else per sample t -> (2 nq,)),
        or an (len(signal_grid(...)), 2 nq)
        array sampled on ``signals.signal_grid(mission, duration, dt)`` (the RK4 stage
        grid, the disturbance's).  The controller sees q + noise_q, qd + noise_qd; the plant
        integrates the true state: logged q, qd, eta_ee are true, eta_qm, S_l, S_s,
        zeta_ref the controller's (computed from the measurement).
    observer : bool, optional
        False: no disturbance observer.
    plant : str, optional
        "coupled" or "decoupled" (default: the mission's).
    controller : ControllerOptions, optional
        Replaces the mission's [controller].
    method : str, optional
        The integrator, "rk4" or "etd4" (default: the mission's).
    progress : bool
        Report the checks, the build and a progress bar on a terminal.
    model : str or Path, optional
        A model file or a generated directory (default: the mission's model).
    plant_options : PlantOptions, optional
        Rotor dynamics, body drag, wind, payload (runtime.plant.options), replacing the
        mission's [rotors], [drag], [wind], [payload].

    Returns
    -------
    Result
        The logged arrays, the metrics (docs/reproduction.md, "Metrics"), the plant's
        and the controller's parameters, and the model's layout.

    Examples
    --------
    Disturbance and noise together (2 nq = 16 for the paper's arm)::

        simulate("point-stabilization", disturbance=lambda t: np.c_[np.sin(t), 0*t, 0*t],
                 noise=lambda t: 1e-3 * rng.standard_normal((t.size, 16)))

    The same disturbance written for one time at a time (called per sample; slower on
    long runs, the same result)::

        simulate("point-stabilization", disturbance=lambda t: [np.sin(t), 0.0, 0.0])
    """
    wall0 = time.perf_counter()
    options = RunOptions(
        duration=duration,
        dt=dt,
        params=params,
        controller_params=controller_params,
        disturbance=disturbance,
        noise=noise,
        observer=observer,
        plant=plant,
        controller=controller,
        method=method,
        model=model,
        plant_options=plant_options,
    )
    with activity("checking the mission (a new model is derived and compiled once)", progress):
        prepared = prepare_run(mission, options)
    reference, x0 = _start(prepared)
    run_mission = prepared.mission
    if run_mission.controller.law == "nmpc":
        nmpc_run.check_mission(run_mission)
    with activity(f"{run_mission.name}: building the closed loop (compiled once per model and options)", progress):
        loop = closed_loop_for(
            run_mission,
            prepared.model,
            prepared.controller_params,
            prepared.plant_model.actuators,
            prepared.plant_model.joint_torque_limits,
        )
    inputs, x0 = _loop_inputs(prepared, loop, reference, noise, x0)
    if loop.options.law == "nmpc":  # one control period per call, the NMPC's inputs between
        trim_at = mission_trim_point(run_mission, prepared.model, prepared.controller_params)
        s = nmpc_run.setup(loop, run_mission, reference, prepared.controller_params, prepared.plant_model, trim_at)
        log, status, counts = nmpc_run.integrate(loop, run_mission, s, inputs, x0, progress)
    else:
        log, status = _integrate(loop, run_mission, reference, noise, inputs, x0, progress)
        counts = {}
    return _result(prepared, loop.stiff, reference, log, status, wall0, counts)


def closed_loop_for(
    mission: Mission, model: QRMModel, pc: np.ndarray, actuators: Any, joint_torque: Any = None
) -> ClosedLoop:
    """The compiled closed loop of a mission; etd4's stiff axes from the controller's
    nominal model (so that a plant mismatch does not change the compiled step);
    joint_torque: the plant's per-joint torque limits (Model.joint_torque_limits)."""
    opts = lqr_for_mission(mission, resolve_gains(mission.controller, model, pc), model, pc, actuators)
    stiff = stiff_axes(model, pc, opts, mission.dt / mission.substeps) if mission.method == "etd4" else ()
    return build(
        model,
        mission.plant,
        opts,
        Integrator(mission.method, mission.substeps, stiff),
        actuators,
        mission.plant_options.features,
        joint_torque,
    )


def _start(prepared: Prepared) -> tuple[Reference, np.ndarray]:
    """The run's reference (a waypoint mission starting "initial" from the initial end
    effector) and initial state x(0)."""
    mission, model, pc = prepared.mission, prepared.model, prepared.controller_params
    reference = mission.reference(ee_start(mission, pc, model) if mission.start == "initial" else None)
    x0 = initial_state(mission, reference_rows(reference, 1, 0.0)[0], prepared.plant_params, pc, model)
    return reference, x0


def _loop_inputs(
    prepared: Prepared, loop: ClosedLoop, reference: Reference, noise: Any, x0: np.ndarray
) -> tuple[LoopInputs, np.ndarray]:
    """The run's rows on its grid (Algorithm 1's, the disturbance's) and parameter
    vectors, and the initial state with the rotor speeds when the plant has rotor lag."""
    mission = prepared.mission
    times = grid(mission)
    alg1 = alg1_rows_on_grid(loop, reference, times.size, mission.dt / loop.rows_per_step, prepared.controller_params)
    dist = signal_rows(mission, noise, times, prepared.model)
    plant_params = prepared.plant_params
    if mission.plant_options.features.any:  # the plant options' values follow the model's parameters
        plant_params = np.r_[plant_params, mission.plant_options.parameters()]
    inputs = LoopInputs(alg1, dist, plant_params, prepared.controller_params)
    if mission.plant_options.features.rotors:
        x0 = np.r_[x0, initial_rotor_speeds(loop, mission, x0, inputs, prepared.plant_model.actuators)]
    return inputs, x0


def _integrate(
    loop: ClosedLoop,
    mission: Mission,
    reference: Reference,
    noise: Any,
    inputs: LoopInputs,
    x: np.ndarray,
    progress: bool,
) -> tuple[np.ndarray, str]:
    """The run's log, one row per step from t = 0, and its status."""
    n = int(round(mission.duration / mission.dt))
    rows = loop.rows_per_step
    # One log for the whole run, written in place by the C loop (no concatenation),
    # column-major: each logged signal is contiguous for the metrics' passes.
    log = np.empty((loop.nlog, n + 1)).T
    done, status = 0, "completed"
    if mission.method == "etd4":
        x, done, status = _startup(loop, mission, reference, noise, x, inputs, n + 1, log)
    # The C loop cannot be interrupted: at most CHUNK_STEPS steps per call, so that Ctrl-C
    # (KeyboardInterrupt, raised between calls) takes effect within ~0.1 s of wall time.
    show = wanted(bool(progress))  # a bar on a terminal only
    chunk = min(CHUNK_STEPS, n + 1 if not show else max(1, (n + 1) // 20))
    with bar(float(mission.duration), mission.name, "s", requested=show) as meter:
        while done < n + 1 and status == "completed":
            k = min(chunk, n + 1 - done)
            _, x, ran = loop.run(x, inputs.rows(rows * done, rows * k + 1), mission.dt, k, out=log[done : done + k])
            if ran < k:
                status = _diverged(loop, x, done + ran - 1, inputs, mission.dt, (done + ran) * mission.dt)
            done += ran
            meter.update(min(done * mission.dt, mission.duration) - meter.n)
    return log[:done], status


def _startup(
    loop: ClosedLoop,
    mission: Mission,
    reference: Reference,
    noise: Any,
    x: np.ndarray,
    inputs: LoopInputs,
    n_max: int,
    out: np.ndarray,
) -> tuple[np.ndarray, int, str]:
    """The initial shape transient (S_s(0) != 0 decays at ~3200 1/s) is not smooth on the
    scale of a 2 ms step; integrating it at dt/16 removes the first-step error (5e-5 rad
    at dt = 2 ms otherwise), after which the solution is smooth.  Logs every dt, into
    out[:k]; returns (state, logged rows, status)."""
    k = min(n_max, int(np.ceil(STARTUP_S / mission.dt - 1e-9)))
    r = STARTUP_REFINE
    rows = loop.rows_per_step
    fine = np.arange(rows * k * r + 1) * (mission.dt / (rows * r))
    noise_f = (
        noise
        if noise is None or callable(noise) or np.ndim(noise) == 1
        else np.column_stack([np.interp(fine, grid(mission), c) for c in np.asarray(noise, float).T])
    )
    alg1 = alg1_rows_on_grid(loop, reference, fine.size, mission.dt / (rows * r), inputs.controller_params)
    fine_inputs = replace(inputs, alg1=alg1, dist=signal_rows(mission, noise_f, fine, loop.model))
    log, x, done = loop.run(x, fine_inputs, mission.dt / r, k * r)
    kept = log[::r]
    out[: len(kept)] = kept
    if done < k * r:
        return x, len(kept), _diverged(loop, x, done - 1, fine_inputs, mission.dt / r, done * mission.dt / r)
    return x, k, "completed"


def _diverged(loop: ClosedLoop, x: np.ndarray, j: int, inputs: LoopInputs, h: float, t_end: float) -> str:
    """The status of a run whose step j (from state x, the last finite one) left the
    finite range: the time and the state component that did, found by evaluating that
    step once more outside the compiled loop (CasADi)."""
    what = "a state component"
    try:
        i = _first_non_finite(loop, x, j, inputs, h)
        if i is not None:
            names = state_names(loop.model, loop.plant, loop.features)
            what = f"{names[i]} (x[{i}] = {float(x[i]):.6g} before the step)"
    except Exception:  # noqa: BLE001 -- the time is reported either way
        pass
    return f"diverged (non-finite state) at t = {t_end:.4f} s: {what} left the finite range"


def _first_non_finite(loop: ClosedLoop, x: np.ndarray, j: int, inputs: LoopInputs, h: float) -> int | None:
    """The state component step j turns non-finite: an infinite one first; when a step
    turns every component non-finite at once (RK4 mixes them), the fastest-growing at
    x: the largest h |x_i'| / (1 + |x_i|)."""
    model, rows = loop.model, loop.rows_per_step
    pp, pc, dist = inputs.plant_params, inputs.controller_params, inputs.dist
    dr = np.asarray(inputs.alg1[rows * j : rows * j + rows + 1], dtype=float)
    dd = (
        np.tile(cl.full_dist_rows(model, dist, loop.ndist)[0], (rows + 1, 1))
        if np.ndim(dist) == 1
        else cl.full_dist_rows(model, dist[rows * j : rows * j + rows + 1], loop.ndist)
    )
    xn = np.asarray(loop.step_function(x, dr.ravel(), dd.ravel(), h, pp, pc)[0], dtype=float).ravel()
    bad = np.flatnonzero(~np.isfinite(xn))
    if not bad.size:
        return None
    inf = bad[np.isinf(xn[bad])]
    if inf.size:
        return int(inf[0])
    xd = np.asarray(loop.rhs_function(x, dr[0], dd[0], pp, pc), dtype=float).ravel()
    growth = np.where(np.isfinite(xd), h * np.abs(xd) / (1 + np.abs(x)), np.inf)[bad]
    return int(bad[np.argmax(growth)])


def _result(
    prepared: Prepared,
    stiff: tuple,
    reference: Reference,
    log: np.ndarray,
    status: str,
    wall0: float,
    counts: dict | None = None,
) -> Result:
    """The Result of a run's log: its arrays, metrics (run_metrics, and the law's own counts:
    the NMPC's) and parameters."""
    mission, model = prepared.mission, prepared.model
    arrays = _arrays(log, mission, model)
    metrics = run_metrics(arrays, prepared, stiff, status, time.perf_counter() - wall0) | (counts or {})
    arrays["observer_gamma"] = np.array(mission.controller.gains.gamma_l if mission.controller.observer else 0.0)
    metrics |= stiffness_metrics(arrays["q"][[0, -1]], prepared)
    if mission.reference_kind == "waypoints":
        metrics |= waypoint_metrics(arrays, reference)
        arrays["waypoints_ee"] = reference.end_effector.points
        arrays["waypoint_times"] = reference.end_effector.times
    return Result(
        mission=mission.name,
        arrays=arrays,
        metrics=metrics,
        params=prepared.plant_values,
        controller_params=prepared.controller_values,
        layout=model.layout,
    )


def _arrays(log: np.ndarray, mission: Mission, model: QRMModel) -> dict:
    """The logged signals by name, with the times, eta0 and the rotor speeds."""
    arrays = cl.split_log(log, model, mission.plant_options.features)
    arrays["t"] = np.arange(len(log)) * mission.dt
    arrays["eta0"] = arrays["q"][:, 0:3]
    arrays["rotor_speed"] = np.sqrt(np.maximum(arrays["rotor_speed_sq"], 0.0))
    return arrays
