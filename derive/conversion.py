"""A robot description (URDF or MJCF) -> model file, through one kinematic tree.

The readers (derive/urdf.py, derive/mjcf.py) turn a file into a ``Tree`` of links
(each with its inertial) and joints (type, parent, child, the child frame's pose at
zero, axis, limits, mimic).  Everything else is written once, here, on the tree:

* ``compose``: a vehicle and an arm from two descriptions (``--base``/``--base-mass``,
  ``--mount``): the arm's root hangs from the vehicle's root by a fixed joint.
* ``snap_rotations``: a fixed rotation within ``tol`` rad of one of the 24 rotations
  that permute the axes (a multiple of pi/2 about each axis) becomes that rotation
  exactly.  At the default tolerance (SNAP_NOISE) only what the doubles of exact
  multiples of pi/2 leave (cos(pi/2) = 6e-17) is cleaned; an author's rounding
  (1.5708, 1.570796325) is snapped only when asked (``--snap-angles TOL``), and every
  snap is reported.
* ``lock``: a movable joint becomes a fixed joint at a value (``--lock JOINT=VALUE``);
  by default every movable joint off the path from the root to the end effector
  (gripper fingers, a mimic joint, a second arm) is locked at 0 (clipped into its
  limits; a mimic joint at its relation), and reported.
* ``convert``: the tree as the model file's tables (derive/urdf.py's former body):
  the root link and every link fixed to it are the quadrotor (its frame: the root
  link frame moved to their CoM); the revolute joints on the path to the end
  effector are the arm; fixed rotations are pushed down the chain with
  Rot(S) Rot(a, t) = Rot(S a, t) Rot(S), because the format has no fixed rotations.

Errors are ``UrdfError`` (the module's one error type, a ``ValueError``; its name is
historical): one line naming the file and the element.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qrm_toolchain.formats.model_file import MAX_JOINTS

MODEL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
RESERVED = ("x", "y", "z", "phi_r", "phi_p", "phi_y", "roll", "pitch", "yaw")
REVOLUTE = ("revolute", "continuous")
MOVABLE = ("revolute", "continuous", "prismatic")
KNOWN_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
# The doubles of exact multiples of pi/2, composed over a few frames, leave rotations
# this close to an axis permutation (cos(pi/2) = 6.1e-17): always cleaned.
SNAP_NOISE = 1e-14
# Fixed rotations this close to an axis permutation, but farther than SNAP_NOISE, are
# named in a hint (an author's rounded pi/2): --snap-angles makes them exact.
SNAP_HINT = 1e-5


class UrdfError(ValueError):
    """A robot description cannot be converted; one line naming the element."""


DescriptionError = UrdfError


# --- the tree ---------------------------------------------------------------------

@dataclass(frozen=True)
class Inertial:
    mass: float
    origin: np.ndarray          # 4x4: the CoM frame in the link frame
    inertia: np.ndarray         # 3x3 about the CoM, CoM-frame axes


@dataclass(frozen=True)
class Limits:
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class TreeJoint:
    name: str
    type: str                   # one of KNOWN_TYPES
    parent: str
    child: str
    origin: np.ndarray          # 4x4: the joint (= child link) frame at zero, in the parent link frame
    axis: np.ndarray            # in the joint frame (unnormalised as read)
    limits: Limits | None = None
    mimic: tuple | None = None  # (joint, multiplier, offset)
    note: str = ""              # what a transform did to it (locked, snapped), for the model file


@dataclass(frozen=True)
class Tree:
    name: str                   # the robot's name as read (sanitised when it becomes a model name)
    links: dict                 # link name -> Inertial | None, in file order
    joints: tuple               # TreeJoint, in file order
    src: str                    # what errors name (the file path)
    source: str                 # the file name, for the model file's provenance line
    sha256: str
    notes: tuple = ()           # whole-tree notes (composition), for the model file
    command: tuple = field(default=(), compare=False)   # extra command-line words, for provenance

    def joint(self, name):
        for j in self.joints:
            if j.name == name:
                return j
        raise UrdfError(f"{self.src}: joint '{name}': no such joint (joints: {', '.join(self.joint_names)})")

    @property
    def joint_names(self):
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
            raise UrdfError(f"{src}: link '{j.child}': child of two joints "
                            f"('{parent_of[j.child].name}', '{j.name}')")
        parent_of[j.child] = j
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        raise UrdfError(f"{src}: {len(roots)} root links ({', '.join(roots) or 'a cycle'}): "
                        "the description must be one tree")
    reached, stack = {roots[0]}, [roots[0]]
    kids = {}
    for j in tree.joints:
        kids.setdefault(j.parent, []).append(j.child)
    while stack:
        for c in kids.get(stack.pop(), []):
            reached.add(c)
            stack.append(c)
    if len(reached) != len(links):
        raise UrdfError(f"{src}: links {', '.join(sorted(set(links) - reached))}: not connected to the "
                        f"root link '{roots[0]}' (a cycle)")
    return parent_of


def root_of(tree: Tree) -> str:
    parent_of = check_tree(tree)
    return next(n for n in tree.links if n not in parent_of)


# --- small geometry ---------------------------------------------------------------

def rot(axis, angle) -> np.ndarray:
    """Rodrigues' rotation by angle about a (normalised here) axis, as a 4x4."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)
    return T


