"""MJCF -> model file: ``qrm derive from-mjcf ROBOT.xml --end-effector BODY[:x,y,z] --out MODEL.toml``.

This module reads an MJCF (MuJoCo Menagerie style) with MuJoCo's own compiler
(``mujoco.MjModel.from_xml_path``: includes, defaults and ``childclass``, compiler
angle units and Euler sequences, ``inertiafromgeom`` are all resolved by MuJoCo) and
turns the COMPILED model into the kinematic tree of derive/conversion/, which does
the rest (composition with a vehicle, locking, snapping, the model file).  What is
MJCF-specific:

* The root.  The world (body 0) is no link.  If exactly one body hangs from the world
  and it is welded to it (no joint) or free (a free joint: the vehicle's 6 DOF, which
  the model file adds itself, so it is dropped), that body is the root link.  Otherwise
  the root link is ``world`` (massless), with the world's children hanging from it:
  several bodies welded to the world are one rigid body; an arm hinged to the world
  needs ``--base``/``--base-mass`` (the vehicle).  A free joint there, or anywhere but
  on the one root body, is an error.  Mocap bodies (driven from outside, e.g. a
  target marker) are not part of the robot: they and their subtrees are skipped.
* Frames.  Every body's link (named by the body) has exactly the MJCF body frame, so
  ``--end-effector BODY[:x,y,z]`` means MuJoCo's ``xpos`` (and ``xmat``).  MuJoCo
  moves a body with joints i = 1..k (each with ``pos`` p_i and ``axis`` a_i in the
  frame left by the joints before it; hinge values relative to ``qpos0`` = ``ref``) by
  B prod_i [Trans(p_i) Rot(a_i, q_i - ref_i) Trans(-p_i)], B the body pose.  That
  product is a chain of tree joints: joint i's origin is Trans(p_i - p_{i-1})
  Rot(a_i, -ref_i) (joint 1's with B in front), its child a massless link
  ``<body>__<joint>`` in the joint frame; then a fixed joint ``<body>__body`` at
  Trans(-p_k) to the body's link (omitted when p_k = 0: the last joint's child is the
  body's link itself).  A slide joint is the same with Trans(a_i (q_i - ref_i)).
* ``ref``: handled, not refused.  The model file's zero is MuJoCo's ``qpos = 0`` (not
  ``qpos0``): the Rot(a, -ref) above puts the zero-angle frame there, so a model-file
  angle IS MuJoCo's ``qpos``, and ranges, locks and equality constraints read in
  MuJoCo's own numbers.
* A body without joints is welded to its parent: a fixed joint ``<body>__weld``.
  Ball joints are refused (the model file has no 3-DOF joint; no lock is offered).
* Inertials: ``body_mass``, ``body_ipos``/``body_iquat`` (the principal frame) and
  ``body_inertia`` (principal moments), as compiled (so geom-derived inertias and the
  compiler's bounds are MuJoCo's).
* Limits: a hinge or slide with ``jnt_limited`` gets ``jnt_range`` as lower/upper (an
  unlimited hinge is ``continuous``).  Effort: the smaller of the joint's
  ``actuatorfrcrange`` (when limited) and the sum over the actuators on the joint of
  what each can exert both ways -- ``forcerange`` x gear when force-limited, else for a
  plain motor (fixed gain, no bias, no dynamics) ``ctrlrange`` x gain x gear when
  control-limited; an actuator without either bound leaves the sum unknown.  A
  one-sided range gives no effort.  MJCF has no velocity limit (None).
* A ``<equality><joint>`` with a linear polynomial, joint1 = y, joint2 = x,
  y - y0 = a0 + a1 (x - x0) (y0, x0 = qpos0), is the mimic
  (joint2, a1, y0 + a0 - a1 x0) on joint1; other equality constraints are ignored, as
  are tendons.
* Sites: each named site is also a massless link, by the site's name, fixed to its
  body at the site's pose (joint ``<site>__site``) -- unless the name is a body's (or
  another link's) -- so ``--end-effector SITE`` works (Menagerie marks tool points
  with sites).
* What the model file cannot hold is noted in it (one comment line each): joint
  ``armature`` (it adds to M), ``damping``, ``frictionloss`` and ``stiffness``, a
  gravity other than 9.81 m/s^2 down, the ignored equality constraints and the
  skipped mocap bodies.

Errors are ``UrdfError`` (a ``ValueError``), one line naming the file and the element.
Dependency: mujoco (imported lazily, only here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .conversion.tree import Inertial, Limits, Tree, TreeJoint, UrdfError, rot, sha256_of

__all__ = ["UrdfError", "read", "mjcf_to_model_toml", "main"]

GRAVITY = 9.81  # m/s^2: what the model file's renderer writes
UNNAMED_MODEL = "MuJoCo Model"  # the name MuJoCo gives a <mujoco> without model=: the file's stem instead


# --- loading ------------------------------------------------------------------------


def _load(path: Path, src: str):
    """The compiled MjModel, or a one-line error (not installed, no file, refused)."""
    try:
        import mujoco
    except ImportError:
        raise UrdfError(f"{src}: reading an MJCF needs MuJoCo: pip install mujoco") from None
    if not path.is_file():
        raise UrdfError(f"{src}: no such file")
    try:
        return mujoco, mujoco.MjModel.from_xml_path(str(path))
    except Exception as e:  # MuJoCo raises ValueError; its message has the element on a second line
        lines = [" ".join(s.split()) for s in str(e).splitlines() if s.strip()]
        raise UrdfError(f"{src}: MuJoCo refuses the file ({'; '.join(lines) or type(e).__name__})") from None


# --- small geometry -----------------------------------------------------------------


def _quat_matrix(q) -> np.ndarray:
    """MuJoCo's quaternion (w, x, y, z), normalised, as a rotation matrix."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _quat_matrix(quat)
    T[:3, 3] = pos
    return T


