"""derive/mjcf.py: MJCF -> model file (``qrm derive from-mjcf``).

* Agreement with MuJoCo's own loader of the ORIGINAL file: the converted model file,
  built by MuJoCo through the runtime's MJCF (runtime/export/mjcf.py, tests/mujoco_plant.py),
  against MuJoCo's compilation of the MJCF itself, at random joint angles and rates
  (the original's root free joint at identity, or the root welded): the full mass
  matrix (base and arm, mapped through the change of base coordinates) and the bias
  forces with the base at rest, the end effector (a site, or a point of a body),
  total mass and system CoM.  The MJCFs exercise what MuJoCo's compiler resolves:
  degrees and an Euler sequence, defaults and childclass, inertias from geoms,
  fullinertia and an inertial quat, two hinges in one body (each with its own pos),
  joint pos, ref != 0, a slide joint and a mimicked gripper off the arm (locked),
  actuator and joint force ranges, a body hinged to the world (with --base-mass), an
  arm on a vehicle of its own file (--base, --mount) against the two in one file.
* The same robots by two routes: an example-robot-data URDF through from-urdf, and
  through MuJoCo's URDF importer and mj_saveLastXML through from-mjcf: equal M at
  random states and equal limits (lower, upper, effort).
* Errors: one line naming the file and the element.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mujoco_plant import MujocoQRM

from qrm_toolchain.derive.conversion import command
from qrm_toolchain.derive.conversion.tree import rpy_matrix
from qrm_toolchain.derive.mjcf import UrdfError, mjcf_to_model_toml, read
from qrm_toolchain.formats.model_file import parse

ROOT = Path(__file__).resolve().parent.parent
TOL = 1e-9

# A quadrotor (free, tilted: its pose must not matter) with a battery welded to it,
# a slide rail off the arm, and a 4-joint arm: j1 (pos, ref, degrees, a motor), a
# universal joint of two hinges in one body (each at its own pos, one with ref and
# actuatorfrcrange), j3 (a position actuator with forcerange), a site as tool point and
# a two-finger gripper coupled by an equality constraint.
RICH = """<mujoco model="rich arm">
  <compiler angle="degree" eulerseq="zyx" autolimits="true"/>
  <default>
    <joint damping="0.1"/>
    <default class="arm"><joint axis="0 1 0" armature="0.01"/></default>
  </default>
  <worldbody>
    <light pos="0 0 3"/>
    <geom name="floor" type="plane" size="5 5 .1"/>
    <body name="quad" pos="1 2 3" euler="10 20 30">
      <freejoint name="root"/>
      <inertial pos="0.01 -0.02 0.03" quat="0.9 0.1 -0.2 0.3" mass="2" diaginertia="0.02 0.025 0.04"/>
      <body name="battery" pos="0.05 0 0.04" euler="40 0 0">
        <geom type="box" size="0.03 0.02 0.01" mass="0.4"/>
      </body>
      <body name="rail" pos="0 0.1 0" euler="0 0 25">
        <joint name="slider" type="slide" axis="1 0 0" range="-0.1 0.1"/>
        <geom type="sphere" size="0.02" pos="0.01 0 0" mass="0.1"/>
      </body>
      <body name="l1" pos="0 0.02 -0.08" euler="15 5 -20" childclass="arm">
        <joint name="j1" axis="0 0 1" pos="0 0 0.01" range="-170 170" ref="30"/>
        <inertial pos="0 0 -0.03" mass="0.2" fullinertia="0.001 0.0012 0.0009 0.0001 -0.00005 0.00008"/>
        <body name="l2" pos="0.02 0 -0.05" euler="0 20 0">
          <joint name="j2a" axis="1 0 0" pos="0 0 0.01"/>
          <joint name="j2b" pos="0.005 0.01 0" ref="-15" actuatorfrcrange="-3 4"/>
          <inertial pos="0.0 0.01 -0.06" euler="23 -17 11" mass="0.15" diaginertia="0.0011 0.0013 0.0004"/>
          <body name="l3" pos="0 0.01 -0.2" quat="0.95 0.1 0.2 0.3">
            <joint name="j3" range="-90 90" pos="0.01 0.02 0.03"/>
            <geom type="capsule" fromto="0 0 0 0.02 0 -0.15" size="0.02" mass="0.25"/>
            <site name="tool" pos="0.01 0.02 -0.15" euler="10 10 10"/>
            <body name="left" pos="0 0.01 -0.16">
              <joint name="f1" type="slide" axis="0 1 0" range="-0.01 0.02"/>
              <geom type="box" size="0.005 0.005 0.01" mass="0.01"/>
            </body>
            <body name="right" pos="0 -0.01 -0.16">
              <joint name="f2" type="slide" axis="0 -1 0" range="-0.01 0.02" ref="0.004"/>
              <geom type="box" size="0.005 0.005 0.01" mass="0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality><joint joint1="f2" joint2="f1" polycoef="0.001 1 0 0 0"/></equality>
  <actuator>
    <motor joint="j1" gear="50" ctrlrange="-1 1"/>
    <position joint="j3" kp="10" gear="2" forcerange="-5 5"/>
  </actuator>
