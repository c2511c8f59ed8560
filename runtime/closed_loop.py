"""The closed loop (plant + observer + controller + attitude derivatives) as one
CasADi SX graph, an RK4 step of it generated to C, compiled once, and run by a C
time loop (templates/closed_loop/driver.c) over all steps.

Layout
  state x   : plant state (16, runtime.plant) followed by the observer state z (3).
  ref row   : runtime.references.REF_COLUMNS (30): end-effector target and shape
              references with derivatives 0..4; Algorithm 1 maps it to the CoM
              reference (and its derivatives, by forward AD) inside the graph.
  dist row  : [tau_dL (3), noise_q (8), noise_qd (8)] at that time (NDIST = 19; any
              functions of time, sampled).  The controller sees q + noise_q and
              qd + noise_qd; the plant integrates the true state.  Logged q, qd, eta_ee
              are true; the controller's signals (eta_qm, S_l, S_s, ...) are what it
              computes from the measurement.
  pp, pc    : plant and controller parameter vectors (generated PARAM_NAMES order);
              they are separate inputs so that model mismatch is a run-time choice.
Each step of size h takes 2 s + 1 reference/disturbance rows (s = substeps) on the
grid t_k + j h / (2 s): RK4 needs the signals at the start, middle and end of each
substep.  The control is continuous in time (evaluated at every RK4 stage), as in
the paper's analysis; nothing is sampled-and-held.

Compiled libraries are cached by the SHA-256 of their C source and compiler flags
(``$QRM_CACHE_DIR``, default ``~/.cache/qrm-toolchain/closed_loop``), built in a
temporary directory and moved into place atomically.
"""
from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from . import plant as plant_mod
from .controller import ControllerOptions, control_law, model_digest, model_functions
from .references import REF_COLUMNS

REPO = Path(__file__).resolve().parent.parent
DRIVER = REPO / "templates" / "closed_loop" / "driver.c"
NX = 19
NP = 16
NDIST = 19          # tau_dL (3), noise on q (8), noise on qd (8)
# -ffast-math halves the loop's time (reassociation lets gcc vectorize the SX code);
# finite-math stays on so that the driver's non-finite check is kept.
# Linking with -ffast-math would add crtfastmath.o, which flushes subnormals to zero
# for the whole process (numpy, hypothesis...): compile with it, link without it.
# -fno-semantic-interposition lets gcc inline the step (and CasADi's exported helpers,
# casadi_sq: ~260 calls per step through the PLT otherwise) into the time loop: -10 %.
CFLAGS = ("-O3", "-march=native", "-ffast-math", "-fno-finite-math-only",
          "-fno-semantic-interposition", "-fPIC")
LDFLAGS = ("-shared",)

# Logged signals (name, width), in log-row order.
LOG_FIELDS = (
    ("q", 8), ("qd", 8), ("z", 3), ("tau", 8), ("thrust", 1), ("u_ct", 3), ("tau_hat", 3),
    ("tau_d", 3), ("tau_S", 5), ("tau_b", 3), ("rotor_speed_sq", 4), ("zeta_ref", 5),
    ("zeta_ref_dot", 5), ("zeta_ref_ddot", 5), ("NT_tau_hat", 5), ("NT_tau_d", 5),
    ("eta_qm", 3), ("eta_qm_dot", 3), ("eta_qm_ref", 3), ("eta_ee", 3), ("eta_ee_ref", 3),
    ("S_l", 3), ("S_s", 5), ("limits", 3),   # limits: runtime.controller.LIMIT_FIELDS
)
NLOG = sum(w for _, w in LOG_FIELDS)


def split_log(log: np.ndarray) -> dict:
    out, i = {}, 0
    for name, w in LOG_FIELDS:
        out[name] = log[:, i:i + w] if w > 1 else log[:, i]
        i += w
    return out


# --------------------------------------------------------------------------- Algorithm 1
def com_reference_derivatives(ref, p):
    """Algorithm 1 with time derivatives: eta_qm^d = com_reference(eta_ee^d, zeta_d) and
    its derivatives 1..4, by nested forward AD along the reference's own derivatives.
    zeta_d = [0, 0, phi_y^d, theta1^d, theta2^d]: the hover attitude (the desired roll
    and pitch depend on u_ct, which depends on eta_qm^d -- using them would be a loop)."""
    F = model_functions()
    a = [ca.SX.sym(f"a{k}", 8) for k in range(5)]        # [ee; zeta] and derivatives
    P = ca.SX.sym("P", NP)
    c = [F["com_reference"](a[0][0:3], a[0][3:8], P)]
    for k in range(1, 5):
        c.append(ca.jtimes(c[-1], ca.vertcat(*a[:k]), ca.vertcat(*a[1:k + 1])))
    f = ca.Function("alg1", [ca.vertcat(*a), P], [ca.vertcat(*c)])
    rows = []
    for k in range(5):
        ee = ref[3 * k:3 * k + 3]
        sh = ref[15 + 3 * k:18 + 3 * k]
        rows.append(ca.vertcat(ee, 0, 0, sh))
    return f(ca.vertcat(*rows), p)