def _trans(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _zero_shift(jtype: str, axis, ref: float) -> np.ndarray:
    """The motion from qpos0 (= ref) back to qpos = 0: Rot(a, -ref) or Trans(-ref a)."""
    if ref == 0:
        return np.eye(4)
    return rot(axis, -ref) if jtype != "prismatic" else _trans(-ref * np.asarray(axis, float))


# --- names --------------------------------------------------------------------------


class _Names:
    """MuJoCo's names, with made-up ones for unnamed elements, and fresh derived names."""

    def __init__(self, mujoco, m):
        self.m, self.mj = m, mujoco
        self.bodies = [self._name(mujoco.mjtObj.mjOBJ_BODY, i) for i in range(m.nbody)]
        self.joints = [self._name(mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
        self.taken_links, self.taken_joints = set(self.bodies), set(self.joints)
        # MuJoCo allows unnamed bodies and joints; the tree needs names (by MuJoCo id).
        self.bodies = [n or self.link(f"body{i}") for i, n in enumerate(self.bodies)]
        self.joints = [n or self.joint(f"joint{i}") for i, n in enumerate(self.joints)]

    def _name(self, kind, i):
        return self.mj.mj_id2name(self.m, kind, i)

    def site(self, i):
        return self._name(self.mj.mjtObj.mjOBJ_SITE, i)

    @staticmethod
    def _fresh(base, taken):
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        return name

    def link(self, base):
        return self._fresh(base, self.taken_links)

    def joint(self, base):
        return self._fresh(base, self.taken_joints)


# --- the tree -----------------------------------------------------------------------

_MOVABLE = ("hinge", "slide")  # ball and free joints have no model-file equivalent


def _jtype(mujoco, m, j) -> str:
    kinds = {
        mujoco.mjtJoint.mjJNT_HINGE: "hinge",
        mujoco.mjtJoint.mjJNT_SLIDE: "slide",
        mujoco.mjtJoint.mjJNT_BALL: "ball",
        mujoco.mjtJoint.mjJNT_FREE: "free",
    }
    return {int(k): v for k, v in kinds.items()}[int(m.jnt_type[j])]


def _skipped(mujoco, m) -> set:
    """Bodies not part of the robot: the world, and mocap bodies with their subtrees."""
    skip = {0}
    for b in range(1, m.nbody):  # ids are depth-first: a parent comes before its children
        parent = int(m.body_parentid[b])
        if m.body_mocapid[b] >= 0 or (parent != 0 and parent in skip):
            skip.add(b)
    return skip


def _root(mujoco, m, names, src, skip) -> int:
    """The body that is the root link (0: the world as a massless link ``world``)."""
    tops = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0 and b not in skip]
    if not tops:
        raise UrdfError(f"{src}: <worldbody>: no body (the robot's root body hangs from the world)")
    kinds = {b: [_jtype(mujoco, m, j) for j in _body_joints(m, b)] for b in tops}
    if len(tops) == 1 and kinds[tops[0]] in ([], ["free"]):
        return tops[0]
    for b in tops:
        if "free" in kinds[b]:
            raise UrdfError(
                f"{src}: <worldbody>: {len(tops)} bodies ({', '.join(names.bodies[t] for t in tops)}) "
                f"and body '{names.bodies[b]}' is free: the robot must be one body tree under the "
                "world (other bodies welded to it)"
            )
    return 0


def _body_joints(m, b) -> range:
    start = int(m.body_jntadr[b])
    return range(start, start + int(m.body_jntnum[b])) if start >= 0 else range(0)


def _inertial(m, b) -> Inertial | None:
    mass, J = float(m.body_mass[b]), np.diag(np.asarray(m.body_inertia[b], float))
    if mass == 0 and not J.any():
        return None
    return Inertial(mass=mass, origin=_pose(m.body_ipos[b], m.body_iquat[b]), inertia=J)


def _body_chain(ctx, b, parent_link) -> list[TreeJoint]:
    """The tree joints that hang body b's link from its parent's link (module docstring)."""
    mujoco, m, names, src = ctx["mujoco"], ctx["m"], ctx["names"], ctx["src"]
    body = names.bodies[b]
    X = _pose(m.body_pos[b], m.body_quat[b])
    joints = [j for j in _body_joints(m, b) if not (b == ctx["root"] and _jtype(mujoco, m, j) == "free")]
    if not joints:
        return [
            TreeJoint(
                name=names.joint(f"{body}__weld"),
                type="fixed",
                parent=parent_link,
                child=body,
                origin=X,
                axis=np.array([0.0, 0.0, 1.0]),
            )
        ]
    out, prev_p, parent = [], np.zeros(3), parent_link
    for k, j in enumerate(joints):
        kind = _jtype(mujoco, m, j)
        if kind not in _MOVABLE:
            why = (
                "the model file has no 3-DOF joint"
                if kind == "ball"
                else "a free joint only on the one body under the world, the vehicle"
            )
            raise UrdfError(
                f"{src}: joint '{names.joints[j]}' ({kind}, body '{body}'): unsupported (allowed: hinge, slide; {why})"
            )
        p, axis = np.asarray(m.jnt_pos[j], float), np.asarray(m.jnt_axis[j], float)
        jtype = _tree_type(kind, bool(m.jnt_limited[j]))
        last_is_body = k == len(joints) - 1 and not p.any()
        child = body if last_is_body else names.link(f"{body}__{names.joints[j]}")
        ref = float(m.qpos0[m.jnt_qposadr[j]])
        origin = (X if k == 0 else np.eye(4)) @ _trans(p - prev_p) @ _zero_shift(jtype, axis, ref)
        out.append(
            TreeJoint(
                name=names.joints[j],
                type=jtype,
                parent=parent,
                child=child,
                origin=origin,
                axis=axis,
                limits=_limits(ctx, j),
                mimic=ctx["mimic"].get(j),
            )
        )
        prev_p, parent = p, child
    if parent != body:
        out.append(
            TreeJoint(
                name=names.joint(f"{body}__body"),
                type="fixed",
                parent=parent,
                child=body,
                origin=_trans(-prev_p),
                axis=np.array([0.0, 0.0, 1.0]),
            )
        )
    return out


def _tree_type(kind: str, limited: bool) -> str:
    if kind == "slide":
        return "prismatic"
    return "revolute" if limited else "continuous"


# --- limits and mimic -----------------------------------------------------------------


def _both_ways(lo: float, hi: float) -> float | None:
    """What a range [lo, hi] allows in both directions (None: one-sided)."""
    return min(-lo, hi) if lo < 0 < hi else None


def _actuator_effort(mujoco, m, a) -> float | None:
    """What actuator a can exert at its joint both ways, or None (unbounded/unknown)."""
    gear = abs(float(m.actuator_gear[a, 0]))
    if m.actuator_forcelimited[a]:
        f = _both_ways(*map(float, m.actuator_forcerange[a]))
        return None if f is None else f * gear
    motor = (int(m.actuator_dyntype[a]), int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])) == (
        int(mujoco.mjtDyn.mjDYN_NONE),
        int(mujoco.mjtGain.mjGAIN_FIXED),
        int(mujoco.mjtBias.mjBIAS_NONE),
    )
    if motor and m.actuator_ctrllimited[a]:
        c = _both_ways(*map(float, m.actuator_ctrlrange[a]))
        return None if c is None else c * abs(float(m.actuator_gainprm[a, 0])) * gear
    return None


