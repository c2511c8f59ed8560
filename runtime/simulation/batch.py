"""The lock-step batched closed loop: LANES runs of one compiled closed loop
(driver.ClosedLoop) advanced together in one compiled call, their states side by side
so that every operation of the step is one SIMD operation over the runs.

``batch_loop(loop)`` makes (and memoizes) a ``BatchLoop`` from a ClosedLoop: its
integrator step emitted lane-wise (runtime/simulation/batch_c.py),
followed by a batched time loop, compiled once into the content-addressed cache
(runtime/model/cache.py) next to the serial loop's.  Each run brings its own state,
Algorithm-1 rows, disturbance (and noise) rows and parameter vectors (pp, pc); a run
that diverges (its state not finite: the serial loop's check) or has fewer steps to go
stops and is masked while the others go on.

Results: every lane runs the same instructions (the serial step's operations in the
serial step's order, on vectors of runs), so that a run's result does not depend on its
lane or on the other runs of its batch.  It is not the serial loop's to the bit: that one
is compiled with -ffast-math (driver.CFLAGS), which lets gcc reassociate, and the batch
fuses multiply-adds and computes sin and cos with its own kernels (batch_c, < 1 ulp);
the two agree within BATCH_TOLERANCE (tests/test_batch_loop.py).  Without a C compiler
(or for a graph holding an operation batch_c cannot emit), ``batch_loop`` returns None
and callers run the serial loop.
"""

from __future__ import annotations

import ctypes
import os
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.model import cache as _cache
from qrm_toolchain.runtime.simulation.batch_c import LANES, UnsupportedOperation, batch_source
from qrm_toolchain.runtime.simulation.driver import ClosedLoop, LoopInputs

# No -ffast-math: it lets gcc reassociate and vectorize sin/cos with libmvec's (whose
# rounding differs between vector and scalar code): the batch vectorizes across runs
# only, and every lane runs the same instructions.  FMA contraction is allowed (the same
# fused operations in every lane), -fno-math-errno makes sqrt one vsqrtpd, and
# pressure-aware scheduling spills less in the long straight-line step.  Measured on the
# paper's step (min of 60 x 100 steps, 4 lanes): 1.62 us per lane-step IEEE and
# unscheduled, 1.41 us with these flags; -O2 2.5 us, 8 lanes 2.1-2.6 us (spills).
# -freciprocal-math (one of -ffast-math's, the serial loop's): the vector field's 98
# divisions share 15 denominators, each divided once and multiplied by (vdivpd was a
# fifth of the vector field's samples); the same operations in every lane.
CFLAGS = (
    "-O3", "-march=native", "-fno-math-errno", "-ffp-contract=fast", "-freciprocal-math", "-fschedule-insns",
    "-fsched-pressure", "-Wno-psabi", "-fPIC",
)  # fmt: skip
LDFLAGS = ("-shared",)
# measured: every logged signal and the final state within 2e-12 of the serial loop's
# relative to max(1, |value|) over mission 1 and the 3-joint mission (20 s each)
BATCH_TOLERANCE = 1e-9
SERIAL_ENV = "QRM_SWEEP_SERIAL"  # "1": sweeps run each task through simulate (the serial loop)
CHUNK_STEPS = 2048  # steps per compiled call: Ctrl-C between calls, as the serial loop

_DP = ctypes.POINTER(ctypes.c_double)
_LP = ctypes.POINTER(ctypes.c_longlong)
_PP = ctypes.POINTER(ctypes.c_void_p)


def serial_forced() -> bool:
    """The environment asks sweeps for the serial path ($QRM_SWEEP_SERIAL=1)."""
    return os.environ.get(SERIAL_ENV, "") not in ("", "0")


@dataclass(frozen=True)
class Lane:
    """One run of a batch: its initial state, its inputs on its grid (LoopInputs: the
    Algorithm-1 rows, the disturbance rows or one constant row, pp and pc), its steps."""

    x0: np.ndarray
    inputs: LoopInputs
    steps: int
    start: int = 0  # the step it starts at (its rows are read from start * rows_per_step)