# Derived reference row (what the closed loop reads): CoM reference and derivatives 0..4
# (15), shape references 0..2 (9), end-effector target (3, logged only).
NDREF = 27


def reference_row_function(name: str = "qrm_alg1_rows") -> ca.Function:
    """ref row (REF_COLUMNS) -> derived row (NDREF).  Algorithm 1 depends on the reference
    only, not on the state, so it runs once per sample row instead of in every RK4 stage."""
    ref = ca.SX.sym("ref", REF_COLUMNS)
    pc = ca.SX.sym("pc", NP)
    out = ca.vertcat(com_reference_derivatives(ref, pc), ref[15:24], ref[0:3])
    return ca.Function(name, [ref, pc], [ca.cse(out)], ["ref", "pc"], ["dref"])


# --------------------------------------------------------------------------- the graph
def closed_loop_function(plant: str, opts: ControllerOptions, actuators=None) -> ca.Function:
    """f(x, dref, dist, pp, pc) -> (x', log row); dref: a derived reference row."""
    x = ca.SX.sym("x", NX)
    dref = ca.SX.sym("dref", NDREF)
    dist = ca.SX.sym("dist", NDIST)
    pp = ca.SX.sym("pp", NP)
    pc = ca.SX.sym("pc", NP)
    F = model_functions()
    q, qd = plant_mod.to_generalized(x[0:16], pp, plant)
    z = x[16:19]
    com_ref = dref[0:15]
    tau_d = dist[0:3]
    # The controller acts on the measurement; the plant below on the true state.
    c = control_law(q + dist[3:11], qd + dist[11:19], z, dref[0:24], pc, opts, actuators)
    xdot = ca.vertcat(plant_mod.rhs(plant)(x[0:16], c["tau"], tau_d, pp), c["zdot"])
    N_true = F["locked_map"](q[3:8], pp)
    eta_ee = F["end_effector"](q, pp)
    sig = dict(c, q=q, qd=qd, z=z, thrust=c["u_t"], tau_d=tau_d, NT_tau_d=N_true.T @ tau_d,
               eta_qm_ref=com_ref[0:3], eta_ee=eta_ee, eta_ee_ref=dref[24:27])
    sig.setdefault("rotor_speed_sq", ca.SX.zeros(4))
    log = ca.vertcat(*[sig[name] for name, _ in LOG_FIELDS])
    return ca.Function("closed_loop", [x, dref, dist, pp, pc], [xdot, log],
                       ["x", "dref", "dist", "pp", "pc"], ["xdot", "log"])


def _step_symbols(substeps: int):
    rows = 2 * substeps + 1
    x = ca.SX.sym("x", NX)
    ref = ca.SX.sym("dref", NDREF * rows)
    dist = ca.SX.sym("dist", NDIST * rows)
    h = ca.SX.sym("h")
    pp, pc = ca.SX.sym("pp", NP), ca.SX.sym("pc", NP)
    r = [ref[NDREF * j:NDREF * (j + 1)] for j in range(rows)]
    d = [dist[NDIST * j:NDIST * (j + 1)] for j in range(rows)]
    return x, ref, dist, h, pp, pc, r, d


def rk4_step_function(f: ca.Function, substeps: int, name: str) -> ca.Function:
    """One step of size h made of `substeps` classical RK4 substeps; logs at the start."""
    x, ref, dist, h, pp, pc, r, d = _step_symbols(substeps)
    hs = h / substeps
    xs, log = x, None
    for j in range(substeps):
        a, mid, b = 2 * j, 2 * j + 1, 2 * j + 2
        k1, lg = f(xs, r[a], d[a], pp, pc)
        log = lg if log is None else log
        k2, _ = f(xs + hs / 2 * k1, r[mid], d[mid], pp, pc)
        k3, _ = f(xs + hs / 2 * k2, r[mid], d[mid], pp, pc)
        k4, _ = f(xs + hs * k3, r[b], d[b], pp, pc)
        xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return _step(name, [x, ref, dist, h, pp, pc], xs, log)