def _effort(ctx, j) -> float | None:
    mujoco, m = ctx["mujoco"], ctx["m"]
    bounds = []
    if m.jnt_actfrclimited[j]:
        f = _both_ways(*map(float, m.jnt_actfrcrange[j]))
        if f is not None:
            bounds.append(f)
    to_joint = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    on_joint = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == j and int(m.actuator_trntype[a]) in to_joint]
    efforts = [_actuator_effort(mujoco, m, a) for a in on_joint]
    if efforts and None not in efforts:
        bounds.append(sum(efforts))
    return min(bounds) if bounds and min(bounds) > 0 else None


def _limits(ctx, j) -> Limits | None:
    m = ctx["m"]
    lower = upper = None
    if m.jnt_limited[j]:
        lower, upper = map(float, m.jnt_range[j])
    lim = Limits(lower=lower, upper=upper, effort=_effort(ctx, j))
    return None if lim == Limits() else lim


def _equalities(mujoco, m, names) -> tuple[dict, list[str]]:
    """{joint id: mimic} from linear joint equalities; the ignored constraints, named."""
    mimic, ignored = {}, []
    for e in range(m.neq):
        label = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e) or f"#{e}"
        kind = mujoco.mjtEq(int(m.eq_type[e])).name.removeprefix("mjEQ_").lower()
        y, x = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        a = np.asarray(m.eq_data[e, :5], float)
        if kind == "joint" and m.eq_active0[e] and x >= 0 and not a[2:].any() and y not in mimic:
            y0, x0 = float(m.qpos0[m.jnt_qposadr[y]]), float(m.qpos0[m.jnt_qposadr[x]])
            mimic[y] = (names.joints[x], float(a[1]), y0 + float(a[0]) - float(a[1]) * x0)
        else:
            ignored.append(f"{kind} '{label}'")
    return mimic, ignored


