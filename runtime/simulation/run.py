"""runtime.simulate: a mission through the compiled closed loop, logged every step.

simulate(mission, duration=, dt=, params=, model=) -> Result (arrays, metrics, .save(dir)).
The model is the mission's (its ``model`` key; the paper's arm without one) unless
``model=`` names another (a model file or a generated directory); every size is the
model's (runtime.model.system).
Beyond the fixed signature, keywords let a caller (a robustness sweep) vary what
the mission file fixes: ``controller_params`` (the controller's model may differ
from the plant's), ``disturbance`` (a constant 3-vector or a vectorized callable of
time), ``noise`` (measurement noise seen by the controller only, below),
``observer`` (False: no disturbance observer), ``plant``, ``controller``.
Metric definitions: docs/reproduction.md ("Metrics").
"""
from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.formats.terminal import activity, bar, wanted
from qrm_toolchain.runtime.control.gains import resolve_gains
from qrm_toolchain.runtime.control.stability import check_gain_conditions
from qrm_toolchain.runtime.model.system import System
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation.integrators import stiff_axes
from qrm_toolchain.runtime.simulation.metrics import RK4_LIMIT, compute_metrics, joint_limit_metrics, stiff_eigenvalue
from qrm_toolchain.runtime.simulation.mission import Mission
from qrm_toolchain.runtime.simulation.overrides import prepare
from qrm_toolchain.runtime.simulation.result import Result
from qrm_toolchain.runtime.simulation.signals import derived_rows, grid, reference_rows, signal_rows
from qrm_toolchain.runtime.simulation.state import ee_start, initial_rotor_speeds, initial_state, state_names


def _diverged(loop, x, j, dref, dist, h, pp, pc, t_end) -> str:
    """The status of a run whose step j (from state x, the last finite one) left the
    finite range: the time and the state component that did, found by evaluating that
    step once more outside the compiled loop (CasADi).  When a step turns every
    component non-finite at once (RK4 mixes them), the one named is the fastest-growing
    at x: the largest h |x_i'| / (1 + |x_i|)."""
    S, rows = loop.system, loop.rows_per_step
    what = "a state component"
    try:
        dr = np.asarray(dref[rows * j:rows * j + rows + 1], dtype=float)
        dd = (np.tile(cl.full_dist_rows(S, dist, loop.ndist)[0], (rows + 1, 1)) if np.ndim(dist) == 1
              else cl.full_dist_rows(S, dist[rows * j:rows * j + rows + 1], loop.ndist))
        xn = np.asarray(loop.step_function(x, dr.ravel(), dd.ravel(), h, pp, pc)[0], dtype=float).ravel()
        bad = np.flatnonzero(~np.isfinite(xn))
        if bad.size:
            inf = bad[np.isinf(xn[bad])]
            if inf.size:
                i = int(inf[0])
            else:
                xd = np.asarray(loop.rhs_function(x, dr[0], dd[0], pp, pc), dtype=float).ravel()
                growth = np.where(np.isfinite(xd), h * np.abs(xd) / (1 + np.abs(x)), np.inf)[bad]
                i = int(bad[np.argmax(growth)])
            what = f"{state_names(S, loop.plant, loop.features)[i]} (x[{i}] = {float(x[i]):.6g} before the step)"
    except Exception:       # noqa: BLE001 -- the time is reported either way
        pass
    return f"diverged (non-finite state) at t = {t_end:.4f} s: {what} left the finite range"


