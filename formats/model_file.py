"""The model description: a TOML file, validated into an immutable record.

Format: docs/model-file.md.  Every error is one line naming the file, the
field, the offending value and what is allowed (``ModelFileError``).
This package (formats/) sits below derive/ and runtime/, which both import it:
stdlib and numpy only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, cast

import numpy as np

from qrm_toolchain.formats.resources import data_path

from . import validation as V
from .exact import unit_axis_floats
from .validation import MISSING  # noqa: F401  (public name, kept)

DEFAULT_MODEL = data_path("models/paper.toml")

Vec3 = tuple[float, float, float]
Matrix3 = tuple[tuple[float, ...], ...]  # 3x3, row by row

INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")
EULER_NAMES = ("phi_r", "phi_p", "phi_y")
POSITION_NAMES = ("x", "y", "z")
# Missions key the vehicle's yaw reference, and metrics the attitude axes, by these.
VEHICLE_ANGLE_NAMES = ("roll", "pitch", "yaw")
# The Panda has 7; the randomised derivation of 7 joints stays in the stated budget (docs/model-file.md).
MAX_JOINTS = 7
# Names reach generated C and Python and file names: a conservative pattern only.
MODEL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
JOINT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")


# Every physical quantity of a model (SI units) is 0 where stated or has a magnitude in
# [PHYSICAL_MIN, PHYSICAL_MAX]: the products and squares the closed loop forms (w^2,
# m l^2, K_s / I, A^-1) then stay far inside double range.  A link inertia of 1e-308
# (M_S singular to double precision) or a rotor speed of 1e308 (w^2 = inf) is refused.
PHYSICAL_MIN, PHYSICAL_MAX = 1e-9, 1e9
PHYSICAL_RULE = (
    f"must be in [{PHYSICAL_MIN:g}, {PHYSICAL_MAX:g}] (SI units: the physical range this toolchain computes in)"
)


class ModelFileError(ValueError):
    """A model file is malformed; the message names field, value and rule."""


@dataclass(frozen=True)
class Link:
    mass: float
    inertia: tuple[tuple[float, ...], ...]  # 3x3, about the CoM, joint frame
    com: tuple[float, float, float]  # CoM in the joint frame


@dataclass(frozen=True)
class JointLimits:
    """[arm.joints.limits]: what the joint's hardware allows (None: not given).  Not
    structure: the derivation never reads them, only the runtime (saturation, checks)."""

    lower: float | None = None  # rad; lower and upper come together
    upper: float | None = None  # rad
    effort: float | None = None  # N m (None: [actuators] max_joint_torque)
    velocity: float | None = None  # rad/s


@dataclass(frozen=True)
class Joint:
    name: str
    axis: tuple[float, float, float]  # unit (normalized on reading), in the parent (= own) frame
    origin: tuple[float, float, float]  # from the previous joint's frame; joint 0: the mount
    link: Link | None  # None: a massless intermediate frame
    limits: JointLimits | None = None  # None: no [arm.joints.limits] table


@dataclass(frozen=True)
class Actuators:
    thrust_coefficient: float
    drag_coefficient: float
    rotor_arm: float
    max_rotor_speed: float
    max_joint_torque: float


@dataclass(frozen=True)
class Model:
    name: str
    gravity: float
    mass: float  # quadrotor m0
    inertia: tuple[tuple[float, ...], ...]
    mount: tuple[float, float, float]
    length: float
    end_effector: tuple[float, float, float]
    joints: tuple[Joint, ...]
    actuators: Actuators
    source: str = field(default="<memory>", compare=False)
    digest: str = field(default="", compare=False)  # sha256 of the file bytes

    @property
    def links(self) -> tuple[Link, ...]:
        return tuple(j.link for j in self.joints if j.link is not None)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """q = [x, y, z, phi_r, phi_p, phi_y, theta_1 .. theta_n] (joint names)."""
        return (*POSITION_NAMES, *EULER_NAMES, *self.joint_names)

    @property
    def nq(self) -> int:
        return 6 + len(self.joints)

    @property
    def param_names(self) -> tuple[str, ...]:
        return param_names(len(self.links))

    @property
    def parameters(self) -> dict[str, float]:
        """The symbolic parameters' values, param_names order (the derivation's p)."""
        vals = {"m0": self.mass, **{f"m{k + 1}": b.mass for k, b in enumerate(self.links)}}
        for k, J in enumerate((self.inertia, *(b.inertia for b in self.links))):
            vals |= dict(zip((f"I{k}{key}" for key in INERTIA_KEYS), _six(J)))
        return vals | {"l": self.length, "g": self.gravity}

    @property
    def parameter_vector(self) -> tuple[float, ...]:
        return tuple(self.parameters.values())

    @property
    def joint_torque_limits(self) -> tuple[float, ...]:
        """Each joint's torque limit (N m): its limits' effort, else [actuators] max_joint_torque."""
        default = self.actuators.max_joint_torque
        return tuple(default if j.limits is None or j.limits.effort is None else j.limits.effort for j in self.joints)

    @property
    def joint_position_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Each joint's (lower, upper) in rad, or None where the file gives no range."""
        # check_joint_limits: lower and upper come together.
        return tuple(
            None if j.limits is None or j.limits.lower is None else (j.limits.lower, cast(float, j.limits.upper))
            for j in self.joints
        )

    @property
    def joint_velocity_limits(self) -> tuple[float | None, ...]:
        """Each joint's speed limit in rad/s, or None where the file gives none."""
        return tuple(None if j.limits is None else j.limits.velocity for j in self.joints)

    @property
    def geometry(self) -> dict[str, tuple[Any, ...]]:
        """What the derivation fixes besides the parameter vector: the geometry in
        units of l and the joint axes (generated code records it; runtime compares)."""
        L = self.length

        def unit(v: Iterable[float]) -> tuple[float, ...]:
            return tuple(x / L for x in v)

        return {
            "mount": unit(self.mount),
            "origins": tuple(unit(j.origin) for j in self.joints[1:]),
            "coms": tuple(unit(b.com) for b in self.links),
            "end_effector": unit(self.end_effector),
            "axes": tuple(tuple(j.axis) for j in self.joints),
            "links_on": tuple(i for i, j in enumerate(self.joints) if j.link is not None),
        }