def rpy_matrix(r, p, y) -> np.ndarray:
    """URDF's rpy: R = Rz(y) Ry(p) Rx(r)."""
    return (rot((0, 0, 1), y) @ rot((0, 1, 0), p) @ rot((1, 0, 0), r))[:3, :3]


def pose(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def _cube_rotations():
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            P = np.zeros((3, 3))
            for i, (j, s) in enumerate(zip(perm, signs)):
                P[i, j] = s
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


CUBE = _cube_rotations()


def nearest_cube(R) -> tuple[np.ndarray, float]:
    """The axis-permutation rotation nearest R and the angle between them (rad)."""
    best, angle = None, math.inf
    for P in CUBE:
        a = _angle_between(R, P)    # atan2 of the skew and symmetric parts: accurate near 0
        if a < angle:
            best, angle = P, a
    return best, angle


# --- transforms on the tree --------------------------------------------------------

def _angle_between(R, P) -> float:
    w = P.T @ R
    s = 0.5 * math.sqrt((w[2, 1] - w[1, 2]) ** 2 + (w[0, 2] - w[2, 0]) ** 2 + (w[1, 0] - w[0, 1]) ** 2)
    return math.atan2(s, (np.trace(w) - 1) / 2)


def _exact_quarter(a, tol):
    """a snapped to the nearest multiple of pi/2 if within tol: (its exact cos, sin,
    distance), else (cos a, sin a, 0)."""
    k = round(a / (math.pi / 2))
    d = abs(a - k * math.pi / 2)
    if d <= tol:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[k % 4] + (d,)
    return math.cos(a), math.sin(a), 0.0


def snap_rpy(R, tol) -> tuple[np.ndarray, float]:
    """R = Rz(y) Ry(p) Rx(r) with each of r, p, y within tol of a multiple of pi/2 made
    exactly that multiple (a rotation with one real tilt, the others rounded quarter
    turns); (R, 0) when there is nothing to snap or R is near gimbal lock."""
    if math.hypot(R[0, 0], R[1, 0]) < 1e-3:
        return R, 0.0
    r, p, y = math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0]))), math.atan2(R[1, 0], R[0, 0])
    (cr, sr, dr), (cp, sp_, dp), (cy, sy, dy) = (_exact_quarter(a, tol) for a in (r, p, y))
    if max(dr, dp, dy) == 0:
        return R, 0.0
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp_], [0.0, 1.0, 0.0], [-sp_, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    out = Rz @ Ry @ Rx
    return out, _angle_between(R, out)


def snap_rotations(tree: Tree, tol: float) -> tuple[Tree, list[str], float]:
    """Every fixed rotation (joint origins, inertial frames) within tol rad of an axis
    permutation made exactly that permutation; else each of its URDF rpy angles within
    tol of a multiple of pi/2 made exactly that multiple.  Returns (tree, what was
    snapped beyond SNAP_NOISE, the largest angle not snapped that is below SNAP_HINT)."""
    snapped, unsnapped = [], 0.0

    def snap(T, what):
        nonlocal unsnapped
        R = T[:3, :3]
        P, angle = nearest_cube(R)
        if angle > tol:
            P, angle = snap_rpy(R, tol)
            what += " (its rpy angles)"
            if angle > 3 * tol:
                P, angle = R, 0.0
        if angle > SNAP_NOISE:
            snapped.append(f"{what} ({angle:.2g} rad)")
        # What a wider tolerance would still snap: the hint's number.
        rest = min(nearest_cube(P)[1], snap_rpy(P, SNAP_HINT)[1] or math.inf)
        if 0 < rest < SNAP_HINT:
            unsnapped = max(unsnapped, rest)
        if angle == 0:
            return T
        T = T.copy()
        T[:3, :3] = P
        return T
    joints = tuple(dataclasses.replace(j, origin=snap(j.origin, f"joint '{j.name}' <origin>"))
                   for j in tree.joints)
    links = {n: (None if i is None else dataclasses.replace(i, origin=snap(i.origin, f"link '{n}' <inertial>")))
             for n, i in tree.links.items()}
    return dataclasses.replace(tree, joints=joints, links=links), snapped, unsnapped


def _check_value(tree, j, value, how):
    if not math.isfinite(value):
        raise UrdfError(f"{tree.src}: {how} {j.name}={value!r}: must be a finite number")
    lim = j.limits
    if lim is not None and lim.lower is not None and lim.upper is not None and j.type != "continuous":
        if not lim.lower <= value <= lim.upper:
            raise UrdfError(f"{tree.src}: {how} {j.name}={value!r}: outside the joint's limits "
                            f"[{lim.lower!r}, {lim.upper!r}]")


def _fixed_at(j: TreeJoint, value: float, note: str) -> TreeJoint:
    if j.type == "prismatic":
        a = np.asarray(j.axis, float) / np.linalg.norm(j.axis)
        T = np.eye(4)
        T[:3, 3] = a * value
    else:
        T = rot(j.axis, value) if value != 0 else np.eye(4)
    return dataclasses.replace(j, type="fixed", origin=j.origin @ T, mimic=None, note=note)


def lock(tree: Tree, values: dict, keep: set) -> tuple[Tree, list[str]]:
    """Movable joints made fixed: those named in values at their value, and every other
    movable joint not in keep (the path to the end effector) at 0 clipped into its
    limits, a mimic joint at multiplier * (its joint's value) + offset.  Returns the tree
    and one line per locked joint (the model file's comments, the command's notes)."""
    src = tree.src
    by_name = {j.name: j for j in tree.joints}
    for name, v in values.items():
        if name not in by_name:
            raise UrdfError(f"{src}: --lock {name}={v!r}: no such joint (joints: {', '.join(by_name)})")
        j = by_name[name]
        if j.type not in MOVABLE:
            raise UrdfError(f"{src}: --lock {name}={v!r}: joint '{name}' is {j.type}; only revolute, "
                            "continuous and prismatic joints can be locked")
        _check_value(tree, j, v, "--lock")
    chosen, locked = dict(values), []

    def value_of(j, depth=0):
        if j.name in chosen:
            return chosen[j.name]
        if j.mimic is not None and depth < len(by_name):
            other, mult, off = j.mimic
            if other not in by_name or by_name[other].type not in MOVABLE:
                raise UrdfError(f"{src}: joint '{j.name}' <mimic joint='{other}'>: no such movable joint")
            if other in keep:
                raise UrdfError(f"{src}: joint '{j.name}' <mimic joint='{other}'>: it follows a joint of the "
                                "arm (not an independent coordinate); lock it with --lock or choose "
                                "another end effector")
            v = mult * value_of(by_name[other], depth + 1) + off
        else:
            lim = j.limits
            v = 0.0
            if lim is not None and j.type != "continuous":
                v = min(max(v, lim.lower if lim.lower is not None else v), lim.upper if lim.upper is not None else v)
        chosen[j.name] = v
        return v
    out = []
    for j in tree.joints:
        if j.type in ("floating", "planar") and j.name not in keep:
            raise UrdfError(f"{src}: joint '{j.name}' type '{j.type}': unsupported (allowed: revolute, "
                            "continuous, fixed; prismatic and mimic joints off the arm are locked)")
        if j.type not in MOVABLE:
            out.append(dataclasses.replace(j, mimic=None) if j.type == "fixed" else j)
            continue
        if j.name in keep and j.name not in values:
            out.append(j)
            continue
        explicit = j.name in values
        v = value_of(j)
        how = "--lock" if explicit else ("its mimic relation" if j.mimic is not None else "default: off the arm")
        note = f"{j.type} joint '{j.name}' locked at {v!r} ({how})"
        locked.append(note)
        out.append(_fixed_at(j, v, note))
    return dataclasses.replace(tree, joints=tuple(out)), locked


def compose(base: Tree, arm: Tree, mount: np.ndarray) -> Tree:
    """The arm hung from the base's root link by a fixed joint at ``mount`` (4x4, the arm
    root link's frame in the base root link's frame).  An arm name that the base already
    uses is prefixed ``arm_`` (reported)."""
    broot, aroot = root_of(base), root_of(arm)
    # Links and joints are separate namespaces (a URDF may name a link like a joint).
    link_names, joint_names = set(base.links), {j.name for j in base.joints}
    link_map, joint_map = {}, {}

    def fresh(n, taken, renamed):
        new, k = n, 1
        while new in taken:
            new, k = (f"arm_{n}" if k == 1 else f"arm{k}_{n}"), k + 1
        if new != n:
            renamed[n] = new
        taken.add(new)
        return new
    links = dict(base.links)
    for n, i in arm.links.items():
        links[fresh(n, link_names, link_map)] = i
    names = [fresh(j.name, joint_names, joint_map) for j in arm.joints]
    joints = list(base.joints)
    for j, name in zip(arm.joints, names):
        mimic = None if j.mimic is None else (joint_map.get(j.mimic[0], j.mimic[0]), *j.mimic[1:])
        joints.append(dataclasses.replace(j, name=name, parent=link_map.get(j.parent, j.parent),
                                          child=link_map.get(j.child, j.child), mimic=mimic))
    rename = link_map | joint_map
    notes = []
    mount_name = fresh("mount", joint_names, {})
    joints.append(TreeJoint(name=mount_name, type="fixed", parent=broot, child=link_map.get(aroot, aroot),
                            origin=np.asarray(mount, float), axis=np.array([0.0, 0.0, 1.0])))
    if rename:
        notes.append("names of the arm that the vehicle uses, prefixed: "
                     + ", ".join(f"'{a}' -> '{b}'" for a, b in rename.items()))
    tree = Tree(name=arm.name, links=links, joints=tuple(joints), src=f"{arm.src} on {base.src}",
                source=f"{arm.source} on {base.source}", sha256=arm.sha256,
                notes=(*base.notes, f"vehicle: {base.source} (sha256 {base.sha256}), arm root link "
                       f"'{aroot}' fixed to its root link '{broot}' by joint '{mount_name}'", *notes))
    check_tree(tree)
    return tree


def point_mass_base(mass: float, inertia, name: str = "quadrotor") -> Tree:
    """A vehicle given as numbers (``--base-mass``, ``--base-inertia``): one link."""
    J = np.asarray(inertia, float)
    return Tree(name=name, links={name: Inertial(mass=float(mass), origin=np.eye(4), inertia=J)},
                joints=(), src="--base-mass", source=f"--base-mass {mass!r}", sha256="-")


# --- the conversion ---------------------------------------------------------------

class _Body:
    """Mass properties accumulated in one body-reference frame U (a link frame)."""

    def __init__(self):
        self.parts = []          # (link name, mass, com in U, inertia about com in U axes)

    def add(self, name, mass, com, inertia):
        self.parts.append((name, mass, com, inertia))

    @property
    def names(self):
        return [p[0] for p in self.parts]

    def total(self):
        """(mass, com, inertia about the com) in U; mass 0 -> (0, None, None)."""
        parts = [p for p in self.parts if p[1] > 0]
        m = sum(p[1] for p in parts)
        if m == 0:
            return 0.0, None, None
        if len(parts) == 1:
            return parts[0][1], parts[0][2], parts[0][3]
        c = sum(p[1] * p[2] for p in parts) / m
        J = np.zeros((3, 3))
        for _, mi, ci, Ji in parts:
            d = ci - c
            J = J + Ji + mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
        return m, c, J


def _check_inertia(src, what, J):
    """The model file's rule: positive-definite, triangle inequality (1e-12 relative)."""
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    if ev.min() <= 0:
        raise UrdfError(f"{src}: {what}: inertia about the CoM is not positive-definite "
                        f"(eigenvalues {ev.tolist()})")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-12):
        raise UrdfError(f"{src}: {what}: principal moments {ev.tolist()} violate the triangle inequality")


