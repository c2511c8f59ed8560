"""The closed loop (plant + observer + controller + attitude derivatives) as one
CasADi SX graph, an RK4 step of it generated to C, compiled once, and run by a C
time loop (templates/closed_loop/driver.c) over all steps.

Layout
  state x   : plant state (16, runtime.plant) followed by the observer state z (3).
  ref row   : runtime.references.REF_COLUMNS (30): end-effector target and shape
              references with derivatives 0..4; Algorithm 1 maps it to the CoM
              reference (and its derivatives, by forward AD) inside the graph.
  dist row  : tau_dL (3) at that time (any function of time, sampled).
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
# -ffast-math halves the loop's time (reassociation lets gcc vectorize the SX code);
# finite-math stays on so that the driver's non-finite check is kept.
CFLAGS = ("-O3", "-march=native", "-ffast-math", "-fno-finite-math-only", "-fPIC", "-shared")

# Logged signals (name, width), in log-row order.
LOG_FIELDS = (
    ("q", 8), ("qd", 8), ("z", 3), ("tau", 8), ("thrust", 1), ("u_ct", 3), ("tau_hat", 3),
    ("tau_d", 3), ("tau_S", 5), ("tau_b", 3), ("rotor_speed_sq", 4), ("zeta_ref", 5),
    ("zeta_ref_dot", 5), ("zeta_ref_ddot", 5), ("NT_tau_hat", 5), ("NT_tau_d", 5),
    ("eta_qm", 3), ("eta_qm_dot", 3), ("eta_qm_ref", 3), ("eta_ee", 3), ("eta_ee_ref", 3),
    ("S_l", 3), ("S_s", 5),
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


# --------------------------------------------------------------------------- the graph
def closed_loop_function(plant: str, opts: ControllerOptions, actuators=None) -> ca.Function:
    """f(x, ref, dist, pp, pc) -> (x', log row)."""
    x = ca.SX.sym("x", NX)
    ref = ca.SX.sym("ref", REF_COLUMNS)
    dist = ca.SX.sym("dist", 3)
    pp = ca.SX.sym("pp", NP)
    pc = ca.SX.sym("pc", NP)
    F = model_functions()
    q, qd = plant_mod.to_generalized(x[0:16], pp, plant)
    z = x[16:19]
    com_ref = com_reference_derivatives(ref, pc)                   # 15
    ctrl_ref = ca.vertcat(com_ref, ref[15:24])                     # + shape refs 0..2
    c = control_law(q, qd, z, ctrl_ref, pc, opts, actuators)
    xdot = ca.vertcat(plant_mod.rhs(plant)(x[0:16], c["tau"], dist, pp), c["zdot"])
    N_true = F["locked_map"](q[3:8], pp)
    eta_ee = F["end_effector"](q, pp)
    ee_ref = ref[0:3]
    sig = dict(c, q=q, qd=qd, z=z, thrust=c["u_t"], tau_d=dist, NT_tau_d=N_true.T @ dist,
               eta_qm_ref=com_ref[0:3], eta_ee=eta_ee, eta_ee_ref=ee_ref)
    sig.setdefault("rotor_speed_sq", ca.SX.zeros(4))
    log = ca.vertcat(*[sig[name] for name, _ in LOG_FIELDS])
    return ca.Function("closed_loop", [x, ref, dist, pp, pc], [xdot, log],
                       ["x", "ref", "dist", "pp", "pc"], ["xdot", "log"])


def rk4_step_function(f: ca.Function, substeps: int, name: str) -> ca.Function:
    """One step of size h made of `substeps` classical RK4 substeps; logs at the start."""
    x = ca.SX.sym("x", NX)
    rows = 2 * substeps + 1
    ref = ca.SX.sym("ref", REF_COLUMNS * rows)
    dist = ca.SX.sym("dist", 3 * rows)
    h = ca.SX.sym("h")
    pp, pc = ca.SX.sym("pp", NP), ca.SX.sym("pc", NP)
    r = [ref[REF_COLUMNS * j:REF_COLUMNS * (j + 1)] for j in range(rows)]
    d = [dist[3 * j:3 * j + 3] for j in range(rows)]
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
    outs = ca.cse([xs, log])
    return ca.Function(name, [x, ref, dist, h, pp, pc], outs,
                       ["x", "ref", "dist", "h", "pp", "pc"], ["x_next", "log"])


# --------------------------------------------------------------------------- compiling
def cache_dir() -> Path:
    base = os.environ.get("QRM_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "qrm-toolchain", "closed_loop")
    return Path(base)


def _c_source(step: ca.Function, rhs: ca.Function) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("closed_loop.c", {"with_header": False})
        cg.add(step)
        cg.add(rhs)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "closed_loop.c").read_text()
    driver = Template(DRIVER.read_text()).substitute(
        step=step.name(), rhs=rhs.name(), rows=step.size1_in(1) // REF_COLUMNS - 1,
        nref=REF_COLUMNS, nx=NX, nlog=NLOG, rhs_w=max(rhs.sz_w(), 1), rhs_iw=max(rhs.sz_iw(), 1),
        rhs_arg=max(rhs.sz_arg(), 5), rhs_res=max(rhs.sz_res(), 1))
    return src + "\n" + driver


def compile_library(source: str) -> Path:
    """gcc the source into the content-addressed cache (atomic rename)."""
    key = hashlib.sha256((source + " ".join(CFLAGS) + _gcc_version()).encode()).hexdigest()[:24]
    out = cache_dir() / f"closed_loop_{key}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=".build-"))
    try:
        (tmp / "closed_loop.c").write_text(source)
        subprocess.run(["gcc", *CFLAGS, "-o", str(tmp / "lib.so"), str(tmp / "closed_loop.c"), "-lm"],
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
    step_function: ca.Function
    rhs_function: ca.Function
    library: Path

    def __post_init__(self):
        lib = ctypes.CDLL(str(self.library))
        self._run = getattr(lib, f"{self.step_function.name()}_run")
        self._run.restype = ctypes.c_longlong
        self._run.argtypes = [ctypes.c_longlong, _DP, _DP, _DP, ctypes.c_double, _DP, _DP, _DP]
        self._rhs = getattr(lib, f"{self.rhs_function.name()}_eval")
        self._rhs.restype = ctypes.c_int
        self._rhs.argtypes = [_DP] * 6
        self._lib = lib

    @property
    def rows_per_step(self) -> int:
        return 2 * self.substeps

    def run(self, x0, ref, dist, h, pp, pc, n) -> tuple[np.ndarray, np.ndarray, int]:
        """n steps; ref, dist: (2 s n + 1, .) rows on the half-substep grid.
        Returns (log rows, final state, rows written)."""
        x = np.array(x0, dtype=float, copy=True)
        ref = np.ascontiguousarray(ref, dtype=float)
        dist = np.ascontiguousarray(dist, dtype=float)
        need = self.rows_per_step * n + 1
        if ref.shape != (need, REF_COLUMNS) or dist.shape != (need, 3):
            raise ValueError(f"ref/dist must have {need} rows, got {ref.shape}, {dist.shape}")
        pp = np.ascontiguousarray(pp, dtype=float)
        pc = np.ascontiguousarray(pc, dtype=float)
        log = np.empty((n, NLOG))
        done = self._run(n, _ptr(x), _ptr(ref), _ptr(dist), float(h), _ptr(pp), _ptr(pc), _ptr(log))
        if done < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return log[:done], x, int(done)

    def rhs(self, x, ref_row, dist_row, pp, pc) -> np.ndarray:
        out = np.empty(NX)
        args = [np.ascontiguousarray(a, dtype=float) for a in (x, ref_row, dist_row, pp, pc)]
        self._rhs(*[_ptr(a) for a in args], _ptr(out))
        return out


_CACHE: dict = {}


def build(plant: str, opts: ControllerOptions, substeps: int = 1, actuators=None) -> ClosedLoop:
    """The compiled closed loop for a plant and controller configuration (memoized)."""
    key = (plant, opts.key(), substeps, repr(actuators), model_digest())
    if key not in _CACHE:
        f = closed_loop_function(plant, opts, actuators)
        tag = hashlib.sha256(repr(key).encode()).hexdigest()[:10]
        step = rk4_step_function(f, substeps, f"qrm_cl_step_{tag}")
        xx, rr, dd, pp, pc = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate(f.name_in()))
        xdot, _ = f(xx, rr, dd, pp, pc)
        rhs = ca.Function(f"qrm_cl_rhs_{tag}", [xx, rr, dd, pp, pc], [ca.cse(xdot)],
                          ["x", "ref", "dist", "pp", "pc"], ["xdot"])
        lib = compile_library(_c_source(step, rhs))
        _CACHE[key] = ClosedLoop(plant, opts, substeps, step, rhs, lib)
    return _CACHE[key]