def mass_names(n_links: int) -> tuple[str, ...]:
    """m0 (the quadrotor), m1..mK (the links in chain order)."""
    return tuple(f"m{k}" for k in range(n_links + 1))


def param_names(n_links: int) -> tuple[str, ...]:
    """m0, m1..mK, I0xx..I0yz, I1xx..IKyz, l, g: the paper's order for K = 1."""
    return (*mass_names(n_links), *(f"I{k}{key}" for k in range(n_links + 1) for key in INERTIA_KEYS), "l", "g")


# Kept for the paper's one-link layout (tests, docs).
PARAM_NAMES = param_names(1)


def _six(J: Matrix3) -> tuple[float, float, float, float, float, float]:
    """[xx, yy, zz, xy, xz, yz] of a symmetric 3x3 (INERTIA_KEYS order)."""
    return (J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2])


_ACTUATOR_KEYS = ("thrust_coefficient", "drag_coefficient", "rotor_arm", "max_rotor_speed", "max_joint_torque")


# The one definition of the checks (formats/validation.py), raising ModelFileError.
_fail = partial(V.fail, ModelFileError)
_keys = partial(V.check_keys, ModelFileError)
_number = partial(V.number, ModelFileError)
_vec3 = partial(V.vector, ModelFileError, n=3)


def _physical(src: str, path: str, v: Any, zero_ok: bool = False) -> float:
    """A positive quantity (or, zero_ok, a non-negative one) within the physical range."""
    x = _number(src, path, v, positive=not zero_ok, nonneg=zero_ok)
    if x != 0 and not PHYSICAL_MIN <= x <= PHYSICAL_MAX:
        _fail(src, path, v, PHYSICAL_RULE + (" or 0" if zero_ok else ""))
    return x