def identifier(raw: str, limit: int, reserved=()) -> str:
    """A description's name as a model-file identifier: invalid characters -> '_', a
    leading non-letter prefixed, at most ``limit`` characters, reserved names prefixed."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", raw)
    if not s or not ("A" <= s[0] <= "Z" or "a" <= s[0] <= "z"):
        s = "j_" + s
    s = s[:limit]
    if s in reserved:
        s = ("joint_" + s)[:limit]
    return s


def _path_to(tree: Tree, parent_of: dict, root: str, link: str) -> list:
    """The joints from the root to a link, root first."""
    path, n = [], link
    while n != root:
        j = parent_of[n]
        path.append(j)
        n = j.parent
    return path[::-1]


def convert(tree: Tree, end_effector_link: str, offset=(0.0, 0.0, 0.0), name: str | None = None,
            locks: dict | None = None, snap: float = SNAP_NOISE) -> dict:
    """The model of a tree as plain data (the model file's tables, plus provenance)."""
    src = tree.src
    parent_of = check_tree(tree)
    root = next(n for n in tree.links if n not in parent_of)
    if end_effector_link not in tree.links:
        raise UrdfError(f"{src}: end-effector link '{end_effector_link}': no such link "
                        f"(links: {', '.join(tree.links)})")
    path = _path_to(tree, parent_of, root, end_effector_link)
    keep = {j.name for j in path if j.type in MOVABLE + ("floating", "planar")}
    tree, snapped, unsnapped = snap_rotations(tree, snap)
    tree, locked = lock(tree, dict(locks or {}), keep)
    parent_of = check_tree(tree)
    path = _path_to(tree, parent_of, root, end_effector_link)
    for j in path:
        if j.type not in REVOLUTE + ("fixed",):
            raise UrdfError(f"{src}: joint '{j.name}' type '{j.type}' on the arm: unsupported (allowed: "
                            "revolute, continuous, fixed; --lock it to make it fixed)")
        if j.mimic is not None:
            raise UrdfError(f"{src}: joint '{j.name}' <mimic joint='{j.mimic[0]}'> on the arm: unsupported "
                            "(a mimic joint is not an independent coordinate; --lock it)")
    chain = [j for j in path if j.type in REVOLUTE]
    if not chain:
        raise UrdfError(f"{src}: end-effector link '{end_effector_link}': no revolute joint between the "
                        f"root link '{root}' and it (the arm needs 1 to {MAX_JOINTS})")
    if len(chain) > MAX_JOINTS:
        raise UrdfError(f"{src}: {len(chain)} revolute joints from '{root}' to '{end_effector_link}' "
                        f"({', '.join(j.name for j in chain)}): at most {MAX_JOINTS} are allowed "
                        "(--lock JOINT=VALUE makes one fixed)")
    frames = _frames(tree, root, {j.name: k + 1 for k, j in enumerate(chain)})
    bodies = _bodies(tree, frames, len(chain))
    m0, c0, I0 = bodies[0].total()
    if m0 == 0:
        raise UrdfError(f"{src}: root link '{root}' (the quadrotor body): no mass (its inertial, and "
                        "those of links fixed to it, give the quadrotor's mass)")
    _check_inertia(src, f"quadrotor body (links {', '.join(bodies[0].names)})", I0)
    joints, Q, p = _chain_joints(tree, chain, frames, bodies, c0)
    pose_ee, _, via_ee = frames[end_effector_link]
    ee = Q @ (pose_ee[:3, :3] @ np.asarray(offset, float) + pose_ee[:3, 3]) + p
    reach = sum((jt["origin"] for jt in joints[1:]), np.zeros(3)) + ee
    model_name = _model_name(tree, name)
    return {"name": model_name, "robot": tree.name, "root": root, "quad_links": bodies[0].names,
            "mass": m0, "inertia": I0, "mount": joints[0]["origin"],
            "length": _scale(float(np.linalg.norm(reach))),
            "end_effector": ee, "end_effector_link": end_effector_link, "end_effector_offset": tuple(offset),
            "end_effector_via": via_ee, "joints": joints, "source": tree.source, "sha256": tree.sha256,
            "notes": (*tree.notes, *([f"fixed rotations made exact (--snap-angles {snap!r}): "
                                      + "; ".join(snapped)] if snapped else []), *locked),
            "snap_hint": unsnapped, "command": tree.command}


def _scale(reach: float) -> float:
    """The model's length: mount to end effector at zero angles, to 3 significant digits
    (a scale only; a short decimal keeps the derivation's geometry ratios small rationals:
    formats.exact.ratio); 1.0 for an end effector at the mount."""
    return float(f"{reach:.3g}") if reach > 0 else 1.0


def _model_name(tree, name):
    if name is None:
        return identifier(tree.name or Path(tree.source).stem, 64)
    if not isinstance(name, str) or not MODEL_NAME.fullmatch(name):
        raise UrdfError(f"name = {name!r}: must match {MODEL_NAME.pattern}")
    return name


def _frames(tree, root, index):
    """Breadth-first from the root: link -> (pose in its body's reference frame, body
    index, the fixed joints it hangs from within its body)."""
    frames = {root: (np.eye(4), 0, [])}
    kids = {}
    for j in tree.joints:
        kids.setdefault(j.parent, []).append(j)
    queue = [root]
    while queue:
        parent = queue.pop(0)
        for j in kids.get(parent, []):
            if j.type in REVOLUTE:
                if j.name not in index:   # unreachable after lock(): every joint off the path is fixed
                    raise UrdfError(f"{tree.src}: joint '{j.name}': not on the arm")
                frames[j.child] = (np.eye(4), index[j.name], [])
            else:
                T, b, via = frames[parent]
                frames[j.child] = (T @ j.origin, b, via + [j.name])
            queue.append(j.child)
    return frames


def _bodies(tree, frames, n):
    bodies = [_Body() for _ in range(n + 1)]
    for ln, inertial in tree.links.items():
        if inertial is None:
            continue
        m, J = inertial.mass, np.asarray(inertial.inertia, float)
        if not math.isfinite(m) or m < 0:
            raise UrdfError(f"{tree.src}: link '{ln}' inertial mass {m!r}: must be finite and >= 0")
        if not np.isfinite(J).all() or not np.isfinite(inertial.origin).all():
            what = "inertia" if not np.isfinite(J).all() else "origin"
            bad = J if what == "inertia" else inertial.origin
            raise UrdfError(f"{tree.src}: link '{ln}' inertial {what} {_comment(bad.tolist())}: must be finite")
        if m == 0:
            if np.any(J != 0):
                raise UrdfError(f"{tree.src}: link '{ln}' inertial: mass 0 with a nonzero inertia")
            continue
        T, b, _ = frames[ln]
        T = T @ inertial.origin
        R = T[:3, :3]
        bodies[b].add(ln, float(m), T[:3, 3].copy(), R @ J @ R.T)
    return bodies


def _chain_joints(tree, chain, frames, bodies, c0):
    """Push the fixed rotations down the chain.  Frame of body k-1 = U_{k-1} seen from
    F_{k-1} as (Q, p): a point u in U_{k-1} is at Q u + p in F_{k-1}."""
    Q, p = np.eye(3), -c0
    out, used = [], set()
    for k, j in enumerate(chain, start=1):
        A = frames[j.parent][0] @ j.origin
        S = Q @ A[:3, :3]
        origin = p + Q @ A[:3, 3]
        a = np.asarray(j.axis, dtype=float)
        na = float(np.linalg.norm(a))
        if not math.isfinite(na) or na == 0:
            raise UrdfError(f"{tree.src}: joint '{j.name}' axis {a.tolist()}: must be nonzero and finite")
        axis = S @ (a / na)
        Q, p = S, np.zeros(3)
        mk, ck, Ik = bodies[k].total()
        link = None
        if mk > 0:
            Ik = Q @ Ik @ Q.T
            _check_inertia(tree.src, f"body of joint '{j.name}' (links {', '.join(bodies[k].names)})", Ik)
            link = {"mass": mk, "inertia": Ik, "com": Q @ ck, "links": bodies[k].names}
        jn = identifier(j.name, 32, RESERVED)
        base, i = jn, 2
        while jn in used:
            suffix = f"_{i}"
            jn, i = base[:32 - len(suffix)] + suffix, i + 1
        used.add(jn)
        out.append({"name": jn, "urdf": j.name, "type": j.type, "axis": axis / np.linalg.norm(axis),
                    "origin": origin, "via": frames[j.parent][2], "link": link, "limits": j.limits})
    if all(jt["link"] is None for jt in out):
        raise UrdfError(f"{tree.src}: no link after a revolute joint on the arm has mass: "
                        "the arm needs at least one massive link")
    return out, Q, p


# --- the model file ---------------------------------------------------------------

def _comment(s) -> str:
    """A name from a description, safe in a TOML comment: printable ASCII only."""
    return re.sub(r"[^\x20-\x7e]", "?", str(s))


def _f(x) -> float:
    """A double as the model file holds it (tomlkit writes its repr: it round-trips); -0.0 -> 0.0."""
    return float(x) + 0.0


def _v(v) -> list:
    return [_f(x) for x in v]


def _item(value, comment: str):
    """A TOML value with a comment (printable ASCII only: a name from the description can
    never end the comment and start TOML)."""
    import tomlkit
    it = tomlkit.item(value)
    it.comment(_comment(comment))
    return it


def _matrix(J, comment):
    import tomlkit
    rows = tomlkit.array()
    for r in J:
        rows.append(_v(r))
    rows.multiline(True)
    rows.comment(_comment(comment))
    return rows


def _quote(names):
    return ", ".join(f"'{n}'" for n in names)


def _fixed(names):
    return f" via fixed joint{'s' if len(names) > 1 else ''} {_quote(names)}" if names else ""


def _links(names):
    if len(names) == 1:
        return f"inertial of link '{names[0]}'"
    return f"inertials of links {_quote(names)}, merged (parallel-axis rule)"


LIMIT_UNITS = {"lower": "rad", "upper": "rad", "effort": "N m", "velocity": "rad/s"}


def _limits_table(lim: Limits | None, name: str):
    import tomlkit
    if lim is None or all(v is None for v in dataclasses.astuple(lim)):
        return None
    t = tomlkit.table()
    for k, unit in LIMIT_UNITS.items():
        v = getattr(lim, k)
        if v is not None:
            t.add(k, _item(_f(v), f"{unit}, limit of joint '{name}'"))
    return t


def _link_table(link):
    import tomlkit
    t = tomlkit.table()
    t.add("mass", _item(_f(link["mass"]), f"kg, {_links(link['links'])}"))
    t.add("inertia", _matrix(link["inertia"], "kg m^2, about the link CoM, joint frame"))
    t.add("com", _item(_v(link["com"]), "m, joint frame"))
    return t


def _joint_table(k, j, previous):
    import tomlkit
    t = tomlkit.table()
    t.add("name", _item(j["name"], f"joint '{j['urdf']}' ({j['type']})"))
    t.add("axis", _item(_v(j["axis"]), f"axis of joint '{j['urdf']}'"))
    if k > 0:
        t.add("origin", _item(_v(j["origin"]), f"m, origin of joint '{j['urdf']}'{_fixed(j['via'])}, "
                                               f"in the frame of joint '{previous['urdf']}'"))
    limits = _limits_table(j["limits"], j["urdf"])
    if limits is not None:
        t.add("limits", limits)
    if j["link"] is None:
        t.add(tomlkit.comment("massless: no mass moves with this joint's frame alone"))
    else:
        t.add("link", _link_table(j["link"]))
    return t


def render(d: dict, actuators: dict, actuators_note: str, command: str) -> str:
    """The model file's text (docs/model-file.md), written by a TOML serializer (tomlkit),
    each value naming its source in a comment."""
    import tomlkit
    js = d["joints"]
    off = d["end_effector_offset"]
    ee_what = f"point {_v(off)} of link" if any(off) else "origin of link"
    doc = tomlkit.document()
    for line in (f"{d['name']}: a quadrotor with a {len(js)}-joint arm, GENERATED from {d['source']}",
                 f"(robot '{d['robot']}', sha256 {d['sha256']})", f"by `{command}`.",
                 "Do not edit: change the description and regenerate.  Format: docs/model-file.md.",
                 f"Quadrotor body: root link '{d['root']}' and the links fixed to it; body frame = the",
                 "root link frame moved to their CoM.  Joint frames are parallel to it at zero angles: the",
                 "description's fixed rotations are pushed down the chain into the axes, origins, CoMs and "
                 "inertias.", *d["notes"]):
        doc.add(tomlkit.comment(_comment(line)))
    doc.add(tomlkit.nl())
    doc.add("name", d["name"])
    doc.add("gravity", _item(9.81, "m/s^2 (a robot description has no gravity)"))
    quad = tomlkit.table()
    quad.add("mass", _item(_f(d["mass"]), f"kg, {_links(d['quad_links'])}"))
    quad.add("inertia", _matrix(d["inertia"], "kg m^2, about the quadrotor CoM, body frame"))
    doc.add("quadrotor", quad)
    arm = tomlkit.table()
    arm.add("mount", _item(_v(d["mount"]), f"m, origin of joint '{js[0]['urdf']}'{_fixed(js[0]['via'])}, "
                                           "in the quadrotor body frame"))
    arm.add("length", _item(_f(d["length"]), "m, mount to end effector at zero angles, 3 digits (a scale only)"))
    arm.add("end_effector", _item(_v(d["end_effector"]), f"m, {ee_what} '{d['end_effector_link']}'"
                                                         f"{_fixed(d['end_effector_via'])}, in the frame of "
                                                         f"joint '{js[-1]['urdf']}'"))
    joints = tomlkit.aot()
    for k, j in enumerate(js):
        joints.append(_joint_table(k, j, js[k - 1] if k else None))
    arm.add("joints", joints)
    doc.add("arm", arm)
    act = tomlkit.table()
    act.add(tomlkit.comment(_comment(actuators_note)))
    for k in actuators:
        act.add(k, _f(actuators[k]))
    doc.add("actuators", act)
    return tomlkit.dumps(doc)


# --- the command ------------------------------------------------------------------

ACTUATOR_KEYS = ("thrust_coefficient", "drag_coefficient", "rotor_arm",
                 "max_rotor_speed", "max_joint_torque")
# A description has no rotor data: models/paper.toml's placeholders unless --actuators is given.
DEFAULT_ACTUATORS = {"thrust_coefficient": 1.0e-5, "drag_coefficient": 1.0e-7,
                     "rotor_arm": 0.25, "max_rotor_speed": 2000.0, "max_joint_torque": 10.0}
SNAP_MAX = 0.01     # rad: a wider --snap-angles would take real tilts for rounding


def actuators_table(path) -> tuple[dict, str]:
    """(the [actuators] table, a note on its source): a TOML file's, or the placeholders."""
    from qrm_toolchain.formats import validation as V
    if path is None:
        return dict(DEFAULT_ACTUATORS), "models/paper.toml's placeholders (a robot description has no rotor data)"
    p = Path(path)
    # The input files' one reader: size, line length, UTF-8, TOML and nesting depth checked.
    _, data = V.load_toml(UrdfError, p, "actuators file")
    act = data.get("actuators")
    if not isinstance(act, dict):
        raise UrdfError(f"{path}: actuators = <missing>: the file needs an [actuators] table")
    if set(act) != set(ACTUATOR_KEYS):
        raise UrdfError(f"{path}: actuators = {sorted(act)}: must have exactly the keys {', '.join(ACTUATOR_KEYS)}")
    for k in ACTUATOR_KEYS:
        v = act[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise UrdfError(f"{path}: actuators.{k} = {v!r}: must be a number > 0")
    return ({k: float(act[k]) for k in ACTUATOR_KEYS},
            f"the [actuators] table of {p.name} (its comments cite the sources)")


def _numbers(option, text, n, what) -> list[float]:
    parts = str(text).replace(",", " ").split()
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if len(vals) not in n or not all(math.isfinite(v) for v in vals):
        counts = " or ".join(str(k) for k in n)
        raise UrdfError(f"{option} = {text!r}: must be {counts} finite numbers ({what})")
    return vals


def parse_end_effector(spec: str) -> tuple[str, tuple[float, float, float]]:
    """``LINK`` or ``LINK:x,y,z`` (a point in the link's frame, m)."""
    link, sep, rest = str(spec).partition(":")
    if not link:
        raise UrdfError(f"--end-effector = {spec!r}: must be LINK or LINK:x,y,z")
    offset = _numbers("--end-effector", rest, (3,), "the point in the link's frame, m") if sep else [0.0] * 3
    return link, tuple(offset)


def parse_locks(items) -> dict:
    """``JOINT=VALUE`` (rad, or m for a prismatic joint) items as a mapping."""
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not name or not math.isfinite(v):
            raise UrdfError(f"--lock = {item!r}: must be JOINT=VALUE (a finite number: rad, or m if prismatic)")
        if name in out:
            raise UrdfError(f"--lock = {item!r}: joint '{name}' is locked twice")
        out[name] = v
    return out


def parse_mount(text) -> np.ndarray:
    """``"x y z"`` or ``"x y z roll pitch yaw"`` (m, rad; URDF's rpy) as a 4x4."""
    if text is None:
        return np.eye(4)
    v = _numbers("--mount", text, (3, 6), "x y z [roll pitch yaw], m and rad")
    return pose(v[:3], v[3:] if len(v) == 6 else (0.0, 0.0, 0.0))


def check_snap(tol) -> float:
    if tol is None:
        return SNAP_NOISE
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 <= tol <= SNAP_MAX:
        raise UrdfError(f"--snap-angles = {tol!r}: must be a tolerance in [0, {SNAP_MAX}] rad")
    return max(float(tol), SNAP_NOISE)


def base_tree(base=None, base_mass=None, base_inertia=None, readers=None) -> Tree | None:
    """The vehicle of ``--base FILE`` (read by suffix) or ``--base-mass M --base-inertia ...``."""
    if base is not None and base_mass is not None:
        raise UrdfError("--base and --base-mass: give one (a vehicle file, or its mass and inertia)")
    if base is not None:
        return read_any(base, readers)
    if base_mass is None:
        if base_inertia is not None:
            raise UrdfError("--base-inertia needs --base-mass")
        return None
    if isinstance(base_mass, bool) or not isinstance(base_mass, (int, float)) or not (
            math.isfinite(base_mass) and base_mass > 0):
        raise UrdfError(f"--base-mass = {base_mass!r}: must be a number > 0 (kg)")
    if base_inertia is None:
        raise UrdfError("--base-mass needs --base-inertia 'ixx iyy izz [ixy ixz iyz]' (kg m^2, at the vehicle's CoM)")
    v = _numbers("--base-inertia", base_inertia, (3, 6), "ixx iyy izz [ixy ixz iyz], kg m^2")
    xx, yy, zz, xy, xz, yz = (*v, 0.0, 0.0, 0.0)[:6]
    J = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    _check_inertia("--base-inertia", "vehicle", J)
    return point_mass_base(float(base_mass), J)


def read_any(path, readers=None) -> Tree:
    """A description by its suffix: .urdf (derive/urdf.py), .xml or .mjcf (derive/mjcf.py)."""
    suffix = Path(path).suffix.lower()
    if readers and suffix in readers:
        return readers[suffix](path)
    if suffix == ".urdf":
        from .urdf import read
        return read(path)
    if suffix in (".xml", ".mjcf"):
        from .mjcf import read
        return read(path)
    raise UrdfError(f"{path}: not a robot description by its name (allowed: .urdf, .xml, .mjcf)")


def provenance(tree: Tree, end_effector: str, options: dict) -> str:
    """The command line that makes the model file (file names only: no machine's paths)."""
    kind = "mjcf" if Path(tree.source.split(" on ")[0]).suffix.lower() in (".xml", ".mjcf") else "urdf"
    words = [f"qrm derive from-{kind}", tree.source.split(" on ")[0], "--end-effector", end_effector]
    for key, v in options.items():
        for item in (v if key == "lock" else [v]):
            if item is not None:
                item = Path(item).name if key in ("actuators", "base") else item
                words += [f"--{key.replace('_', '-')}", repr(item) if " " in str(item) else str(item)]
    return " ".join(words)


def model_text(tree: Tree, end_effector: str, *, name=None, actuators=None, lock=None, base=None,
               base_mass=None, base_inertia=None, mount=None, snap_angles=None) -> tuple[str, dict]:
    """(the model file's text, the conversion's data) of a tree, with the command's options;
    the text is checked by the model-file rules (formats/model_file.py) before it is returned."""
    import tomllib

    from qrm_toolchain.formats.model_file import ModelFileError, parse
    link, offset = parse_end_effector(end_effector)
    snap = check_snap(snap_angles)
    vehicle = base_tree(base, base_mass, base_inertia)
    arm = tree
    if vehicle is not None:
        tree = compose(vehicle, tree, parse_mount(mount))
    elif mount is not None:
        raise UrdfError("--mount needs --base or --base-mass (the arm's pose on the vehicle)")
    d = convert(tree, link, offset, name=name, locks=parse_locks(lock), snap=snap)
    act, note = actuators_table(actuators)
    command = provenance(arm, end_effector, dict(name=name, actuators=actuators, lock=lock or [], base=base,
                                                   base_mass=base_mass, base_inertia=base_inertia,
                                                   mount=mount, snap_angles=snap_angles))
    text = render(d, act, note, command)
    try:
        parse(tomllib.loads(text), src=f"the model converted from {tree.src}")
    except ModelFileError as e:
        raise UrdfError(f"{' '.join(str(e).split())} (the description converts to a model file the "
                        "model-file rules refuse)") from None
    return text, d


def write_text(text: str, out) -> None:
    """Write ``out`` atomically: the tree's one writer (formats.files; mode as open() gives).
    An OSError (a full disk) is not bad input: it propagates, and the command exits 1."""
    from qrm_toolchain.formats import files
    files.write_text(Path(out), text, mode=None)


def main(reader, path, end_effector, out, **options) -> int:
    """``qrm derive from-urdf|from-mjcf``: convert, check, write atomically; one line per
    note (locks, snaps) and a hint where rounded fixed rotations could be snapped."""
    text, d = model_text(reader(path), end_effector, **options)
    write_text(text, out)
    for n in d["notes"]:
        print(f"note: {n}")
    if d["snap_hint"]:
        print(f"hint: a fixed rotation is {d['snap_hint']:.2g} rad from a multiple of pi/2 (a rounded pi/2?); "
              f"--snap-angles {10 ** math.ceil(math.log10(d['snap_hint'] * 1.01)):g} makes such rotations exact "
              "(a smaller, faster derivation)")
    print(f"wrote {out}")
    return 0
