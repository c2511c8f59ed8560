"""URDF -> model file: ``qrm derive from-urdf ROBOT.urdf --end-effector LINK --out MODEL.toml``.

The URDF is read by yourdfpy (no scene graph, no meshes); this module only maps
its tree onto the model-file format (docs/model-file.md), exactly:

* The root link is the quadrotor body, together with every link fixed to it.
  Its mass is m0; the model's quadrotor body frame is the root LINK frame
  translated to that body's CoM (the inertial ``rpy`` rotates the tensor,
  I = R I_urdf R^T, not the frame).
* The arm is the chain of revolute (``continuous`` read as revolute) joints on
  the path from the root to the end-effector link, 1 to 6 of them.  Fixed
  joints are merged into their parent body (masses added, CoMs combined,
  inertias by the parallel-axis rule), on the path or hanging off it; any other
  joint off the path is an error, as are prismatic, planar and floating joints
  and mimic tags.
* The format has no fixed rotations between joint frames (at zero angles every
  joint frame is parallel to the quadrotor body frame), so every fixed rotation
  of the URDF (joint and inertial ``rpy``) is pushed down the chain with
  Rot(S) Rot(a, t) = Rot(S a, t) Rot(S): axes, origins, CoMs (S c) and inertias
  (S I S^T) are re-expressed in those parallel frames.  Floating point is the
  only approximation.
* The end effector is the origin of the end-effector link's frame, in the last
  revolute joint's frame; ``length`` (only a scale) is the distance from the
  mount to the end effector at zero joint angles (1.0 if zero).

Errors are ``UrdfError`` (a ``ValueError``), one line naming the file and the
element.  Dependency: yourdfpy (imported lazily, only here).
"""
from __future__ import annotations

import hashlib
import logging
import math
import os
import re
import tempfile
import tomllib
from pathlib import Path

import numpy as np

MAX_JOINTS = 6
MODEL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
JOINT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}")
RESERVED = ("x", "y", "z", "phi_r", "phi_p", "phi_y")
ALLOWED_TYPES = ("revolute", "continuous", "fixed")
REVOLUTE = ("revolute", "continuous")
GRAVITY = 9.81
ACTUATOR_KEYS = ("thrust_coefficient", "drag_coefficient", "rotor_arm",
                 "max_rotor_speed", "max_joint_torque")
# A URDF has no rotor data: models/paper.toml's placeholders unless --actuators is given.
DEFAULT_ACTUATORS = {"thrust_coefficient": 1.0e-5, "drag_coefficient": 1.0e-7,
                     "rotor_arm": 0.25, "max_rotor_speed": 2000.0, "max_joint_torque": 10.0}


class UrdfError(ValueError):
    """The URDF cannot be converted; the message is one line naming the element."""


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
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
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


class _Body:
    """Mass properties accumulated in one body-reference frame U (a URDF link frame)."""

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
        raise UrdfError(f"{src}: {what}: inertia about the CoM {_mat_repr(J)} is not positive-definite "
                        f"(eigenvalues {ev.tolist()})")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-12):
        raise UrdfError(f"{src}: {what}: principal moments {ev.tolist()} violate the triangle inequality")


def _mat_repr(J):
    return "[" + ", ".join("[" + ", ".join(_f(x) for x in r) + "]" for r in J) + "]"


