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

import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.terminal import activity, bar, wanted
from qrm_toolchain.runtime.control.controller import (
    ControllerConfigError,
    check_gain_conditions,
    check_options,
    resolve_gains,
)
from qrm_toolchain.runtime.model.system import System, system
from qrm_toolchain.runtime.plant import dynamics as plant_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import limits
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation import mission as missions_mod
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError, check_finite
from qrm_toolchain.runtime.simulation.mission import load as load_mission

if TYPE_CHECKING:
    import matplotlib.figure
    import pandas

AFTER_TRANSIENT_S = 5.0    # s: "max_com_error_after_5s"
SETTLE_BAND = 0.02          # rad: settled = tracking error stays inside +-0.02 rad
OBSERVER_BAND = 0.01        # relative: |tau_hat - tau_d| <= 1 % of |tau_d|


# --------------------------------------------------------------------------- params
def resolve_params(params, S: System | None = None, field: str = "params") -> tuple[np.ndarray, dict, model_file.Model]:
    """The parameters of model S (default: the paper's): None (its model file's) | a
    model-file path (same chain) | a dict of overrides by param name | a full vector
    | a Model (same chain)  ->  (vector in S.param_names order, dict, Model).  A file
    or Model describing another chain than S's generated code is refused
    (formats.model_file.check_chain: the one check, also load_model's); field names
    the input in the message (the CLI: --params)."""
    S = system() if S is None else S
    base = S.model_file
    if params is None:
        model = _load_model(base)
    elif isinstance(params, (str, Path)):
        model = _load_model(params)
        model_file.check_chain(model, S.layout["geometry"], MissionError, field, "pass it as model= instead")
    elif isinstance(params, dict):
        model = model_file.with_parameters(_load_model(base), params)
    elif isinstance(params, model_file.Model):
        model = model_file.check_model(params)
        model_file.check_chain(model, S.layout["geometry"], MissionError, field, "pass it as model= instead")
    else:
        model = model_file.with_parameters(_load_model(base), list(params))
    names = S.param_names
    if model.param_names != names:
        raise MissionError(f"{field}: model {model.source!r} ({len(model.joints)} joints, "
                           f"{len(model.links)} links) is not the chain of model {S.name!r}; "
                           f"pass it as model= instead")
    values = model.parameters
    vec = np.array([values[k] for k in names], dtype=float)
    return vec, dict(zip(names, vec.tolist())), model


# Parsed model and mission files, keyed by path and content (a rewritten file is
# re-read): parsing the TOML cost ~0.7 ms per file per run.  Models are immutable; the
# cached Missions stay inside simulate (it never mutates them, and returns none).
_FILES: OrderedDict = OrderedDict()


def _cached_file(kind: str, path: Path, load):
    try:
        raw = path.read_bytes()
    except OSError:
        return load()               # the loader reports the error
    key = (kind, str(path), raw)
    with _CACHE_LOCK:
        if key in _FILES:
            _FILES.move_to_end(key)
            return _FILES[key]
    val = load()
    with _CACHE_LOCK:
        _FILES[key] = val
        while len(_FILES) > 32:
            _FILES.popitem(last=False)
    return val


def _load_model(path=None) -> model_file.Model:
    p = Path(path) if path is not None else model_file.DEFAULT_MODEL
    return _cached_file("model", p, lambda: model_file.load(path))


def _load_mission(mission) -> Mission:
    """missions.load, memoized on the file's path and content."""
    if isinstance(mission, Mission):
        return mission
    path = missions_mod.mission_path(mission)
    return _cached_file("mission", path, lambda: load_mission(path))


@cache
def _alg1_function(S: System):
    ref = ca.SX.sym("ref", cl.ref_width(S))
    p = ca.SX.sym("p", S.n_params)
    return ca.Function("alg1_num", [ref, p], [cl.com_reference_derivatives(S, ref, p)])


def initial_state(mission: Mission, ref0: np.ndarray, pp, pc, S: System | None = None) -> np.ndarray:
    """x(0): q from the initial CoM (eta0 = eta_qm - offset(zeta)), zero velocities,
    observer z(0) = -gamma m S_l(0) so that the estimate starts at tau_hat(0) = 0."""
    S = system() if S is None else S
    F = S.functions
    zeta0 = np.concatenate([mission.attitude0, mission.joints0])
    offset = np.asarray(F["system_com"](np.r_[0, 0, 0, zeta0], pp)).ravel()
    q0 = np.r_[mission.com0 - offset, zeta0]
    qd0 = np.zeros(S.nq)
    xp = np.asarray(plant_mod.from_generalized(S, ca.DM(q0), ca.DM(qd0), ca.DM(pp), mission.plant)).ravel()
    z0 = np.zeros(3)
    if mission.controller.observer:
        g = mission.controller.gains
        m = S.mass(pc)
        com_ref = np.asarray(_alg1_function(S)(ref0, pc)).ravel()
        x1 = np.asarray(F["system_com"](q0, pc)).ravel()
        e1, e2 = x1 - com_ref[0:3], -com_ref[3:6]
        z0 = -g.gamma_l * m * (e2 + np.asarray(g.lambda_l) * e1)
    return np.r_[xp, z0]


