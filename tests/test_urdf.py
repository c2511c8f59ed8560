"""derive/urdf.py: URDF -> model file.

* Exactness: URDFs with rpy on every joint, fixed joint and inertial (root link
  included), fixed links on and off the chain, an unnormalised axis, a massless
  revolute joint: the converted model's rigid bodies are those of the URDF, checked
  against two independent readers of the same URDF at random joint angles:
    - yourdfpy's own forward kinematics (its scene graph) with the URDF's inertials:
      system mass, CoM, inertia tensor about the CoM and the end effector;
    - MuJoCo's URDF importer (which fuses the fixed links itself): the arm's mass
      matrix and bias forces with the base held fixed, against MuJoCo built from
      the converted model file (runtime/export/mjcf.py, tests/mujoco_plant.py).
* Fixed-joint merging by the parallel-axis rule, against a hand computation.
* Every unsupported element: a one-line error naming it.
* models/lsh330.toml is a fresh conversion of models/urdf/lsh330.urdf.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yourdfpy
from mujoco_plant import MujocoQRM

from qrm_toolchain.derive.urdf import UrdfError, urdf_to_model_toml
from qrm_toolchain.derive.urdf import main as urdf_main
from qrm_toolchain.formats.model_file import MAX_JOINTS, parse

ROOT = Path(__file__).resolve().parent.parent
LSH_URDF = ROOT / "models" / "urdf" / "lsh330.urdf"
LSH_ACT = ROOT / "models" / "urdf" / "lsh330_actuators.toml"
LSH_TOML = ROOT / "models" / "lsh330.toml"
LSH_CMD = (
    "qrm derive from-urdf models/urdf/lsh330.urdf --end-effector end_effector "
    "--actuators models/urdf/lsh330_actuators.toml --out models/lsh330.toml"
)


def _inertial(mass, xyz="0 0 0", rpy="0 0 0", I=(0.001, 0.0012, 0.0009, 0.0001, -0.00005, 0.00008)):
    ixx, iyy, izz, ixy, ixz, iyz = I
    return (
        f'<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="{ixy}" ixz="{ixz}" iyz="{iyz}"/></inertial>'
    )


def _joint(name, type_, parent, child, xyz="0 0 0", rpy="0 0 0", axis="0 0 1", extra=""):
    lim = '<limit lower="-3" upper="3" effort="5" velocity="5"/>' if type_ in ("revolute", "prismatic") else ""
    ax = f'<axis xyz="{axis}"/>' if type_ != "fixed" else ""
    return (
        f'<joint name="{name}" type="{type_}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{lim}{extra}</joint>'
    )


def rpy_robot(massless_j2=False, extra="") -> str:
    """rpy everywhere; fixed links on the chain (bracket, tool) and off it (battery,
    camera, with a fixed grandchild); an unnormalised axis; optionally a massless j2."""
    l3 = (
        ""
        if massless_j2
        else _inertial(0.15, "0.0 0.01 -0.06", "0.4 -0.3 0.2", (0.0011, 0.0013, 0.0004, -0.00007, 0.00002, 0.00005))
    )
    cam = "" if massless_j2 else _inertial(0.05, "0.01 0 0", "0 0.5 0", (0.00002, 0.00003, 0.00004, 0, 0, 0))
    body = _inertial(2.0, "0.01 -0.02 0.03", "0.1 -0.2 0.3", (0.021, 0.025, 0.04, 0.001, -0.0005, 0.0007))
    l4 = _inertial(0.25, "0.0 0.0 -0.1", "-0.1 0.2 0.7", (0.0021, 0.0022, 0.0004, 0.0001, 0.0001, -0.0001))
    return f"""<?xml version="1.0"?>