def _step(name, inputs, x_next, log):
    outs = ca.cse([x_next, log])
    return ca.Function(name, inputs, outs, ["x", "dref", "dist", "h", "pp", "pc"], ["x_next", "log"])


# ---- exponential RK4 (Krogstad): the stiff theta1 rate is integrated exactly
STIFF_INDEX = 14          # x[14] = theta1' (both plants: velocities at 8:16, theta1 = q[6])


def stiff_rate(plant: str, x, pp, opts: ControllerOptions):
    """a such that theta1'' ~ -a theta1' + (non-stiff): K_s[theta1] over the plant's inertia
    on that axis (mass-matrix diagonal entry).  -a is the closed loop's fast eigenvalue
    (~ -3150 of the exact -3182 1/s); the remaining spectrum is <= 160 1/s
    (docs/controller.md), so the rest can be treated explicitly at h = 1-2 ms."""
    F = model_functions()
    k = float(opts.gains.K_s[3])
    if plant == "coupled":
        inertia = F["mass_matrix"](x[0:8], pp)[6, 6]
    else:
        inertia = F["shape_mass_matrix"](x[3:8], pp)[3, 3]
    return k / inertia


def phi_scalars(z, order: int = 4) -> list:
    """phi_0..phi_order at a scalar z <= 0 (phi_0 = e^z, phi_{j+1} = (phi_j - 1/j!)/z).
    The recurrence cancels for small |z|: a 16-term Taylor series is used below 0.5."""
    fact = [math.factorial(j) for j in range(order + 20)]
    rec = [ca.exp(z)]
    for j in range(order):
        rec.append((rec[-1] - 1.0 / fact[j]) / z)
    small = ca.fabs(z) < 0.5
    zs = ca.if_else(small, z, 0.0)      # keeps the unused branch finite
    out = []
    for j in range(order + 1):
        tay = sum(zs ** n / fact[n + j] for n in range(16))
        out.append(ca.if_else(small, tay, rec[j]))
    return out


def _phi_apply(coefs: dict, phis: list, g):
    """sum_j coefs[j] phi_j(tau L) g for the diagonal L = -a e_s e_s^T (phis at -tau a)."""
    plain = sum(c / math.factorial(j) for j, c in coefs.items())
    stiff = sum(c * phis[j] for j, c in coefs.items())
    e = ca.DM.zeros(NX)
    e[STIFF_INDEX] = 1.0
    return plain * g + (stiff - plain) * g[STIFF_INDEX] * e


def etd4_step_function(f: ca.Function, plant: str, opts: ControllerOptions, substeps: int,
                       name: str) -> ca.Function:
    """Krogstad's exponential RK4 (ETDRK4-B) for x' = L x + N(x, t), L = -a e_s e_s^T frozen
    at each substep's start, N = f - L x.  Exact for the stiff linear mode; reduces to
    classical RK4 as a -> 0.  Same rows as RK4 (start, middle, end); logs at the start."""
    x, ref, dist, h, pp, pc, r, d = _step_symbols(substeps)
    hs = h / substeps
    xs, log = x, None
    for j in range(substeps):
        a_rate = stiff_rate(plant, xs, pp, opts)
        P1, P2 = phi_scalars(-hs * a_rate), phi_scalars(-hs * a_rate / 2)
        e = ca.DM.zeros(NX)
        e[STIFF_INDEX] = 1.0

        def N(X, k):
            fx, lg = f(X, r[k], d[k], pp, pc)
            return fx + a_rate * X[STIFF_INDEX] * e, lg

        a, mid, b = 2 * j, 2 * j + 1, 2 * j + 2
        N1, lg = N(xs, a)
        log = lg if log is None else log
        half = _phi_apply({0: 1.0}, P2, xs) + hs / 2 * _phi_apply({1: 1.0}, P2, N1)
        N2, _ = N(half, mid)
        N3, _ = N(half + hs * _phi_apply({2: 1.0}, P2, N2 - N1), mid)
        full = _phi_apply({0: 1.0}, P1, xs) + hs * _phi_apply({1: 1.0}, P1, N1)
        N4, _ = N(full + 2 * hs * _phi_apply({2: 1.0}, P1, N3 - N1), b)
        xs = (_phi_apply({0: 1.0}, P1, xs)
              + hs * (_phi_apply({1: 1.0, 2: -3.0, 3: 4.0}, P1, N1)
                      + _phi_apply({2: 2.0, 3: -4.0}, P1, N2 + N3)
                      + _phi_apply({2: -1.0, 3: 4.0}, P1, N4)))
    return _step(name, [x, ref, dist, h, pp, pc], xs, log)


