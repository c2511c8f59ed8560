"""Mission files (missions/*.toml): the model, initial state, disturbance, reference,
gains, integrator.

A mission is for one model (``model = "NAME"`` for models/NAME.toml, or a path relative
to the mission file; absent: the paper's arm) and names that model's joints: the
initial joint angles and the shape references are keyed by joint name.  Every error is
one line naming the file, the field, the value and what is allowed (``MissionError``).
Format: docs/reproduction.md ("Mission files").
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import model_file as MF
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.resources import data_dir, shipped, shipped_names
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions, parse_controller
from qrm_toolchain.runtime.control.references import BLENDS, DEFAULT_BLEND, Polynomials, Reference, Waypoints, setpoint
from qrm_toolchain.runtime.model.params import cached_file
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.plant.dynamics import PLANTS
from qrm_toolchain.runtime.simulation.integrators import METHODS
from qrm_toolchain.runtime.simulation.limits import MAX_SUBSTEPS

MISSION_DIR = data_dir("missions")
# Largest step per integrator: RK4 is unstable above ~0.87 ms on the stiff shape loop
# (docs/controller.md); etd4 integrates that mode exactly and was verified at 2 ms.
MAX_DT = {"rk4": 8e-4, "etd4": 2e-3}
SUBSTEPS_RULE = f"must be an integer in [1, {MAX_SUBSTEPS}] (each substep is unrolled in the compiled step)"


def step_rule(method: str) -> str:
    """What the step of an integrator must be (one wording for every entry point)."""
    return (
        f"must be <= {MAX_DT[method]} s with method {method!r} (stability on the stiff shape "
        f"loop: RK4 is unstable above ~0.875 ms; e.g. dt = 0.0005 for rk4, 0.002 for etd4)"
    )


def check_step(method: str, dt: float, field: str, error_cls=None) -> None:
    """The step an integrator can take (whether given or inherited from the mission)."""
    if dt > MAX_DT[method]:
        raise (error_cls or MissionError)(f"{field} = {dt!r}: {step_rule(method)}")


# |pitch| = 90 deg is the ZYX Euler singularity (T(Phi) singular); a start near it is
# refused.  Angles are compared modulo 2 pi (2 pi + 1.5 rad is 1.5 rad), and a run starts
# from the initial attitude wrapped into (-pi, pi] (wrap_angles).
MAX_INITIAL_PITCH = math.radians(80.0)
PITCH_RULE = (
    f"|pitch| (modulo 2 pi) must be <= {math.degrees(MAX_INITIAL_PITCH):.0f} deg (ZYX Euler singularity at 90 deg)"
)


def pitch_ok(pitch: float) -> bool:
    return abs(math.remainder(pitch, 2 * math.pi)) <= MAX_INITIAL_PITCH


def wrap_angles(angles) -> np.ndarray:
    """Angles (rad) wrapped into (-pi, pi]: the same attitude.  A run starts from the
    wrapped initial attitude (simulation.overrides.prepare), because the controller does not wrap
    its attitude errors: from pitch 2 pi + 0.1 it commanded a whole turn back to 0 through
    the Euler singularity and diverged; from 0.1 it converges."""
    a = np.asarray(angles, dtype=float)
    w = np.remainder(a + np.pi, 2 * np.pi) - np.pi  # [-pi, pi)
    return np.where(w == -np.pi, np.pi, w)


# A run's status says whether it met its mission: "completed" only when its final
# end-effector error is <= the mission's [success] final_ee_error (m), default
# DEFAULT_EE_TOLERANCE, the sweeps' success band (docs/robustness.md; the bundled missions
# end 0.5-3.4 cm from their targets); otherwise "missed (...)" with the error.  A run
# shortened by a caller's duration (simulate(duration=...) below the mission's) stops
# before the mission's end and is not judged (runtime.simulation.run.simulate).
DEFAULT_EE_TOLERANCE = 0.10
MAX_EE_TOLERANCE = 1e3
EE_TOLERANCE_RULE = f"must be a number of metres in (0, {MAX_EE_TOLERANCE:g}]"


class MissionError(ValueError):
    """A mission file or name is malformed; one line naming field, value and rule."""


@dataclass(frozen=True)
class Mission:
    name: str
    description: str
    duration: float
    com0: np.ndarray  # eta_qm(0), m
    attitude0: np.ndarray  # Phi(0), rad
    joints0: np.ndarray  # Theta(0), rad, in the model's joint order
    disturbance: object  # (3,) constant tau_dL, or callable t[n] -> (n, 3)
    reference_kind: str  # "setpoint" | "waypoints" | "planned"
    ee_points: np.ndarray  # (k, 3) end-effector target(s)
    times: np.ndarray | None  # waypoint arrival times (k + 1 with start="initial")
    start: str | None  # "initial": p0 from the initial CoM
    shape_poly: tuple  # yaw, then each joint: polynomial coefficients
    blend: str = DEFAULT_BLEND  # waypoint segments: "nonic" (C^4) | "quintic" (the paper's)
    plan: object = None  # kind "planned": runtime.planning.reference.Planned
    controller: ControllerOptions = field(default_factory=ControllerOptions)
    plant: str = "coupled"
    method: str = "rk4"
    dt: float = 5e-4
    substeps: int = 1
    source: str = "<memory>"
    model: str | None = None  # model file or generated directory (None: the paper's)
    joint_names: tuple = ()  # the model's, in order (set by parse)
    plant_options: physics.PlantOptions = physics.OFF  # [rotors], [drag], [wind] (runtime.plant.options)
    ee_tolerance: float = DEFAULT_EE_TOLERANCE  # m, [success] final_ee_error
    data: dict = field(default_factory=dict, compare=False, repr=False)  # the decoded file

    def with_(self, **kw) -> Mission:
        return replace(self, **kw)

    def for_model(self, model) -> Mission:
        """The same mission file validated for another model (its joint names)."""
        if model is None:
            return self
        model = shipped("model", model, error=MissionError)  # a shipped name or a path
        if self.model is not None and Path(model) == Path(self.model):
            return self
        if not self.data:
            raise MissionError(f"{self.source}: a Mission built in memory cannot be re-bound to model {model!r}")
        return parse(self.data, src=self.source, model=model)

    def reference(self, ee_start=None) -> Reference:
        """The sampled reference; ee_start supplies p0 when start = "initial"."""
        if self.reference_kind == "planned":
            from qrm_toolchain.runtime.planning.reference import planned_reference

            return planned_reference(self.plan)
        shape = Polynomials(self.shape_poly)
        if self.reference_kind == "setpoint":
            return Reference(setpoint(self.ee_points[0]), shape)
        pts = self.ee_points
        if self.start == "initial":
            pts = np.vstack([np.asarray(ee_start, float)[None], pts])
        return Reference(Waypoints(points=pts, times=np.asarray(self.times, float), blend=self.blend), shape)

    def disturbance_at(self, t: np.ndarray) -> np.ndarray:
        """tau_dL at times t as an (n, 3) array (a callable may vary in time)."""
        t = np.asarray(t, float)
        if callable(self.disturbance):
            d = np.asarray(self.disturbance(t), float)
            if d.shape != (t.size, 3):
                raise MissionError(f"disturbance: callable returned shape {d.shape}, expected ({t.size}, 3)")
        else:
            d = np.asarray(self.disturbance, float)
            if d.shape != (3,):
                raise MissionError(
                    f"disturbance = {self.disturbance!r}: must be 3 numbers (tau_dL, N) or a callable of t"
                )
            d = np.broadcast_to(d, (t.size, 3))
        check_finite("disturbance", d, t, ("x", "y", "z"))
        return np.ascontiguousarray(d)


def check_finite(name, values, t, columns) -> None:
    """A non-finite input is reported where it first appears (time and component),
    instead of surfacing later as a non-finite state."""
    bad = ~np.isfinite(values)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise MissionError(f"{name}[{columns[j]}] = {float(values[k, j])!r} at t = {t[k]:.6g} s: must be finite")


def reference_range(coefficients, duration: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """((t, lowest), (t, highest)) of a shape reference polynomial (lowest order first) over
    the run, t in [0, duration]: the ends and the stationary points between them."""
    P = np.polynomial.polynomial
    c = P.polytrim(np.asarray(coefficients, dtype=float))
    t = [0.0, float(duration)]
    if c.size > 2:
        # Every root's real part, clipped into the run: a value at any of these times is
        # one the reference takes, so a rounded root can only refine, never overstate.
        t += [min(max(float(r.real), 0.0), float(duration)) for r in P.polyroots(P.polyder(c))]
    t = np.array(t)
    v = P.polyval(t, c)
    lo, hi = int(np.argmin(v)), int(np.argmax(v))
    return (float(t[lo]), float(v[lo])), (float(t[hi]), float(v[hi]))


def check_joint_limits(
    m: Mission, model: MF.Model, initial: str = "initial", reference: str = "reference", error=MissionError
) -> None:
    """A run starts and commands every joint inside its position limits (the model's
    [arm.joints.limits] lower, upper): the initial angle and the reference polynomial over
    [0, duration].  One line ``<field>.<joint> = <value>: <rule>`` as error (MissionError);
    initial, reference: how the entry point names those fields."""
    for i, (name, rng) in enumerate(zip(model.joint_names, model.joint_position_limits)):
        if rng is None:
            continue
        allowed = f"must stay within {name}'s limits [{rng[0]!r}, {rng[1]!r}] rad (the model's [arm.joints.limits])"
        q0 = float(m.joints0[i])
        if not rng[0] <= q0 <= rng[1]:
            raise error(f"{initial}.joints.{name} = {q0!r}: {allowed}")
        coefficients = m.shape_poly[1 + i]  # yaw first, then the joints
        for t, v in reference_range(coefficients, m.duration):
            if not rng[0] <= v <= rng[1]:
                raise error(
                    f"{reference}.{name} = {V.show(list(coefficients))}: the reference reaches "
                    f"{v:.6g} rad at t = {t:.6g} s; {allowed}"
                )


# The shared checks (derive/validation.py) raising MissionError, worded as missions
# always were: an absent key shows None, a number breaks one "finite number" rule.
_fail = partial(V.fail, MissionError)
_keys = partial(V.check_keys, MissionError, missing=None, top="")
_num = partial(V.number, MissionError, terse=True)


def _vec(src, path, v, n):
    return np.array(V.vector(MissionError, src, path, v, n, terse=True))


def _poly(src, path, v):
    if not isinstance(v, list) or not v:
        _fail(src, path, v, "must be a non-empty list of polynomial coefficients in t (lowest order first)")
    return tuple(_num(src, f"{path}[{i}]", x) for i, x in enumerate(v))


def model_path(src: str, value) -> Path:
    """The model a mission file names, by formats.resources.shipped's rule: a shipped
    model's name ('three_joint': models/three_joint.toml) or a .toml path, a relative one
    read from the mission file's directory (the working directory for a mission in memory)."""
    if not isinstance(value, str) or not value or "\0" in value:
        _fail(src, "model", value, "must be a model name (models/NAME.toml) or a .toml path")
    base = Path(src).parent if src != "<memory>" else None
    path = shipped("model", value, base=base, field=f"{src}: model", error=MissionError)
    if path.suffix == ".toml" and path.is_file():
        return path
    if path.exists():
        _fail(src, "model", value, "must be a model name or the path of a .toml model file")
    where = (
        "relative to the working directory"
        if base is None
        else f"relative to the mission file: {os.path.abspath(src)}"
        if not Path(value).is_absolute()
        else "an absolute path"
    )
    _fail(src, "model", value, f"not found at {os.path.abspath(path)} ({where})")