def _coordinate(src: str, path: str, v: Any) -> float:
    x = _number(src, path, v)
    if abs(x) > PHYSICAL_MAX:
        _fail(src, path, v, f"must be in [-{PHYSICAL_MAX:g}, {PHYSICAL_MAX:g}] (SI units)")
    return x


def _position(src: str, path: str, v: object) -> Vec3:
    """A 3-vector of positions, each within the physical range."""
    vec = _vec3(src, path, v)
    for i, x in enumerate(vec):
        _coordinate(src, f"{path}[{i}]", x)
    return cast(Vec3, vec)  # _vec3: three numbers


def _inertia(src: str, path: str, v: object) -> Matrix3:
    """A physical inertia tensor: symmetric, positive-definite, triangle inequality,
    principal moments within the physical range."""
    if not isinstance(v, list) or len(v) != 3 or any(not isinstance(r, list) or len(r) != 3 for r in v):
        _fail(src, path, v, "must be a 3x3 list of lists")
    J = np.array([[_coordinate(src, f"{path}[{i}][{j}]", x) for j, x in enumerate(r)] for i, r in enumerate(v)])
    scale = max(np.abs(J).max(), 1e-300)
    if np.abs(J - J.T).max() > 1e-12 * scale:
        _fail(src, path, v, "must be symmetric (I[i][j] == I[j][i])")
    ev = np.linalg.eigvalsh(J)
    if ev.min() <= 0:
        _fail(src, path, v, f"must be positive-definite (eigenvalues {ev.tolist()})")
    a, b, c = ev
    if a + b < c * (1 - 1e-12):
        _fail(
            src,
            path,
            v,
            f"principal moments {ev.tolist()} violate the triangle inequality "
            "(each must be <= the sum of the other two)",
        )
    if a < PHYSICAL_MIN or c > PHYSICAL_MAX:
        _fail(src, path, v, f"principal moments {ev.tolist()} {PHYSICAL_RULE}")
    return tuple(tuple(float(x) for x in r) for r in J)


def _link(src: str, path: str, t: Any) -> Link:
    _keys(src, path, t, ("mass", "inertia", "com"))
    return Link(
        mass=_physical(src, f"{path}.mass", t["mass"]),
        inertia=_inertia(src, f"{path}.inertia", t["inertia"]),
        com=_position(src, f"{path}.com", t["com"]),
    )


def check_name(
    error_cls: V.ErrorClass,
    src: str,
    path: str,
    name: object,
    pattern: re.Pattern[str] = JOINT_NAME,
    reserved: Sequence[str] = (),
) -> str:
    """A name that may reach generated code and file names: the pattern, nothing else."""
    if not isinstance(name, str) or not pattern.fullmatch(name):
        V.fail(error_cls, src, path, name, f"must match {pattern.pattern} (a letter, then letters, digits, _)")
    if name in reserved:
        V.fail(
            error_cls,
            src,
            path,
            name,
            f"is reserved (names of the quadrotor's coordinates and references: {', '.join(reserved)})",
        )
    return name


_LIMIT_KEYS = tuple(f.name for f in dataclasses.fields(JointLimits))


def check_joint_limits(src: str, path: str, values: JointLimits | Mapping[str, object]) -> JointLimits:
    """A joint's [arm.joints.limits] (a table or a JointLimits record): at least one key;
    lower and upper both or neither, finite, lower < upper; effort and velocity > 0
    within the physical range."""
    if isinstance(values, JointLimits):
        values = {k: v for k, v in dataclasses.asdict(values).items() if v is not None}
    _keys(src, path, values, (), _LIMIT_KEYS, listed=_LIMIT_KEYS)
    if not values:
        _fail(src, path, values, f"must give at least one of {', '.join(_LIMIT_KEYS)} (or be removed)")
    for have, need in (("lower", "upper"), ("upper", "lower")):
        if have in values and need not in values:
            _fail(src, f"{path}.{need}", V.MISSING, f"required with {have} (a position range has both ends)")
    out = {k: _number(src, f"{path}.{k}", values[k]) for k in ("lower", "upper") if k in values}
    if out and not out["lower"] < out["upper"]:
        _fail(src, f"{path}.lower", values["lower"], f"must be < upper = {out['upper']!r}")
    out |= {k: _physical(src, f"{path}.{k}", values[k]) for k in ("effort", "velocity") if k in values}
    return JointLimits(**out)