</mujoco>
"""

# An arm hinged to the world (a Menagerie arm whose base MuJoCo fused into the world),
# next to a pedestal welded to the world; gravity not 9.81 and a mocap target.
ON_THE_WORLD = """<mujoco model="world arm">
  <compiler angle="radian"/>
  <option gravity="0 0 -9.8"/>
  <worldbody>
    <body name="target" mocap="true" pos="0.3 0 0.3"><geom type="sphere" size="0.02" mass="0.3"/></body>
    <body name="pedestal" pos="0 0 -0.1"><geom type="cylinder" size="0.05 0.1" mass="1.0"/></body>
    <body name="a1" pos="0 0 0.05" euler="0.1 0.2 0.3">
      <joint name="s1" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 0.1" size="0.03"/>
      <body name="a2" pos="0.2 0 0.1">
        <joint name="s2" axis="0 1 0" pos="0.01 0 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.025"/>
        <site name="a2" pos="1 1 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def write(tmp_path, text, name="robot.xml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def convert(path, ee, **kw):
    text = mjcf_to_model_toml(path, ee, **kw)
    return text, parse(tomllib.loads(text), src=str(path))


# --- MuJoCo's own compilation of the original file ---------------------------------------


def _skew(c):
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def _locked_values(text) -> dict:
    """The converter's notes 'joint 'X' locked at V': the configuration the model is of."""
    return {n: float(v) for n, v in re.findall(r"joint '([^']+)' locked at (\S+) \(", text)}