<robot name="rpy-robot">
  <link name="body">{body}</link>
  <link name="battery">{_inertial(0.4, "0.01 0 0", "0.2 0 0", (0.0004, 0.0006, 0.0007, 0, 0, 0))}</link>
  <link name="strap">{_inertial(0.03, "0 0.02 0", "0 0 0.9", (0.00001, 0.00002, 0.00002, 0, 0, 0))}</link>
  <link name="l1">{_inertial(0.2, "0 0 -0.03", "0.5 0.2 0.1")}</link>
  <link name="bracket">{_inertial(0.1, "0.01 0 -0.02", "0 0 0", (0.0002, 0.0003, 0.0001, 0, 0, 0))}</link>
  <link name="l3">{l3}</link>
  <link name="camera">{cam}</link>
  <link name="l4">{l4}</link>
  <link name="tip"/>
  {_joint("battery_mount", "fixed", "body", "battery", "0.05 0 0.04", "0 0 0.7")}
  {_joint("strap_mount", "fixed", "battery", "strap", "0 0.03 0", "0.3 0 0")}
  {_joint("j1", "revolute", "body", "l1", "0 0.02 -0.08", "0.3 0.1 -0.4", "0 0 1")}
  {_joint("bracket_mount", "fixed", "l1", "bracket", "0.02 0 -0.05", "0 0.4 0")}
  {_joint("j2", "continuous", "bracket", "l3", "0 0 -0.02", "-0.2 0.3 0.5", "1 1 0")}
  {_joint("camera_mount", "fixed", "l3", "camera", "0.03 0 -0.01", "0.1 0.1 0.1")}
  {_joint("j3", "revolute", "l3", "l4", "0 0.01 -0.2", "0.1 0.2 0.3", "0 1 0")}
  {_joint("tool", "fixed", "l4", "tip", "0.01 0.02 -0.15", "0.3 0.3 0.3")}
  {extra}
</robot>
"""


def write(tmp_path, text, name="robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def convert(path, ee="tip", **kw):
    text = urdf_to_model_toml(path, ee, **kw)
    return text, parse(tomllib.loads(text), src=str(path))


# --- references ------------------------------------------------------------------------


def _rot(axis, t):
    a = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def model_bodies(m, theta):
    """The format's bodies at joint angles theta, quadrotor at the origin with identity
    attitude: [(mass, CoM, inertia about the CoM)], end effector."""
    bodies = [(m.mass, np.zeros(3), np.array(m.inertia))]
    o, R = np.zeros(3), np.eye(3)
    for k, j in enumerate(m.joints):
        o = o + R @ np.asarray(m.mount if k == 0 else j.origin)
        R = R @ _rot(j.axis, theta[k])
        if j.link is not None:
            bodies.append((j.link.mass, o + R @ np.asarray(j.link.com), R @ np.array(j.link.inertia) @ R.T))
    return bodies, o + R @ np.asarray(m.end_effector)


def composite(bodies):
    m = sum(b[0] for b in bodies)
    c = sum(b[0] * b[1] for b in bodies) / m
    J = sum(b[2] + b[0] * ((b[1] - c) @ (b[1] - c) * np.eye(3) - np.outer(b[1] - c, b[1] - c)) for b in bodies)
    return m, c, J


def yourdfpy_bodies(u, cfg, links=None):
    """yourdfpy's forward kinematics: every inertial (or those of ``links``) in the root frame."""
    u.update_cfg(cfg)
    out = []
    for link in u.robot.links:
        if link.inertial is None or link.inertial.mass == 0 or (links is not None and link.name not in links):
            continue
        T = u.get_transform(link.name, u.base_link) @ (
            np.eye(4) if link.inertial.origin is None else link.inertial.origin
        )
        R = T[:3, :3]
        out.append((link.inertial.mass, T[:3, 3], R @ link.inertial.inertia @ R.T))
    return out


QUAD_LINKS = ("body", "battery", "strap")