def _joint(src: str, path: str, t: Any, first: bool) -> Joint:
    _keys(src, path, t, ("name", "axis"), ("origin", "link", "limits"))
    name = check_name(
        ModelFileError, src, f"{path}.name", t["name"], reserved=POSITION_NAMES + EULER_NAMES + VEHICLE_ANGLE_NAMES
    )
    axis = _vec3(src, f"{path}.axis", t["axis"])
    if not any(axis) or not math.isfinite(math.hypot(*axis)):
        _fail(src, f"{path}.axis", list(axis), "must be a nonzero direction (any length; it is normalized)")
    # The one normalization (formats/exact.py): the doubles of the exactly unit rational
    # axis the derivation uses, so every consumer sees the rotation that was derived.
    axis = unit_axis_floats(axis)
    if first and "origin" in t:
        _fail(src, f"{path}.origin", t["origin"], "the first joint's origin is [arm] mount (remove origin)")
    origin = _position(src, f"{path}.origin", t["origin"]) if "origin" in t else (0.0, 0.0, 0.0)
    link = _link(src, f"{path}.link", t["link"]) if "link" in t else None
    limits = check_joint_limits(src, f"{path}.limits", t["limits"]) if "limits" in t else None
    return Joint(name=name, axis=axis, origin=origin, link=link, limits=limits)


def parse(data: dict[str, Any], src: str = "<memory>", digest: str = "") -> Model:
    """Validate a decoded TOML document into a ``Model``."""
    _keys(src, "", data, ("name", "gravity", "quadrotor", "arm", "actuators"))
    check_name(ModelFileError, src, "name", data["name"], MODEL_NAME)
    quad, arm, act = data["quadrotor"], data["arm"], data["actuators"]
    _keys(src, "quadrotor", quad, ("mass", "inertia"))
    _keys(src, "arm", arm, ("mount", "length", "end_effector", "joints"))
    _keys(src, "actuators", act, _ACTUATOR_KEYS)
    joints = arm["joints"]
    if isinstance(joints, list) and len(joints) > MAX_JOINTS:
        _fail(src, "arm.joints", f"{len(joints)} joints", f"1 to {MAX_JOINTS} joints are allowed")
    parsed, names = V.named_tables(
        ModelFileError, src, "arm.joints", joints, lambda s, p, t: _joint(s, p, t, p.endswith("[0]")), "joint"
    )
    if not any(j.link is not None for j in parsed):
        _fail(src, "arm.joints", names, "at least one joint must carry a link ([arm.joints.link])")
    if parsed[-1].link is None:
        # A joint with nothing massive beyond it has no inertia: M would be singular.
        _fail(src, f"arm.joints[{len(parsed) - 1}]", names[-1], "the last joint must carry a link (else M is singular)")
    mount = _position(src, "arm.mount", arm["mount"])
    parsed = (dataclasses.replace(parsed[0], origin=mount), *parsed[1:])
    return Model(
        name=data["name"],
        gravity=_physical(src, "gravity", data["gravity"], zero_ok=True),
        mass=_physical(src, "quadrotor.mass", quad["mass"]),
        inertia=_inertia(src, "quadrotor.inertia", quad["inertia"]),
        mount=mount,
        length=_physical(src, "arm.length", arm["length"]),
        end_effector=_position(src, "arm.end_effector", arm["end_effector"]),
        joints=parsed,
        actuators=check_actuators(src, "actuators", {k: act[k] for k in _ACTUATOR_KEYS}),
        source=src,
        digest=digest,
    )


def check_actuators(src: str, path: str, values: Actuators | Mapping[str, object]) -> Actuators:
    """The [actuators] limits (a table or an Actuators record): each positive, within the
    physical range."""
    if isinstance(values, Actuators):
        values = dataclasses.asdict(values)
    return Actuators(**{k: _physical(src, f"{path}.{k}", values[k]) for k in _ACTUATOR_KEYS})