def ee_start(mission: Mission, pc, S: System | None = None) -> np.ndarray:
    """p0 of a waypoint mission starting "initial": the end-effector point whose
    Algorithm-1 CoM is the initial CoM (reference posture at t = 0)."""
    S = system() if S is None else S
    sh = mission.reference(np.zeros(3)).shape.sample([0.0])[0, 0]
    zeta_d = np.r_[0.0, 0.0, sh]
    off = np.asarray(S.functions["com_reference"](np.zeros(3), zeta_d, pc)).ravel()
    return mission.com0 - off


# --------------------------------------------------------------------------- result
@dataclass
class Result:
    """A logged run: ``res["q"]`` (steps x nq) and every other logged array by name, the
    metrics, the plant's and the controller's parameters, and the model's layout."""
    mission: str
    arrays: dict[str, np.ndarray]
    metrics: dict[str, Any]
    params: dict[str, float]
    controller_params: dict[str, float] = field(default_factory=dict)
    layout: dict[str, Any] = field(default_factory=dict)      # the model's generated layout

    def __getitem__(self, k: str) -> np.ndarray:
        return self.arrays[k]

    def save(self, out_dir: str | Path, figures: bool = False) -> list[Path]:
        """DIR/<mission>.npz (every logged array + params JSON), DIR/<mission>.json
        (metrics; strict JSON, a non-finite metric is null) and with figures=True
        DIR/figures/<mission>-*.png, written as one unit (formats.outputs.Unit): staged,
        fsync'ed, moved into place under DIR's lock, DIR/<mission>.manifest.json last.
        The mission name must be a plain file name (it is checked, and the files are
        resolved under DIR).  On any error nothing of this run is left in DIR."""
        out = Path(out_dir)
        npz = _fs.output_path(out, self.mission, ".npz", "mission")
        js = _fs.output_path(out, self.mission, ".json", "mission")
        with _fs.Unit(out, self.mission, field="mission") as u:
            with _fs.atomic_file(u.stage(npz.name)) as f:
                np.savez_compressed(f, **self.arrays, params=np.array(_fs.dumps_json(self.params)),
                                    controller_params=np.array(_fs.dumps_json(self.controller_params)),
                                    mission=np.array(self.mission),
                                    layout=np.array(_fs.dumps_json(self.layout)))
            _fs.write_json(u.stage(js.name), self.metrics)
            if figures:
                from qrm_toolchain.runtime.export.figures import plot_run
                for p in plot_run(u.dir / npz.name, u.stage_dir("figures")):
                    u.add(f"figures/{p.name}")
        return u.paths

    # Components of the logged arrays, by array name (a width is not enough: a 1-joint
    # arm's shape has as many components as there are rotors).
    _COORDINATES = ("q", "qd", "tau")
    _SHAPE = ("zeta_ref", "zeta_ref_dot", "zeta_ref_ddot", "tau_S", "NT_tau_hat", "NT_tau_d", "S_s")
    _AXES = ("x", "y", "z")

    def _components(self, key: str, width: int) -> tuple[str, ...]:
        from qrm_toolchain.runtime.control.controller import LIMIT_FIELDS
        coords = tuple(self.layout.get("coordinate_names") or
                       ("x", "y", "z", "phi_r", "phi_p", "phi_y",
                        *(f"theta{i + 1}" for i in range(self.arrays["q"].shape[1] - 6))))
        if key in self._COORDINATES:
            return coords
        if key in self._SHAPE:
            return coords[3:]
        if key == "limits":
            return LIMIT_FIELDS
        if key == "chain_points":           # the base (quadrotor CoM), each joint's origin, the EE
            return tuple(f"{p}.{x}" for p in ("base", *coords[6:], "ee") for x in self._AXES)
        if width == len(self._AXES):
            return self._AXES
        return tuple(str(i + 1) for i in range(width))    # rotors 1..4, other signals

    def to_dataframe(self) -> pandas.DataFrame:
        """The logged run as a pandas DataFrame, one row per logged time.

        Columns: ``t`` [s], then every per-step array in log order; a scalar signal keeps
        its name (``thrust``), a vector one is ``<array>.<component>``:
          q, qd, tau                     .<coordinate>: q.x, q.phi_r, q.<joint name>, qd.x ...
          zeta_ref(_dot, _ddot), tau_S, NT_tau_hat, NT_tau_d, S_s
                                         .<shape coordinate>: zeta_ref.phi_y, tau_S.<joint> ...
          3-vectors (eta_ee, eta_qm, eta0, u_ct, tau_hat, tau_d, tau_b, z, S_l ...)  .x .y .z
          rotor_speed, rotor_speed_sq    .1 .. .4 (Remark 2's rotor numbering)
          limits                         .rotors_saturated, .joints_saturated, .vertical_floor
          chain_points                   .base.x, .<joint name>.x (that joint's origin), .ee.x ...
        The coordinate and joint names are the model's (its layout).  Arrays that are not
        one row per step (observer_gamma, waypoints_ee, waypoint_times) stay in ``arrays``;
        ``df.attrs`` holds the mission and model names.  Needs the [dataframe] extra."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_dataframe needs pandas: pip install 'qrm-toolchain[dataframe]'") from None
        t = np.asarray(self.arrays["t"])
        cols = {"t": t}
        for key, v in self.arrays.items():
            v = np.asarray(v)
            if key == "t" or v.ndim == 0 or v.shape[0] != t.size:
                continue
            if v.ndim == 1:
                cols[key] = v
                continue
            names = self._components(key, v.shape[1])
            cols.update((f"{key}.{c}", v[:, i]) for i, c in enumerate(names))
        df = pd.DataFrame(cols)
        df.attrs.update(mission=self.mission, model=self.layout.get("name"))
        return df

    def plot(self) -> matplotlib.figure.Figure:
        """A matplotlib Figure of the run (runtime.export.figures.overview: positions against
        their references, attitude, one panel per joint, CoM/EE errors, thrust and joint
        torques).  Nothing is written or shown; it draws headless (Agg):
        ``result.plot().savefig("run.png")``."""
        from qrm_toolchain.runtime.export import figures
        return figures.overview(*figures.run_arrays(self))


def _jsonable(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


# --------------------------------------------------------------------------- metrics
def last_time_outside(t, err, band) -> float:
    """The last time |err| exceeds band (0 if never): the settling time."""
    out = np.abs(err) > band
    if out.ndim > 1:
        out = out.any(axis=1)
    idx = np.flatnonzero(out)
    if idx.size == 0:
        return 0.0
    return float(t[min(idx[-1] + 1, len(t) - 1)])


def observer_rate(t, err_norm) -> float:
    """Least-squares slope of -ln|tau_hat - tau_d| over its first four decades, where it
    dominates the integration error of the state it is computed from (~1e-7 m x gamma m)."""
    ok = err_norm > max(1e-9, 1e-4 * err_norm.max())
    ok &= t < t[ok][-1] if ok.any() else ok
    if ok.sum() < 10:
        return float("nan")
    return float(-np.polyfit(t[ok], np.log(err_norm[ok]), 1)[0])


def compute_metrics(a: dict, mission: Mission, actuators, S: System | None = None) -> dict:
    S = system() if S is None else S
    t = a["t"]
    e_zeta = a["q"][:, 3:] - a["zeta_ref"]
    err_obs = np.linalg.norm(a["tau_hat"] - a["tau_d"], axis=1)
    d_norm = np.linalg.norm(a["tau_d"], axis=1)
    names = ("roll", "pitch", "yaw", *S.joint_names)
    settle = {n: last_time_outside(t, e_zeta[:, i], SETTLE_BAND) for i, n in enumerate(names)}
    w2 = a["rotor_speed_sq"]
    return {
        "duration": float(t[-1]),
        "settling_time_attitude": max(settle[n] for n in names[:3]),
        "settling_time_joints": max(settle[n] for n in names[3:]),
        "settling_time_per_axis": settle,
        "settling_band_rad": SETTLE_BAND,
        "final_com_error": float(np.linalg.norm(a["eta_qm"][-1] - a["eta_qm_ref"][-1])),
        "final_ee_error": float(np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1])),
        "max_com_error_after_5s": float(
            np.linalg.norm(a["eta_qm"] - a["eta_qm_ref"], axis=1)[t >= AFTER_TRANSIENT_S].max(initial=0)),
        "observer_time_to_1pct": (last_time_outside(t, err_obs / np.maximum(d_norm, 1e-300), OBSERVER_BAND)
                                  if mission.controller.observer else None),
        "observer_rate_fit": observer_rate(t, err_obs) if mission.controller.observer else None,
        "observer_gamma": mission.controller.gains.gamma_l,
        "peak_thrust": float(np.abs(a["thrust"]).max()),
        "peak_body_torque": float(np.abs(a["tau_b"]).max()),
        "peak_joint_torque": float(np.abs(a["tau"][:, 6:]).max()),
        "peak_rotor_speed": float(np.sqrt(np.maximum(w2, 0)).max()),
        "min_rotor_speed_sq": float(w2.min()),
        "max_rotor_speed_limit": actuators.max_rotor_speed,
        "max_joint_torque_limit": actuators.max_joint_torque,
    }


def joint_limit_metrics(a: dict, model: model_file.Model) -> dict:
    """The joints' limits in force and whether the run kept them (the model's
    [arm.joints.limits]): each joint's torque limit; for each joint with a position range
    or a speed limit, how far beyond it the run went (0.0: never); and one line per joint
    and kind for the first time it did (``joint_limit_violations``, empty: none)."""
    t, q, qd = a["t"], a["q"][:, 6:], a["qd"][:, 6:]
    position, velocity, lines = {}, {}, []
    for i, name in enumerate(model.joint_names):
        rng, vmax = model.joint_position_limits[i], model.joint_velocity_limits[i]
        if rng is not None:
            what = f"{name} left its position limits [{rng[0]!r}, {rng[1]!r}] rad"
            position[name] = _beyond(t, q[:, i], np.maximum(q[:, i] - rng[1], rng[0] - q[:, i]), what, "rad", lines)
        if vmax is not None:
            what = f"{name} exceeded its velocity limit {vmax!r} rad/s"
            velocity[name] = _beyond(t, qd[:, i], np.abs(qd[:, i]) - vmax, what, "rad/s", lines)
    return {"joint_torque_limits": dict(zip(model.joint_names, model.joint_torque_limits)),
            "joint_position_excess": position, "joint_velocity_excess": velocity,
            "joint_limit_violations": lines}


def _beyond(t, value, excess, what: str, unit: str, lines: list) -> float:
    """The largest excess over the run (0.0: none); the first sample beyond it, if any,
    is described on a line appended to lines."""
    out = np.flatnonzero(excess > 0)
    if out.size == 0:
        return 0.0
    k, worst = out[0], float(excess.max())
    lines.append(f"{what}: {float(value[k]):.6g} {unit} at t = {t[k]:.4f} s (at most {worst:.3g} {unit} beyond)")
    return worst


RK4_LIMIT = 2.785   # classical RK4 is stable on the negative real axis for h |lambda| < 2.785


def stiff_eigenvalue(qs, pp, ctrl, S: System | None = None) -> float:
    """The fastest closed-loop shape rate, max eig(M_S^-1 K_s), at the given configurations:
    the term -K_s S_s against the link's small axial inertia sets RK4's step limit."""
    S = system() if S is None else S
    K = np.diag(ctrl.gains.K_s)
    lam = 0.0
    for q in np.atleast_2d(qs):
        M = np.asarray(S.functions["shape_mass_matrix"](q[3:], pp))
        try:
            A = np.linalg.solve(M, K)
            if not np.all(np.isfinite(A)):
                return float("nan")        # M_S singular to double precision: reported as null
            lam = max(lam, float(np.max(np.real(np.linalg.eigvals(A)))))
        except np.linalg.LinAlgError:
            return float("nan")
    return lam


# --------------------------------------------------------------------------- checks
# The field each setting is named by in a message, per entry point: simulate's keywords
# by default; the CLI passes its options (--duration ...), a sweep spec its keys.
FIELDS = {"name": "mission name", "duration": "duration", "dt": "dt", "method": "method",
          "plant": "plant", "substeps": "integrator.substeps", "initial": "initial",
          "controller": "controller", "disturbance": "disturbance", "params": "params",
          "controller_params": "controller_params", "model": "model", "noise": "noise",
          "plant_options": "plant_options", "reference": "reference", "ee_tolerance": "success.final_ee_error"}


def run_bytes(S: System, m: Mission, signals: bool, steps: int | None = None) -> int:
    """The memory a run of m on model S holds at its peak (runtime.simulation.limits.bytes_per_step)."""
    steps = int(round(m.duration / m.dt)) + 1 if steps is None else steps
    per = limits.bytes_per_step(cl.log_width(S), cl.ref_width(S), cl.derived_width(S), S.ndist,
                                m.substeps, signals)
    return per * steps


def check_run(m: Mission, S: System, *, fields=None, error=MissionError, signals: bool = False,
              workers: int = 1, model: model_file.Model | None = None) -> Mission:
    """The one check of what a run is asked to do, whatever built it: every entry point
    calls it (simulate, hence runtime.simulate and each sweep run; the CLI before it
    creates --out; a sweep spec when it is parsed), so each refuses the same things with
    the same words:

      name          a plain file name (it names the output files)
      method/plant  known;  substeps an integer in [1, MAX_SUBSTEPS]
      duration, dt  positive finite numbers;  dt within the method's limit (MAX_DT) and
                    >= limits.MIN_DT (1 us); duration <= limits.MAX_DURATION (1e9 s) and
                    >= dt (a run of at least one step)
      steps         duration / dt within what the machine can hold (runtime.simulation.limits:
                    the log, the reference and signal rows of ``workers`` concurrent runs
                    in half the available memory, and <= limits.MAX_STEPS)
      initial       finite com, attitude, joints of the model's sizes; |pitch| modulo 2 pi
                    <= 80 deg (the Euler singularity)
      joint limits  each joint's initial angle and reference over [0, duration] inside its
                    position limits (missions.check_joint_limits; ``model``, the plant's
                    Model, default S's model file)
      controller    every gain positive and finite, one per shape coordinate
      disturbance   a finite 3-vector or a callable
    One line `<field> = <value>: <rule>` as ``error`` (MissionError; SweepError for a
    spec); ``fields`` renames the fields for the entry point."""
    f = {**FIELDS, **(fields or {})}

    def bad(key, value, rule):
        raise error(f"{f[key]} = {V.show(value)}: {rule}")
    if not isinstance(m.name, str) or not V.FILE_NAME.fullmatch(m.name):
        bad("name", m.name, V.FILE_NAME_RULE)
    if m.method not in cl.METHODS:
        bad("method", m.method, f"must be one of {', '.join(cl.METHODS)}")
    if m.plant not in plant_mod.PLANTS:
        bad("plant", m.plant, f"must be one of {', '.join(plant_mod.PLANTS)}")
    if isinstance(m.substeps, bool) or not isinstance(m.substeps, int) \
            or not 1 <= m.substeps <= limits.MAX_SUBSTEPS:
        bad("substeps", m.substeps, missions_mod.SUBSTEPS_RULE)
    for key in ("duration", "dt"):
        v = getattr(m, key)
        if not V.is_real(v) or not np.isfinite(v) or v <= 0:
            bad(key, v, "must be a positive finite number of seconds")
    if m.dt > missions_mod.MAX_DT[m.method]:
        bad("dt", m.dt, missions_mod.step_rule(m.method))
    if m.dt < limits.MIN_DT:
        bad("dt", m.dt, f"must be >= {limits.MIN_DT:g} s (limits.MIN_DT: duration / dt steps must fit "
                        f"the step budget, at most {limits.MAX_STEPS} steps)")
    if m.duration > limits.MAX_DURATION:
        bad("duration", m.duration, f"must be <= {limits.MAX_DURATION:g} s (limits.MAX_DURATION; the step "
                                    f"budget allows at most {limits.MAX_STEPS} steps of dt = {m.dt!r} s)")
    steps = int(round(m.duration / m.dt))
    if m.duration < m.dt or steps < 1:
        bad("duration", m.duration, f"must be >= dt = {m.dt!r} s (a run of at least one step)")
    per = run_bytes(S, m, signals, 1)
    limit = limits.max_steps(per, workers)
    if steps + 1 > limit:
        bad("duration", m.duration,
            f"duration / dt = {steps} steps must be <= {limit} steps (a step holds {per} bytes of log and "
            f"signal rows: {limits.gib(per * (steps + 1.0))} asked, {limits.gib(per * limit)} fit in "
            f"{limits.MEMORY_FRACTION:.0%} of the {limits.gib(limits.available_memory())} available"
            + (f" for {workers} workers" if workers > 1 else "") + ")")
    for key, n in (("com0", 3), ("attitude0", 3), ("joints0", S.n_joints)):
        v = np.asarray(getattr(m, key), dtype=float) if not isinstance(getattr(m, key), str) else None
        if v is None or v.shape != (n,) or not np.all(np.isfinite(v)):
            bad("initial", getattr(m, key), f"{key}: must be {n} finite numbers")
    if not missions_mod.pitch_ok(float(m.attitude0[1])):
        raise error(f"{f['initial']}.attitude[1] = {float(m.attitude0[1])!r}: {missions_mod.PITCH_RULE}")
    try:
        check_options(m.controller, S.ns, src=f["controller"])
    except ControllerConfigError as e:
        raise error(str(e)) from None
    if not callable(m.disturbance):
        d = np.asarray(m.disturbance, dtype=float) if not isinstance(m.disturbance, str) else None
        if d is None or d.shape != (3,) or not np.all(np.isfinite(d)):
            bad("disturbance", m.disturbance, "must be 3 finite numbers (tau_dL, N) or a callable of t")
    tol = m.ee_tolerance
    if not V.is_real(tol) or not np.isfinite(tol) or not 0 < tol <= missions_mod.MAX_EE_TOLERANCE:
        bad("ee_tolerance", tol, missions_mod.EE_TOLERANCE_RULE)
    po = m.plant_options
    if not isinstance(po, physics.PlantOptions):
        bad("plant_options", po, "must be a runtime.plant.options.PlantOptions")
    physics.check_values(po, error, f["plant_options"])
    if po.payload_mass is not None and m.plant != "coupled":
        bad("plant", m.plant, "must be \"coupled\" with a [payload] (the payload's terms are added to M q'' + h)")
    if po.features.any:                  # rk4 must resolve the rotor lag (runtime.plant.options)
        physics.check_step(po, m.method, m.dt / m.substeps, error, f.get("rotors", "rotors.time_constant"))
    missions_mod.check_joint_limits(m, _load_model(S.model_file) if model is None else model,
                                    f["initial"], f["reference"], error)
    return m


@dataclass(frozen=True)
class Prepared:
    """A checked run: the mission with every override applied, its model and parameters."""
    mission: Mission
    system: System
    pp: np.ndarray
    pdict: dict
    pmodel: model_file.Model
    pc: np.ndarray
    pcdict: dict
    judged: bool = True      # the run covers the mission's duration: its status says if it met it


def prepare(mission, *, duration=None, dt=None, params=None, controller_params=None,
            disturbance=None, noise=None, observer=None, plant=None, controller=None,
            method=None, model=None, fields=None, workers: int = 1, plant_options=None) -> Prepared:
    """Everything simulate does before it runs, and every check (check_run, the
    parameters' resolve_params): the CLI calls it with its own field names before it
    creates --out, simulate calls it first.  Bad input is one MissionError /
    ModelFileError / ControllerConfigError line."""
    f = {**FIELDS, **(fields or {})}
    m = _load_mission(mission)
    own_duration = m.duration
    if model is not None:
        if not isinstance(model, (str, Path)) or "\0" in str(model) or not Path(model).exists():
            raise MissionError(f"{f['model']} = {V.show(str(model) if isinstance(model, Path) else model)}: "
                               "no such model file or generated directory")
        m = m.for_model(model)
    try:
        S = system(m.model)
    except ValueError as e:
        raise MissionError(str(e)) from None
    # A setting the caller did not pass is named as the mission's.
    names = dict(f)
    for key, where, given in (("duration", "duration", duration), ("dt", "integrator.dt", dt),
                              ("method", "integrator.method", method)):
        if given is None:
            names[key] = f"{f[key]} (the mission's {where})"
    if duration is not None:
        m = replace(m, duration=_positive(f["duration"], duration))
    if dt is not None:
        m = replace(m, dt=_positive(f["dt"], dt))
    if method is not None:
        m = replace(m, method=_method(method, f["method"]))
    if disturbance is not None:
        m = replace(m, disturbance=disturbance if callable(disturbance) else _vector3(f["disturbance"], disturbance))
    if plant is not None:
        m = replace(m, plant=plant)
    if controller is not None:
        m = replace(m, controller=controller)
    if observer is not None:
        # not bool(observer): "false" is truthy; check_run's check_options refuses a non-bool
        m = replace(m, controller=replace(m.controller, observer=observer))
    if plant_options is not None:
        m = replace(m, plant_options=plant_options)
    pp, pdict, pmodel = resolve_params(params, S, f["params"])
    # the plant's model: its joints' limits are the ones the run is checked against
    check_run(m, S, fields=names, signals=noise is not None or callable(m.disturbance), workers=workers,
              model=pmodel)
    # the same attitude in (-pi, pi]: the controller does not wrap its errors (missions.wrap_angles)
    m = replace(m, attitude0=missions_mod.wrap_angles(m.attitude0))
    pc, pcdict, _ = ((pp, pdict, pmodel) if controller_params is None
                     else resolve_params(controller_params, S, f["controller_params"]))
    m = replace(m, controller=resolve_gains(m.controller, S, pc))
    return Prepared(m, S, pp, pdict, pmodel, pc, pcdict, judged=not m.duration < own_duration)


def state_names(S: System, plant: str, features: physics.Features = physics.NONE) -> tuple[str, ...]:
    """The closed-loop state's components: the plant's, then the observer's z (then the
    rotor speeds, with rotor dynamics)."""
    if plant == "coupled":
        pos = S.coordinate_names
    else:
        pos = ("com_x", "com_y", "com_z", *S.shape_names)
    rotors = tuple(f"rotor_speed_{i + 1}" for i in range(physics.ROTORS)) if features.rotors else ()
    return (*pos, *(f"{c}_dot" for c in pos), "observer_z_x", "observer_z_y", "observer_z_z", *rotors)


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

    tgrid = _grid(m)
    reference = m.reference(ee_start(m, pc, S) if m.start == "initial" else None)
    ref0 = reference_rows(reference, 1, 0.0)[0]
    x = initial_state(m, ref0, pp, pc, S)
    with activity(f"{m.name}: building the closed loop (compiled once per model and options)", progress):
        loop = closed_loop_for(m, S, pc, pmodel.actuators, pmodel.joint_torque_limits)
    n = int(round(m.duration / m.dt))
    rows = loop.rows_per_step
    dref, _ = derived_rows(loop, reference, tgrid.size, m.dt / rows, pc)
    dist = _signal_rows(m, noise, tgrid, S)
    pm = pp
    if feats.any:     # the plant options' values follow the model's parameters
        pp = np.r_[pp, m.plant_options.parameters()]
    if feats.rotors:
        x = np.r_[x, _initial_rotor_speeds(loop, m, x, dref[0], dist, pp, pc, pmodel.actuators)]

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
    stiff = cl.stiff_axes(S, pc, opts, m.dt / m.substeps) if m.method == "etd4" else ()
    return cl.build(S, m.plant, opts, m.substeps, actuators, m.method, stiff, m.plant_options.features,
                    joint_torque)


def _initial_rotor_speeds(loop, m: Mission, x, dref0, dist, pp, pc, actuators) -> np.ndarray:
    """w(0) (runtime.plant.options): "command", the rotor command at the initial state (x' of the
    rotor rows at w = 0 is w_cmd / tau_m), or "hover", sqrt(m g / (4 a)) of the plant."""
    po, S = m.plant_options, loop.system
    if po.rotor_initial == "hover":
        return physics.hover_rotor_speeds(float(S.mass(pp)), float(S.gravity(pp)), actuators)
    d0 = dist if dist.ndim == 1 else dist[0]
    xdot = loop.rhs(np.r_[x, np.zeros(physics.ROTORS)], None, d0, pp, pc, derived=dref0)
    return xdot[physics.rotor_state_slice(S)] * po.rotor_time_constant


def _grid(m: Mission) -> np.ndarray:

    # n + 1 steps so that the log also holds the final state t_n (the last x_next is unused);
    # 2 s rows per step: RK4 reads the signals at each substep's start, middle and end.
    n = int(round(m.duration / m.dt))
    rows = 2 * m.substeps
    return np.arange(rows * (n + 1) + 1) * (m.dt / rows)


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
        np.column_stack([np.interp(g, _grid(m), c) for c in np.asarray(noise, float).T])
    dref, _ = derived_rows(loop, reference, g.size, m.dt / (rows * r), pc)
    dist = _signal_rows(m, noise_f, g, loop.system)
    log, x, done = loop.run(x, None, dist, m.dt / r, pp, pc, k * r, derived=dref)
    kept = log[::r]
    out[:len(kept)] = kept
    if done < k * r:
        return x, len(kept), _diverged(loop, x, done - 1, dref, dist, m.dt / r, pp, pc, done * m.dt / r)
    return x, k, "completed"


def _signal_rows(m: Mission, noise, t: np.ndarray, S: System) -> np.ndarray:
    """The closed loop's disturbance input at times t: without noise, tau_dL alone (the C
    loop fills the zero noise columns), as one 1-D row when it is constant; otherwise
    [tau_dL, noise] rows (S.ndist columns); with drag (runtime.plant.options) the wind velocity
    follows: [tau_dL, noise, wind] rows, or one such row when all three are constant."""
    po = m.plant_options
    if po.payload_mass is not None:     # m_p(t) switches: always rows
        wind = po.wind_at(t) if po.drag_linear is not None else np.zeros((t.size, 0))
        return np.hstack([m.disturbance_at(t), noise_at(noise, t, S), wind, po.payload_at(t)[:, None]])
    if po.drag_linear is not None:
        if noise is None and not callable(m.disturbance) and po.wind_constant:
            return np.r_[m.disturbance_at(t[:1])[0], np.zeros(2 * S.nq), po.wind]
        return np.hstack([m.disturbance_at(t), noise_at(noise, t, S), po.wind_at(t)])
    if noise is None:
        if not callable(m.disturbance):
            return m.disturbance_at(t[:1])[0]       # validated (finite, 3 numbers) at t[0]
        return m.disturbance_at(t)
    return np.hstack([m.disturbance_at(t), noise_at(noise, t, S)])



# Reference rows and their Algorithm-1 rows depend only on the reference, the grid and
# the controller's parameters: the most recent ones are kept (up to _ROW_CACHE_BYTES per
# cache; a larger array is not kept) so that a repeated mission (sweeps, benchmarks)
# skips them.  Cached arrays are read-only; the lock makes the caches safe for sweeps'
# threads (the rows are computed outside it).
_ROW_CACHE_BYTES = 64 << 20
_REF_ROWS: OrderedDict = OrderedDict()
_DERIVED_ROWS: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _reference_key(reference) -> tuple:
    ee, sh = reference.end_effector, reference.shape
    pts, times = np.asarray(ee.points, float), np.asarray(ee.times, float)
    return (type(ee).__name__, getattr(ee, "blend", None), pts.shape, pts.tobytes(), times.tobytes(), type(sh).__name__,
            repr(sh.coefficients))


def _lru_get(cache: OrderedDict, key, make):
    with _CACHE_LOCK:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    val = make()
    parts = val if isinstance(val, tuple) else (val,)
    size = sum(v.nbytes for v in parts)
    if size > _ROW_CACHE_BYTES:
        return val
    for v in parts:
        v.flags.writeable = False
    with _CACHE_LOCK:
        cache[key] = val
        total = sum(sum(v.nbytes for v in (e if isinstance(e, tuple) else (e,))) for e in cache.values())
        while total > _ROW_CACHE_BYTES:
            _, old = cache.popitem(last=False)
            total -= sum(v.nbytes for v in (old if isinstance(old, tuple) else (old,)))
    return val


def reference_rows(reference, count: int, spacing: float) -> np.ndarray:
    """reference.sample(np.arange(count) * spacing), memoized (read-only)."""
    key = (_reference_key(reference), int(count), float(spacing))
    return _lru_get(_REF_ROWS, key, lambda: reference.sample(np.arange(count) * spacing))


def derived_rows(loop, reference, count: int, spacing: float, pc) -> tuple[np.ndarray, np.ndarray]:
    """(Algorithm-1 rows of the reference on the grid arange(count) * spacing, the first
    reference row), memoized per loop, reference, grid and controller parameters."""
    pc = np.ascontiguousarray(pc, dtype=float)
    key = (loop.reference_function.name(), str(loop.library), _reference_key(reference),
           int(count), float(spacing), pc.tobytes())

    def make():
        ref = reference_rows(reference, count, spacing)
        return loop.derive(ref, pc), ref[0].copy()
    return _lru_get(_DERIVED_ROWS, key, make)


def signal_grid(mission, duration=None, dt=None) -> np.ndarray:
    """The times at which simulate samples disturbance and noise (for array noise)."""
    m = load_mission(mission)
    if duration is not None:
        m = replace(m, duration=_positive("duration", duration))
    if dt is not None:
        m = replace(m, dt=_positive("dt", dt))
    return _grid(m)


def noise_columns(S: System) -> tuple[str, ...]:
    """Names of the noise columns: q then q' per coordinate."""
    return (*S.coordinate_names, *(f"{c}_dot" for c in S.coordinate_names))


