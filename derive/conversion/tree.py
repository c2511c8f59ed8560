"""The kinematic tree every robot-description reader produces (package docstring), its
structure check, its one error type and the 4x4 poses its joints and inertials carry."""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REVOLUTE = ("revolute", "continuous")
MOVABLE = ("revolute", "continuous", "prismatic")
KNOWN_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


class UrdfError(ValueError):
    """A robot description cannot be converted; one line naming the element (a
    ``ValueError``; its name is historical: MJCF's errors are UrdfErrors too)."""


def printable(s: object) -> str:
    """A name from a description, safe in a TOML comment or an error line: printable ASCII only."""
    return re.sub(r"[^\x20-\x7e]", "?", str(s))


@dataclass(frozen=True)
class Inertial:
    mass: float
    origin: np.ndarray  # 4x4: the CoM frame in the link frame
    inertia: np.ndarray  # 3x3 about the CoM, CoM-frame axes


@dataclass(frozen=True)
class Limits:
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class TreeJoint:
    name: str
    type: str  # one of KNOWN_TYPES
    parent: str
    child: str
    origin: np.ndarray  # 4x4: the joint (= child link) frame at zero, in the parent link frame
    axis: np.ndarray  # in the joint frame (unnormalised as read)
    limits: Limits | None = None
    mimic: tuple | None = None  # (joint, multiplier, offset)
    note: str = ""  # what a transform did to it (locked, snapped), for the model file


@dataclass(frozen=True)
class Tree:
    name: str  # the robot's name as read (sanitised when it becomes a model name)
    links: dict  # link name -> Inertial | None, in file order
    joints: tuple  # TreeJoint, in file order
    src: str  # what errors name (the file path)
    source: str  # the file name, for the model file's provenance line
    sha256: str
    notes: tuple = ()  # whole-tree notes (composition), for the model file
    command: tuple = field(default=(), compare=False)  # extra command-line words, for provenance

    def joint(self, name: str) -> TreeJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise UrdfError(f"{self.src}: joint '{name}': no such joint (joints: {', '.join(self.joint_names)})")

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_tree(tree: Tree) -> dict:
    """The tree's structure checked once for every reader: names unique, parents and
    children known, one root, no cycle, types known.  Returns {child link: joint}."""
    src, links = tree.src, tree.links
    parent_of, seen = {}, set()
    for j in tree.joints:
        if j.name in seen:
            raise UrdfError(f"{src}: joint '{j.name}': defined twice")
        seen.add(j.name)
        if j.type not in KNOWN_TYPES:
            raise UrdfError(f"{src}: joint '{j.name}' type '{j.type}': unknown (known: {', '.join(KNOWN_TYPES)})")
        for role, ln in (("parent", j.parent), ("child", j.child)):
            if ln not in links:
                raise UrdfError(f"{src}: joint '{j.name}' {role} link '{ln}': no such link")
        if j.child in parent_of:
            raise UrdfError(f"{src}: link '{j.child}': child of two joints ('{parent_of[j.child].name}', '{j.name}')")
        parent_of[j.child] = j
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        raise UrdfError(
            f"{src}: {len(roots)} root links ({', '.join(roots) or 'a cycle'}): the description must be one tree"
        )
    reached, stack = {roots[0]}, [roots[0]]
    kids = {}
    for j in tree.joints:
        kids.setdefault(j.parent, []).append(j.child)
    while stack:
        for c in kids.get(stack.pop(), []):
            reached.add(c)
            stack.append(c)
    if len(reached) != len(links):
        raise UrdfError(
            f"{src}: links {', '.join(sorted(set(links) - reached))}: not connected to the "
            f"root link '{roots[0]}' (a cycle)"
        )
    return parent_of


def root_of(tree: Tree) -> str:
    parent_of = check_tree(tree)
    return next(n for n in tree.links if n not in parent_of)


def rot(axis: Sequence[float] | np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation by angle about a (normalised here) axis, as a 4x4."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)
    return T


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF's rpy: R = Rz(y) Ry(p) Rx(r)."""
    return (rot((0, 0, 1), y) @ rot((0, 1, 0), p) @ rot((1, 0, 0), r))[:3, :3]


def pose(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T