@pytest.mark.parametrize("massless_j2", [False, True])
def test_rpy_honoured_against_yourdfpy_fk(tmp_path, massless_j2):
    path = write(tmp_path, rpy_robot(massless_j2))
    _, m = convert(path)
    assert [j.name for j in m.joints] == ["j1", "j2", "j3"]
    assert (m.joints[1].link is None) == massless_j2
    u = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    m0, c0, I0 = composite(yourdfpy_bodies(u, {}, QUAD_LINKS))
    assert m.mass == pytest.approx(m0, rel=1e-15)
    assert np.abs(np.array(m.inertia) - I0).max() <= 1e-15 * np.abs(I0).max()
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(50):
        theta = rng.uniform(-np.pi, np.pi, 3)
        bodies, ee = model_bodies(m, theta)
        ref = yourdfpy_bodies(u, dict(zip(("j1", "j2", "j3"), theta)))
        mm, cm, Jm = composite(bodies)
        mr, cr, Jr = composite(ref)
        assert mm == pytest.approx(mr, rel=1e-14)
        ee_ref = u.get_transform("tip", "body")[:3, 3] - c0
        worst = max(
            worst,
            np.abs(cm - (cr - c0)).max() / 0.1,
            np.abs(Jm - Jr).max() / np.abs(Jr).max(),
            np.abs(ee - ee_ref).max() / 0.1,
        )
    print(f"\nrpy robot (massless j2 = {massless_j2}): worst relative difference to yourdfpy FK: {worst:.1e}")
    assert worst <= 1e-13


def test_against_mujocos_urdf_importer(tmp_path):
    """MuJoCo reads the same URDF (base welded to the world, fixed links fused by
    MuJoCo): its arm mass matrix and bias equal the converted model's arm block with
    the quadrotor at rest.  (MuJoCo rejects massless moving bodies: all links massive.)"""
    path = write(tmp_path, rpy_robot())
    _, m = convert(path)
    ours = MujocoQRM(m)
    theirs = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(theirs)
    names = [j.name for j in m.joints]
    qadr = [theirs.joint(n).qposadr[0] for n in names]
    dadr = [theirs.joint(n).dofadr[0] for n in names]
    assert theirs.nv == len(names)
    rng = np.random.default_rng(8)
    worst = 0.0
    M = np.zeros((theirs.nv, theirs.nv))
    for _ in range(50):
        theta, thetad = rng.uniform(-np.pi, np.pi, 3), rng.normal(0, 2, 3)
        d.qpos[qadr], d.qvel[dadr] = theta, thetad
        mujoco.mj_fwdPosition(theirs, d)
        mujoco.mj_fwdVelocity(theirs, d)
        mujoco.mj_fullM(theirs, d, M)
        M_ref, b_ref = M[np.ix_(dadr, dadr)], d.qfrc_bias[dadr]
        q, qd = np.r_[np.zeros(6), theta], np.r_[np.zeros(6), thetad]
        worst = max(
            worst,
            np.abs(ours.mj_mass_matrix(q)[6:, 6:] - M_ref).max() / np.abs(M_ref).max(),
            np.abs(ours.mj_bias(q, qd)[6:] - b_ref).max() / np.abs(b_ref).max(),
        )
    print(f"\nrpy robot: worst relative difference to MuJoCo's URDF importer: {worst:.1e}")
    assert worst <= 1e-12


def test_fixed_links_merge_by_the_parallel_axis_rule(tmp_path):
    """Root 1 kg + a 0.5 kg battery fixed at (0.1, 0, -0.05) and turned 90 deg about z:
    m0, the CoM (mount = joint position - CoM) and the inertia about the CoM by hand."""
    Ib = np.diag([0.001, 0.002, 0.003])
    text = f"""<robot name="merge">
      <link name="body">{_inertial(1.0, I=(0.01, 0.012, 0.02, 0, 0, 0))}</link>
      <link name="battery">{_inertial(0.5, I=(0.001, 0.002, 0.003, 0, 0, 0))}</link>
      <link name="arm">{_inertial(0.2, "0 0 -0.1", I=(0.0007, 0.0007, 0.0001, 0, 0, 0))}</link>
      <link name="weight">{_inertial(0.1, "0.05 0 0", I=(0.0001, 0.0001, 0.0001, 0, 0, 0))}</link>
      {_joint("fix", "fixed", "body", "battery", "0.1 0 -0.05", "0 0 1.5707963267948966")}
      {_joint("j", "revolute", "body", "arm", "0 0 -0.1", axis="0 1 0")}
      {_joint("w", "fixed", "arm", "weight", "0 0 -0.2")}
    </robot>"""
    _, m = convert(write(tmp_path, text), "arm")
    c0 = np.array([0.5 * 0.1, 0.0, 0.5 * -0.05]) / 1.5
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

    def shift(mass, d):
        return mass * (d @ d * np.eye(3) - np.outer(d, d))

    I0 = np.diag([0.01, 0.012, 0.02]) + shift(1.0, -c0) + R @ Ib @ R.T + shift(0.5, np.array([0.1, 0, -0.05]) - c0)
    assert m.mass == 1.5
    assert np.allclose(m.mount, np.array([0, 0, -0.1]) - c0, rtol=0, atol=1e-16)
    assert np.allclose(m.inertia, I0, rtol=0, atol=1e-16)
    link = m.joints[0].link
    c1 = (0.2 * np.array([0, 0, -0.1]) + 0.1 * np.array([0.05, 0, -0.2])) / 0.3
    I1 = (
        np.diag([0.0007, 0.0007, 0.0001])
        + shift(0.2, np.array([0, 0, -0.1]) - c1)
        + np.diag([0.0001] * 3)
        + shift(0.1, np.array([0.05, 0, -0.2]) - c1)
    )
    assert link.mass == pytest.approx(0.3, rel=1e-15)
    assert np.allclose(link.com, c1, rtol=0, atol=1e-16)
    assert np.allclose(link.inertia, I1, rtol=0, atol=1e-17)
    assert m.end_effector == (0.0, 0.0, 0.0) and m.length == pytest.approx(np.linalg.norm(m.end_effector) or 1.0)


