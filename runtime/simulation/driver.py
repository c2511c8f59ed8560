"""The compiled closed loop: the C source of runtime/simulation/loop.py's graph (an
integrator step of it, its vector field and Algorithm 1's rows, by CasADi) followed by
the C time loop (generated/c/qrm_closed_loop.c, rendered from
templates/c99/qrm_closed_loop.c.jinja by ``qrm derive generate``), compiled once, and
``ClosedLoop``, which runs it through ctypes; ``build`` makes (and memoizes) one.

Compiled libraries live in the same content-addressed cache as the model's
(runtime/model/cache.py), keyed by the SHA-256 of their C source, compiler and flags.

Without a C compiler (and no compiled copy in the cache) the same step function is
evaluated by CasADi's virtual machine instead (``ClosedLoop`` with ``library=None``: the
same inputs, log rows and divergence handling, the same results to rounding, and
EVALUATOR_SLOWDOWN times slower), after one line on stderr saying so.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.mixer import joint_torque_limits
from qrm_toolchain.runtime.control.options import ControllerOptions, check_gains_fit
from qrm_toolchain.runtime.model import cache as _cache
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation.integrators import RK4, Integrator, step_function
from qrm_toolchain.runtime.simulation.loop import (
    closed_loop_function,
    derived_width,
    full_dist_rows,
    log_width,
    ref_width,
    reference_row_function,
)

DRIVER = "qrm_closed_loop.c"  # in the generated set's c/
# -ffast-math halves the loop's time (reassociation lets gcc vectorize the SX code);
# finite-math stays on so that the driver's non-finite check is kept.
# Linking with -ffast-math would add crtfastmath.o, which flushes subnormals to zero
# for the whole process (numpy, hypothesis...): compile with it, link without it.
# -fno-semantic-interposition lets gcc inline the step (and CasADi's exported helpers,
# casadi_sq: ~260 calls per step through the PLT otherwise) into the time loop: -10 %.
CFLAGS = ("-O3", "-march=native", "-ffast-math", "-fno-finite-math-only", "-fno-semantic-interposition", "-fPIC")
LDFLAGS = ("-shared",)
# The CasADi evaluator's wall time over the compiled loop's, whole runs of the paper's two
# missions in a warm process: point stabilization 2.0 s / 0.07 s, pick and place 3.3 s / 0.12 s.
EVALUATOR_SLOWDOWN = 30
# Their results differ from the compiled loop's by rounding only (the C is compiled with
# -ffast-math): measured on both missions, every logged array and metric within 6e-13 of
# it relative to max(1, |value|); tests/test_no_compiler.py holds them to this bound.
EVALUATOR_TOLERANCE = 1e-10
ACCUM_KEPT = 8  # step counts whose mapaccum the evaluator keeps per loop
# Set in the environment once the notice is printed: a sweep's worker processes, which
# inherit it, do not repeat it.
NOTICE_ENV = "QRM_EVALUATOR_NOTICE_SHOWN"


# --------------------------------------------------------------------------- compiling
def _c_source(
    model: QRMModel, step: ca.Function, rhs: ca.Function, alg: ca.Function, features: physics.Features = physics.NONE
) -> str:
    """The CasADi code of the three functions, the driver's size macros, then the
    driver rendered for this model by the codegen (generated set's c/qrm_closed_loop.c).
    The state and disturbance-row widths are the driver's own (the layout's) unless the
    plant options change them."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("closed_loop.c", {"with_header": False})
        for fn in (step, rhs, alg):
            cg.add(fn)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "closed_loop.c").read_text()
    driver = model.directory / "c" / DRIVER
    if not driver.is_file():
        raise FileNotFoundError(
            f"{driver}: the closed-loop driver is missing from the generated set (regenerate: qrm derive generate)"
        )
    macros = {
        "QRM_CL_STEP": step.name(),
        "QRM_CL_RHS": rhs.name(),
        "QRM_CL_ALG": alg.name(),
        "QRM_CL_ROWS": step.size1_in(1) // derived_width(model) - 1,
        "QRM_CL_NREF": ref_width(model),
        "QRM_CL_NDREF": derived_width(model),
        "QRM_CL_NLOG": log_width(model, features),
    }
    text = driver.read_text()
    if features.any:
        if "#ifndef QRM_CL_NX" not in text:
            raise FileNotFoundError(
                f"{driver}: this closed-loop driver fixes the state width; the plant "
                "options need a newer one (regenerate: qrm derive generate)"
            )
        macros |= {
            "QRM_CL_NX": physics.state_width(model, features),
            "QRM_CL_NDIST": physics.dist_width(model, features),
        }
    defs = "".join(f"#define {k} {v}\n" for k, v in macros.items())
    return src + "\n" + defs + text


