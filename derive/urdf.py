"""URDF -> model file: ``qrm derive from-urdf ROBOT.urdf --end-effector LINK[:x,y,z] --out MODEL.toml``.

This module reads a URDF with yourdfpy (no scene graph, no meshes) into the
kinematic tree of derive/conversion/, which does the rest (composition with a
vehicle, locking, snapping, the conversion and the model file; its docstring).
What is URDF-specific:

* ``continuous`` is a revolute joint without position limits (its ``<limit>``
  ``lower``/``upper`` are ignored, as the URDF specification says); ``<limit>``'s
  ``effort`` and ``velocity`` are kept.
* a ``<mimic>`` tag is read as (joint, multiplier, offset) (defaults 1, 0);
* a joint without ``<axis>`` turns about x (the URDF default);
* a document that the XML parser had to repair is an error, not a guess.

Errors are ``UrdfError`` (a ``ValueError``), one line naming the file and the element.
Dependency: yourdfpy (imported lazily, only here).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from .conversion.tree import Inertial, Limits, Tree, TreeJoint, UrdfError, sha256_of

__all__ = ["UrdfError", "read", "urdf_to_model_toml", "main"]


# --- reading ------------------------------------------------------------------------


def _load(path: Path, src: str):
    try:
        import yourdfpy
    except ImportError as e:  # pragma: no cover - environment problem
        raise UrdfError(f"{src}: the URDF reader yourdfpy is not installed ({e})") from None
    if not path.is_file():
        raise UrdfError(f"{src}: no such file")
    # yourdfpy logs a malformed XML document and then parses it in lxml's "recover"
    # mode; a document it had to repair is an error here, not a guess.
    logger = logging.getLogger("yourdfpy.urdf")
    errors: list[str] = []

    class _Capture(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.ERROR:
                errors.append(" ".join(record.getMessage().split()))

    handler, propagate = _Capture(), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        urdf = yourdfpy.URDF.load(
            str(path),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as e:  # yourdfpy raises whatever lxml or its parser raise
        msg = " ".join(str(e).split()) or type(e).__name__
        raise UrdfError(f"{src}: not a readable URDF ({type(e).__name__}: {msg})") from None
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    if errors:
        raise UrdfError(f"{src}: not a well-formed URDF ({errors[0]})")
    return urdf


def _tf(origin) -> np.ndarray:
    return np.eye(4) if origin is None else np.asarray(origin, dtype=float)


def _limits(j) -> Limits | None:
    lim = j.limit
    if lim is None:
        return None

    def val(x):
        return None if x is None else float(x)

    lower, upper = (None, None) if j.type == "continuous" else (val(lim.lower), val(lim.upper))
    if lower is not None and upper is not None and lower == upper == 0 and j.type == "revolute":
        lower = upper = None  # URDF's defaults (0, 0): no range was given
    return Limits(
        lower=lower,
        upper=upper,
        effort=val(lim.effort) if lim.effort else None,
        velocity=val(lim.velocity) if lim.velocity else None,
    )


def read(urdf_path) -> Tree:
    """A URDF file as a kinematic tree (derive/conversion/tree.py)."""
    path = Path(urdf_path)
    src = str(urdf_path)
    robot = _load(path, src).robot
    links = {}
    for link in robot.links:
        if link.name in links:
            raise UrdfError(f"{src}: link '{link.name}': defined twice")
        inertial = link.inertial
        if inertial is not None:
            if inertial.mass is None or inertial.inertia is None:
                missing = "<mass>" if inertial.mass is None else "<inertia>"
                raise UrdfError(f"{src}: link '{link.name}' <inertial>: no {missing}")
            inertial = Inertial(
                mass=float(inertial.mass),
                origin=_tf(inertial.origin),
                inertia=np.asarray(inertial.inertia, dtype=float),
            )
        links[link.name] = inertial
    joints = []
    for j in robot.joints:
        mimic = None
        if j.mimic is not None:
            mimic = (
                j.mimic.joint,
                1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier),
                0.0 if j.mimic.offset is None else float(j.mimic.offset),
            )
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=float)
        if j.type in ("revolute", "continuous", "prismatic"):
            na = float(np.linalg.norm(axis))
            if not math.isfinite(na) or na == 0:
                raise UrdfError(
                    f"{src}: joint '{j.name}' <axis xyz='{' '.join(map(repr, axis.tolist()))}'>: must be nonzero"
                )
        joints.append(
            TreeJoint(
                name=j.name,
                type=j.type,
                parent=j.parent,
                child=j.child,
                origin=_tf(j.origin),
                axis=axis,
                limits=_limits(j),
                mimic=mimic,
            )
        )
    return Tree(
        name=robot.name or path.stem,
        links=links,
        joints=tuple(joints),
        src=src,
        source=path.name,
        sha256=sha256_of(path),
    )


def urdf_to_model_toml(urdf_path, end_effector_link: str, name: str | None = None, actuators=None, **options) -> str:
    """The model-file text of a URDF (``actuators``: a TOML file whose [actuators]
    table to copy, e.g. another model file; default models/paper.toml's placeholders;
    ``options``: the other fields of conversion.command.ConversionOptions)."""
    from .conversion.command import ConversionOptions, model_text

    return model_text(read(urdf_path), end_effector_link, ConversionOptions(name=name, actuators=actuators, **options))[
        0
    ]


def main(urdf, end_effector, out, **options) -> int:
    """``qrm derive from-urdf``: convert and write ``out`` atomically."""
    from .conversion.command import ConversionOptions
    from .conversion.command import main as convert_main

    return convert_main(read, urdf, end_effector, out, ConversionOptions(**options))