# --- notes ------------------------------------------------------------------------------


def _notes(mujoco, m, names, skip, ignored) -> tuple[str, ...]:
    """What the model file cannot hold, one line each."""
    notes = []
    robot = [j for j in range(m.njnt) if m.body_rootid[m.jnt_bodyid[j]] not in skip]
    for what, values in (
        ("armature (rotor inertia, added to M)", m.dof_armature),
        ("damping", m.dof_damping),
        ("frictionloss", m.dof_frictionloss),
    ):
        named = [
            f"'{names.joints[j]}' {float(values[m.jnt_dofadr[j]])!r}" for j in robot if values[m.jnt_dofadr[j]] != 0
        ]
        if named:
            notes.append(f"MJCF joint {what} not in the model file: {', '.join(named)}")
    stiff = [f"'{names.joints[j]}' {float(m.jnt_stiffness[j])!r}" for j in robot if m.jnt_stiffness[j] != 0]
    if stiff:
        notes.append(f"MJCF joint stiffness not in the model file: {', '.join(stiff)}")
    g = np.asarray(m.opt.gravity, float)
    if not np.array_equal(g, [0.0, 0.0, -GRAVITY]):
        notes.append(f"MJCF gravity {g.tolist()} m/s^2 replaced by the model file's {GRAVITY} down")
    if ignored:
        notes.append(
            "MJCF equality constraints ignored (only an active linear joint coupling is a mimic): " + ", ".join(ignored)
        )
    mocap = [names.bodies[b] for b in sorted(skip - {0}) if m.body_mocapid[b] >= 0]
    if mocap:
        notes.append("MJCF mocap bodies skipped (not part of the robot): " + ", ".join(f"'{n}'" for n in mocap))
    return tuple(notes)