METHODS = ("rk4", "etd4")


# --------------------------------------------------------------------------- compiling
def cache_dir() -> Path:
    base = os.environ.get("QRM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "qrm-toolchain", "closed_loop")
    return Path(base)


def _c_source(step: ca.Function, rhs: ca.Function, alg: ca.Function) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("closed_loop.c", {"with_header": False})
        for fn in (step, rhs, alg):
            cg.add(fn)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "closed_loop.c").read_text()
    work = lambda fn, tag, nin: {f"{tag}_w": max(fn.sz_w(), 1), f"{tag}_iw": max(fn.sz_iw(), 1),
                                 f"{tag}_arg": max(fn.sz_arg(), nin), f"{tag}_res": max(fn.sz_res(), 1)}
    driver = Template(DRIVER.read_text()).substitute(
        step=step.name(), rhs=rhs.name(), alg=alg.name(), rows=step.size1_in(1) // NDREF - 1,
        nref=REF_COLUMNS, ndref=NDREF, ndist=NDIST, nx=NX, nlog=NLOG,
        **work(rhs, "rhs", 5), **work(alg, "alg", 2))
    return src + "\n" + driver


def compile_library(source: str) -> Path:
    """gcc the source into the content-addressed cache (atomic rename)."""
    key = hashlib.sha256((source + " ".join(CFLAGS + LDFLAGS) + _gcc_version()).encode()).hexdigest()[:24]
    out = cache_dir() / f"closed_loop_{key}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=".build-"))
    try:
        (tmp / "closed_loop.c").write_text(source)
        obj = tmp / "closed_loop.o"
        subprocess.run(["gcc", *CFLAGS, "-c", "-o", str(obj), str(tmp / "closed_loop.c")],
                       check=True, capture_output=True, text=True)
        subprocess.run(["gcc", *LDFLAGS, "-o", str(tmp / "lib.so"), str(obj), "-lm"],
                       check=True, capture_output=True, text=True)
        os.replace(tmp / "lib.so", out)
    except subprocess.CalledProcessError as e:
        raise RuntimeError(f"gcc failed building the closed loop: {e.stderr.strip()[:2000]}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


@lru_cache(maxsize=None)
def _gcc_version() -> str:
    return subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]


_DP = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