# --- errors ----------------------------------------------------------------------------


def _minimal(extra_links="", extra_joints="", j_type="revolute", ee_mass=True, root_mass=True):
    return f"""<robot name="r">
      <link name="body">{_inertial(1.0, I=(0.01, 0.01, 0.02, 0, 0, 0)) if root_mass else ""}</link>
      <link name="arm">{_inertial(0.2) if ee_mass else ""}</link>
      {extra_links}
      {_joint("j", j_type, "body", "arm", "0 0 -0.1", axis="0 1 0")}
      {extra_joints}
    </robot>"""


def _chain(n):
    links = "".join(f'<link name="a{i}">{_inertial(0.1)}</link>' for i in range(1, n + 1))
    joints = "".join(
        _joint(f"q{i}", "revolute", "body" if i == 1 else f"a{i - 1}", f"a{i}", "0 0 -0.05") for i in range(1, n + 1)
    )
    body = _inertial(1.0, I=(0.01, 0.01, 0.02, 0, 0, 0))
    return f'<robot name="r"><link name="body">{body}</link>{links}{joints}</robot>'


ERRORS = {
    "prismatic": (
        _minimal(j_type="prismatic"),
        "arm",
        "joint 'j' type 'prismatic' on the arm: unsupported (allowed: revolute, continuous, fixed",
    ),
    "planar": (_minimal(j_type="planar"), "arm", "joint 'j' type 'planar' on the arm: unsupported"),
    "floating inside": (
        _minimal('<link name="x1">' + _inertial(0.1) + "</link>", _joint("loose", "floating", "arm", "x1")),
        "arm",
        "joint 'loose' type 'floating': unsupported",
    ),
    "mimic on the arm": (
        _minimal(
            '<link name="b">' + _inertial(0.1) + "</link>",
            _joint("k", "revolute", "arm", "b", extra='<mimic joint="j" multiplier="2"/>'),
        ),
        "b",
        "joint 'k' <mimic joint='j'> on the arm: unsupported",
    ),
    "mimic of an arm joint": (
        _minimal(
            '<link name="b">' + _inertial(0.1) + "</link>",
            _joint("k", "revolute", "arm", "b", extra='<mimic joint="j"/>'),
        ),
        "arm",
        "joint 'k' <mimic joint='j'>: it follows a joint of the arm",
    ),
    "missing end-effector link": (_minimal(), "gripper", "end-effector link 'gripper': no such link"),
    "end effector is the root": (_minimal(), "body", "end-effector link 'body': no revolute joint between"),
    "too many revolute joints": (
        _chain(MAX_JOINTS + 1),
        f"a{MAX_JOINTS + 1}",
        f"{MAX_JOINTS + 1} revolute joints from 'body' to 'a{MAX_JOINTS + 1}'",
    ),
    "no massive link": (_minimal(ee_mass=False), "arm", "no link after a revolute joint on the arm has mass"),
    "massless root": (_minimal(root_mass=False), "arm", "root link 'body' (the quadrotor body): no mass"),
    "unknown link": (
        _minimal(extra_joints=_joint("f", "fixed", "arm", "ghost")),
        "arm",
        "joint 'f' child link 'ghost': no such link",
    ),
    "two roots": (_minimal('<link name="stray"/>'), "arm", "2 root links (body, stray)"),
    "point-mass body": (
        _minimal().replace(_inertial(0.2), _inertial(0.2, I=(0, 0, 0, 0, 0, 0))),
        "arm",
        "body of joint 'j' (links arm): inertia about the CoM",
    ),
    "malformed XML": ("<robot name='r'><link name='body'></robot>", "arm", "not a well-formed URDF"),
}