class Original:
    """The original MJCF compiled by MuJoCo, with its root at identity (free joint at
    the origin or the welded root body re-posed), armature off (the model file has
    none), gravity 9.81 down, the locked joints at their lock values.  ``vehicle``:
    the mass of a --base-mass vehicle, at the world origin (the mount at identity)."""

    def __init__(self, path, model, text, vehicle=0.0):
        self.mm = mujoco.MjModel.from_xml_path(str(path))
        mm = self.mm
        mm.dof_armature[:] = 0.0
        mm.opt.gravity[:] = (0.0, 0.0, -9.81)
        self.d = mujoco.MjData(mm)
        self.arm = [mm.joint(j.name).id for j in model.joints]
        self.vehicle = vehicle
        # The root as the reader's docstring defines it: the one body under the world if it
        # is welded or free, else the world.
        tops = [b for b in range(1, mm.nbody) if mm.body_parentid[b] == 0 and mm.body_mocapid[b] < 0]
        kinds = [int(mm.jnt_type[j]) for j in range(mm.njnt) if len(tops) == 1 and mm.jnt_bodyid[j] == tops[0]]
        self.free = kinds == [int(mujoco.mjtJoint.mjJNT_FREE)]
        self.root = tops[0] if len(tops) == 1 and kinds in ([], [int(mujoco.mjtJoint.mjJNT_FREE)]) else 0
        if self.root and not self.free:
            mm.body_pos[self.root], mm.body_quat[self.root] = 0.0, (1.0, 0.0, 0.0, 0.0)
        self.qpos = np.zeros(mm.nq)  # MuJoCo's qpos = 0 is the model file's zero
        if self.free:
            self.qpos[mm.jnt_qposadr[mm.body_jntadr[self.root]] + 3] = 1.0
        for name, v in _locked_values(text).items():
            self.qpos[mm.jnt_qposadr[mm.joint(name).id]] = v
        self.c0 = self._quad_com()
        # The columns that the model's coordinates map to: the free joint's (v, w), the arm's.
        base = (
            list(range(mm.jnt_dofadr[mm.body_jntadr[self.root]], 6 + mm.jnt_dofadr[mm.body_jntadr[self.root]]))
            if self.free
            else []
        )
        self.idx = base + [mm.jnt_dofadr[j] for j in self.arm]
        # Our base velocity is the quadrotor CoM's and the Euler rates (= w at identity);
        # MuJoCo's is the root origin's, v_o = v_c + c0 x w (c0: root origin -> CoM).
        n = len(self.idx)
        self.T = np.eye(n)
        if self.free:
            self.T[0:3, 3:6] = _skew(self.c0)

    def _moved_by_arm(self, b) -> bool:
        movers = {int(self.mm.jnt_bodyid[j]) for j in self.arm}
        while b:
            if b in movers:
                return True
            b = int(self.mm.body_parentid[b])
        return False

    def _quad_com(self):
        """The CoM of the bodies that no arm joint moves (with the root at identity)."""
        mm, d = self.mm, self.d
        d.qpos[:] = self.qpos
        mujoco.mj_kinematics(mm, d)
        quad = [b for b in range(1, mm.nbody) if not self._moved_by_arm(b) and mm.body_mocapid[b] < 0]
        mass = mm.body_mass[quad]
        c = mass @ d.xipos[quad] / (mass.sum() + self.vehicle)  # the vehicle's CoM: the origin
        return c - (d.xpos[self.root] if self.root else 0.0)

    def at(self, theta, thetad=None):
        mm, d = self.mm, self.d
        d.qpos[:], d.qvel[:] = self.qpos, 0.0
        d.qpos[[mm.jnt_qposadr[j] for j in self.arm]] = theta
        if thetad is not None:
            d.qvel[[mm.jnt_dofadr[j] for j in self.arm]] = thetad
        mujoco.mj_fwdPosition(mm, d)
        mujoco.mj_fwdVelocity(mm, d)
        M = np.zeros((mm.nv, mm.nv))
        mujoco.mj_fullM(mm, d, M)
        T = self.T
        return T.T @ M[np.ix_(self.idx, self.idx)] @ T, T.T @ d.qfrc_bias[self.idx]

    def point(self, spec):
        """An end effector (SITE or BODY[:x,y,z]) relative to the quadrotor CoM, after ``at``."""
        mm, d = self.mm, self.d
        name, offset = command.parse_end_effector(spec)
        sid = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_SITE, name)
        bid = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            p, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
        else:
            p, R = d.xpos[bid], d.xmat[bid].reshape(3, 3)
        return p + R @ np.asarray(offset) - self._origin()

    def _origin(self):
        return (self.d.xpos[self.root] if self.root else 0.0) + self.c0

    def com(self):
        mm, d = self.mm, self.d
        robot = [b for b in range(1, mm.nbody) if mm.body_mocapid[b] < 0]
        return mm.body_mass[robot] @ d.xipos[robot] / self.mass() - self._origin()

    def mass(self):
        robot = [b for b in range(1, self.mm.nbody) if self.mm.body_mocapid[b] < 0]
        return float(self.mm.body_mass[robot].sum()) + self.vehicle


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def against_mujoco(path, ee, seed=3, n=40, reference=None, **kw) -> dict:
    """Worst relative differences between the converted model (MuJoCo through the
    runtime's MJCF) and MuJoCo's compilation of the original (or of ``reference``, the
    same robot in one file), at n random states."""
    text, m = convert(path, ee, **kw)
    ours, theirs = MujocoQRM(m), Original(reference or path, m, text, kw.get("base_mass", 0.0))
    k = len(m.joints)
    nb = 6 if theirs.free else 0
    rng = np.random.default_rng(seed)
    worst = {"M": 0.0, "bias": 0.0, "ee": 0.0, "com": 0.0}
    for _ in range(n):
        theta, thetad = rng.uniform(-1.5, 1.5, k), rng.normal(0.0, 2.0, k)
        q, qd = np.r_[np.zeros(6), theta], np.r_[np.zeros(6), thetad]
        M_ref, b_ref = theirs.at(theta, thetad)
        M, b = ours.mj_mass_matrix(q)[6 - nb :, 6 - nb :], ours.mj_bias(q, qd)[6 - nb :]
        worst["M"] = max(worst["M"], rel(M, M_ref))
        worst["bias"] = max(worst["bias"], rel(b, b_ref))
        scale = max(np.abs(theirs.point(ee)).max(), 0.1)
        worst["ee"] = max(worst["ee"], np.abs(ours.end_effector(q) - theirs.point(ee)).max() / scale)
        worst["com"] = max(worst["com"], np.abs(ours.system_com(q) - theirs.com()).max() / 0.1)
    total = m.mass + sum(link.mass for link in m.links)
    worst["mass"] = abs(total - theirs.mass()) / theirs.mass()
    print(
        f"\n{Path(path).name} ({ee}, {'full 6+' if nb else 'arm '}{k} block): worst relative differences "
        "to MuJoCo's loader: " + ", ".join(f"{key} {v:.1e}" for key, v in worst.items())
    )
    return worst