@dataclass
class ClosedLoop:
    """A compiled closed loop: ``run`` integrates, ``rhs`` evaluates x' at one point."""
    plant: str
    options: ControllerOptions
    substeps: int
    method: str
    step_function: ca.Function
    rhs_function: ca.Function
    reference_function: ca.Function
    library: Path

    def __post_init__(self):
        lib = ctypes.CDLL(str(self.library))
        self._run = getattr(lib, f"{self.step_function.name()}_run")
        self._run.restype = ctypes.c_longlong
        self._run.argtypes = [ctypes.c_longlong, _DP, _DP, _DP, ctypes.c_longlong, ctypes.c_longlong,
                              ctypes.c_double, _DP, _DP, _DP, ctypes.c_longlong, ctypes.c_longlong]
        self._rhs = getattr(lib, f"{self.rhs_function.name()}_eval")
        self._rhs.restype = ctypes.c_int
        self._rhs.argtypes = [_DP] * 6
        self._alg = getattr(lib, f"{self.reference_function.name()}_rows")
        self._alg.restype = ctypes.c_int
        self._alg.argtypes = [ctypes.c_longlong, _DP, _DP, _DP]
        self._lib = lib

    @property
    def rows_per_step(self) -> int:
        return 2 * self.substeps

    def derive(self, ref, pc) -> np.ndarray:
        """Reference rows (REF_COLUMNS) -> derived rows (NDREF): Algorithm 1, compiled."""
        ref = np.ascontiguousarray(np.atleast_2d(ref), dtype=float)
        if ref.shape[1] != REF_COLUMNS:
            raise ValueError(f"ref rows must have {REF_COLUMNS} columns, got {ref.shape}")
        pc = np.ascontiguousarray(pc, dtype=float)
        out = np.empty((ref.shape[0], NDREF))
        self._alg(ref.shape[0], _ptr(ref), _ptr(pc), _ptr(out))
        return out

    def run(self, x0, ref, dist, h, pp, pc, n, derived=None, out=None) -> tuple[np.ndarray, np.ndarray, int]:
        """n steps; ref, dist: (2 s n + 1, .) rows on the half-substep grid (ref may be
        None when `derived`, the rows of ``derive(ref, pc)``, is given).  dist rows have 3
        (tau_dL, zero noise) or NDIST columns; a 1-D dist (3 or NDIST) is one constant row,
        read in place by the C loop (no rows materialized).  out: an optional (n, NLOG)
        float array (any strides, e.g. the transpose of a C-contiguous (NLOG, n) array, so
        that each logged signal is contiguous) the log is written into.
        Returns (log rows, final state, rows written)."""
        x = np.array(x0, dtype=float, copy=True)
        dref = self.derive(ref, pc) if derived is None else np.ascontiguousarray(derived, dtype=float)
        dist = np.ascontiguousarray(dist, dtype=float)
        need = self.rows_per_step * n + 1
        width = dist.shape[-1] if dist.ndim else 0
        if dist.ndim == 1 and width in (3, NDIST):
            stride = 0
        elif dist.ndim == 2 and width in (3, NDIST) and dist.shape[0] == need:
            stride = width
        else:
            stride = -1
        if dref.shape != (need, NDREF) or stride < 0:
            raise ValueError(f"ref/dist must have {need} rows (dist: 3 or {NDIST} columns, or one "
                             f"1-D row), got {dref.shape}, {dist.shape}")
        pp = np.ascontiguousarray(pp, dtype=float)
        pc = np.ascontiguousarray(pc, dtype=float)
        if out is None:
            log = np.empty((n, NLOG))
        else:
            log = out
            if (not isinstance(log, np.ndarray) or log.shape != (n, NLOG) or log.dtype != np.float64
                    or not log.flags.writeable or any(s % 8 for s in log.strides)):
                raise ValueError(f"out must be a writeable float ({n}, {NLOG}) array")
        rs, cs = (s // 8 for s in log.strides)
        done = self._run(n, _ptr(x), _ptr(dref), _ptr(dist), stride, width, float(h),
                         _ptr(pp), _ptr(pc), _ptr(log), rs, cs)
        if done < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return log[:done], x, int(done)

    def rhs(self, x, ref_row, dist_row, pp, pc) -> np.ndarray:
        out = np.empty(NX)
        dref = self.derive(ref_row, pc)[0]
        args = [np.ascontiguousarray(a, dtype=float) for a in (x, dref, full_dist_rows(dist_row)[0], pp, pc)]
        self._rhs(*[_ptr(a) for a in args], _ptr(out))
        return out


def full_dist_rows(dist) -> np.ndarray:
    """(n, 3) disturbance-only rows (or one 3-/19-vector) -> (n, NDIST) rows with zero noise."""
    d = np.atleast_2d(np.asarray(dist, dtype=float))
    if d.shape[1] == 3:
        d = np.hstack([d, np.zeros((d.shape[0], NDIST - 3))])
    return np.ascontiguousarray(d)


_CACHE: dict = {}


def step_function(f: ca.Function, plant: str, opts: ControllerOptions, substeps: int,
                  method: str, name: str) -> ca.Function:
    if method == "rk4":
        return rk4_step_function(f, substeps, name)
    if method == "etd4":
        return etd4_step_function(f, plant, opts, substeps, name)
    raise ValueError(f"method = {method!r}: must be one of {', '.join(METHODS)}")


def build(plant: str, opts: ControllerOptions, substeps: int = 1, actuators=None,
          method: str = "rk4") -> ClosedLoop:
    """The compiled closed loop for a plant, controller and integrator (memoized)."""
    key = (plant, opts.key(), substeps, repr(actuators), model_digest(), method)
    if key not in _CACHE:
        f = closed_loop_function(plant, opts, actuators)
        tag = hashlib.sha256(repr(key).encode()).hexdigest()[:10]
        step = step_function(f, plant, opts, substeps, method, f"qrm_cl_step_{tag}")
        xx, rr, dd, pp, pc = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(f.name_in()))
        xdot, _ = f(xx, rr, dd, pp, pc)
        rhs = ca.Function(f"qrm_cl_rhs_{tag}", [xx, rr, dd, pp, pc], [ca.cse(xdot)],
                          ["x", "dref", "dist", "pp", "pc"], ["xdot"])
        alg = reference_row_function(f"qrm_alg1_{tag}")
        lib = compile_library(_c_source(step, rhs, alg))
        _CACHE[key] = ClosedLoop(plant, opts, substeps, method, step, rhs, alg, lib)
    return _CACHE[key]