def compile_library(source: str) -> Path:
    """The closed loop's shared library, built into the model's cache (runtime/model/cache.py)."""
    return _cache.build_library("closed_loop", source, CFLAGS, LDFLAGS)


def _library_or_none(source: str) -> Path | None:
    """compile_library(source), or None (the CasADi evaluator, after the notice) when
    there is no C compiler and no compiled copy in the cache."""
    try:
        return compile_library(source)
    except _cache.CompilerNotFound:
        evaluator_notice()
        return None


def evaluator_notice() -> None:
    """One line on stderr, once per process (and its sweep workers): no compiler, the
    CasADi evaluator runs the loop, how much slower."""
    if os.environ.get(NOTICE_ENV):
        return
    os.environ[NOTICE_ENV] = "1"
    from tqdm import tqdm  # written above a progress bar or activity line, not into it

    tqdm.write(
        "qrm: no C compiler found ($CC, cc, gcc, clang): the closed loop runs in CasADi's evaluator, "
        f"~{EVALUATOR_SLOWDOWN}x slower; install a C compiler (or set $CC) for full speed",
        file=sys.stderr,
    )


_DP = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


@dataclass(frozen=True)
class LoopInputs:
    """What the compiled loop reads besides its state, on a run's grid: the Algorithm-1
    rows of the reference (ClosedLoop.alg1_rows), the disturbance rows (or one constant
    1-D row), and the plant's (pp) and the controller's (pc) parameter vectors."""

    alg1: np.ndarray
    dist: np.ndarray
    plant_params: np.ndarray
    controller_params: np.ndarray

    def rows(self, start: int, count: int) -> LoopInputs:
        """Rows start .. start + count - 1 (a constant 1-D dist row stays as it is)."""
        dist = self.dist if self.dist.ndim == 1 else self.dist[start : start + count]
        return replace(self, alg1=self.alg1[start : start + count], dist=dist)