# --- agreement with MuJoCo ------------------------------------------------------------------


@pytest.mark.parametrize("ee", ["tool", "tool:0.03,-0.02,0.01", "l3:0.01,0.02,-0.15", "l2"])
def test_rich_mjcf_agrees_with_mujocos_loader(tmp_path, ee):
    worst = against_mujoco(write(tmp_path, RICH), ee)
    assert max(worst.values()) <= TOL, worst


def test_rich_mjcf_structure(tmp_path):
    """The arm is the four hinges (the universal joint's two included); the rail and
    the fingers are locked (f2 by its equality constraint); limits, efforts, notes."""
    text, m = convert(write(tmp_path, RICH), "tool")
    assert [j.name for j in m.joints] == ["j1", "j2a", "j2b", "j3"]
    assert m.joints[1].link is None  # j2a: the massless frame between
    lim = {j.name: j.limits for j in m.joints}
    assert lim["j1"].lower == pytest.approx(-170 * np.pi / 180, rel=1e-15) and lim["j1"].effort == 50.0
    assert lim["j2a"] is None  # unlimited hinge, no actuator
    assert lim["j2b"].lower is None and lim["j2b"].effort == 3.0  # actuatorfrcrange, both ways
    assert lim["j3"].effort == 10.0  # position actuator: forcerange x gear
    assert _locked_values(text) == {"slider": 0.0, "f1": 0.0, "f2": 0.001 + 0.004}
    assert "MJCF joint armature (rotor inertia, added to M) not in the model file: 'j1' 0.01" in text
    assert "MJCF joint damping not in the model file" in text


