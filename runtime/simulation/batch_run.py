"""Many runs of simulate's closed loop at once: each run prepared as simulate prepares it
(overrides.prepare_run, its reference, its rows on its grid), then the runs that share a
compiled loop advanced in lock step by its batched form (batch.BatchLoop), etd4's refined
startup included, and each run's log columns and status returned as simulate's Result
would hold them.  Runs whose loop has no batched form (no C compiler) go through the
serial loop (driver.ClosedLoop.run) with the same inputs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from qrm_toolchain.runtime.simulation import run as serial
from qrm_toolchain.runtime.simulation.batch import Lane, LaneResult, batch_loop
from qrm_toolchain.runtime.simulation.driver import ClosedLoop, LoopInputs
from qrm_toolchain.runtime.simulation.loop import log_fields
from qrm_toolchain.runtime.simulation.mission import Mission
from qrm_toolchain.runtime.simulation.overrides import Prepared, RunOptions, prepare_run
from qrm_toolchain.runtime.simulation.signals import alg1_rows_on_grid, grid, signal_rows


@dataclass(frozen=True)
class Setup:
    """One run, prepared: its Prepared mission, compiled loop, inputs on its grid and
    initial state, its noise (etd4's startup resamples it) and its reference."""

    prepared: Prepared
    loop: ClosedLoop
    inputs: LoopInputs
    x0: np.ndarray
    noise: Any
    reference: Any

    @property
    def mission(self) -> Mission:
        return self.prepared.mission


@dataclass(frozen=True)
class Outcome:
    """A run's logged signals (only the fields asked for, by name, with "t") and its
    status ("completed" or the serial loop's "diverged ..." line)."""

    arrays: dict
    status: str


def setup(mission: Mission, options: RunOptions) -> Setup:
    """A run prepared exactly as simulate prepares it (every check included)."""
    prepared = prepare_run(mission, options)
    reference, x0 = serial._start(prepared)
    m = prepared.mission
    loop = serial.closed_loop_for(
        m, prepared.model, prepared.controller_params, prepared.plant_model.actuators,
        prepared.plant_model.joint_torque_limits,
    )  # fmt: skip
    inputs, x0 = serial._loop_inputs(prepared, loop, reference, options.noise, x0)
    return Setup(prepared, loop, inputs, x0, options.noise, reference)


def field_columns(loop: ClosedLoop, names: tuple) -> tuple[np.ndarray, dict]:
    """The log columns of the named fields, and each field's slice of them."""
    cols, where, i = [], {}, 0
    for name, w in log_fields(loop.model, loop.features):
        if name in names:
            where[name] = (slice(len(cols), len(cols) + w), w)
            cols.extend(range(i, i + w))
        i += w
    return np.array(cols, dtype=np.int64), where


def simulate_many(setups: list[Setup], fields: tuple) -> list[Outcome]:
    """Each run's named log fields and status, as simulate would log them; the runs that
    share a compiled loop (and step) are advanced in lock step."""
    groups: dict = {}
    for i, s in enumerate(setups):
        groups.setdefault((id(s.loop), s.mission.dt, s.mission.duration, s.mission.method), []).append(i)
    out: list = [None] * len(setups)
    for members in groups.values():
        for i, o in zip(members, _run_group([setups[i] for i in members], fields)):
            out[i] = o
    return out


def _run_group(setups: list[Setup], fields: tuple) -> list[Outcome]:
    loop, mission = setups[0].loop, setups[0].mission
    cols, where = field_columns(loop, fields)
    n = int(round(mission.duration / mission.dt)) + 1  # log rows: t = 0 .. duration
    batch = batch_loop(loop, cols)  # its step computes only these log columns
    logs = [np.empty((cols.size, n)).T for _ in setups]  # column-major: each signal contiguous
    done = [0] * len(setups)
    status = ["completed"] * len(setups)
    xs = [s.x0 for s in setups]
    if mission.method == "etd4":
        _startup(batch, setups, cols, logs, xs, done, status)
    live = [i for i, s in enumerate(status) if s == "completed" and done[i] < n]
    lanes = [Lane(xs[i], setups[i].inputs, n - done[i], done[i]) for i in live]
    results = _advance(batch, loop, lanes, mission.dt, cols)
    for i, r in zip(live, results):
        logs[i][done[i] : done[i] + r.done] = r.log
        done[i] += r.done
        if r.diverged:
            status[i] = serial._diverged(loop, r.x, done[i] - 1, setups[i].inputs, mission.dt, done[i] * mission.dt)
    return [_outcome(logs[i][: done[i]], where, mission.dt, status[i]) for i in range(len(setups))]


def _startup(batch, setups: list[Setup], cols, logs, xs, done, status) -> None:
    """etd4's first STARTUP_S at dt / STARTUP_REFINE, logged every dt (run._startup's)."""
    loop, mission = setups[0].loop, setups[0].mission
    r, rows = serial.STARTUP_REFINE, loop.rows_per_step
    k = min(len(logs[0]), int(np.ceil(serial.STARTUP_S / mission.dt - 1e-9)))
    h = mission.dt / r
    fine = np.arange(rows * k * r + 1) * (mission.dt / (rows * r))
    lanes, fine_inputs = [], []
    for i, s in enumerate(setups):
        noise_f = (
            s.noise
            if s.noise is None or callable(s.noise) or np.ndim(s.noise) == 1
            else np.column_stack([np.interp(fine, grid(s.mission), c) for c in np.asarray(s.noise, float).T])
        )
        alg1 = alg1_rows_on_grid(loop, s.reference, fine.size, h / rows, s.inputs.controller_params)
        inputs = replace(s.inputs, alg1=alg1, dist=signal_rows(s.mission, noise_f, fine, loop.model))
        fine_inputs.append(inputs)
        lanes.append(Lane(xs[i], inputs, k * r))
    for i, res in enumerate(_advance(batch, loop, lanes, h, cols)):
        kept = res.log[::r]
        logs[i][: len(kept)] = kept
        xs[i], done[i] = res.x, (len(kept) if res.diverged else k)
        if res.diverged:
            status[i] = serial._diverged(loop, res.x, res.done - 1, fine_inputs[i], h, res.done * h)


def _advance(batch, loop: ClosedLoop, lanes: list[Lane], h: float, cols: np.ndarray) -> list[LaneResult]:
    """The lanes through the batched loop, or one by one through the serial one."""
    if batch is not None:
        return batch.run(lanes, h, cols)
    out = []
    for lane in lanes:
        rows = loop.rows_per_step
        inputs = lane.inputs.rows(rows * lane.start, rows * lane.steps + 1)
        log, x, ran = loop.run(lane.x0, inputs, h, lane.steps)
        out.append(LaneResult(log[:, cols], x, ran, ran < lane.steps))
    return out


def _outcome(log: np.ndarray, where: dict, dt: float, status: str) -> Outcome:
    arrays = {name: (log[:, s] if w > 1 else log[:, s.start]) for name, (s, w) in where.items()}
    arrays["t"] = np.arange(len(log)) * dt
    return Outcome(arrays, status)