@dataclass
class ClosedLoop:
    """A compiled closed loop: ``run`` integrates, ``rhs`` evaluates x' at one point.
    library None: no compiled code, the same functions evaluated by CasADi (``run`` maps
    the step over the steps with ``mapaccum``; same arguments, results and divergence
    handling as the C time loop, generated/c/qrm_closed_loop.c)."""

    model: QRMModel
    plant: str
    options: ControllerOptions
    substeps: int
    method: str
    stiff: tuple
    step_function: ca.Function
    rhs_function: ca.Function
    reference_function: ca.Function
    library: Path | None
    features: physics.Features = physics.NONE

    def __post_init__(self) -> None:
        model = self.model
        f = self.features
        self.nlog, self.nref, self.ndref = log_width(model, f), ref_width(model), derived_width(model)
        self.nx, self.ndist, self.npp = (
            physics.state_width(model, f),
            physics.dist_width(model, f),
            len(physics.plant_param_names(model, f)),
        )
        self._lib: ctypes.CDLL | None = None
        self._accum: dict[int, ca.Function] = {}  # the evaluator's step mapped over n steps, by n
        # the evaluator's step as one SX graph: the MX step calls the vector field as a
        # function; inlined, CasADi's VM runs a run 2.4x faster (point stabilization 1.4 s, not 3.2 s)
        self._expanded: ca.Function | None = None
        if self.library is not None:
            self._bind(ctypes.CDLL(str(self.library)))

    def _bind(self, lib: ctypes.CDLL) -> None:
        """The compiled library's three entry points."""
        self._run = lib.qrm_cl_run
        self._run.restype = ctypes.c_longlong
        self._run.argtypes = [
            ctypes.c_longlong,
            _DP,
            _DP,
            _DP,
            ctypes.c_longlong,
            ctypes.c_longlong,
            ctypes.c_double,
            _DP,
            _DP,
            _DP,
            ctypes.c_longlong,
            ctypes.c_longlong,
        ]
        self._rhs = lib.qrm_cl_rhs_eval
        self._rhs.restype = ctypes.c_int
        self._rhs.argtypes = [_DP] * 6
        self._alg = lib.qrm_cl_alg_rows
        self._alg.restype = ctypes.c_int
        self._alg.argtypes = [ctypes.c_longlong, _DP, _DP, _DP]
        self._lib = lib

    @property
    def rows_per_step(self) -> int:
        return 2 * self.substeps

    def alg1_rows(self, ref, pc) -> np.ndarray:
        """Reference rows -> their Algorithm-1 rows (the derived reference rows), compiled."""
        ref = np.ascontiguousarray(np.atleast_2d(ref), dtype=float)
        if ref.shape[1] != self.nref:
            raise ValueError(f"ref rows must have {self.nref} columns, got {ref.shape}")
        pc = np.ascontiguousarray(pc, dtype=float)
        if self._lib is None:
            return np.asarray(self.reference_function.map(ref.shape[0])(ref.T, pc), dtype=float).T.copy()
        out = np.empty((ref.shape[0], self.ndref))
        if self._alg(ref.shape[0], _ptr(ref), _ptr(pc), _ptr(out)) < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return out

    def run(self, x0, inputs: LoopInputs, h: float, n: int, out=None) -> tuple[np.ndarray, np.ndarray, int]:
        """n steps of size h from x0; inputs: (2 s n + 1, .) rows on the half-substep grid.
        Its dist rows have 3 (tau_dL, zero noise) or ndist columns; a 1-D dist (3 or ndist)
        is one constant row, read in place by the C loop (no rows materialized).  out: an
        optional (n, nlog) float array (any strides, e.g. the transpose of a C-contiguous
        (nlog, n) array, so that each logged signal is contiguous) the log is written into.
        Returns (log rows, final state, rows written)."""
        x = np.array(x0, dtype=float, copy=True)
        if x.shape != (self.nx,):
            raise ValueError(f"x0 must have {self.nx} entries, got shape {x.shape}")
        alg1 = np.ascontiguousarray(inputs.alg1, dtype=float)
        dist = np.ascontiguousarray(inputs.dist, dtype=float)
        need = self.rows_per_step * n + 1
        width = dist.shape[-1] if dist.ndim else 0
        if dist.ndim == 1 and width in (3, self.ndist):
            stride = 0
        elif dist.ndim == 2 and width in (3, self.ndist) and dist.shape[0] == need:
            stride = width
        else:
            stride = -1
        if alg1.shape != (need, self.ndref) or stride < 0:
            raise ValueError(
                f"ref/dist must have {need} rows (dist: 3 or {self.ndist} columns, or one "
                f"1-D row), got {alg1.shape}, {dist.shape}"
            )
        pp = np.ascontiguousarray(inputs.plant_params, dtype=float)
        pc = np.ascontiguousarray(inputs.controller_params, dtype=float)
        if pp.shape != (self.npp,):
            raise ValueError(f"pp must have {self.npp} entries (plant_param_names), got {pp.shape}")
        log = self._log_array(n, out)
        if self._lib is None:
            done = self._evaluate(x, alg1, dist, width, (float(h), pp, pc), log)
            return log[:done], x, done
        rs, cs = (s // log.itemsize for s in log.strides)
        done = self._run(
            n, _ptr(x), _ptr(alg1), _ptr(dist), stride, width, float(h), _ptr(pp), _ptr(pc), _ptr(log), rs, cs
        )
        if done < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return log[:done], x, int(done)

    def _evaluate(self, x: np.ndarray, alg1: np.ndarray, dist: np.ndarray, width: int, hpp: tuple, log) -> int:
        """The C time loop's work (qrm_cl_run) by CasADi: the step over the n = len(log)
        steps in one mapaccum call, each step reading its 2 s + 1 overlapping rows; the
        rows up to the first step whose state is non-finite (included, as in C) are
        logged, x becomes the last finite state.  Returns the rows written."""
        n, rows = len(log), self.rows_per_step
        if not n:
            return 0
        window = rows * np.arange(n)[:, None] + np.arange(rows + 1)  # step k's row indices
        d = full_dist_rows(self.model, dist, self.ndist) if width == 3 else np.atleast_2d(dist)
        if dist.ndim == 1:
            d_steps = np.tile(np.tile(d[0], rows + 1)[:, None], (1, n))
        else:
            d_steps = d[window].reshape(n, -1).T
        # a sweep's threads share the loop: no step between a look-up and its use
        steps = self._accum.get(n)
        if steps is None:
            if len(self._accum) >= ACCUM_KEPT:  # the oldest (a run's chunks have 2-3 lengths)
                self._accum.pop(next(iter(self._accum), None), None)
            if self._expanded is None:
                self._expanded = self.step_function.expand()
            steps = self._accum[n] = self._expanded.mapaccum(n)  # 0.4 s for 2048 steps: memoized
        xs, logs = steps(x, alg1[window].reshape(n, -1).T, d_steps, *hpp)
        xs, logs = np.asarray(xs, dtype=float), np.asarray(logs, dtype=float)
        bad = np.flatnonzero(~np.isfinite(xs).all(axis=0))
        done = int(bad[0]) + 1 if bad.size else n
        log[:done] = logs[:, :done].T
        last = done - 2 if bad.size else done - 1  # the last finite state's step (-1: x0)
        if last >= 0:
            x[:] = xs[:, last]
        return done

    def _log_array(self, n: int, out) -> np.ndarray:
        """out, checked, or a new (n, nlog) log."""
        if out is None:
            return np.empty((n, self.nlog))
        if (
            not isinstance(out, np.ndarray)
            or out.shape != (n, self.nlog)
            or out.dtype != np.float64
            or not out.flags.writeable
            or any(s % out.itemsize for s in out.strides)
        ):
            raise ValueError(f"out must be a writeable float ({n}, {self.nlog}) array")
        return out

    def rhs(self, x, ref_row, dist_row, pp, pc, alg1_row=None) -> np.ndarray:
        """x' at one point; ref_row: a reference row, or None with ``alg1_row`` its
        Algorithm-1 row."""
        out = np.empty(self.nx)
        dref = self.alg1_rows(ref_row, pc)[0] if alg1_row is None else alg1_row
        args = [
            np.ascontiguousarray(a, dtype=float)
            for a in (x, dref, full_dist_rows(self.model, dist_row, self.ndist)[0], pp, pc)
        ]
        if self._lib is None:
            return np.asarray(self.rhs_function(*args), dtype=float).ravel()
        if self._rhs(*[_ptr(a) for a in args], _ptr(out)) < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return out


_CACHE: dict = {}


def build(
    model: QRMModel,
    plant: str,
    opts: ControllerOptions,
    integrator: Integrator = RK4,
    actuators=None,
    features: physics.Features = physics.NONE,
    joint_torque=None,
) -> ClosedLoop:
    """The compiled closed loop for a model, plant, controller and integrator (memoized).
    integrator: the method, substeps and (etd4) the shape axes integrated exactly
    (``stiff_axes``; ignored by rk4); features: the plant options compiled in
    (runtime.plant.options; part of the key when on); joint_torque: each joint's torque
    limit, compiled in like the [actuators] constants (Model.joint_torque_limits; part of
    the key when a joint's differs from max_joint_torque)."""
    check_gains_fit(opts.gains, model)
    if integrator.method != "etd4":
        integrator = replace(integrator, stiff=())
    integrator = replace(integrator, stiff=tuple(integrator.stiff))
    joint_torque = joint_torque_limits(actuators, joint_torque)
    # the key's layout names the compiled functions (their tag): a change recompiles every loop
    key = (model.digest, plant, opts.key(), integrator.substeps, repr(actuators), integrator.method, integrator.stiff)
    if features.any:
        key += (repr(features),)
    if joint_torque is not None:
        key += (("joint_torque", joint_torque),)
    if key not in _CACHE:
        _CACHE[key] = _compile(
            model,
            plant,
            opts,
            integrator,
            actuators,
            features,
            joint_torque,
            hashlib.sha256(repr(key).encode()).hexdigest()[:10],
        )
    return _CACHE[key]


def _compile(
    model: QRMModel,
    plant: str,
    opts: ControllerOptions,
    integrator: Integrator,
    actuators,
    features: physics.Features,
    joint_torque,
    tag: str,
) -> ClosedLoop:
    f = closed_loop_function(model, plant, opts, actuators, features, joint_torque)
    step = step_function(model, f, plant, opts, integrator, f"qrm_cl_step_{tag}", features)
    xx, rr, dd, pp, pc = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(f.name_in()))
    xdot, _ = f(xx, rr, dd, pp, pc)
    rhs = ca.Function(
        f"qrm_cl_rhs_{tag}", [xx, rr, dd, pp, pc], [ca.cse(xdot)], ["x", "dref", "dist", "pp", "pc"], ["xdot"]
    )
    alg = reference_row_function(model, f"qrm_alg1_{tag}")
    lib = _library_or_none(_c_source(model, step, rhs, alg, features))
    return ClosedLoop(
        model, plant, opts, integrator.substeps, integrator.method, integrator.stiff, step, rhs, alg, lib, features
    )
