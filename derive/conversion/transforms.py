"""Transforms on the tree (package docstring): snapping fixed rotations, locking movable
joints, hanging an arm from a vehicle."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence

import numpy as np

from .tree import MOVABLE, Inertial, Tree, TreeJoint, UrdfError, check_tree, root_of, rot

# The doubles of exact multiples of pi/2, composed over a few frames, leave rotations
# this close to an axis permutation (cos(pi/2) = 6.1e-17): always cleaned.
SNAP_NOISE = 1e-14
# Fixed rotations this close to an axis permutation, but farther than SNAP_NOISE, are
# named in a hint (an author's rounded pi/2): --snap-angles makes them exact.
SNAP_HINT = 1e-5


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


def nearest_cube(R: np.ndarray) -> tuple[np.ndarray, float]:
    """The axis-permutation rotation nearest R and the angle between them (rad)."""
    best, angle = None, math.inf
    for P in CUBE:
        a = _angle_between(R, P)  # atan2 of the skew and symmetric parts: accurate near 0
        if a < angle:
            best, angle = P, a
    return best, angle


def _angle_between(R: np.ndarray, P: np.ndarray) -> float:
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


def snap_rpy(R: np.ndarray, tol: float) -> tuple[np.ndarray, float]:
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

    joints = tuple(dataclasses.replace(j, origin=snap(j.origin, f"joint '{j.name}' <origin>")) for j in tree.joints)
    links = {
        n: (None if i is None else dataclasses.replace(i, origin=snap(i.origin, f"link '{n}' <inertial>")))
        for n, i in tree.links.items()
    }
    return dataclasses.replace(tree, joints=joints, links=links), snapped, unsnapped


def _check_value(tree, j, value, how):
    if not math.isfinite(value):
        raise UrdfError(f"{tree.src}: {how} {j.name}={value!r}: must be a finite number")
    lim = j.limits
    if lim is not None and lim.lower is not None and lim.upper is not None and j.type != "continuous":
        if not lim.lower <= value <= lim.upper:
            raise UrdfError(
                f"{tree.src}: {how} {j.name}={value!r}: outside the joint's limits [{lim.lower!r}, {lim.upper!r}]"
            )


def _fixed_at(j: TreeJoint, value: float, note: str) -> TreeJoint:
    if j.type == "prismatic":
        a = np.asarray(j.axis, float) / np.linalg.norm(j.axis)
        T = np.eye(4)
        T[:3, 3] = a * value
    else:
        T = rot(j.axis, value) if value != 0 else np.eye(4)
    return dataclasses.replace(j, type="fixed", origin=j.origin @ T, mimic=None, note=note)


def _check_locks(tree: Tree, by_name: dict, values: dict) -> None:
    """Every --lock names a movable joint, at a finite value within its limits."""
    for name, v in values.items():
        if name not in by_name:
            raise UrdfError(f"{tree.src}: --lock {name}={v!r}: no such joint (joints: {', '.join(by_name)})")
        j = by_name[name]
        if j.type not in MOVABLE:
            raise UrdfError(
                f"{tree.src}: --lock {name}={v!r}: joint '{name}' is {j.type}; only revolute, "
                "continuous and prismatic joints can be locked"
            )
        _check_value(tree, j, v, "--lock")


def lock(tree: Tree, values: dict, keep: set) -> tuple[Tree, list[str]]:
    """Movable joints made fixed: those named in values at their value, and every other
    movable joint not in keep (the path to the end effector) at 0 clipped into its
    limits, a mimic joint at multiplier * (its joint's value) + offset.  Returns the tree
    and one line per locked joint (the model file's comments, the command's notes)."""
    src = tree.src
    by_name = {j.name: j for j in tree.joints}
    _check_locks(tree, by_name, values)
    chosen, locked = dict(values), []

    def value_of(j, depth=0):
        if j.name in chosen:
            return chosen[j.name]
        if j.mimic is not None and depth < len(by_name):
            other, mult, off = j.mimic
            if other not in by_name or by_name[other].type not in MOVABLE:
                raise UrdfError(f"{src}: joint '{j.name}' <mimic joint='{other}'>: no such movable joint")
            if other in keep:
                raise UrdfError(
                    f"{src}: joint '{j.name}' <mimic joint='{other}'>: it follows a joint of the "
                    "arm (not an independent coordinate); lock it with --lock or choose "
                    "another end effector"
                )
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
            raise UrdfError(
                f"{src}: joint '{j.name}' type '{j.type}': unsupported (allowed: revolute, "
                "continuous, fixed; prismatic and mimic joints off the arm are locked)"
            )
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
        joints.append(
            dataclasses.replace(
                j, name=name, parent=link_map.get(j.parent, j.parent), child=link_map.get(j.child, j.child), mimic=mimic
            )
        )
    rename = link_map | joint_map
    notes = []
    mount_name = fresh("mount", joint_names, {})
    joints.append(
        TreeJoint(
            name=mount_name,
            type="fixed",
            parent=broot,
            child=link_map.get(aroot, aroot),
            origin=np.asarray(mount, float),
            axis=np.array([0.0, 0.0, 1.0]),
        )
    )
    if rename:
        notes.append(
            "names of the arm that the vehicle uses, prefixed: "
            + ", ".join(f"'{a}' -> '{b}'" for a, b in rename.items())
        )
    tree = Tree(
        name=arm.name,
        links=links,
        joints=tuple(joints),
        src=f"{arm.src} on {base.src}",
        source=f"{arm.source} on {base.source}",
        sha256=arm.sha256,
        notes=(
            *base.notes,
            f"vehicle: {base.source} (sha256 {base.sha256}), arm root link "
            f"'{aroot}' fixed to its root link '{broot}' by joint '{mount_name}'",
            *notes,
        ),
    )
    check_tree(tree)
    return tree


def point_mass_base(mass: float, inertia: np.ndarray | Sequence[Sequence[float]], name: str = "quadrotor") -> Tree:
    """A vehicle given as numbers (``--base-mass``, ``--base-inertia``): one link."""
    J = np.asarray(inertia, float)
    return Tree(
        name=name,
        links={name: Inertial(mass=float(mass), origin=np.eye(4), inertia=J)},
        joints=(),
        src="--base-mass",
        source=f"--base-mass {mass!r}",
        sha256="-",
    )