def test_mimic_follows_mujocos_equality_residual(tmp_path):
    """f2 = mult f1 + offset (in qpos): MuJoCo's own constraint residual is zero there."""
    path = write(tmp_path, RICH)
    other, mult, off = read(path).joint("f2").mimic
    assert other == "f1"
    mm = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(mm)
    for x in (-0.01, 0.0, 0.013):
        d.qpos[mm.joint("f1").qposadr[0]] = x
        d.qpos[mm.joint("f2").qposadr[0]] = mult * x + off
        mujoco.mj_forward(mm, d)
        rows = [i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
        assert rows and np.abs(d.efc_pos[rows]).max() <= 1e-15


def test_arm_hinged_to_the_world(tmp_path):
    """Root 'world' (the pedestal welded to it is the vehicle's mass), gravity and mocap
    noted; the world-fixed arm block against MuJoCo."""
    path = write(tmp_path, ON_THE_WORLD)
    text, m = convert(path, "a2")
    assert m.mass == pytest.approx(1.0, rel=1e-15) and [j.name for j in m.joints] == ["s1", "s2"]
    assert "MJCF gravity [0.0, 0.0, -9.8] m/s^2 replaced by the model file's 9.81 down" in text
    assert "MJCF mocap bodies skipped (not part of the robot): 'target'" in text
    worst = against_mujoco(path, "a2")
    assert max(worst.values()) <= TOL, worst
    # The site named like a body is not a link: 'a2' is the body.
    assert "a2__site" not in {j.name for j in read(path).joints}


def test_hinged_to_the_world_needs_a_vehicle(tmp_path):
    path = write(
        tmp_path,
        ON_THE_WORLD.replace(
            '<body name="pedestal" pos="0 0 -0.1"><geom type="cylinder" size="0.05 0.1" mass="1.0"/></body>', ""
        ),
    )
    with pytest.raises(UrdfError, match="root link 'world' \\(the quadrotor body\\): no mass"):
        convert(path, "a2")
    worst = against_mujoco(path, "a2", base_mass=1.5, base_inertia="0.01 0.01 0.02")
    assert max(worst.values()) <= TOL, worst


VEHICLE = """<mujoco model="x2"><worldbody><body name="x2" pos="0 0 1" euler="0.3 0.2 0.1"><freejoint/>
  <inertial pos="0.01 0.02 -0.01" mass="1.3" diaginertia="0.012 0.014 0.02"/>
  <site name="imu"/>MOUNTED</body></worldbody></mujoco>"""
MOUNT = (0.02, -0.01, -0.05, 0.1, -0.2, 0.3)


def test_arm_on_a_vehicle_from_its_own_file(tmp_path):
    """--base VEHICLE.xml --mount: as MuJoCo's loading of the arm placed in the vehicle
    body (a static body at the mount pose, rpy as URDF's: Rz Ry Rx)."""
    arm = ON_THE_WORLD.replace(
        '<body name="pedestal" pos="0 0 -0.1"><geom type="cylinder" size="0.05 0.1" mass="1.0"/></body>', ""
    )
    bodies = arm[arm.index('<body name="a1"') : arm.index("</worldbody>")]
    x, y, z, r, p, yaw = MOUNT
    R = rpy_matrix(r, p, yaw)
    placed = f'<body name="mount" pos="{x} {y} {z}" xyaxes="{_vec(R[:, 0])} {_vec(R[:, 1])}">{bodies}</body>'
    vehicle = write(tmp_path, VEHICLE.replace("MOUNTED", ""), "x2.xml")
    together = write(
        tmp_path,
        VEHICLE.replace("MOUNTED", placed).replace("<worldbody>", '<compiler angle="radian"/><worldbody>'),
        "together.xml",
    )
    worst = against_mujoco(
        write(tmp_path, arm, "arm.xml"), "a2", reference=together, base=vehicle, mount=" ".join(map(str, MOUNT))
    )
    assert max(worst.values()) <= TOL, worst


# --- the same robot by two routes -----------------------------------------------------------

ROBOTS = (
    Path(sys.prefix)
    / "lib"
    / f"python{sys.version_info.major}.{sys.version_info.minor}"
    / "site-packages"
    / "cmeel.prefix"
    / "share"
    / "example-robot-data"
    / "robots"
)
ERD = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp", ("panda_joint7=0.3",)),
    "z1": ("z1_description/urdf/z1.urdf", "link06", ()),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", ()),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link", ()),
}


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def mujoco_route(urdf: Path, tmp_path) -> tuple[Path, Path]:
    """(the mesh-less URDF, MuJoCo's MJCF of it by mj_saveLastXML).  MuJoCo writes 6
    significant digits, so the numbers of its compiled model are written back into
    the file's attributes: the structure is MuJoCo's, the values its doubles."""
    text = urdf.read_text()
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", text, flags=re.S)
    text = re.sub(
        r"(<robot[^>]*>)", r'\1<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>', text, count=1
    )
    bare = write(tmp_path, text, urdf.name)
    mm = mujoco.MjModel.from_xml_path(str(bare))
    out = tmp_path / (urdf.stem + ".xml")
    mujoco.mj_saveLastXML(str(out), mm)
    tree = ET.parse(out)
    for el in tree.iter("body"):
        b = mm.body(el.get("name"))
        el.set("pos", _vec(b.pos))
        el.set("quat", _vec(b.quat))
        inertial = el.find("inertial")
        for key, v in (("pos", b.ipos), ("quat", b.iquat), ("diaginertia", b.inertia), ("mass", b.mass)):
            inertial.set(key, _vec(v))
    for el in tree.getroot().find("worldbody").iter("joint"):
        j = mm.joint(el.get("name"))
        el.set("pos", _vec(j.pos))
        el.set("axis", _vec(j.axis))
        for key, v in (("range", j.range), ("actuatorfrcrange", mm.jnt_actfrcrange[j.id])):
            if el.get(key) is not None:
                el.set(key, _vec(v))
    tree.write(out)
    return bare, out


