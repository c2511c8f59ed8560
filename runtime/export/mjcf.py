"""The robot of a model file as a MuJoCo model (MJCF): the dynamics of the generated
model, and a picture of it for ``python -m mujoco.viewer --mjcf FILE.xml``.

``mjcf_xml(model)`` is the text, ``write_mjcf(model, out)`` writes it (``qrm export-mjcf``);
docs/mjcf.md.  This is the one MJCF builder: the tests and the bench cross-check the
generated dynamics against MuJoCo through it.  No mujoco import here: the text is built
with xml.etree (names from the model are escaped by the serializer).

Dynamics (MuJoCo shares nothing with derive/: its own recursive Newton-Euler and
composite-rigid-body algorithms, so agreement with the Lagrangian of the derivation,
paper eq. (9) M q'' + C q' + G = tau, is evidence for both):
  * body ``quadrotor``: slide joints x, y, z, then hinges phi_y, phi_p, phi_r about
    z, y, x.  MuJoCo applies the joints of one body in order, each in the frame left
    by the previous ones, so the slides move the CoM along inertial axes and the
    hinges compose to R0 = Rz(yaw) Ry(pitch) Rx(roll) (paper Appendix A).  Hinge
    velocities are joint rates, i.e. exactly our Euler rates, and the conjugate
    generalized forces are the Euler-coordinate forces tau[3:6].  (The model file
    reserves these six names, so no arm joint can collide with them.)
  * one body ``link<k>`` per link, in chain order, carrying its own joint and every
    massless joint before it (MuJoCo rejects massless moving bodies, and needs none).
    The format's joint frame k is F_{k-1} Trans(origin_k) Rot(axis_k, theta_k), with
    no fixed rotations.  MuJoCo moves a body with hinges i = j..k, each at ``pos`` p_i
    and ``axis`` in the frame left by the previous ones, by
    Trans(P) prod_i [Trans(p_i) Rot(axis_i, theta_i) Trans(-p_i)].  With c_i the
    position of joint i relative to F_{j-1} at zero angles (c_i = origin_j + .. +
    origin_i), the body ``pos`` P = c_k and hinge ``pos`` p_i = c_i - c_k make that
    product telescope to Trans(origin_j) Rot_j Trans(origin_{j+1}) Rot_{j+1} ..
    Trans(origin_k) Rot_k: the body frame is exactly joint k's frame F_k, in which
    the link's CoM (inertial ``pos``), its full inertia tensor about the CoM
    (``fullinertia``) and the next body's ``pos`` are given.  (For the paper's
    chain this is the one body ``link1`` at the mount with both hinges at pos 0.)
  * a site ``end_effector`` in the last joint's frame.  Massless joints after the
    last link would make M singular; they are rejected.
  * contacts, constraints, springs and dampers are off: the model is eq. (9) only.
MuJoCo's qpos is [x, y, z, yaw, pitch, roll, theta_1..theta_n]; ours is
[x, y, z, roll, pitch, yaw, theta_1..theta_n].  ``perm(nq)`` maps one to the other
(it is its own inverse) for positions, velocities, accelerations and forces.

Picture (every geom massless for the dynamics: each body keeps its explicit
``<inertial>`` and the compiler has ``inertiafromgeom="false"``, so MuJoCo never derives
mass from a geom; contype = conaffinity = 0, so none could collide):
  * the quadrotor: a flat box hub, four struts and four rotor discs (thin cylinders,
    ``rotor1``..``rotor4``) at the model's ``[actuators] rotor_arm`` -- a required field
    of the format, so there is no default -- in the plus layout of the mixer (Remark 2,
    runtime.control.mixer.mixer_matrix): rotor 1 on +y, 2 on +x, 3 on -y, 4 on -x; the
    rotors spinning one way (1, 3) and the other (2, 4) in two colours.  Hub, struts and
    discs are sized in units of the rotor arm (``_RATIO``);
  * a strut ``mount`` from the quadrotor CoM to the first joint;
  * each link as a capsule ``link<k>`` from its joint's origin to the next joint's
    origin (the last link: to the end effector), rigid in its joint's frame.  The
    offsets after a massless joint (a frame with no link) are not drawn: they belong to
    no rigid body MuJoCo has;
  * the end effector as the site; a ground plane below the arm's reach at q = 0 (so the
    robot stands above it in the viewer) and a light.

Viewing (no dynamics: cameras and lights carry no mass and exert no force): a camera
``track`` on the quadrotor body with ``mode="trackcom"`` -- it keeps a fixed offset in the
world frame from the vehicle's centre of mass and a fixed orientation, so it follows the
flight without rolling with the vehicle -- looking down at the vehicle and its arm from
behind and above, far enough to frame both (``_camera``); and a light ``key`` that tracks
the vehicle the same way, so the vehicle stays lit wherever it flies (the world's
directional ``sun`` lights the ground).  ``mujoco.Renderer(model).update_scene(data,
camera="track")`` renders the vehicle; in the viewer, its camera list (or the [ and ] keys) selects it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.model_file import DEFAULT_MODEL, Model, ModelFileError, load, with_parameters
from qrm_toolchain.formats.resources import shipped

QUAD_JOINTS = (
    ("x", "slide", "1 0 0"),
    ("y", "slide", "0 1 0"),
    ("z", "slide", "0 0 1"),
    ("phi_y", "hinge", "0 0 1"),
    ("phi_p", "hinge", "0 1 0"),
    ("phi_r", "hinge", "1 0 0"),
)
# Rotor centres in units of the rotor arm: the plus layout of the mixer's roll and
# pitch rows (tau_x = arm (f1 - f3), tau_y = arm (f4 - f2)).
ROTORS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
# Visual sizes in units of the rotor arm (a picture only: nothing here reaches M).
_RATIO = {
    "hub": (0.3, 0.3, 0.08),
    "strut": 0.04,
    "rotor_radius": 0.4,
    "rotor_half_height": 0.01,
    "link_radius": 0.07,
    "site": 0.1,
}
_RGBA = {
    "hub": "0.25 0.27 0.3 1",
    "strut": "0.35 0.37 0.4 1",
    "rotor_ccw": "0.2 0.5 0.9 0.6",
    "rotor_cw": "0.9 0.4 0.2 0.6",
    "link": "0.95 0.65 0.15 1",
    "site": "0.9 0.1 0.1 1",
}
MJCF_SUFFIX = ".xml"


# --- coordinates --------------------------------------------------------------------------------

# The base's coordinates in MuJoCo's order: x y z, then the Euler angles reversed (its hinge
# chain is yaw, pitch, roll for our R0 = Rz Ry Rx); the joints follow in order.
BASE_ORDER = (0, 1, 2, 5, 4, 3)


def perm(nq: int) -> np.ndarray:
    """ours[i] = mujoco[perm[i]] and mujoco[i] = ours[perm[i]]: the swap roll <-> yaw."""
    if nq <= len(BASE_ORDER):
        raise ValueError(f"nq = {nq}: a quadrotor with at least one joint has nq > {len(BASE_ORDER)}")
    return np.array([*BASE_ORDER, *range(len(BASE_ORDER), nq)])


def to_mujoco(v) -> np.ndarray:
    """A vector (or the last axis of an array) in our coordinate order -> MuJoCo's dof order."""
    v = np.asarray(v, dtype=float)
    return v[..., perm(v.shape[-1])]