@dataclass(frozen=True)
class LaneResult:
    """A lane's log rows (steps start .. start + done - 1, the columns asked for), its
    last finite state and whether it stopped on a non-finite state."""

    log: np.ndarray
    x: np.ndarray
    done: int
    diverged: bool


class BatchLoop:
    """A ClosedLoop's step, compiled LANES-wide: ``run`` integrates any number of runs,
    LANES at a time.  cols: the log columns its step computes (default all)."""

    def __init__(self, loop: ClosedLoop, library, cols=None) -> None:
        self.loop = loop
        self.cols = np.arange(loop.nlog) if cols is None else np.asarray(cols, dtype=np.int64)
        lib = ctypes.CDLL(str(library))
        self._run = lib.qrm_bl_run
        self._run.restype = ctypes.c_longlong
        self._run.argtypes = [
            ctypes.c_longlong,
            ctypes.c_longlong,
            _LP,
            _LP,
            _LP,
            _DP,
            _PP,
            _PP,
            _LP,
            ctypes.c_longlong,
            ctypes.c_double,
            _DP,
            _DP,
            _PP,
            ctypes.c_longlong,
            ctypes.c_longlong,
            ctypes.c_longlong,
            _LP,
        ]
        self._lib = lib

    def run(self, lanes: list[Lane], h: float, cols=None) -> list[LaneResult]:
        """Each lane's steps of size h, LANES lanes per compiled call (the last group
        padded with stopped copies of its first lane); cols: the log columns kept (default
        all the step computes, self.cols), each lane's log an (its steps, len(cols)) array."""
        cols = self.cols if cols is None else np.asarray(cols, dtype=np.int64)
        where = np.searchsorted(self.cols, cols)  # the columns' places in the step's log
        if np.any(where >= self.cols.size) or np.any(self.cols[np.minimum(where, self.cols.size - 1)] != cols):
            raise ValueError(f"log columns {cols.tolist()}: this batched loop computes {self.cols.tolist()}")
        out = []
        for g in range(0, len(lanes), LANES):
            out.extend(self._group(lanes[g : g + LANES], h, np.ascontiguousarray(where, dtype=np.int64)))
        return out

    def _group(self, lanes: list[Lane], h: float, cols: np.ndarray) -> list[LaneResult]:
        """Up to LANES lanes in one lock-step run, CHUNK_STEPS steps per compiled call."""
        loop, real = self.loop, len(lanes)
        lanes = lanes + [lanes[0]] * (LANES - real)
        keep, width = self._rows(lanes)
        x = np.array([lane.x0 for lane in lanes], dtype=float)
        pp = np.array([lane.inputs.plant_params for lane in lanes], dtype=float)
        pc = np.array([lane.inputs.controller_params for lane in lanes], dtype=float)
        if x.shape[1] != loop.nx or pp.shape[1] != loop.npp:
            raise ValueError(f"x0 must have {loop.nx} entries and pp {loop.npp}, got {x.shape}, {pp.shape}")
        starts = np.array([lane.start for lane in lanes], dtype=np.int64)
        ends = starts + np.array([lane.steps for lane in lanes], dtype=np.int64)
        active = (ends > starts).astype(np.int64)
        active[real:] = 0
        self._check_start(starts, active)
        # column-major logs (each signal contiguous for the metrics' passes), one length
        n = int(ends.max())
        logs = [np.empty((cols.size, n)).T for _ in range(real)]
        logs += [logs[0]] * (LANES - real)  # the padding lanes never write
        refs, dists = (np.array([a.ctypes.data for a in keep[i::2]], dtype=np.uintp) for i in (0, 1))
        strides = np.array([0 if d.ndim == 1 else d.shape[1] for d in keep[1::2]], dtype=np.int64)
        log_ptrs = np.array([a.ctypes.data for a in logs], dtype=np.uintp)
        done, k = starts.copy(), int(starts.min())
        while active.any():
            k1 = min(k + CHUNK_STEPS, int(ends[active.astype(bool)].max()))
            self._run(
                k, k1, _l(ends), _l(active), _l(done), _d(x), _p(refs), _p(dists), _l(strides),
                width, float(h), _d(pp), _d(pc), _p(log_ptrs), 1, n, cols.size, _l(cols),
            )  # fmt: skip
            k = k1
        return [
            LaneResult(logs[b][starts[b] : done[b]], x[b].copy(), int(done[b] - starts[b]), bool(done[b] < ends[b]))
            for b in range(real)
        ]

    def _rows(self, lanes: list[Lane]) -> tuple[list, int]:
        """Each lane's Algorithm-1 and disturbance rows, checked, as contiguous arrays
        ([alg1, dist] per lane), and their common width (3 or ndist; mixed: widened)."""
        loop, rows = self.loop, self.loop.rows_per_step
        widths = {self._dist(lane.inputs.dist).shape[-1] for lane in lanes}
        full = len(widths) > 1 or not widths <= {3, loop.ndist}
        keep = []
        for lane in lanes:
            alg1 = np.ascontiguousarray(lane.inputs.alg1, dtype=float)
            dist = self._dist(lane.inputs.dist, full)
            need = rows * (lane.start + lane.steps) + 1
            if (
                alg1.ndim != 2
                or alg1.shape[0] < need
                or alg1.shape[1] != loop.ndref
                or dist.shape[-1] != (loop.ndist if full else dist.shape[-1])
                or (dist.ndim == 2 and dist.shape[0] < need)
            ):
                raise ValueError(
                    f"a lane's ref/dist rows must be at least {need} (ref: {loop.ndref} columns, "
                    f"dist: 3 or {loop.ndist}), got {alg1.shape}, {dist.shape}"
                )
            keep += [alg1, dist]
        return keep, loop.ndist if full else widths.pop()

    @staticmethod
    def _check_start(starts: np.ndarray, active: np.ndarray) -> None:
        """The lanes of one call start at the same step (the time loop's k is shared)."""
        if np.unique(starts[active.astype(bool)]).size > 1:
            raise ValueError("the lanes of a batch must start at the same step")

    def _dist(self, dist, full: bool = False) -> np.ndarray:
        d = np.ascontiguousarray(dist, dtype=float)
        if full and d.shape[-1] == 3:
            from qrm_toolchain.runtime.simulation.loop import full_dist_rows

            d = full_dist_rows(self.loop.model, d, self.loop.ndist)
            return d[0] if np.ndim(dist) == 1 else d
        return d