def model_joint_names(src: str, field_name: str, model) -> tuple[str, ...]:
    """The joint names of a model file or generated directory (None: the paper's)."""
    if model is None:
        return MF.load().joint_names
    path = Path(model)
    if path.is_dir():
        layout = path / "layout.json"
        if not layout.is_file():
            _fail(src, field_name, str(model), "a directory must be a generated set (layout.json)")
        return tuple(json.loads(layout.read_text(encoding="utf-8"))["joint_names"])
    try:
        return MF.load(path).joint_names
    except MF.ModelFileError as e:
        raise MissionError(f"{src}: {field_name} = {str(model)!r}: {e}") from None


def model_link_joints(src: str, field_name: str, model) -> tuple[str, ...]:
    """The joints of a model that carry a link (its massive bodies after the quadrotor)."""
    if model is None:
        return tuple(j.name for j in MF.load().joints if j.link is not None)
    path = Path(model)
    if path.is_dir():
        layout = json.loads((path / "layout.json").read_text(encoding="utf-8"))
        return tuple(layout["joint_names"][i] for i in layout["geometry"]["links_on"])
    try:
        return tuple(j.name for j in MF.load(path).joints if j.link is not None)
    except MF.ModelFileError as e:
        raise MissionError(f"{src}: {field_name} = {str(model)!r}: {e}") from None


