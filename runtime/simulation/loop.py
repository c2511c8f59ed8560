"""The closed loop (plant + observer + controller + attitude derivatives) as one
CasADi SX graph, an RK4 step of it generated to C, compiled once, and run by a C
time loop (generated/c/qrm_closed_loop.c, rendered from
templates/c99/qrm_closed_loop.c.jinja by ``qrm derive generate``) over all steps.
Every size comes from the model's QRMModel (runtime.model.shared): any arm.

Layout (nq = 6 + n coordinates, ns = 3 + n shape variables, nr = 1 + n shape references)
  state x   : plant state (2 nq, runtime.plant.dynamics) followed by the observer state z (3).
  ref row   : runtime.control.references.reference_columns(nr): end-effector target and shape
              references with derivatives 0..4; Algorithm 1 maps it to the CoM
              reference (and its derivatives, by forward AD) once per row.
  dist row  : [tau_dL (3), noise_q (nq), noise_qd (nq)] at that time (model.ndist; any
              functions of time, sampled).  The controller sees q + noise_q and
              qd + noise_qd; the plant integrates the true state.  Logged q, qd, eta_ee
              are true; the controller's signals (eta_qm, S_l, S_s, ...) are what it
              computes from the measurement.
  pp, pc    : plant and controller parameter vectors (the layout's param_names order);
              they are separate inputs so that model mismatch is a run-time choice.
  Options of the plant (runtime.plant.options: rotor dynamics, body drag, wind; off by default)
  add the rotor speeds to the state (after z), the wind velocity to the dist row (after
  the noise) and their coefficients to pp (after the model's); without them the graph is
  exactly the one above.
Each step of size h takes 2 s + 1 reference/disturbance rows (s = substeps) on the
grid t_k + j h / (2 s): RK4 needs the signals at the start, middle and end of each
substep.  The control is continuous in time (evaluated at every RK4 stage), as in
the paper's analysis; nothing is sampled-and-held.

Compiled libraries live in the same content-addressed cache as the model's
(runtime/model/cache.py), keyed by the SHA-256 of their C source, compiler and flags.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.frames import rotation_zyx
from qrm_toolchain.runtime.control.laws import control_law
from qrm_toolchain.runtime.control.mixer import Actuation, joint_torque_limits
from qrm_toolchain.runtime.control.options import ControllerOptions, check_gains_fit
from qrm_toolchain.runtime.control.references import COM_COLUMNS, ORDERS, reference_columns
from qrm_toolchain.runtime.model import cache as _cache
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import dynamics as plant_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation.integrators import RK4, Integrator, step_function

DRIVER = "qrm_closed_loop.c"  # in the generated set's c/
# -ffast-math halves the loop's time (reassociation lets gcc vectorize the SX code);
# finite-math stays on so that the driver's non-finite check is kept.
# Linking with -ffast-math would add crtfastmath.o, which flushes subnormals to zero
# for the whole process (numpy, hypothesis...): compile with it, link without it.
# -fno-semantic-interposition lets gcc inline the step (and CasADi's exported helpers,
# casadi_sq: ~260 calls per step through the PLT otherwise) into the time loop: -10 %.
CFLAGS = ("-O3", "-march=native", "-ffast-math", "-fno-finite-math-only", "-fno-semantic-interposition", "-fPIC")
LDFLAGS = ("-shared",)


def log_fields(model: QRMModel, features: physics.Features = physics.NONE) -> tuple:
    """Logged signals (name, width), in log-row order; the plant options' own signals
    (runtime.plant.options.extra_log_fields) come last."""
    nq, ns = model.nq, model.ns
    return (
        ("q", nq),
        ("qd", nq),
        ("z", 3),
        ("tau", nq),
        ("thrust", 1),
        ("u_ct", 3),
        ("tau_hat", 3),
        ("tau_d", 3),
        ("tau_S", ns),
        ("tau_b", 3),
        ("rotor_speed_sq", 4),
        ("zeta_ref", ns),
        ("zeta_ref_dot", ns),
        ("zeta_ref_ddot", ns),
        ("NT_tau_hat", ns),
        ("NT_tau_d", ns),
        ("eta_qm", 3),
        ("eta_qm_dot", 3),
        ("eta_qm_ref", 3),
        ("eta_ee", 3),
        ("eta_ee_ref", 3),
        ("S_l", 3),
        ("S_s", ns),
        ("limits", 3),  # limits: runtime.control.laws.LIMIT_FIELDS
        ("chain_points", 3 * (model.n_joints + 2)),  # [eta0, joint origins, eta_ee], x y z each
        *physics.extra_log_fields(features),
    )


def log_width(model: QRMModel, features: physics.Features = physics.NONE) -> int:
    return sum(w for _, w in log_fields(model, features))


def split_log(log: np.ndarray, model: QRMModel, features: physics.Features = physics.NONE) -> dict:
    out, i = {}, 0
    for name, w in log_fields(model, features):
        out[name] = log[:, i : i + w] if w > 1 else log[:, i]
        i += w
    return out


def n_refs(model: QRMModel) -> int:
    """Shape references per row: yaw and every joint."""
    return len(model.reference_names)


def ref_width(model: QRMModel) -> int:
    return reference_columns(n_refs(model))


def derived_width(model: QRMModel) -> int:
    """Derived reference row: CoM reference and derivatives 0..4 (15), shape references
    orders 0..2 (3 nr), end-effector target (3, logged only)."""
    return COM_COLUMNS + 3 * n_refs(model) + 3


# --------------------------------------------------------------------------- Algorithm 1
def com_reference_derivatives(model: QRMModel, ref, p):
    """Algorithm 1 with time derivatives: eta_qm^d = com_reference(eta_ee^d, zeta_d) and
    its derivatives 1..4, by nested forward AD along the reference's own derivatives.
    zeta_d = [0, 0, phi_y^d, joints^d]: the hover attitude (the desired roll and pitch
    depend on u_ct, which depends on eta_qm^d -- using them would be a loop)."""
    F, nr, ns = model.functions, n_refs(model), model.ns
    a = [ca.SX.sym(f"a{k}", 3 + ns) for k in range(ORDERS)]  # [ee; zeta] and derivatives
    P = ca.SX.sym("P", model.n_params)
    c = [F["com_reference"](a[0][0:3], a[0][3:], P)]
    for k in range(1, ORDERS):
        c.append(ca.jtimes(c[-1], ca.vertcat(*a[:k]), ca.vertcat(*a[1 : k + 1])))
    f = ca.Function("alg1", [ca.vertcat(*a), P], [ca.vertcat(*c)])
    rows = []
    for k in range(ORDERS):
        ee = ref[3 * k : 3 * k + 3]
        sh = ref[COM_COLUMNS + nr * k : COM_COLUMNS + nr * (k + 1)]
        rows.append(ca.vertcat(ee, 0, 0, sh))
    return f(ca.vertcat(*rows), p)


def reference_row_function(model: QRMModel, name: str = "qrm_alg1_rows") -> ca.Function:
    """ref row -> derived row.  Algorithm 1 depends on the reference only, not on the
    state, so it runs once per sample row instead of in every RK4 stage."""
    nr = n_refs(model)
    ref = ca.SX.sym("ref", ref_width(model))
    pc = ca.SX.sym("pc", model.n_params)
    out = ca.vertcat(com_reference_derivatives(model, ref, pc), ref[COM_COLUMNS : COM_COLUMNS + 3 * nr], ref[0:3])
    return ca.Function(name, [ref, pc], [ca.cse(out)], ["ref", "pc"], ["dref"])


# --------------------------------------------------------------------------- the graph
def closed_loop_function(
    model: QRMModel,
    plant: str,
    opts: ControllerOptions,
    actuators=None,
    features: physics.Features = physics.NONE,
    joint_torque=None,
) -> ca.Function:
    """f(x, dref, dist, pp, pc) -> (x', log row); dref: a derived reference row.
    features: the plant options compiled in (runtime.plant.options; NONE: the paper's plant);
    joint_torque: each joint's torque limit (None: actuators.max_joint_torque)."""
    nq = model.nq
    x = ca.SX.sym("x", physics.state_width(model, features))
    dref = ca.SX.sym("dref", derived_width(model))
    dist = ca.SX.sym("dist", physics.dist_width(model, features))
    pp = ca.SX.sym("pp", len(physics.plant_param_names(model, features)))
    pc = ca.SX.sym("pc", model.n_params)
    pm = pp[0 : model.n_params] if features.any else pp  # the model's parameters
    F = model.functions
    q, qd = plant_mod.to_generalized(model, x[0 : 2 * nq], pm, plant)
    z = x[2 * nq : 2 * nq + 3]
    com_ref = dref[0:COM_COLUMNS]
    tau_d = dist[0:3]
    nd = COM_COLUMNS + 3 * n_refs(model)
    # The controller acts on the measurement; the plant below on the true state.
    c = control_law(
        model,
        q + dist[3 : 3 + nq],
        qd + dist[3 + nq : 3 + 2 * nq],
        z,
        dref[0:nd],
        pc,
        opts,
        Actuation(actuators, joint_torque, rotor_command=features.rotors),
    )
    tau, extra, sig_over = c["tau"], [], {}
    if features.drag:  # at eta0: generalized force [F; 0], i.e. part of tau_dL
        sig_over = _drag_signals(model, features, q, qd, dist, pp)
        tau_d = tau_d + sig_over["drag_force"]
    if features.rotors:
        rotor_signals = _rotor_signals(model, x, q, c, actuators, pp)
        tau = rotor_signals["tau"]
        extra.append(rotor_signals.pop("rotor_speed_dot"))
        sig_over.update(rotor_signals)
    if features.payload:  # a point mass at the end effector (coupled plant only)
        if plant != "coupled":
            raise ValueError(f"plant = {plant!r}: a payload needs the coupled plant")
        mp = dist[physics.payload_column(model, features)]
        x_plant = physics.payload_rhs(model, x[0 : 2 * nq], tau, tau_d, pm, mp)
        sig_over.update(payload_mass=mp)
    else:
        x_plant = plant_mod.rhs(plant)(model, x[0 : 2 * nq], tau, tau_d, pm)
    xdot = ca.vertcat(x_plant, c["zdot"], *extra)
    N_true = F["locked_map"](q[3:], pm)
    eta_ee = F["end_effector"](q, pm)
    sig = dict(
        c,
        q=q,
        qd=qd,
        z=z,
        thrust=c["u_t"],
        tau_d=tau_d,
        NT_tau_d=N_true.T @ tau_d,
        eta_qm_ref=com_ref[0:3],
        eta_ee=eta_ee,
        eta_ee_ref=dref[nd : nd + 3],
        chain_points=ca.vec(F["chain_points"](q, pm)),
    )
    sig.update(sig_over)
    sig.setdefault("rotor_speed_sq", ca.SX.zeros(4))
    log = ca.vertcat(*[sig[name] for name, _ in log_fields(model, features)])
    xdot, log = ca.cse([xdot, log])
    return ca.Function(
        "closed_loop", [x, dref, dist, pp, pc], [xdot, log], ["x", "dref", "dist", "pp", "pc"], ["xdot", "log"]
    )


def _drag_signals(model: QRMModel, features: physics.Features, q, qd, dist, pp) -> dict:
    """Body drag at the true state (runtime.plant.options.drag_force) and the wind it acts in."""
    k = physics.drag_param_index(model, features)
    wind = dist[model.ndist : model.ndist + physics.WIND]
    drag = physics.drag_force(rotation_zyx(model, q[3:6]), qd[0:3], wind, pp[k : k + 3], pp[k + 3 : k + 6])
    return {"drag_force": drag, "wind": wind}


def _rotor_signals(model: QRMModel, x, q, c: dict, actuators, pp) -> dict:
    """The lagged rotors (runtime.plant.options.rotor_plant): the generalized force they
    apply, their speeds' rate and the signals logged in place of the commanded ones."""
    w = x[physics.rotor_state_slice(model)]
    tau, wdot, ub = physics.rotor_plant(
        model, q, w, c["rotor_speed_sq"], c["tau"], actuators, pp[physics.time_constant_index(model)]
    )
    return {
        "rotor_speed_dot": wdot,
        "tau": tau,
        "thrust": ub[0],
        "tau_b": ub[1:4],
        "rotor_speed_sq": w * w,
        "rotor_speed_cmd": ca.sqrt(c["rotor_speed_sq"]),
    }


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
    """A compiled closed loop: ``run`` integrates, ``rhs`` evaluates x' at one point."""

    model: QRMModel
    plant: str
    options: ControllerOptions
    substeps: int
    method: str
    stiff: tuple
    step_function: ca.Function
    rhs_function: ca.Function
    reference_function: ca.Function
    library: Path
    features: physics.Features = physics.NONE

    def __post_init__(self):
        lib = ctypes.CDLL(str(self.library))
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
        model = self.model
        f = self.features
        self.nlog, self.nref, self.ndref = log_width(model, f), ref_width(model), derived_width(model)
        self.nx, self.ndist, self.npp = (
            physics.state_width(model, f),
            physics.dist_width(model, f),
            len(physics.plant_param_names(model, f)),
        )

    @property
    def rows_per_step(self) -> int:
        return 2 * self.substeps

    def alg1_rows(self, ref, pc) -> np.ndarray:
        """Reference rows -> their Algorithm-1 rows (the derived reference rows), compiled."""
        ref = np.ascontiguousarray(np.atleast_2d(ref), dtype=float)
        if ref.shape[1] != self.nref:
            raise ValueError(f"ref rows must have {self.nref} columns, got {ref.shape}")
        pc = np.ascontiguousarray(pc, dtype=float)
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
        rs, cs = (s // log.itemsize for s in log.strides)
        done = self._run(
            n, _ptr(x), _ptr(alg1), _ptr(dist), stride, width, float(h), _ptr(pp), _ptr(pc), _ptr(log), rs, cs
        )
        if done < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return log[:done], x, int(done)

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
        if self._rhs(*[_ptr(a) for a in args], _ptr(out)) < 0:
            raise MemoryError("closed loop: work-array allocation failed")
        return out


def full_dist_rows(model: QRMModel, dist, width: int | None = None) -> np.ndarray:
    """(n, 3) disturbance-only rows (or one 3-/ndist-vector) -> (n, ndist) rows with zero noise
    (width: the loop's row width, runtime.plant.options.dist_width; default model.ndist)."""
    d = np.atleast_2d(np.asarray(dist, dtype=float))
    if d.shape[1] == 3:
        d = np.hstack([d, np.zeros((d.shape[0], (model.ndist if width is None else width) - 3))])
    return np.ascontiguousarray(d)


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
    lib = compile_library(_c_source(model, step, rhs, alg, features))
    return ClosedLoop(
        model, plant, opts, integrator.substeps, integrator.method, integrator.stiff, step, rhs, alg, lib, features
    )