def check_model(model: Model) -> Model:
    """A Model built in memory (dataclasses.replace of a loaded one) checked by the file's
    rules: its parameters (with_parameters), its actuator limits and its joints' limits."""
    if not isinstance(model, Model):
        raise ModelFileError(f"model = {V.show(model)}: must be a formats.model_file.Model")
    with_parameters(model, model.parameters)
    check_actuators(model.source, "actuators", model.actuators)
    for i, j in enumerate(model.joints):
        if j.limits is not None:
            check_joint_limits(model.source, f"arm.joints[{i}].limits", j.limits)
    return model


def check_chain(model: Model, geometry: Mapping[str, Any], error_cls: V.ErrorClass, field: str, hint: str) -> None:
    """The one check that a model given for its parameters (simulate's params=, the CLI's
    --params, load_model(params=FILE)) describes the chain the generated code was derived
    for: the same geometry in units of l, joint axes and links (within 1e-12).  The first
    difference is one error_cls line naming it."""
    have = model.geometry
    for key, want in geometry.items():
        got: Any = have.get(key)  # None (no such key) is a difference too
        try:
            ok = np.shape(got) == np.shape(want) and np.allclose(
                np.asarray(got, float), np.asarray(want, float), rtol=0, atol=1e-12
            )
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise error_cls(
                f"{field} = {model.source!r}: arm {key} (in units of l) = {V.show(got)}: "
                f"the generated code was derived for {V.show(want)}; {hint}"
            )


def with_parameters(model: Model, params: Mapping[str, float] | Iterable[float]) -> Model:
    """The model with its symbolic parameters replaced (a param_names mapping, possibly
    partial, or a full vector) and validated by the file's rules.  The geometry
    (mount, origins, coms, end_effector) scales with l, as in the derivation, where
    it is expressed in units of l."""
    src = f"{model.source} (parameter override)"
    names = model.param_names
    if isinstance(params, Mapping):
        for k in params:
            if k not in names:
                _fail(src, f"params[{k!r}]", params[k], f"unknown parameter (allowed: {', '.join(names)})")
        values = model.parameters | dict(params)
    else:
        seq = list(params)
        if len(seq) != len(names):
            _fail(src, "params", seq, f"must have {len(names)} entries ({', '.join(names)})")
        values = dict(zip(names, seq))
    # g = 0 is allowed: zero-gravity runs test momentum conservation.
    v = {
        k: (
            _physical(src, f"params[{k!r}]", x, zero_ok=k == "g")
            if k[0] == "m" or k in ("l", "g")
            else _coordinate(src, f"params[{k!r}]", x)
        )
        for k, x in values.items()
    }

    def tensor(k: int) -> Matrix3:
        xx, yy, zz, xy, xz, yz = (v[f"I{k}{key}"] for key in INERTIA_KEYS)
        return _inertia(src, f"params[I{k}xx..I{k}yz]", [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    scale = v["l"] / model.length

    def scaled(vec: Vec3) -> Vec3:
        return cast(Vec3, tuple(float(x * scale) for x in vec))

    joints, k = [], 0
    for j in model.joints:
        link = None
        if j.link is not None:
            k += 1
            link = Link(mass=v[f"m{k}"], inertia=tensor(k), com=scaled(j.link.com))
        joints.append(dataclasses.replace(j, origin=scaled(j.origin), link=link))
    return dataclasses.replace(
        model,
        gravity=v["g"],
        mass=v["m0"],
        inertia=tensor(0),
        mount=scaled(model.mount),
        length=v["l"],
        end_effector=scaled(model.end_effector),
        joints=tuple(joints),
        source=src,
        digest="",
    )


def load(path: str | Path | None = None) -> Model:
    """Read and validate a model file (default: ``models/paper.toml``)."""
    path = Path(path) if path is not None else DEFAULT_MODEL
    raw, data = V.load_toml(ModelFileError, path, "model file")
    return parse(data, src=str(path), digest=hashlib.sha256(raw).hexdigest())