def _identifier(raw: str, limit: int, reserved=()) -> str:
    """A URDF name as a model-file identifier: invalid characters -> '_', a leading
    non-letter prefixed, at most ``limit`` characters, reserved names prefixed."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", raw)
    if not s or not ("A" <= s[0] <= "Z" or "a" <= s[0] <= "z"):
        s = "j_" + s
    s = s[:limit]
    if s in reserved:
        s = ("joint_" + s)[:limit]
    return s


def _actuators(path) -> tuple[dict, str]:
    if path is None:
        return dict(DEFAULT_ACTUATORS), "models/paper.toml's placeholders (a URDF has no rotor data)"
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise UrdfError(f"{path}: actuators file: cannot be read ({' '.join(str(e).split())})") from None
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


# --- the conversion -------------------------------------------------------------------

def convert(urdf_path, end_effector_link: str, name: str | None = None, actuators=None) -> dict:
    """The model of a URDF as plain data (the TOML's tables, plus provenance)."""
    path = Path(urdf_path)
    src = str(urdf_path)
    robot = _load(path, src).robot
    links = {}
    for link in robot.links:
        if link.name in links:
            raise UrdfError(f"{src}: link '{link.name}': defined twice")
        links[link.name] = link
    joints, parent_of, children = {}, {}, {n: [] for n in links}
    for j in robot.joints:
        if j.name in joints:
            raise UrdfError(f"{src}: joint '{j.name}': defined twice")
        joints[j.name] = j
        if j.type not in ALLOWED_TYPES:
            raise UrdfError(f"{src}: joint '{j.name}' type '{j.type}': unsupported "
                            f"(allowed: {', '.join(ALLOWED_TYPES)})")
        if j.mimic is not None:
            raise UrdfError(f"{src}: joint '{j.name}' <mimic joint='{j.mimic.joint}'>: unsupported "
                            f"(a mimic joint is not an independent coordinate)")
        for role, ln in (("parent", j.parent), ("child", j.child)):
            if ln not in links:
                raise UrdfError(f"{src}: joint '{j.name}' {role} link '{ln}': no such link")
        if j.child in parent_of:
            raise UrdfError(f"{src}: link '{j.child}': child of two joints "
                            f"('{parent_of[j.child].name}', '{j.name}')")
        parent_of[j.child] = j
        children[j.parent].append(j)
    roots = [n for n in links if n not in parent_of]
    if len(roots) != 1:
        raise UrdfError(f"{src}: {len(roots)} root links ({', '.join(roots) or 'a cycle'}): "
                        "the URDF must be one tree")
    root = roots[0]
    if end_effector_link not in links:
        raise UrdfError(f"{src}: end-effector link '{end_effector_link}': no such link "
                        f"(links: {', '.join(links)})")

    # Breadth-first from the root: each link's pose in its body's reference frame
    # (the root link, or the child link of a revolute joint) and its body index.
    pose, body_of, order, via = {root: np.eye(4)}, {root: 0}, [root], {root: []}
    chain = []   # the revolute joints on the path, root to end effector
    n = end_effector_link
    while n != root:
        j = parent_of[n]
        if j.type in REVOLUTE:
            chain.append(j)
        n = j.parent
    chain.reverse()
    if not chain:
        raise UrdfError(f"{src}: end-effector link '{end_effector_link}': no revolute joint between the "
                        f"root link '{root}' and it (the arm needs 1 to {MAX_JOINTS})")
    if len(chain) > MAX_JOINTS:
        raise UrdfError(f"{src}: {len(chain)} revolute joints from '{root}' to '{end_effector_link}' "
                        f"({', '.join(j.name for j in chain)}): at most {MAX_JOINTS} are allowed")
    index = {j.name: k + 1 for k, j in enumerate(chain)}
    queue = [root]
    while queue:
        parent = queue.pop(0)
        for j in children[parent]:
            c = j.child
            if j.type in REVOLUTE:
                if j.name not in index:
                    raise UrdfError(
                        f"{src}: joint '{j.name}' ({j.type}, parent link '{j.parent}'): not on the path "
                        f"from the root link '{root}' to the end effector '{end_effector_link}' "
                        "(only fixed joints may branch off the chain)")
                pose[c], body_of[c], via[c] = np.eye(4), index[j.name], []
            else:
                pose[c], body_of[c] = pose[parent] @ _tf(j.origin), body_of[parent]
                via[c] = via[parent] + [j.name]
            order.append(c)
            queue.append(c)
    if len(order) != len(links):   # unreachable links form a cycle (every link has a parent)
        raise UrdfError(f"{src}: links {', '.join(sorted(set(links) - set(order)))}: not connected to the "
                        f"root link '{root}' (a cycle)")

    bodies = [_Body() for _ in range(len(chain) + 1)]
    for ln in order:
        inertial = links[ln].inertial
        if inertial is None:
            continue
        m = inertial.mass
        if m is None or inertial.inertia is None:
            missing = "<mass>" if m is None else "<inertia>"
            raise UrdfError(f"{src}: link '{ln}' <inertial>: no {missing}")
        J = np.asarray(inertial.inertia, dtype=float)
        if not math.isfinite(m) or m < 0 or not np.isfinite(J).all():
            raise UrdfError(f"{src}: link '{ln}' <inertial> mass {m!r}: must be finite and >= 0")
        if m == 0:
            if np.any(J != 0):
                raise UrdfError(f"{src}: link '{ln}' <inertial>: mass 0 with a nonzero inertia")
            continue
        T = pose[ln] @ _tf(inertial.origin)
        R = T[:3, :3]
        bodies[body_of[ln]].add(ln, float(m), T[:3, 3].copy(), R @ J @ R.T)

    # Body 0: the quadrotor; its frame is the root link frame moved to its CoM.
    m0, c0, I0 = bodies[0].total()
    if m0 == 0:
        raise UrdfError(f"{src}: root link '{root}' (the quadrotor body): no mass (its <inertial>, and "
                        "those of links fixed to it, give the quadrotor's mass)")
    _check_inertia(src, f"quadrotor body (links {', '.join(bodies[0].names)})", I0)

    # Push the fixed rotations down the chain.  Frame of body k-1 = U_{k-1} seen from
    # F_{k-1} as (Q, p): a point u in U_{k-1} is at Q u + p in F_{k-1}.
    Q, p = np.eye(3), -c0
    out_joints = []
    used = set()
    for k, j in enumerate(chain, start=1):
        A = pose[j.parent] @ _tf(j.origin)
        S = Q @ A[:3, :3]
        origin = p + Q @ A[:3, 3]
        a = np.asarray(j.axis, dtype=float)
        na = float(np.linalg.norm(a))
        if not math.isfinite(na) or na == 0:
            raise UrdfError(f"{src}: joint '{j.name}' <axis xyz='{' '.join(map(repr, a.tolist()))}'>: must be nonzero")
        axis = S @ (a / na)
        axis = axis / np.linalg.norm(axis)
        Q, p = S, np.zeros(3)
        mk, ck, Ik = bodies[k].total()
        link = None
        if mk > 0:
            what = f"body of joint '{j.name}' (links {', '.join(bodies[k].names)})"
            Ik = Q @ Ik @ Q.T
            _check_inertia(src, what, Ik)
            link = {"mass": mk, "inertia": Ik, "com": Q @ ck, "links": bodies[k].names}
        jn = _identifier(j.name, 32, RESERVED)
        base, i = jn, 2
        while jn in used:
            suffix = f"_{i}"
            jn, i = base[:32 - len(suffix)] + suffix, i + 1
        used.add(jn)
        out_joints.append({"name": jn, "urdf": j.name, "type": j.type, "axis": axis,
                           "origin": origin, "via": via[j.parent], "link": link})
    if all(jt["link"] is None for jt in out_joints):
        raise UrdfError(f"{src}: no link after a revolute joint on the path to '{end_effector_link}' has "
                        "mass: the arm needs at least one massive link")
    ee = Q @ pose[end_effector_link][:3, 3] + p

    reach = sum((jt["origin"] for jt in out_joints[1:]), np.zeros(3)) + ee
    length = float(np.linalg.norm(reach)) or 1.0
    if name is None:
        model_name = _identifier(robot.name or path.stem, 64)
    else:
        if not isinstance(name, str) or not MODEL_NAME.fullmatch(name):
            raise UrdfError(f"name = {name!r}: must match {MODEL_NAME.pattern}")
        model_name = name
    act, act_note = _actuators(actuators)
    return {"name": model_name, "robot": robot.name, "root": root, "quad_links": bodies[0].names,
            "mass": m0, "inertia": I0, "mount": out_joints[0]["origin"], "length": length,
            "end_effector": ee, "end_effector_link": end_effector_link,
            "end_effector_via": via[end_effector_link], "joints": out_joints,
            "actuators": act, "actuators_note": act_note, "actuators_file": actuators,
            "source": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


# --- writing --------------------------------------------------------------------------

def _f(x) -> str:
    """repr round-trips a double exactly (and is valid TOML); -0.0 -> 0.0."""
    return repr(float(x) + 0.0)


def _v(v) -> str:
    return "[" + ", ".join(_f(x) for x in v) + "]"


def _inertia_lines(key, J, comment, indent=""):
    pad = " " * (len(key) + 4)
    rows = [_v(r) for r in J]
    body = f"{indent}{key} = [{rows[0]},\n" + ",\n".join(f"{indent}{pad}{r}" for r in rows[1:]) + "]"
    return f"{body}  # {comment}"


def _quote(names):
    return ", ".join(f"'{n}'" for n in names)


def _fixed(names):
    return f" via fixed joint{'s' if len(names) > 1 else ''} {_quote(names)}" if names else ""


def _links(names):
    if len(names) == 1:
        return f"<inertial> of link '{names[0]}'"
    return f"<inertial>s of links {_quote(names)}, merged (parallel-axis rule)"


def render(d: dict) -> str:
    js = d["joints"]
    cmd = f"qrm derive from-urdf {d['source']} --end-effector {d['end_effector_link']}"
    if d["actuators_file"] is not None:
        cmd += f" --actuators {Path(d['actuators_file']).name}"
    q = d["quad_links"]
    lines = [
        f"# {d['name']}: a quadrotor with a {len(js)}-joint arm, GENERATED from the URDF {d['source']}",
        f"# (robot '{d['robot']}', sha256 {d['sha256']})",
        f"# by `{cmd}` (derive/urdf.py).",
        "# Do not edit: change the URDF and regenerate.  Format: docs/model-file.md.",
        "# Each value names the URDF elements it comes from (their sources: the URDF's comments).",
        f"# Quadrotor body: root link '{d['root']}' and the links fixed to it; body frame = the root link",
        "# frame moved to their CoM.  Joint frames are parallel to it at zero angles: the URDF's fixed",
        "# rotations are pushed down the chain into the axes, origins, CoMs and inertias below.",
        "",
        f'name = "{d["name"]}"',
        f"gravity = {_f(GRAVITY)}  # m/s^2 (a URDF has no gravity)",
        "",
        "[quadrotor]",
        f"mass = {_f(d['mass'])}  # kg, {_links(q)}",
        _inertia_lines("inertia", d["inertia"], "kg m^2, about the quadrotor CoM, body frame"),
        "",
        "[arm]",
        f"mount = {_v(d['mount'])}  # m, <origin> of joint '{js[0]['urdf']}'{_fixed(js[0]['via'])}, "
        "in the quadrotor body frame",
        f"length = {_f(d['length'])}  # m, mount to end effector at zero angles (a scale only)",
        f"end_effector = {_v(d['end_effector'])}  # m, origin of link '{d['end_effector_link']}'"
        f"{_fixed(d['end_effector_via'])}, in the frame of joint '{js[-1]['urdf']}'",
    ]
    for k, j in enumerate(js):
        lines += ["", "[[arm.joints]]",
                  f'name = "{j["name"]}"  # URDF joint \'{j["urdf"]}\' ({j["type"]})',
                  f"axis = {_v(j['axis'])}  # <axis> of joint '{j['urdf']}'"]
        if k > 0:
            lines.append(f"origin = {_v(j['origin'])}  # m, <origin> of joint '{j['urdf']}'{_fixed(j['via'])}, "
                         f"in the frame of joint '{js[k - 1]['urdf']}'")
        link = j["link"]
        if link is None:
            lines.append("# massless: no mass moves with this joint's frame alone")
            continue
        lines += ["[arm.joints.link]",
                  f"mass = {_f(link['mass'])}  # kg, {_links(link['links'])}",
                  _inertia_lines("inertia", link["inertia"], "kg m^2, about the link CoM, joint frame"),
                  f"com = {_v(link['com'])}  # m, joint frame"]
    lines += ["", "[actuators]", f"# {d['actuators_note']}"]
    lines += [f"{k} = {_f(d['actuators'][k])}" for k in ACTUATOR_KEYS]
    return "\n".join(lines) + "\n"


def urdf_to_model_toml(urdf_path, end_effector_link: str, name: str | None = None,
                       actuators=None) -> str:
    """The model-file text of a URDF (``actuators``: a TOML file whose [actuators]
    table to copy, e.g. another model file; default models/paper.toml's placeholders)."""
    return render(convert(urdf_path, end_effector_link, name=name, actuators=actuators))


def main(urdf, end_effector, out, name=None, actuators=None) -> int:
    """Convert and write ``out`` atomically (a temporary file in its directory, then
    os.replace); print one line naming it.  Raises UrdfError."""
    text = urdf_to_model_toml(urdf, end_effector, name=name, actuators=actuators)
    out = Path(out)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=out.parent if str(out.parent) else ".",
                                   prefix=f".{out.name}.", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        umask = os.umask(0o022)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp's 0600 -> an ordinary file's mode
        os.replace(tmp, out)
        tmp = None
    except OSError as e:
        raise UrdfError(f"{out}: cannot write ({e.strerror or e})") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    print(f"wrote {out}")
    return 0