def _blend(src, value):
    if value not in BLENDS:
        _fail(
            src,
            "reference.blend",
            value,
            f"must be one of {', '.join(BLENDS)} (nonic: C^4, the default; quintic: the paper's minimum-jerk, C^2)",
        )
    return value


def _joints(src, value, names):
    """initial.joints: a list in joint order or a table keyed by joint name."""
    if isinstance(value, dict):
        _keys(src, "initial.joints", value, names)
        return np.array([_num(src, f"initial.joints.{n}", value[n]) for n in names])
    if not isinstance(value, list) or len(value) != len(names):
        _fail(
            src,
            "initial.joints",
            value,
            f"must be {len(names)} angles in joint order ({', '.join(names)}) or a table keyed by joint name",
        )
    return _vec(src, "initial.joints", value, len(names))


def parse(data: dict, src: str = "<memory>", model=None) -> Mission:
    """Validate a decoded mission TOML document for a model (None: the one the file
    names, or the paper's arm)."""
    _keys(
        src,
        "",
        data,
        ("name", "duration", "initial", "disturbance", "reference"),
        ("description", "plant", "controller", "integrator", "model", "rotors", "drag", "wind", "payload", "success")
        + ("plan",),  # runtime.planning.options
    )
    V.file_name(MissionError, src, "name", data["name"])  # it names the run's output files
    fell_back = model is None and "model" not in data
    if model is None and "model" in data:
        model = model_path(src, data["model"])
    joint_names = model_joint_names(src, "model", model)
    try:
        return _parse_for(data, src, model, joint_names)
    except MissionError as e:
        if fell_back and _names_other_joints(data, joint_names):
            raise MissionError(
                f"{e}; the mission has no `model =`, so it ran on the paper's arm ({MF.DEFAULT_MODEL.stem}, joints "
                f'{", ".join(joint_names)}): name its arm with model = "NAME" in the mission, or pass '
                "--model NAME (simulate(..., model=NAME); `qrm models` lists the shipped ones)"
            ) from None
        raise