# --- reading ----------------------------------------------------------------------------


def _sites(ctx, link_of) -> tuple[dict, list[TreeJoint]]:
    """Each named site on the robot as a massless link fixed at its pose, if its name is free."""
    m, names = ctx["m"], ctx["names"]
    links, joints = {}, []
    for s in range(m.nsite):
        name, b = names.site(s), int(m.site_bodyid[s])
        if not name or b not in link_of or name in names.taken_links:
            continue
        names.taken_links.add(name)
        links[name] = None
        joints.append(
            TreeJoint(
                name=names.joint(f"{name}__site"),
                type="fixed",
                parent=link_of[b],
                child=name,
                origin=_pose(m.site_pos[s], m.site_quat[s]),
                axis=np.array([0.0, 0.0, 1.0]),
            )
        )
    return links, joints


def read(mjcf_path) -> Tree:
    """An MJCF file as a kinematic tree (derive/conversion/tree.py), through MuJoCo's compiler."""
    path, src = Path(mjcf_path), str(mjcf_path)
    mujoco, m = _load(path, src)
    names = _Names(mujoco, m)
    skip = _skipped(mujoco, m)
    root = _root(mujoco, m, names, src, skip)
    mimic, ignored = _equalities(mujoco, m, names)
    ctx = {"mujoco": mujoco, "m": m, "names": names, "src": src, "root": root, "mimic": mimic}
    link_of = {root: names.bodies[root]}  # body id -> the name of its link (its body frame)
    links = {names.bodies[root]: _inertial(m, root) if root else None}
    joints = []
    for b in range(1, m.nbody):
        if b in skip or b == root:
            continue
        # Body ids are depth-first, so the parent's link is known; with a root body, _root
        # has made sure that nothing else hangs from the world.
        chain = _body_chain(ctx, b, link_of[int(m.body_parentid[b])])
        for j in chain:
            links.setdefault(j.child, None)
        links[names.bodies[b]] = _inertial(m, b)
        link_of[b] = names.bodies[b]
        joints += chain
    site_links, site_joints = _sites(ctx, link_of)
    links.update(site_links)
    model_name = bytes(m.names).split(b"\0", 1)[0].decode("utf-8", "replace")
    if model_name == UNNAMED_MODEL:
        model_name = path.stem
    return Tree(
        name=model_name or path.stem,
        links=links,
        joints=(*joints, *site_joints),
        src=src,
        source=path.name,
        sha256=sha256_of(path),
        notes=_notes(mujoco, m, names, skip, ignored),
    )


def mjcf_to_model_toml(mjcf_path, end_effector: str, name: str | None = None, actuators=None, **options) -> str:
    """The model-file text of an MJCF (``end_effector``: BODY or SITE [":x,y,z"];
    ``actuators`` and ``options`` as for derive.urdf.urdf_to_model_toml)."""
    from .conversion.command import ConversionOptions, model_text

    return model_text(read(mjcf_path), end_effector, ConversionOptions(name=name, actuators=actuators, **options))[0]


def main(mjcf, end_effector, out, **options) -> int:
    """``qrm derive from-mjcf``: convert and write ``out`` atomically."""
    from .conversion.command import ConversionOptions
    from .conversion.command import main as convert_main

    return convert_main(read, mjcf, end_effector, out, ConversionOptions(**options))