# (options, the error's start, a needle): what the conveniences refuse, in one line.
OPTION_ERRORS = {
    "lock outside the limits": ({"lock": ["j=3.5"]}, "", "--lock j=3.5: outside the joint's limits [-3.0, 3.0]"),
    "lock an unknown joint": ({"lock": ["nope=0.1"]}, "", "--lock nope=0.1: no such joint (joints: j)"),
    "lock not a number": ({"lock": ["j=abc"]}, "--lock", "must be JOINT=VALUE"),
    "lock twice": ({"lock": ["j=0.1", "j=0.2"]}, "--lock", "is locked twice"),
    "lock infinite": ({"lock": ["j=inf"]}, "--lock", "must be JOINT=VALUE"),
    "end effector offset of two numbers": (
        {"end_effector": "arm:0.1,0.2"},
        "--end-effector",
        "must be 3 finite numbers",
    ),
    "end effector offset nan": ({"end_effector": "arm:0,nan,0"}, "--end-effector", "must be 3 finite numbers"),
    "snap too wide": ({"snap_angles": 0.5}, "--snap-angles", "must be a tolerance in [0, 0.01] rad"),
    "mount without a base": ({"mount": "0 0 -0.1"}, "--mount", "needs --base or --base-mass"),
    "base mass without inertia": ({"base_mass": 2.0}, "--base-mass", "needs --base-inertia"),
    "base inertia not physical": (
        {"base_mass": 2.0, "base_inertia": "0.01 0.01 0.05"},
        "--base-inertia",
        "triangle inequality",
    ),
    "mount of five numbers": (
        {"base_mass": 2.0, "base_inertia": "0.02 0.02 0.03", "mount": "0 0 0 1 2"},
        "--mount",
        "must be 3 or 6 finite numbers",
    ),
}


@pytest.mark.parametrize("case", list(OPTION_ERRORS))
def test_impossible_option_values_give_one_line_errors(tmp_path, case):
    options, start, needle = OPTION_ERRORS[case]
    path = write(tmp_path, _minimal(), "ROBOT.urdf")
    options = dict(options)
    ee = options.pop("end_effector", "arm")
    with pytest.raises(UrdfError) as e:
        urdf_to_model_toml(path, ee, **options)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(start or f"{path}: "), msg
    assert needle in msg, msg


@pytest.mark.parametrize("case", list(ERRORS))
def test_unsupported_elements_give_one_line_errors(tmp_path, case):
    text, ee, needle = ERRORS[case]
    path = write(tmp_path, text, "ROBOT.urdf")
    with pytest.raises(UrdfError) as e:
        urdf_to_model_toml(path, ee)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: "), msg
    assert needle in msg, msg


def test_the_most_revolute_joints_are_allowed(tmp_path):
    _, m = convert(write(tmp_path, _chain(MAX_JOINTS)), f"a{MAX_JOINTS}")
    assert len(m.joints) == MAX_JOINTS and all(j.link is not None for j in m.joints)


def test_names_become_identifiers(tmp_path):
    text = _minimal().replace('name="j"', 'name="2nd-joint"').replace('name="r"', 'name="my robot"')
    _, m = convert(write(tmp_path, text), "arm")
    assert m.name == "my_robot" and m.joints[0].name == "j_2nd_joint"
    text = _minimal().replace('name="j"', 'name="phi_y"')
    assert convert(write(tmp_path, text), "arm")[1].joints[0].name == "joint_phi_y"


# --- the command line ----------------------------------------------------------------