def _names_other_joints(data: dict, joint_names: tuple) -> bool:
    """Whether a mission's initial.joints name or count joints other than joint_names (a
    mission written for another arm; a mistyped [reference] key alone is not one)."""
    ini = data.get("initial")
    joints = ini.get("joints") if isinstance(ini, dict) else None
    if isinstance(joints, dict):
        return set(joints) != set(joint_names)
    return isinstance(joints, list) and len(joints) != len(joint_names)


def _parse_for(data: dict, src: str, model, joint_names: tuple) -> Mission:
    """parse, once the model and its joint names are known."""
    ini, dist, ref = data["initial"], data["disturbance"], data["reference"]
    _keys(src, "initial", ini, ("com", "attitude", "joints"))
    _keys(src, "disturbance", dist, ("locked",))
    planned = isinstance(ref, dict) and ref.get("kind") == "planned"  # runtime.planning.reference
    required = ("kind", "plan") if planned else ("kind", "end_effector", "yaw", *joint_names)
    _keys(src, "reference", ref, required, () if planned else ("times", "start", "blend"))
    if planned:
        kind, pts, times, start, shape_poly, plan = _planned(src, ref["plan"], model)
    else:
        kind, pts, times, start = _reference_points(src, ref)
        shape_poly, plan = tuple(_poly(src, f"reference.{k}", ref[k]) for k in ("yaw", *joint_names)), None
    plant, integ, method, substeps = _integrator(src, data)
    ctrl = _controller(src, data.get("controller"), model, len(joint_names))
    att0 = _vec(src, "initial.attitude", ini["attitude"], 3)
    if not pitch_ok(att0[1]):
        _fail(src, "initial.attitude[1]", float(att0[1]), PITCH_RULE)
    dt = _num(src, "integrator.dt", integ.get("dt", 5e-4), positive=True)
    if dt > MAX_DT[method]:
        _fail(src, "integrator.dt", dt, step_rule(method))
    duration = _num(src, "duration", data["duration"], positive=True)
    if duration < dt:
        _fail(src, "duration", duration, f"must be >= integrator.dt = {dt}")
    succ = data.get("success", {})
    _keys(src, "success", succ, (), ("final_ee_error",))
    tol = _num(
        src,
        "success.final_ee_error",
        succ.get("final_ee_error", DEFAULT_EE_TOLERANCE),
        lo=0.0,
        lo_open=True,
        hi=MAX_EE_TOLERANCE,
    )
    return Mission(
        ee_tolerance=tol,
        name=data["name"],
        description=str(data.get("description", "")),
        duration=duration,
        com0=_vec(src, "initial.com", ini["com"], 3),
        attitude0=att0,
        joints0=_joints(src, ini["joints"], joint_names),
        disturbance=_vec(src, "disturbance.locked", dist["locked"], 3),
        reference_kind=kind,
        ee_points=pts,
        times=times,
        start=start,
        shape_poly=shape_poly,
        plan=plan,
        controller=ctrl,
        plant=plant,
        method=method,
        dt=dt,
        substeps=substeps,
        source=src,
        model=None if model is None else str(model),
        joint_names=tuple(joint_names),
        data=data,
        plant_options=physics.parse(data, src, MissionError),
        blend=_blend(src, ref.get("blend", DEFAULT_BLEND)),
    )


