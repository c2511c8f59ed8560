"""The model description: a TOML file, validated into an immutable record.

Format: docs/model-file.md.  Every error is one line naming the file, the
field, the offending value and what is allowed (``ModelFileError``).
This module must stay free of sympy: runtime/ reads model files too.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from . import validation as V
from .validation import MISSING  # noqa: F401  (public name, kept)

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "paper.toml"

# The run-time parameter vector (same order as derive.algebra.PARAMS, which
# tests/test_model_file.py checks; duplicated so that this module needs no sympy).
INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")
PARAM_NAMES = ("m0", "m1", *(f"I0{k}" for k in INERTIA_KEYS),
               *(f"I1{k}" for k in INERTIA_KEYS), "l", "g")


class ModelFileError(ValueError):
    """A model file is malformed; the message names field, value and rule."""


@dataclass(frozen=True)
class Link:
    mass: float
    inertia: tuple[tuple[float, ...], ...]   # 3x3, about the CoM, link frame
    com: tuple[float, float, float]


@dataclass(frozen=True)
class Joint:
    name: str
    axis: tuple[float, float, float]
    link: Link | None                         # None: a massless intermediate frame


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
    mass: float                               # quadrotor m0
    inertia: tuple[tuple[float, ...], ...]
    mount: tuple[float, float, float]
    length: float
    end_effector: tuple[float, float, float]
    joints: tuple[Joint, ...]
    actuators: Actuators
    source: str = field(default="<memory>", compare=False)
    digest: str = field(default="", compare=False)   # sha256 of the file bytes

    @property
    def links(self) -> tuple[Link, ...]:
        return tuple(j.link for j in self.joints if j.link is not None)

    @property
    def parameters(self) -> dict[str, float]:
        """The symbolic parameters' values, PARAM_NAMES order (the derivation's p)."""
        link = self.links[0]
        return dict(zip(PARAM_NAMES, (self.mass, link.mass, *_six(self.inertia),
                                      *_six(link.inertia), self.length, self.gravity)))

    @property
    def parameter_vector(self) -> tuple[float, ...]:
        return tuple(self.parameters.values())


def _six(J):
    """[xx, yy, zz, xy, xz, yz] of a symmetric 3x3 (INERTIA_KEYS order)."""
    return (J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2])


_ACTUATOR_KEYS = ("thrust_coefficient", "drag_coefficient", "rotor_arm",
                  "max_rotor_speed", "max_joint_torque")


# The one definition of the checks (derive/validation.py), raising ModelFileError.
_fail = partial(V.fail, ModelFileError)
_keys = partial(V.check_keys, ModelFileError)
_number = partial(V.number, ModelFileError)
_vec3 = partial(V.vector, ModelFileError, n=3)


def _inertia(src, path, v):
    """A physical inertia tensor: symmetric, positive-definite, triangle inequality."""
    if not isinstance(v, list) or len(v) != 3 or any(not isinstance(r, list) or len(r) != 3 for r in v):
        _fail(src, path, v, "must be a 3x3 list of lists")
    J = np.array([[_number(src, f"{path}[{i}][{j}]", x) for j, x in enumerate(r)]
                  for i, r in enumerate(v)])
    scale = max(np.abs(J).max(), 1e-300)
    if np.abs(J - J.T).max() > 1e-12 * scale:
        _fail(src, path, v, "must be symmetric (I[i][j] == I[j][i])")
    ev = np.linalg.eigvalsh(J)
    if ev.min() <= 0:
        _fail(src, path, v, f"must be positive-definite (eigenvalues {ev.tolist()})")
    a, b, c = ev
    if a + b < c * (1 - 1e-12):
        _fail(src, path, v, f"principal moments {ev.tolist()} violate the triangle inequality (each must be <= the sum of the other two)")
    return tuple(tuple(float(x) for x in r) for r in J)


def _link(src, path, t):
    _keys(src, path, t, ("mass", "inertia", "com"))
    return Link(mass=_number(src, f"{path}.mass", t["mass"], positive=True),
                inertia=_inertia(src, f"{path}.inertia", t["inertia"]),
                com=_vec3(src, f"{path}.com", t["com"]))


def _joint(src, path, t):
    _keys(src, path, t, ("name", "axis"), ("link",))
    name = t["name"]
    if not isinstance(name, str) or not name.isidentifier():
        _fail(src, f"{path}.name", name, "must be an identifier string")
    axis = _vec3(src, f"{path}.axis", t["axis"])
    norm = math.sqrt(sum(a * a for a in axis))
    if abs(norm - 1.0) > 1e-12:
        _fail(src, f"{path}.axis", list(axis), f"must be a unit vector (norm is {norm!r}, allowed 1 +- 1e-12)")
    link = _link(src, f"{path}.link", t["link"]) if "link" in t else None
    return Joint(name=name, axis=axis, link=link)


def parse(data: dict, src: str = "<memory>", digest: str = "") -> Model:
    """Validate a decoded TOML document into a ``Model``."""
    _keys(src, "", data, ("name", "gravity", "quadrotor", "arm", "actuators"))
    if not isinstance(data["name"], str) or not data["name"]:
        _fail(src, "name", data["name"], "must be a non-empty string")
    quad, arm, act = data["quadrotor"], data["arm"], data["actuators"]
    _keys(src, "quadrotor", quad, ("mass", "inertia"))
    _keys(src, "arm", arm, ("mount", "length", "end_effector", "joints"))
    _keys(src, "actuators", act, _ACTUATOR_KEYS)
    parsed, names = V.named_tables(ModelFileError, src, "arm.joints", arm["joints"], _joint, "joint")
    if not any(j.link is not None for j in parsed):
        _fail(src, "arm.joints", names, "at least one joint must carry a link")
    # Only the paper's chain is generated today (docs/model-file.md).
    if len(parsed) != 2 or parsed[-1].link is None or parsed[0].link is not None:
        _fail(src, "arm.joints", names,
              "this version derives a chain of exactly 2 joints with one link on the last")
    return Model(
        name=data["name"],
        gravity=_number(src, "gravity", data["gravity"], nonneg=True),
        mass=_number(src, "quadrotor.mass", quad["mass"], positive=True),
        inertia=_inertia(src, "quadrotor.inertia", quad["inertia"]),
        mount=_vec3(src, "arm.mount", arm["mount"]),
        length=_number(src, "arm.length", arm["length"], positive=True),
        end_effector=_vec3(src, "arm.end_effector", arm["end_effector"]),
        joints=parsed,
        actuators=Actuators(**{k: _number(src, f"actuators.{k}", act[k], positive=True)
                               for k in _ACTUATOR_KEYS}),
        source=src, digest=digest)


def with_parameters(model: Model, params) -> Model:
    """The model with its symbolic parameters replaced (a PARAM_NAMES mapping, possibly
    partial, or a full vector) and validated by the file's rules.  The geometry
    (mount, com, end_effector) scales with l, as in the derivation, where it is
    expressed in units of l."""
    src = f"{model.source} (parameter override)"
    if isinstance(params, Mapping):
        for k in params:
            if k not in PARAM_NAMES:
                _fail(src, f"params[{k!r}]", params[k], f"unknown parameter (allowed: {', '.join(PARAM_NAMES)})")
        values = model.parameters | dict(params)
    else:
        seq = list(params)
        if len(seq) != len(PARAM_NAMES):
            _fail(src, "params", seq, f"must have {len(PARAM_NAMES)} entries ({', '.join(PARAM_NAMES)})")
        values = dict(zip(PARAM_NAMES, seq))
    # g = 0 is allowed: zero-gravity runs test momentum conservation.
    v = {k: _number(src, f"params[{k!r}]", x, positive=k in ("m0", "m1", "l"), nonneg=k == "g")
         for k, x in values.items()}
    def tensor(prefix):
        xx, yy, zz, xy, xz, yz = (v[f"{prefix}{k}"] for k in INERTIA_KEYS)
        return _inertia(src, f"params[{prefix}xx..{prefix}yz]", [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    scale = v["l"] / model.length
    def scaled(vec):
        return tuple(float(x * scale) for x in vec)
    joints = tuple(j if j.link is None else dataclasses.replace(
        j, link=Link(mass=v["m1"], inertia=tensor("I1"), com=scaled(j.link.com)))
        for j in model.joints)
    return dataclasses.replace(model, gravity=v["g"], mass=v["m0"], inertia=tensor("I0"),
                               mount=scaled(model.mount), length=v["l"],
                               end_effector=scaled(model.end_effector), joints=joints,
                               source=src, digest="")


def load(path: str | Path | None = None) -> Model:
    """Read and validate a model file (default: ``models/paper.toml``)."""
    path = Path(path) if path is not None else DEFAULT_MODEL
    raw, data = V.load_toml(ModelFileError, path, "model file")
    return parse(data, src=str(path), digest=hashlib.sha256(raw).hexdigest())
