"""The signals a run samples on its grid: reference rows and their Algorithm-1 rows
(memoized), the disturbance and measurement noise rows.

A disturbance or noise given as a callable of time is sampled by one rule (``sampled``):
called once on the whole times array first (a vectorised callable, t[n] -> (n, width));
if that raises or returns another shape, called per sample (t -> (width,)).  Either form
gives the same rows, so the same run."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation.checks import check_positive
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError, check_finite
from qrm_toolchain.runtime.simulation.mission import load as load_mission


def grid(mission: Mission) -> np.ndarray:
    """The times of a run's signal rows: 2 s rows per step (RK4 reads the signals at
    each substep's start, middle and end) over n + 1 steps, so that the log also holds
    the final state t_n (the last x_next is unused)."""
    n = int(round(mission.duration / mission.dt))
    rows = 2 * mission.substeps
    return np.arange(rows * (n + 1) + 1) * (mission.dt / rows)


def disturbance_at(mission: Mission, t: np.ndarray) -> np.ndarray:
    """tau_dL at times t as (n, 3) rows: a constant or a callable of time, vectorised or
    per sample (``sampled``); a non-finite sample is reported with its time and axis."""
    if not callable(mission.disturbance):
        return mission.disturbance_at(t)
    d = sampled("disturbance", mission.disturbance, np.asarray(t, dtype=float), 3)
    check_finite("disturbance", d, t, ("x", "y", "z"))
    return np.ascontiguousarray(d)


def sampled(name: str, fn: Callable[[Any], Any], t: np.ndarray, width: int) -> np.ndarray:
    """fn, a callable of time, on the times t as an (n, width) float array.  fn(t) on the
    whole array first (a vectorised callable: one call); if it raises or its result is not
    (n, width), fn(t_i) per sample, each of which must be (width,) (a scalar callable such as
    ``lambda t: [0, 0, np.sin(t)]``).  One MissionError saying what each form gave when
    neither fits (chained to the per-sample exception, if one was raised)."""
    n = t.size
    try:
        on_array = np.asarray(fn(t), dtype=float)
        if on_array.shape == (n, width):
            return on_array
        tried = f"returned shape {on_array.shape} on the times array"
    except Exception as e:  # noqa: BLE001 -- a scalar callable on an array: retried per sample
        tried = f"raised {type(e).__name__} on the times array"
    try:
        rows = [np.asarray(fn(float(ti)), dtype=float) for ti in t]
    except Exception as e:  # noqa: BLE001 -- named in the one-line error, and chained
        per_sample, cause = f"raised {type(e).__name__}: {e}".split("\n")[0], e
    else:
        bad = next((r.shape for r in rows if r.shape != (width,)), None)
        if bad is None:
            return np.array(rows, dtype=float).reshape(n, width)
        per_sample, cause = f"returned shape {bad}", None
    raise MissionError(
        f"{name}: callable {tried} and {per_sample} per sample; expected ({n}, {width}) on the "
        f"array t (vectorised) or ({width},) for one time t"
    ) from cause


def signal_rows(mission: Mission, noise, t: np.ndarray, model: QRMModel) -> np.ndarray:
    """The closed loop's disturbance input at times t: without noise, tau_dL alone (the C
    loop fills the zero noise columns), as one 1-D row when it is constant; otherwise
    [tau_dL, noise] rows (model.ndist columns); with drag (runtime.plant.options) the wind velocity
    follows: [tau_dL, noise, wind] rows, or one such row when all three are constant."""
    po = mission.plant_options
    if po.payload_mass is not None:  # m_p(t) switches: always rows
        wind = po.wind_at(t) if po.drag_linear is not None else np.zeros((t.size, 0))
        return np.hstack([disturbance_at(mission, t), noise_at(noise, t, model), wind, po.payload_at(t)[:, None]])
    if po.drag_linear is not None:
        if noise is None and not callable(mission.disturbance) and po.wind_constant:
            return np.r_[disturbance_at(mission, t[:1])[0], np.zeros(2 * model.nq), po.wind]
        return np.hstack([disturbance_at(mission, t), noise_at(noise, t, model), po.wind_at(t)])
    if noise is None:
        if not callable(mission.disturbance):
            return disturbance_at(mission, t[:1])[0]  # validated (finite, 3 numbers) at t[0]
        return disturbance_at(mission, t)
    return np.hstack([disturbance_at(mission, t), noise_at(noise, t, model)])


# Reference rows and their Algorithm-1 rows depend only on the reference, the grid and
# the controller's parameters: the most recent ones are kept (up to _ROW_CACHE_BYTES per
# cache; a larger array is not kept) so that a repeated mission (sweeps, benchmarks)
# skips them.  Cached arrays are read-only; the lock makes the caches safe for sweeps'
# threads (the rows are computed outside it).
_ROW_CACHE_BYTES = 64 << 20
_REF_ROWS: OrderedDict = OrderedDict()
_ALG1_ROWS: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _reference_key(reference) -> tuple:
    ee, sh = reference.end_effector, reference.shape
    pts, times = np.asarray(ee.points, float), np.asarray(ee.times, float)
    return (
        type(ee).__name__,
        getattr(ee, "blend", None),
        pts.shape,
        pts.tobytes(),
        times.tobytes(),
        type(sh).__name__,
        repr(sh.coefficients),
    )


def _lru_get(cache: OrderedDict, key, make) -> np.ndarray:
    with _CACHE_LOCK:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    val = make()
    if val.nbytes > _ROW_CACHE_BYTES:
        return val
    val.flags.writeable = False
    with _CACHE_LOCK:
        cache[key] = val
        total = sum(v.nbytes for v in cache.values())
        while total > _ROW_CACHE_BYTES:
            _, old = cache.popitem(last=False)
            total -= old.nbytes
    return val


def reference_rows(reference, count: int, spacing: float) -> np.ndarray:
    """reference.sample(np.arange(count) * spacing), memoized (read-only)."""
    key = (_reference_key(reference), int(count), float(spacing))
    return _lru_get(_REF_ROWS, key, lambda: reference.sample(np.arange(count) * spacing))


def alg1_rows_on_grid(loop, reference, count: int, spacing: float, pc) -> np.ndarray:
    """The Algorithm-1 rows (ClosedLoop.alg1_rows) of the reference on the grid
    arange(count) * spacing, memoized per loop, reference, grid and controller parameters."""
    pc = np.ascontiguousarray(pc, dtype=float)
    key = (
        loop.reference_function.name(),
        str(loop.library),
        _reference_key(reference),
        int(count),
        float(spacing),
        pc.tobytes(),
    )
    return _lru_get(_ALG1_ROWS, key, lambda: loop.alg1_rows(reference_rows(reference, count, spacing), pc))


def signal_grid(mission, duration=None, dt=None) -> np.ndarray:
    """The times at which simulate samples disturbance and noise (for array noise)."""
    mission = load_mission(mission)
    if duration is not None:
        mission = replace(mission, duration=check_positive("duration", duration))
    if dt is not None:
        mission = replace(mission, dt=check_positive("dt", dt))
    return grid(mission)


def noise_columns(model: QRMModel) -> tuple[str, ...]:
    """Names of the noise columns: q then q' per coordinate."""
    return (*model.coordinate_names, *(f"{c}_dot" for c in model.coordinate_names))


def noise_at(noise, t: np.ndarray, model: QRMModel | None = None) -> np.ndarray:
    """Measurement noise [noise_q, noise_qd] at times t as an (n, 2 nq) array; a
    non-finite sample is reported with its time and component."""
    model = shared_model() if model is None else model
    w = 2 * model.nq
    a = _noise_samples(noise, t, w)
    check_finite("noise", np.broadcast_to(a, (t.size, w)), t, noise_columns(model))
    return a


def _noise_samples(noise, t: np.ndarray, w: int) -> np.ndarray:
    n = t.size
    if noise is None:
        return np.zeros((n, w))
    if callable(noise):
        return sampled("noise", noise, t, w)
    a = np.asarray(noise, dtype=float)
    if a.shape == (w,):
        return np.broadcast_to(a, (n, w))
    if a.shape != (n, w):
        raise MissionError(
            f"noise: array of shape {a.shape}, expected ({w},) or ({n}, {w}) "
            "sampled on signal_grid(mission, duration, dt)"
        )
    return a
