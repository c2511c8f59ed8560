"""The conversion (package docstring): a tree as the model file's tables, as plain data --
the quadrotor body (the root link and the links fixed to it), the revolute joints on the
path to the end effector, the fixed rotations pushed down the chain."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from qrm_toolchain.formats.model_file import MAX_JOINTS

from .transforms import SNAP_NOISE, lock, snap_rotations
from .tree import MOVABLE, REVOLUTE, Tree, UrdfError, check_tree, printable

MODEL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
RESERVED = ("x", "y", "z", "phi_r", "phi_p", "phi_y", "roll", "pitch", "yaw")


class _Body:
    """Mass properties accumulated in one body-reference frame U (a link frame)."""

    def __init__(self) -> None:
        # (link name, mass, com in U, inertia about com in U axes)
        self.parts: list[tuple[str, float, np.ndarray, np.ndarray]] = []

    def add(self, name: str, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
        self.parts.append((name, mass, com, inertia))

    @property
    def names(self) -> list[str]:
        return [p[0] for p in self.parts]

    def total(self) -> tuple[float, np.ndarray | None, np.ndarray | None]:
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


def check_inertia(src: str, what: str, J: np.ndarray) -> None:
    """The model file's rule: positive-definite, triangle inequality (1e-12 relative)."""
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    if ev.min() <= 0:
        raise UrdfError(f"{src}: {what}: inertia about the CoM is not positive-definite (eigenvalues {ev.tolist()})")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-12):
        raise UrdfError(f"{src}: {what}: principal moments {ev.tolist()} violate the triangle inequality")


def identifier(raw: str, limit: int, reserved: Sequence[str] = ()) -> str:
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


def convert(
    tree: Tree,
    end_effector_link: str,
    offset: Sequence[float] = (0.0, 0.0, 0.0),
    name: str | None = None,
    locks: dict | None = None,
    snap: float = SNAP_NOISE,
) -> dict:
    """The model of a tree as plain data (the model file's tables, plus provenance)."""
    src = tree.src
    parent_of = check_tree(tree)
    root = next(n for n in tree.links if n not in parent_of)
    if end_effector_link not in tree.links:
        raise UrdfError(
            f"{src}: end-effector link '{end_effector_link}': no such link (links: {', '.join(tree.links)})"
        )
    path = _path_to(tree, parent_of, root, end_effector_link)
    keep = {j.name for j in path if j.type in MOVABLE + ("floating", "planar")}
    tree, snapped, unsnapped = snap_rotations(tree, snap)
    tree, locked = lock(tree, dict(locks or {}), keep)
    parent_of = check_tree(tree)
    chain = _arm(src, _path_to(tree, parent_of, root, end_effector_link), root, end_effector_link)
    frames = _frames(tree, root, {j.name: k + 1 for k, j in enumerate(chain)})
    bodies = _bodies(tree, frames, len(chain))
    m0, c0, I0 = bodies[0].total()
    if m0 == 0:
        raise UrdfError(
            f"{src}: root link '{root}' (the quadrotor body): no mass (its inertial, and "
            "those of links fixed to it, give the quadrotor's mass)"
        )
    check_inertia(src, f"quadrotor body (links {', '.join(bodies[0].names)})", I0)
    joints, Q, p = _chain_joints(tree, chain, frames, bodies, c0)
    pose_ee, _, via_ee = frames[end_effector_link]
    ee = Q @ (pose_ee[:3, :3] @ np.asarray(offset, float) + pose_ee[:3, 3]) + p
    reach = sum((jt["origin"] for jt in joints[1:]), np.zeros(3)) + ee
    model_name = _model_name(tree, name)
    return {
        "name": model_name,
        "robot": tree.name,
        "root": root,
        "quad_links": bodies[0].names,
        "mass": m0,
        "inertia": I0,
        "mount": joints[0]["origin"],
        "length": _scale(float(np.linalg.norm(reach))),
        "end_effector": ee,
        "end_effector_link": end_effector_link,
        "end_effector_offset": tuple(offset),
        "end_effector_via": via_ee,
        "joints": joints,
        "source": tree.source,
        "sha256": tree.sha256,
        "notes": (
            *tree.notes,
            *([f"fixed rotations made exact (--snap-angles {snap!r}): " + "; ".join(snapped)] if snapped else []),
            *locked,
        ),
        "snap_hint": unsnapped,
        "command": tree.command,
    }


def _arm(src: str, path: list, root: str, end_effector_link: str) -> list:
    """The revolute joints of the path from the root to the end effector (the arm), the path
    checked: revolute or fixed joints only (the rest locked by then), none a mimic, 1 to
    MAX_JOINTS of them."""
    for j in path:
        if j.type not in REVOLUTE + ("fixed",):
            raise UrdfError(
                f"{src}: joint '{j.name}' type '{j.type}' on the arm: unsupported (allowed: "
                "revolute, continuous, fixed; --lock it to make it fixed)"
            )
        if j.mimic is not None:
            raise UrdfError(
                f"{src}: joint '{j.name}' <mimic joint='{j.mimic[0]}'> on the arm: unsupported "
                "(a mimic joint is not an independent coordinate; --lock it)"
            )
    chain = [j for j in path if j.type in REVOLUTE]
    if not chain:
        raise UrdfError(
            f"{src}: end-effector link '{end_effector_link}': no revolute joint between the "
            f"root link '{root}' and it (the arm needs 1 to {MAX_JOINTS})"
        )
    if len(chain) > MAX_JOINTS:
        raise UrdfError(
            f"{src}: {len(chain)} revolute joints from '{root}' to '{end_effector_link}' "
            f"({', '.join(j.name for j in chain)}): at most {MAX_JOINTS} are allowed "
            "(--lock JOINT=VALUE makes one fixed)"
        )
    return chain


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
                if j.name not in index:  # unreachable after lock(): every joint off the path is fixed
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
            raise UrdfError(f"{tree.src}: link '{ln}' inertial {what} {printable(bad.tolist())}: must be finite")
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
            check_inertia(tree.src, f"body of joint '{j.name}' (links {', '.join(bodies[k].names)})", Ik)
            link = {"mass": mk, "inertia": Ik, "com": Q @ ck, "links": bodies[k].names}
        jn = identifier(j.name, 32, RESERVED)
        base, i = jn, 2
        while jn in used:
            suffix = f"_{i}"
            jn, i = base[: 32 - len(suffix)] + suffix, i + 1
        used.add(jn)
        out.append(
            {
                "name": jn,
                "urdf": j.name,
                "type": j.type,
                "axis": axis / np.linalg.norm(axis),
                "origin": origin,
                "via": frames[j.parent][2],
                "link": link,
                "limits": j.limits,
            }
        )
    if all(jt["link"] is None for jt in out):
        raise UrdfError(
            f"{tree.src}: no link after a revolute joint on the arm has mass: the arm needs at least one massive link"
        )
    return out, Q, p