@pytest.mark.parametrize("robot", list(ERD))
def test_urdf_and_its_mujoco_mjcf_convert_alike(tmp_path, robot):
    rel_path, ee, locks = ERD[robot]
    urdf = ROBOTS / rel_path
    if not urdf.is_file():
        pytest.skip(f"example-robot-data has no {rel_path}")
    bare, mjcf = mujoco_route(urdf, tmp_path)
    _, a = convert(mjcf, ee, lock=list(locks))
    text = command.model_text(command.read_any(bare), ee, command.ConversionOptions(lock=list(locks)))[0]
    b = parse(tomllib.loads(text), src=str(bare))
    assert [j.name for j in a.joints] == [j.name for j in b.joints]
    assert [(j.limits.lower, j.limits.upper, j.limits.effort) for j in a.joints] == [
        (j.limits.lower, j.limits.upper, j.limits.effort) for j in b.joints
    ]
    A, B = MujocoQRM(a), MujocoQRM(b)
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(20):
        q = np.r_[rng.normal(0, 1, 6), rng.uniform(-3, 3, len(a.joints))]
        qd = rng.normal(0, 2, len(q))
        worst = max(
            worst,
            rel(A.mj_mass_matrix(q), B.mj_mass_matrix(q)),
            rel(A.mj_bias(q, qd), B.mj_bias(q, qd)),
            rel(A.end_effector(q), B.end_effector(q)),
        )
    print(f"\n{robot}: from-mjcf of MuJoCo's MJCF vs from-urdf: worst relative difference {worst:.1e}")
    assert worst <= TOL


# --- errors ----------------------------------------------------------------------------------


def _small(arm="", world=""):
    return f"""<mujoco model="small"><worldbody>{world}
      <body name="quad"><freejoint/><geom type="box" size="0.1 0.1 0.02" mass="1"/>
        <body name="l1" pos="0 0 -0.05"><joint name="j1" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>{arm}</body>
      </body></worldbody></mujoco>"""


ERRORS = {
    "ball joint on the arm": (
        _small(
            '<body name="l2" pos="0 0 -0.2"><joint name="wrist" type="ball"/><geom type="sphere" size="0.03"/></body>'
        ),
        "l2",
        "joint 'wrist' (ball, body 'l2'): unsupported (allowed: hinge, slide; the model file has no 3-DOF joint)",
    ),
    "two roots": (
        _small(world='<body name="other"><freejoint/><geom type="sphere" size="0.1"/></body>'),
        "l1",
        "<worldbody>: 2 bodies (other, quad) and body 'other' is free",
    ),
    "refused by MuJoCo": (
        _small("<bogus/>"),
        "l1",
        "MuJoCo refuses the file (XML Error: Schema violation: unrecognized element; Element 'bogus', line 4)",
    ),
    "missing end-effector body": (_small(), "gripper", "end-effector link 'gripper': no such link"),
    "no body": ("<mujoco><worldbody/></mujoco>", "l1", "<worldbody>: no body"),
}


@pytest.mark.parametrize("case", list(ERRORS))
def test_errors_are_one_line_naming_the_element(tmp_path, case):
    text, ee, needle = ERRORS[case]
    path = write(tmp_path, text, "ROBOT.xml")
    with pytest.raises(UrdfError) as e:
        mjcf_to_model_toml(path, ee)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: "), msg
    assert needle in msg, msg


def test_missing_file_and_missing_mujoco(tmp_path, monkeypatch):
    with pytest.raises(UrdfError, match=r"nowhere\.xml: no such file$"):
        read(tmp_path / "nowhere.xml")
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco -> ImportError
    with pytest.raises(UrdfError, match="reading an MJCF needs MuJoCo: pip install mujoco$"):
        read(write(tmp_path, _small()))


def test_cli(tmp_path):
    """`qrm derive from-mjcf`: the file, its notes on stdout, errors one line with exit 2."""
    src, out = write(tmp_path, RICH), tmp_path / "m.toml"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "qrm_toolchain",
            "derive",
            "from-mjcf",
            str(src),
            "--end-effector",
            "tool",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr

    def body(text):  # all but the provenance line (the command as typed)
        return [line for line in text.splitlines() if not line.startswith("# by `")]

    assert "# by `qrm derive from-mjcf " in out.read_text()
    assert body(out.read_text()) == body(mjcf_to_model_toml(src, "tool"))
    assert "note: prismatic joint 'slider' locked at 0.0 (default: off the arm)" in r.stdout
    assert r.stdout.endswith(f"wrote {out}\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "qrm_toolchain",
            "derive",
            "from-mjcf",
            str(src),
            "--end-effector",
            "nope",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "end-effector link 'nope'" in r.stderr