def from_mujoco(v) -> np.ndarray:
    """A vector in MuJoCo's dof order -> ours (the permutation is an involution)."""
    return to_mujoco(v)


def matrix_from_mujoco(A) -> np.ndarray:
    """An nv x nv matrix in MuJoCo's dof order -> ours (rows and columns)."""
    A = np.asarray(A, dtype=float)
    p = perm(A.shape[-1])
    return A[..., p[:, None], p[None, :]]


# --- the model ----------------------------------------------------------------------------------


def model_file(model=None) -> Path:
    """The model file of what ``load_model`` accepts: None (models/paper.toml), a shipped
    model's name, a model file, or a generated directory (its model file, as runtime.model.shared.QRMModel says)."""
    if model is None:
        return DEFAULT_MODEL
    if not isinstance(model, (str, Path)):
        raise TypeError(
            f"model = {V.show(model)}: must be None, a model file (.toml), "
            "a generated directory or a formats.model_file.Model"
        )
    path = shipped("model", model, error=ModelFileError)  # a shipped model's name or a path
    if path.is_dir():
        from qrm_toolchain.runtime.model.shared import shared_model  # lazy: casadi is only needed for a directory

        return shared_model(path).model_file
    return path


def resolve(model=None, params=None) -> Model:
    """The Model (a Model as is; else loaded from ``model_file(model)``), with ``params``
    (a param_names mapping or vector) overriding its symbolic parameters."""
    m = model if isinstance(model, Model) else load(model_file(model))
    return m if params is None else with_parameters(m, params)


def joint_origins(m: Model) -> list[tuple[float, float, float]]:
    """origin_k of every joint: the mount for the first, ``origin`` after."""
    return [tuple(m.mount)] + [tuple(j.origin) for j in m.joints[1:]]