def _planned(src: str, value, model) -> tuple:
    """kind = "planned": (kind, the plan's waypoints, times, start, its final shape as
    constant polynomials, the Planned record) -- runtime.planning.reference."""
    from qrm_toolchain.runtime.planning.reference import parse_planned

    plan = parse_planned(src, value, model, MissionError)
    times = plan.waypoint_times if plan.waypoint_times.size else None
    return "planned", plan.waypoints, times, None, tuple((float(v),) for v in plan.shape[-1]), plan


def _reference_points(src: str, ref: dict) -> tuple:
    """[reference]'s kind and end-effector target(s): (kind, points (k, 3), waypoint times
    or None, start or None)."""
    kind = ref["kind"]
    if kind not in ("setpoint", "waypoints"):
        _fail(src, "reference.kind", kind, "must be one of setpoint, waypoints, planned")
    if kind == "setpoint":
        pts = _vec(src, "reference.end_effector", ref["end_effector"], 3)[None]
        for k in ("times", "start", "blend"):
            if k in ref:
                _fail(src, f"reference.{k}", ref[k], 'only allowed with kind = "waypoints"')
        return kind, pts, None, None
    e = ref["end_effector"]
    if not isinstance(e, list) or not e:
        _fail(src, "reference.end_effector", e, "must be a non-empty list of [x, y, z] points")
    pts = np.stack([_vec(src, f"reference.end_effector[{i}]", p, 3) for i, p in enumerate(e)])
    start = ref.get("start")
    if start not in (None, "initial"):
        _fail(src, "reference.start", start, 'must be "initial" (or absent)')
    if "times" not in ref:
        _fail(src, "reference.times", None, 'missing required key for kind = "waypoints"')
    n_times = len(pts) + (1 if start == "initial" else 0)
    times = _vec(src, "reference.times", ref["times"], n_times)
    if n_times < 2 or np.any(np.diff(times) <= 0):
        _fail(src, "reference.times", ref["times"], f"must be {n_times} strictly increasing times")
    return kind, pts, times, start


def _integrator(src: str, data: dict) -> tuple:
    """The plant and [integrator]: (plant, the table, method, substeps); its dt is read
    after the controller and the initial attitude."""
    plant = data.get("plant", "coupled")
    if plant not in PLANTS:
        _fail(src, "plant", plant, f"must be one of {', '.join(PLANTS)}")
    integ = data.get("integrator", {})
    _keys(src, "integrator", integ, (), ("method", "dt", "substeps"))
    method = integ.get("method", "rk4")
    if method not in METHODS:
        _fail(src, "integrator.method", method, f"must be one of {', '.join(METHODS)}")
    substeps = integ.get("substeps", 1)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= MAX_SUBSTEPS:
        _fail(src, "integrator.substeps", substeps, SUBSTEPS_RULE)
    return plant, integ, method, substeps


def _controller(src: str, table, model, n_joints: int) -> ControllerOptions:
    """[controller] for the model (the paper's gains are the defaults of the paper's arm only)."""
    try:
        paper = model is None or Path(model).resolve() == MF.DEFAULT_MODEL.resolve()
        return parse_controller(table, src=f"{src}: controller", n_joints=n_joints, paper=paper)
    except ControllerConfigError as e:
        raise MissionError(str(e)) from None


def names() -> list[str]:
    """The shipped missions' names (`qrm missions`)."""
    return shipped_names("mission")


def mission_path(mission) -> Path:
    """The file of a shipped mission's name (missions/<name>.toml) or a path, by
    formats.resources.shipped's rule (one for models, missions and sweeps)."""
    return shipped("mission", mission, field="mission", error=MissionError)


def load(mission, model=None) -> Mission:
    """A Mission from a Mission, a mission name (missions/<name>.toml) or a path; model
    (a model file or generated directory, None: the one the file names, or the paper's)
    is the arm it is validated for."""
    if isinstance(mission, Mission):
        return mission
    path = mission_path(mission)
    _, data = V.load_toml(MissionError, path, "mission file")
    return parse(data, src=str(path), model=model)


def read(mission, model=None) -> Mission:
    """load, memoized on the file's path, content and model (runtime.model.params.cached_file:
    a rewritten file is re-read); a Mission is returned as it is."""
    if isinstance(mission, Mission):
        return mission
    path = mission_path(mission)
    return cached_file("mission" if model is None else f"mission for {model}", path, lambda: load(path, model))