def _l(a: np.ndarray):
    return a.ctypes.data_as(_LP)


def _d(a: np.ndarray):
    return a.ctypes.data_as(_DP)


def _p(a: np.ndarray):
    return a.ctypes.data_as(_PP)


_BATCH: dict = {}
_LOCK = threading.Lock()


def pruned_step(step: ca.Function, cols) -> ca.Function:
    """The step with only the log columns cols (ascending): the vector field's unread log
    entries, and whatever only they need, are not computed (11,248 -> 11,104 operations a
    step for the sweep's 27 of the paper's 112 columns)."""
    ins = step.mx_in()
    x_next, log = step.call(ins, True, False)  # inlined: split_step finds the field's calls
    return ca.Function(step.name(), ins, [x_next, log[[int(c) for c in cols]]])


def batch_loop(loop: ClosedLoop, cols=None) -> BatchLoop | None:
    """The batched form of a compiled closed loop computing the log columns cols (ascending;
    default all), memoized per loop and columns, or None: no C compiler (the loop runs in
    CasADi's evaluator), or an operation batch_c cannot emit."""
    if loop.library is None:
        return None
    cols = None if cols is None else tuple(int(c) for c in cols)
    if cols is not None and (list(cols) != sorted(set(cols)) or not all(0 <= c < loop.nlog for c in cols)):
        raise ValueError(f"log columns {list(cols)}: ascending, distinct, in 0 .. {loop.nlog - 1}")
    key = (id(loop), cols)
    with _LOCK:
        if key in _BATCH and _BATCH[key][0] is loop:
            return _BATCH[key][1]
    try:
        step = loop.step_function if cols is None else pruned_step(loop.step_function, cols)
        source = batch_source(step, loop.rows_per_step, loop.nlog if cols is None else len(cols))
        made = BatchLoop(loop, _cache.build_library("batch_loop", source, CFLAGS, LDFLAGS), cols)
    except (UnsupportedOperation, _cache.CompilerNotFound):
        made = None
    with _LOCK:
        _BATCH[key] = (loop, made)
    return made