def noise_at(noise, t: np.ndarray, S: System | None = None) -> np.ndarray:
    """Measurement noise [noise_q, noise_qd] at times t as an (n, 2 nq) array; a
    non-finite sample is reported with its time and component."""
    S = system() if S is None else S
    w = 2 * S.nq
    a = _noise_samples(noise, t, w)
    check_finite("noise", np.broadcast_to(a, (t.size, w)), t, noise_columns(S))
    return a


def _noise_samples(noise, t: np.ndarray, w: int) -> np.ndarray:
    n = t.size
    if noise is None:
        return np.zeros((n, w))
    if callable(noise):
        return _call_noise(noise, t, w)
    a = np.asarray(noise, dtype=float)
    if a.shape == (w,):
        return np.broadcast_to(a, (n, w))
    if a.shape != (n, w):
        raise MissionError(f"noise: array of shape {a.shape}, expected ({w},) or ({n}, {w}) "
                           "sampled on signal_grid(mission, duration, dt)")
    return a


def _call_noise(noise, t, w):
    # Vectorized first (fast); a per-sample callable returns a wrong shape or raises.
    try:
        a = np.asarray(noise(t), dtype=float)
        if a.shape == (t.size, w):
            return a
    except (ValueError, TypeError, IndexError):
        pass
    a = np.array([np.asarray(noise(float(ti)), dtype=float) for ti in t])
    if a.shape != (t.size, w):
        raise MissionError(f"noise: callable returned shape {a.shape[1:]} per sample, expected ({w},)")
    return a


def _method(v, name="method"):
    if not isinstance(v, str) or v not in cl.METHODS:
        raise MissionError(f"{name} = {V.show(v)}: must be one of {', '.join(cl.METHODS)}")
    return v


def _positive(name, v):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
            or not np.isfinite(v) or v <= 0:
        raise MissionError(f"{name} = {V.show(v)}: must be a positive finite number of seconds")
    return float(v)


def _vector3(name, v):
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise MissionError(f"{name} = {V.show(v)}: must be 3 finite numbers (tau_dL, N) or a callable of t")
    return a