# --------------------------------------------------------------------------- simulate
def simulate(mission: str | Path | Mission, *, duration: float | None = None, dt: float | None = None,
             params: Any = None, controller_params: Any = None, disturbance: Any = None, noise: Any = None,
             observer: bool | None = None, plant: str | None = None, controller: Any = None,
             method: str | None = None, progress: bool = False, model: str | Path | None = None,
             plant_options: physics.PlantOptions | None = None) -> Result:
    """Run a mission (name, path or Mission) through the compiled closed loop.

    Disturbance and noise together, e.g.
        simulate("point-stabilization", disturbance=lambda t: np.c_[np.sin(t), 0*t, 0*t],
                 noise=lambda t: 1e-3 * rng.standard_normal((t.size, 16)))   # 2 nq = 16 for the paper's arm
    disturbance: tau_dL, a 3-vector or a vectorized callable t[n] -> (n, 3).
    noise: None (= zeros, bit-for-bit the noise-free loop) | a 2 nq-vector (constant bias)
    | a callable of time, vectorized t[n] -> (n, 2 nq) or per sample t -> (2 nq,) |
    an (len(signal_grid(...)), 2 nq) array sampled on the grid ``signal_grid(mission,
    duration, dt)`` returns (the RK4 stage grid, the same grid as the disturbance).
    Columns [noise_q (nq), noise_qd (nq)]: the controller sees q + noise_q, qd + noise_qd;
    the plant integrates the true state.  Logged q, qd, eta_ee are the true ones,
    eta_qm/S_l/S_s/zeta_ref are the controller's (computed from the measurement).

    model: None (the mission's model) | a model file | a generated directory.
    params: the plant's parameters (None | model-file path of the same chain | dict of
    overrides by param name | full vector); controller_params: the controller's model
    (default: the plant's).  Every argument is checked first (prepare, check_run).
    plant_options: a runtime.plant.options.PlantOptions (rotor dynamics, body drag, wind)
    replacing the mission's [rotors], [drag], [wind]."""
    wall0 = time.perf_counter()
    with activity("checking the mission (a new model is derived and compiled once)", progress):
        P = prepare(mission, duration=duration, dt=dt, params=params, controller_params=controller_params,
                    disturbance=disturbance, noise=noise, observer=observer, plant=plant,
                    controller=controller, method=method, model=model, plant_options=plant_options)
    m, S, pp, pdict, pmodel, pc, pcdict = (P.mission, P.system, P.pp, P.pdict, P.pmodel, P.pc, P.pcdict)
    feats = m.plant_options.features

    tgrid = grid(m)
    reference = m.reference(ee_start(m, pc, S) if m.start == "initial" else None)
    ref0 = reference_rows(reference, 1, 0.0)[0]
    x = initial_state(m, ref0, pp, pc, S)
    with activity(f"{m.name}: building the closed loop (compiled once per model and options)", progress):
        loop = closed_loop_for(m, S, pc, pmodel.actuators, pmodel.joint_torque_limits)
    n = int(round(m.duration / m.dt))
    rows = loop.rows_per_step
    dref, _ = derived_rows(loop, reference, tgrid.size, m.dt / rows, pc)
    dist = signal_rows(m, noise, tgrid, S)
    pm = pp
    if feats.any:     # the plant options' values follow the model's parameters
        pp = np.r_[pp, m.plant_options.parameters()]
    if feats.rotors:
        x = np.r_[x, initial_rotor_speeds(loop, m, x, dref[0], dist, pp, pc, pmodel.actuators)]

    # One log for the whole run, written in place by the C loop (no concatenation),
    # column-major: each logged signal is contiguous for the metrics' passes below.
    log_all = np.empty((loop.nlog, n + 1)).T
    done_total, status = 0, "completed"
    if m.method == "etd4":
        x, done_total, status = _startup(loop, m, reference, noise, x, pp, pc, n + 1, log_all)
    # The C loop cannot be interrupted: at most CHUNK_STEPS steps per call, so that Ctrl-C
    # (KeyboardInterrupt, raised between calls) takes effect within ~0.1 s of wall time.
    show = wanted(bool(progress))      # a bar on a terminal only
    chunk = min(CHUNK_STEPS, n + 1 if not show else max(1, (n + 1) // 20))
    with bar(float(m.duration), m.name, "s", requested=show) as meter:
        while done_total < n + 1 and status == "completed":
            k = min(chunk, n + 1 - done_total)
            lo = rows * done_total
            d = dist if dist.ndim == 1 else dist[lo:lo + rows * k + 1]
            _, x, done = loop.run(x, None, d, m.dt, pp, pc, k, derived=dref[lo:lo + rows * k + 1],
                                  out=log_all[done_total:done_total + k])
            if done < k:
                status = _diverged(loop, x, done_total + done - 1, dref, dist, m.dt, pp, pc,
                                   (done_total + done) * m.dt)
            done_total += done
            meter.update(min(done_total * m.dt, m.duration) - meter.n)
    log = log_all[:done_total]
    a = cl.split_log(log, S, feats)
    a["t"] = np.arange(len(log)) * m.dt
    a["eta0"] = a["q"][:, 0:3]
    a["rotor_speed"] = np.sqrt(np.maximum(a["rotor_speed_sq"], 0.0))
    wall = time.perf_counter() - wall0
    metrics = compute_metrics(a, m, pmodel.actuators, S) | joint_limit_metrics(a, pmodel) if len(log) > 1 else {}
    met = None
    if status == "completed" and P.judged and "final_ee_error" in metrics:
        err = metrics["final_ee_error"]
        met = bool(err <= m.ee_tolerance)
        if not met:
            status = (f"missed: final EE error {err:.4g} m > {m.ee_tolerance:g} m "
                      "(the mission's success.final_ee_error)")
    metrics.update(mission_met=met, ee_tolerance=m.ee_tolerance)
    metrics.update(status=status, wall_time_s=wall, steps=int(len(log)), dt=m.dt, substeps=m.substeps,
                   plant=m.plant, integrator=m.method, yaw=m.controller.yaw,
                   attitude_derivatives=m.controller.attitude_derivatives,
                   observer=m.controller.observer,
                   gain_conditions=check_gain_conditions(m.controller.gains, pc, S),
                   eps1=m.controller.gains.eps1, eps2=m.controller.gains.eps2,
                   model=S.name, stiff_axes=[S.shape_names[i] for i in loop.stiff])
    a["observer_gamma"] = np.array(m.controller.gains.gamma_l if m.controller.observer else 0.0)
    if feats.any:
        metrics["plant_options"] = asdict(m.plant_options)
    lam = stiff_eigenvalue(a["q"][[0, -1]], pm, m.controller, S)
    metrics.update(stiff_eigenvalue=lam, rk4_h_lambda=lam * m.dt / m.substeps, rk4_real_axis_limit=RK4_LIMIT)
    if m.reference_kind == "waypoints":
        wp, wt = reference.end_effector.points, reference.end_effector.times
        idx = np.minimum(np.searchsorted(a["t"], wt), len(a["t"]) - 1)
        metrics["ee_error_at_waypoints"] = np.linalg.norm(a["eta_ee"][idx] - wp, axis=1).tolist()
        metrics["waypoint_times"] = wt.tolist()
        a["waypoints_ee"] = reference.end_effector.points
        a["waypoint_times"] = reference.end_effector.times
    return Result(mission=m.name, arrays=a, metrics=metrics, params=pdict, controller_params=pcdict,
                  layout=S.layout)


def closed_loop_for(m: Mission, S: System, pc, actuators, joint_torque=None) -> cl.ClosedLoop:
    """The compiled closed loop of a mission; etd4's stiff axes from the controller's
    nominal model (so that a plant mismatch does not change the compiled step);
    joint_torque: the plant's per-joint torque limits (Model.joint_torque_limits)."""
    opts = resolve_gains(m.controller, S, pc)
    stiff = stiff_axes(S, pc, opts, m.dt / m.substeps) if m.method == "etd4" else ()
    return cl.build(S, m.plant, opts, m.substeps, actuators, m.method, stiff, m.plant_options.features,
                    joint_torque)


CHUNK_STEPS = 2048          # steps per call of the compiled loop (Ctrl-C between calls)
STARTUP_S = 0.01            # etd4: the first 10 ms at h = dt / STARTUP_REFINE
STARTUP_REFINE = 16


def _startup(loop, m: Mission, reference, noise, x, pp, pc, n_max, out):
    """The initial shape transient (S_s(0) != 0 decays at ~3200 1/s) is not smooth on the
    scale of a 2 ms step; integrating it at dt/16 removes the first-step error (5e-5 rad
    at dt = 2 ms otherwise), after which the solution is smooth.  Logs every dt, into
    out[:k]; returns (state, logged rows, status)."""
    k = min(n_max, int(np.ceil(STARTUP_S / m.dt - 1e-9)))
    r = STARTUP_REFINE
    rows = loop.rows_per_step
    g = np.arange(rows * k * r + 1) * (m.dt / (rows * r))
    noise_f = noise if noise is None or callable(noise) or np.ndim(noise) == 1 else \
        np.column_stack([np.interp(g, grid(m), c) for c in np.asarray(noise, float).T])
    dref, _ = derived_rows(loop, reference, g.size, m.dt / (rows * r), pc)
    dist = signal_rows(m, noise_f, g, loop.system)
    log, x, done = loop.run(x, None, dist, m.dt / r, pp, pc, k * r, derived=dref)
    kept = log[::r]
    out[:len(kept)] = kept
    if done < k * r:
        return x, len(kept), _diverged(loop, x, done - 1, dref, dist, m.dt / r, pp, pc, done * m.dt / r)
    return x, k, "completed"