def link_groups(m: Model) -> list[list[int]]:
    """Joint indices per MuJoCo body: each massive joint with the massless ones before it."""
    groups, run = [], []
    for i, j in enumerate(m.joints):
        run.append(i)
        if j.link is not None:
            groups.append(run)
            run = []
    if run:
        names = ", ".join(m.joints[i].name for i in run)
        raise ValueError(
            f"{m.source}: arm.joints: massless joints after the last link ({names}) move no mass: M would be singular"
        )
    return groups


# --- XML ----------------------------------------------------------------------------------------


def _f(x) -> str:
    """repr round-trips a double exactly, so the MJCF is exact and reproducible."""
    return repr(float(x) + 0.0)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _fullinertia(J) -> str:
    """MuJoCo's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz."""
    return _vec((J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2]))


def _el(parent: ET.Element, tag: str, **attrs) -> ET.Element:
    """A child element; ``class_`` is MJCF's ``class``; the serializer escapes values."""
    return ET.SubElement(parent, tag, {k.rstrip("_"): str(v) for k, v in attrs.items()})


def _header(root: ET.Element, m: Model, timestep: float, integrator: str) -> None:
    _el(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    option = _el(root, "option", gravity=f"0 0 {_f(-m.gravity)}", timestep=_f(timestep), integrator=integrator)
    _el(option, "flag", contact="disable", constraint="disable", spring="disable", damper="disable")
    default = _el(root, "default")
    _el(default, "joint", limited="false", damping="0", armature="0", frictionloss="0", stiffness="0")
    _el(default, "geom", contype="0", conaffinity="0")
    asset = _el(root, "asset")
    _el(
        asset,
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        rgb1="0.2 0.3 0.4",
        rgb2="0.1 0.15 0.2",
        width="512",
        height="512",
    )
    _el(asset, "material", name="grid", texture="grid", texrepeat="8 8", reflectance="0.1")


def _reach(m: Model) -> float:
    """An upper bound of the arm's extent below the quadrotor CoM, at any angles."""
    return float(sum(np.linalg.norm(o) for o in joint_origins(m)) + np.linalg.norm(m.end_effector))


def _world(root: ET.Element, m: Model) -> ET.Element:
    world = _el(root, "worldbody")
    a = m.actuators.rotor_arm
    _el(world, "light", name="sun", pos=f"0 0 {_f(4 * a + 2)}", dir="0 0 -1", directional="true")
    _el(world, "geom", name="ground", type="plane", size="0 0 1", material="grid", pos=f"0 0 {_f(-(_reach(m) + a))}")
    return world


CAMERA_FOVY = 45.0  # deg: MuJoCo's default vertical field of view
CAMERA_DIRECTION = (-1.0, -0.6, 0.55)  # from the vehicle towards the camera: behind, left, above
CAMERA_FILL = 0.75  # a sphere holding the vehicle and its arm spans this fraction of the frame's height


def _camera(m: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos, xyaxes, target) of the tracking camera, relative to the quadrotor CoM: aimed
    at the middle of the vehicle-and-arm extent (the hub above, the arm's reach below),
    at the distance where a sphere holding both spans CAMERA_FILL of the frame's height.  MuJoCo's
    camera looks along its -z axis; xyaxes are its x (right) and y (up) axes."""
    reach = _reach(m)
    # a sphere about the target holding the rotor discs (level with the CoM) and the arm hanging down
    radius = float(np.hypot((1 + _RATIO["rotor_radius"]) * m.actuators.rotor_arm, reach / 2))
    target = np.array([0.0, 0.0, -reach / 2])
    distance = radius / np.tan(np.radians(CAMERA_FOVY / 2)) / CAMERA_FILL
    back = np.asarray(CAMERA_DIRECTION) / np.linalg.norm(CAMERA_DIRECTION)
    pos = target + distance * back
    forward = -back
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(back, right)  # the camera's y = z x x, with z = back
    return pos, np.r_[right, up], target


def _viewing(body: ET.Element, m: Model) -> None:
    """The tracking camera and key light on the quadrotor body (module docstring)."""
    pos, xyaxes, target = _camera(m)
    _el(body, "camera", name="track", mode="trackcom", pos=_vec(pos), xyaxes=_vec(xyaxes), fovy=_f(CAMERA_FOVY))
    above = target + np.array([0.0, 0.0, float(np.linalg.norm(pos - target))])
    _el(body, "light", name="key", mode="trackcom", pos=_vec(above), dir="0 0 -1", diffuse="0.5 0.5 0.5")


def _quadrotor_visuals(body: ET.Element, m: Model) -> None:
    """Hub, struts and rotor discs at the rotor arm; the mount strut (sizes: _RATIO)."""
    a = m.actuators.rotor_arm
    hub = np.multiply(_RATIO["hub"], a)
    _el(body, "geom", name="hub", type="box", size=_vec(hub), rgba=_RGBA["hub"])
    z = hub[2] + _RATIO["rotor_half_height"] * a  # the discs sit on the hub
    for k, (x, y) in enumerate(ROTORS, start=1):
        centre = (x * a, y * a, z)
        _el(
            body,
            "geom",
            name=f"strut{k}",
            type="capsule",
            size=_f(_RATIO["strut"] * a),
            fromto=_vec((0.0, 0.0, z, *centre)),
            rgba=_RGBA["strut"],
        )
        _el(
            body,
            "geom",
            name=f"rotor{k}",
            type="cylinder",
            pos=_vec(centre),
            size=_vec((_RATIO["rotor_radius"] * a, _RATIO["rotor_half_height"] * a)),
            rgba=_RGBA["rotor_ccw" if k % 2 else "rotor_cw"],
        )
    if np.linalg.norm(m.mount) > 0:
        _el(
            body,
            "geom",
            name="mount",
            type="capsule",
            size=_f(_RATIO["strut"] * a),
            fromto=_vec((0.0, 0.0, 0.0, *m.mount)),
            rgba=_RGBA["strut"],
        )


def _link_visual(body: ET.Element, name: str, tip, radius: float) -> None:
    """A capsule from the joint's origin to ``tip`` (its frame); a sphere if they coincide
    (MuJoCo refuses a zero-length fromto)."""
    if np.linalg.norm(tip) > 0:
        _el(
            body,
            "geom",
            name=name,
            type="capsule",
            size=_f(radius),
            fromto=_vec((0.0, 0.0, 0.0, *tip)),
            rgba=_RGBA["link"],
        )
    else:
        _el(body, "geom", name=name, type="sphere", size=_f(radius), rgba=_RGBA["link"])


def _arm(parent: ET.Element, m: Model) -> None:
    """The link bodies, nested in chain order, then the end-effector site."""
    origins = joint_origins(m)
    radius = _RATIO["link_radius"] * m.actuators.rotor_arm
    for k, group in enumerate(link_groups(m), start=1):
        cum = np.cumsum([origins[i] for i in group], axis=0)  # c_i relative to the parent
        ck = cum[-1]
        parent = _el(parent, "body", name=f"link{k}", pos=_vec(ck))
        for i, ci in zip(group, cum):
            _el(parent, "joint", name=m.joints[i].name, type="hinge", pos=_vec(ci - ck), axis=_vec(m.joints[i].axis))
        link = m.joints[group[-1]].link
        _el(parent, "inertial", pos=_vec(link.com), mass=_f(link.mass), fullinertia=_fullinertia(link.inertia))
        last = group[-1] + 1 == len(m.joints)
        _link_visual(parent, f"link{k}", m.end_effector if last else origins[group[-1] + 1], radius)
    _el(
        parent,
        "site",
        name="end_effector",
        pos=_vec(m.end_effector),
        size=_f(_RATIO["site"] * m.actuators.rotor_arm),
        rgba=_RGBA["site"],
    )


def mjcf_xml(model=None, *, params=None, timestep: float = 1e-3, integrator: str = "RK4") -> str:
    """The MJCF text of a model: None (models/paper.toml), a model file, a generated
    directory or a formats.model_file.Model; ``params`` overrides its symbolic parameters
    (a param_names mapping or vector; the geometry scales with l as in the derivation)."""
    m = resolve(model, params)
    root = ET.Element("mujoco", {"model": m.name})
    _header(root, m, timestep, integrator)
    quad = _el(_world(root, m), "body", name="quadrotor")
    for name, kind, axis in QUAD_JOINTS:
        _el(quad, "joint", name=name, type=kind, axis=axis)
    _el(quad, "inertial", pos="0 0 0", mass=_f(m.mass), fullinertia=_fullinertia(m.inertia))
    _quadrotor_visuals(quad, m)
    _viewing(quad, m)
    _arm(quad, m)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def write_mjcf(model=None, out=None) -> Path:
    """Write ``mjcf_xml(model)`` to ``out`` (a path ending in .xml), atomically: a failed
    write leaves no partial file and ``out`` as it was.  Creates out's parent directory."""
    if not isinstance(out, (str, Path)) or Path(out).suffix != MJCF_SUFFIX:
        raise ValueError(
            f"out = {V.show(str(out) if isinstance(out, Path) else out)}: "
            f"must be a file path ending in {MJCF_SUFFIX} (MuJoCo's MJCF)"
        )
    text = mjcf_xml(model)  # before any directory is made: a bad model leaves none
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return _fs.write_text(out, text)