def _cli(*args):
    """`qrm derive from-urdf ...` (python -m qrm_toolchain is the qrm command)."""
    return subprocess.run(
        [sys.executable, "-m", "qrm_toolchain", "derive", "from-urdf", *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )


def test_cli_writes_the_file_and_says_so(tmp_path):
    out = tmp_path / "model.toml"
    r = _cli(write(tmp_path, rpy_robot()), "--end-effector", "tip", "--out", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"wrote {out}\n" and r.stderr == ""
    assert out.read_text() == urdf_to_model_toml(tmp_path / "robot.urdf", "tip")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.toml", "robot.urdf"]  # no temp file left
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask():
    u = os.umask(0o022)
    os.umask(u)
    return u


def test_cli_errors_are_one_line_exit_2(tmp_path):
    out = tmp_path / "model.toml"
    r = _cli(write(tmp_path, ERRORS["prismatic"][0], "ROBOT.urdf"), "--end-effector", "arm", "--out", out)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (
        f"qrm derive: error: {tmp_path / 'ROBOT.urdf'}: joint 'j' type 'prismatic' on the arm: "
        "unsupported (allowed: revolute, continuous, fixed; --lock it to make it fixed)\n"
    )
    assert not out.exists()
    r = _cli(tmp_path / "missing.urdf", "--end-effector", "arm", "--out", out)
    assert r.returncode == 2 and r.stderr == f"qrm derive: error: {tmp_path / 'missing.urdf'}: no such file\n"
    r = _cli(LSH_URDF, "--end-effector", "end_effector", "--out", tmp_path / "no" / "dir.toml")
    assert r.returncode == 2 and r.stderr.startswith("qrm derive: error: ") and r.stderr.count("\n") == 1


def test_actuators_file(tmp_path):
    text, m = convert(LSH_URDF, "end_effector", actuators=LSH_ACT)
    assert m.actuators.max_joint_torque == 5.0 and m.actuators.thrust_coefficient == 8.54858e-6
    bad = write(tmp_path, "[actuators]\nrotor_arm = 0.2\n", "a.toml")
    with pytest.raises(UrdfError, match="must have exactly the keys"):
        urdf_to_model_toml(LSH_URDF, "end_effector", actuators=bad)


# --- the checked-in conversion ---------------------------------------------------------


def test_lsh330_toml_is_a_fresh_conversion():
    fresh = urdf_to_model_toml(LSH_URDF, "end_effector", actuators=LSH_ACT)
    assert LSH_TOML.read_text() == fresh, f"models/lsh330.toml is stale: regenerate it with\n  {LSH_CMD}"


def test_lsh330_is_upstreams_arm():
    """One rigid body of both upstream links (0.3 kg + 0.2 kg sharing the joint-2 frame)."""
    m = parse(tomllib.loads(LSH_TOML.read_text()), src=str(LSH_TOML))
    assert m.mass == 1.5 and m.mount == (0.0, 0.0, -0.1)
    assert [j.axis for j in m.joints] == [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0)]
    assert m.joints[0].link is None
    link = m.joints[1].link
    assert link.mass == 0.5
    assert link.com == pytest.approx((0.0, 0.0, -(0.3 * 0.15 + 0.2 * 0.425) / 0.5), abs=1e-16)
    d1, d2 = 0.15 - 0.26, 0.425 - 0.26
    Ixx = 0.001 + 0.0005 + 0.3 * d1**2 + 0.2 * d2**2
    assert np.allclose(link.inertia, np.diag([Ixx, Ixx + 0.0027 + 0.0012 - 0.001 - 0.0005, 0.0039]), rtol=1e-14, atol=0)
    assert m.end_effector == (0.0, 0.0, -0.55)


def test_main_replaces_the_file_atomically(tmp_path, capsys):
    out = tmp_path / "model.toml"
    out.write_text("old")
    assert urdf_main(LSH_URDF, "end_effector", out, actuators=LSH_ACT) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert out.read_text() == LSH_TOML.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["model.toml"]
    with pytest.raises(UrdfError, match="no such link"):
        urdf_main(LSH_URDF, "nowhere", out)
    assert out.read_text() == LSH_TOML.read_text()  # a failed conversion leaves it alone
