"""from-urdf on real published descriptions, checked against Pinocchio's own URDF parser.

Two routes from the same URDF to the same numbers, sharing nothing but the file:

    URDF --(qrm derive from-urdf: derive/urdf.py, derive/conversion/)--> model file
         --(MuJoCo, built from the model file by runtime/export/mjcf.py; tests/mujoco_plant.py)--> numbers
    URDF --(Pinocchio's URDF parser, buildModelFromXML with a free-flyer root)--> numbers

The arms are example-robot-data's (the `dev` extra): UR5, Franka Panda (7 joints), Unitree
Z1, Kinova j2s6s200, SO-101, each hung under a quadrotor (``--base-mass 2.0 --base-inertia
'0.02 0.02 0.04' --mount '0 0 -0.05 pi 0 0'``: the arm hanging down), in full and truncated
after its 2nd and 3rd joint (the end effector a point of that link: ``LINK:x,y,z``); and the
aerial manipulator Borinot, whose URDF's root is the vehicle, plain and with ``--snap-angles
1e-4`` (its rpy are rounded pi/2s: 1.5708, 3.1416).  Pinocchio reads the composite: the arm's
URDF with a root link ``quadrotor`` of the same mass and inertia and a fixed joint ``mount``
of the same pose (for a snapped conversion, the URDF with those rpy made exact); joints off
the arm are locked (``buildReducedModel``) at the values the converter documents, computed
here from the URDF: 0 clipped into the joint's limits, a mimic joint at its relation.

Coordinates.  Ours: q = [x, y, z, roll, pitch, yaw, theta..], the position of the quadrotor
body's CoM (the root link and the links fixed to it), R0 = Rz(yaw) Ry(pitch) Rx(roll) the
root link's orientation.  Pinocchio's free flyer: the root link frame's origin o and
orientation (a quaternion), and v = [R0^T o', w, theta'] with w the body angular velocity.
With c the root body's CoM in the root link frame (Pinocchio's merged inertia of joint 1)
and E the ZYX Euler-rate map (w = E(roll, pitch) phi'):

    o = p - R0 c,   v = J(q) q' with J = [[R0^T, [c]x E, 0], [0, E, 0], [0, 0, I]],
    v' = J q'' + b,  b = [-w x (R0^T p') + c x (E' phi'), E' phi', 0],

so (Lagrange's equations are coordinate-free) M = J^T M_pin J, bias = J^T (M_pin b + nle),
q'' = J^-1 (aba(J^-T tau) - b), and the end effector and system CoM are points.  Each
comparison is the worst relative difference max|ours - theirs| / max|theirs| over random
states; the tolerance is 1e-9.

Part 1 also checks the joint names, limits and total mass against Pinocchio's, and that the
comparison sees Borinot's rounded right angles (snapped model vs the URDF as written: ~1e-6).
z1.urdf names a link and a joint alike ('gripperStator': URDF's links and joints are
separate name spaces).

Part 2 does the same for the GENERATED model (``runtime.load_model(model=FILE)``: derived,
verified, generated and compiled into a temporary cache, timed) of the 2-joint UR5 and Z1, of
Borinot and of the full UR5 (snapped: its 1.570796325 rad is 2e-9 from pi/2), against
Pinocchio directly (pytest -s prints each load_model's time).
"""

from __future__ import annotations

import math
import re
import sysconfig
import time
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mujoco_plant import MujocoQRM

from qrm_toolchain.derive.urdf import urdf_to_model_toml
from qrm_toolchain.formats.model_file import parse

TOL = 1e-9
ROBOTS = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
if not ROBOTS.is_dir():
    pytest.skip(f"example-robot-data is not installed ({ROBOTS}; pip install '.[dev]')", allow_module_level=True)

BASE_MASS, BASE_INERTIA = 2.0, (0.02, 0.02, 0.04)
MOUNT = (0.0, 0.0, -0.05, math.pi, 0.0, 0.0)
QUAD = dict(base_mass=BASE_MASS, base_inertia=" ".join(map(repr, BASE_INERTIA)), mount=" ".join(map(repr, MOUNT)))


# --- the robots ----------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    urdf: str  # under ROBOTS
    end_effector: str  # LINK or LINK:x,y,z
    joints: int  # the arm's revolute joints
    mounted: bool = True  # under the quadrotor of QUAD (else the URDF's root is the vehicle)
    options: dict = field(default_factory=dict)


UR5 = "ur_description/urdf/ur5_robot.urdf"
PANDA = "panda_description/urdf/panda.urdf"
Z1 = "z1_description/urdf/z1.urdf"
KINOVA = "kinova_description/robots/kinova.urdf"
SO101 = "so_arm_description/urdf/so101.urdf"
BORINOT = "borinot_description/urdf/borinot_flying_arm_2.urdf"

CASES = {
    "ur5": Case(UR5, "tool0", 6),
    "ur5-2": Case(UR5, "upper_arm_link:0.2,0.01,-0.03", 2),
    "ur5-3": Case(UR5, "forearm_link:0.1,-0.02,0.05", 3),
    "panda": Case(PANDA, "panda_hand", 7),
    "panda-2": Case(PANDA, "panda_link2:0.02,-0.1,0.03", 2),
    "panda-3": Case(PANDA, "panda_link3:0.05,0.02,-0.1", 3),
    "panda-locked": Case(
        PANDA, "panda_hand_tcp", 6, options=dict(lock=["panda_joint7=0.3", "panda_finger_joint1=0.02"])
    ),
    "z1": Case(Z1, "link06", 6),
    "z1-2": Case(Z1, "link02:0.1,0.02,-0.01", 2),
    "z1-3": Case(Z1, "link03:0.15,0.0,0.04", 3),
    "kinova": Case(KINOVA, "j2s6s200_end_effector", 6),
    "kinova-2": Case(KINOVA, "j2s6s200_link_2:0.1,0.2,-0.03", 2),
    "kinova-3": Case(KINOVA, "j2s6s200_link_3:0.02,0.1,0.2", 3),
    "so101": Case(SO101, "gripper_frame_link", 5),
    "so101-2": Case(SO101, "upper_arm_link:0.05,0.01,0.02", 2),
    "so101-3": Case(SO101, "lower_arm_link:0.04,-0.02,0.01", 3),
    "borinot": Case(BORINOT, "flying_arm_2__ee", 2, mounted=False),
    "borinot-snapped": Case(BORINOT, "flying_arm_2__ee", 2, mounted=False, options=dict(snap_angles=1e-4)),
}


def urdf_text(case: Case) -> str:
    return (ROBOTS / case.urdf).read_text()


def convert(case: Case, tmp_path: Path) -> tuple[Path, object]:
    """(the model file, its Model) by from-urdf of the case's URDF."""
    src = tmp_path / Path(case.urdf).name
    src.write_text(urdf_text(case))
    options = dict(QUAD, **case.options) if case.mounted else dict(case.options)
    text = urdf_to_model_toml(src, case.end_effector, **options)
    out = tmp_path / f"{src.stem}.toml"
    out.write_text(text)
    return out, parse(tomllib.loads(text), src=str(out))


# --- Pinocchio's side ----------------------------------------------------------------


def _snap_rpy(text: str, tol: float) -> str:
    """Every rpy angle within tol of a multiple of pi/2 made that multiple (what
    --snap-angles does to these files' fixed rotations, written independently)."""

    def one(x):
        k = round(float(x) / (math.pi / 2))
        return repr(k * math.pi / 2) if abs(float(x) - k * math.pi / 2) <= tol else x

    def attr(m):
        return f'rpy="{" ".join(one(x) for x in m.group(1).split())}"'

    return re.sub(r'rpy="([^"]*)"', attr, text)


def composite_urdf(case: Case) -> str:
    """The URDF Pinocchio reads: the arm under the quadrotor link, or the URDF itself;
    visuals and collisions dropped (meshes are not needed)."""
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", urdf_text(case), flags=re.S)
    snap = case.options.get("snap_angles")
    if snap:
        text = _snap_rpy(text, snap)
    robot = ET.fromstring(text.encode())
    children = {j.find("child").get("link") for j in robot.findall("joint")}
    root = next(ln.get("name") for ln in robot.findall("link") if ln.get("name") not in children)
    if not case.mounted:
        return text
    ixx, iyy, izz = BASE_INERTIA
    x, y, z, r, p, yaw = MOUNT
    quad = (
        f'<link name="quadrotor"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{BASE_MASS!r}"/>'
        f'<inertia ixx="{ixx!r}" iyy="{iyy!r}" izz="{izz!r}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        f'<joint name="mount" type="fixed"><parent link="quadrotor"/><child link="{root}"/>'
        f'<origin xyz="{x!r} {y!r} {z!r}" rpy="{r!r} {p!r} {yaw!r}"/></joint>'
    )
    return re.sub(r"(<robot\b[^>]*>)", lambda m: m.group(1) + quad, text, count=1)


def lock_values(text: str, keep: set, explicit: dict) -> dict:
    """The values of the joints off the arm, from the URDF: ``explicit``, else 0 clipped
    into the joint's limits (continuous: 0), a mimic joint at multiplier * value + offset."""
    joints = {j.get("name"): j for j in ET.fromstring(text.encode()).findall("joint")}
    out = dict(explicit)

    def value(name):
        if name in out:
            return out[name]
        j = joints[name]
        mimic = j.find("mimic")
        if mimic is not None:
            v = float(mimic.get("multiplier", 1)) * value(mimic.get("joint")) + float(mimic.get("offset", 0))
        else:
            v, lim = 0.0, j.find("limit")
            if j.get("type") != "continuous" and lim is not None:
                v = min(max(v, float(lim.get("lower", 0))), float(lim.get("upper", 0)))
        out[name] = v
        return v

    for name, j in joints.items():
        if j.get("type") in ("revolute", "continuous", "prismatic") and name not in keep:
            value(name)
    return out


def _set(model, q, jid, value):
    jm = model.joints[jid]
    if jm.nq == 1:
        q[jm.idx_q] = value
    else:  # a continuous joint: (cos, sin)
        assert jm.nq == 2, jm
        q[jm.idx_q : jm.idx_q + 2] = math.cos(value), math.sin(value)


class PinocchioRef:
    """Pinocchio's model of the composite URDF in OUR coordinates (the module docstring)."""

    def __init__(self, case: Case):
        text = composite_urdf(case)
        full = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        link, _, off = case.end_effector.partition(":")
        self.offset = np.array([float(v) for v in off.split(",")]) if off else np.zeros(3)
        fid = full.getFrameId(link, pin.FrameType.BODY)
        assert fid < len(full.frames), link
        chain, jid = [], full.frames[fid].parentJoint
        while jid > 1:
            chain.append(full.names[jid])
            jid = full.parents[jid]
        assert jid == 1, "the free flyer is the chain's root"
        explicit = dict((s.split("=")[0], float(s.split("=")[1])) for s in case.options.get("lock", ()))
        self.chain = [n for n in chain[::-1] if n not in explicit]  # --lock can fix a joint of the path
        self.locks = lock_values(text, set(chain), explicit)
        q_ref = pin.neutral(full)
        ids = []
        for name, v in self.locks.items():
            jid = full.getJointId(name)
            _set(full, q_ref, jid, v)
            ids.append(jid)
        self.model = pin.buildReducedModel(full, ids, q_ref) if ids else full
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(link, pin.FrameType.BODY)
        assert [self.model.names[i] for i in range(2, self.model.njoints)] == self.chain
        assert self.model.nv == 6 + len(self.chain)
        self.c = self.model.inertias[1].lever.copy()  # the root body's CoM, root link frame
        self.mass = sum(self.model.inertias[i].mass for i in range(1, self.model.njoints))

    def limits(self) -> list:
        """The arm's joint limits as the model file has them (a continuous joint: no range)."""
        from qrm_toolchain.formats.model_file import JointLimits

        out, md = [], self.model
        for k in range(2, md.njoints):
            jm = md.joints[k]
            lo, hi = (None, None) if jm.nq == 2 else (md.lowerPositionLimit[jm.idx_q], md.upperPositionLimit[jm.idx_q])
            out.append(
                JointLimits(lower=lo, upper=hi, effort=md.effortLimit[jm.idx_v], velocity=md.velocityLimit[jm.idx_v])
            )
        return out

    # the change of coordinates
    def config(self, q) -> np.ndarray:
        R = pin.rpy.rpyToMatrix(*q[3:6])
        out = pin.neutral(self.model)
        out[:3] = q[:3] - R @ self.c
        out[3:7] = pin.Quaternion(R).coeffs()
        for k, th in enumerate(q[6:]):
            _set(self.model, out, k + 2, th)
        return out

    @staticmethod
    def _E(r, p):
        sr, cr, sp, cp = math.sin(r), math.cos(r), math.sin(p), math.cos(p)
        E = np.array([[1, 0, -sp], [0, cr, sr * cp], [0, -sr, cr * cp]])
        dE_dr = np.array([[0, 0, 0], [0, -sr, cr * cp], [0, -cr, -sr * cp]])
        dE_dp = np.array([[0, 0, -cp], [0, 0, -sr * sp], [0, 0, -cr * sp]])
        return E, dE_dr, dE_dp

    def J(self, q) -> np.ndarray:
        n = len(q)
        R = pin.rpy.rpyToMatrix(*q[3:6])
        E = self._E(q[3], q[4])[0]
        out = np.zeros((n, n))
        out[:3, :3] = R.T
        out[:3, 3:6] = pin.skew(self.c) @ E
        out[3:6, 3:6] = E
        out[6:, 6:] = np.eye(n - 6)
        return out

    def b(self, q, qd) -> np.ndarray:
        R = pin.rpy.rpyToMatrix(*q[3:6])
        E, dE_dr, dE_dp = self._E(q[3], q[4])
        w = E @ qd[3:6]
        Ed = (dE_dr * qd[3] + dE_dp * qd[4]) @ qd[3:6]
        out = np.zeros(len(q))
        out[:3] = -np.cross(w, R.T @ qd[:3]) + np.cross(self.c, Ed)
        out[3:6] = Ed
        return out

    # our quantities, through Pinocchio
    def mass_matrix(self, q) -> np.ndarray:
        Mp = pin.crba(self.model, self.data, self.config(q))
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        J = self.J(q)
        return J.T @ Mp @ J

    def bias(self, q, qd) -> np.ndarray:
        qp, J = self.config(q), self.J(q)
        Mp = pin.crba(self.model, self.data, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        nle = pin.nonLinearEffects(self.model, self.data, qp, J @ qd)
        return J.T @ (Mp @ self.b(q, qd) + nle)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        J = self.J(q)
        a = pin.aba(self.model, self.data, self.config(q), J @ qd, np.linalg.solve(J.T, tau))
        return np.linalg.solve(J, a - self.b(q, qd))

    def end_effector(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, self.config(q))
        return self.data.oMf[self.fid].act(self.offset)

    def system_com(self, q) -> np.ndarray:
        return pin.centerOfMass(self.model, self.data, self.config(q)).copy()


# --- the comparison ------------------------------------------------------------------


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def states(ref: PinocchioRef, n: int, seed: int):
    """n random (q, qd, tau): attitude away from pitch = +-pi/2 (where Euler rates are
    singular), joint angles inside the joints' limits."""
    rng = np.random.default_rng(seed)
    lo = np.array([ref.model.lowerPositionLimit[ref.model.joints[k].idx_q] for k in range(2, ref.model.njoints)])
    hi = np.array([ref.model.upperPositionLimit[ref.model.joints[k].idx_q] for k in range(2, ref.model.njoints)])
    for k in range(2, ref.model.njoints):  # continuous joints: (cos, sin) limits
        if ref.model.joints[k].nq == 2:
            lo[k - 2], hi[k - 2] = -math.pi, math.pi
    for _ in range(n):
        q = np.r_[rng.normal(0, 1, 3), rng.uniform(-1.2, 1.2, 2), rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)]
        qd = rng.normal(0, 1.5, len(q))
        tau = rng.normal(0, 5, len(q))
        yield q, qd, tau


QUANTITIES = ("M", "bias", "forward dynamics", "end effector", "system CoM")


def compare(ours, ref: PinocchioRef, n=10, seed=0) -> dict:
    """Worst relative differences of ``ours`` (an object with mass_matrix, bias,
    forward_dynamics, end_effector, system_com in our coordinates) against Pinocchio."""
    worst = dict.fromkeys(QUANTITIES, 0.0)
    for q, qd, tau in states(ref, n, seed):
        for k, a, b in (
            ("M", ours.mass_matrix(q), ref.mass_matrix(q)),
            ("bias", ours.bias(q, qd), ref.bias(q, qd)),
            ("forward dynamics", ours.forward_dynamics(q, qd, tau), ref.forward_dynamics(q, qd, tau)),
            ("end effector", ours.end_effector(q), ref.end_effector(q)),
            ("system CoM", ours.system_com(q), ref.system_com(q)),
        ):
            worst[k] = max(worst[k], rel(a, b))
    return worst


class MujocoOurs:
    """The model file's numbers by MuJoCo (tests/mujoco_plant.py), under the names above."""

    def __init__(self, model):
        self.plant = MujocoQRM(model)
        self.mass_matrix = self.plant.mj_mass_matrix
        self.bias = self.plant.mj_bias
        self.forward_dynamics = self.plant.mj_forward_dynamics
        self.end_effector = self.plant.end_effector
        self.system_com = self.plant.system_com


def _line(name, worst):
    return f"{name:16s} " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())


# --- part 1: the model file (MuJoCo) against Pinocchio, every case ---------------------


@pytest.mark.parametrize("name", list(CASES))
def test_model_file_against_pinocchio(tmp_path, name):
    case = CASES[name]
    _, m = convert(case, tmp_path)
    ref = PinocchioRef(case)
    assert len(m.joints) == case.joints == len(ref.chain)
    assert [j.name for j in m.joints] == ref.chain
    total = m.mass + sum(j.link.mass for j in m.joints if j.link is not None)
    assert abs(total - ref.mass) <= TOL * ref.mass
    assert [j.limits for j in m.joints] == ref.limits()
    worst = compare(MujocoOurs(m), ref)
    print(f"\n{_line(name, worst)}")
    assert max(worst.values()) <= TOL, worst


def test_the_comparison_sees_a_rounded_right_angle(tmp_path):
    """Borinot's rpy 1.5708 and 3.1416 are 4e-6 and 7e-6 rad from pi/2 and pi: the snapped
    model file against Pinocchio of the URDF as written differs far above the tolerance."""
    _, m = convert(CASES["borinot-snapped"], tmp_path)
    worst = compare(MujocoOurs(m), PinocchioRef(CASES["borinot"]))
    print(f"\n{_line('snapped vs plain', worst)}")
    assert min(worst.values()) > 100 * TOL, worst


# --- part 2: the generated model against Pinocchio ----------------------------------------

GENERATED = {
    "ur5-2": CASES["ur5-2"],
    "z1-2": CASES["z1-2"],
    "borinot": CASES["borinot"],
    "ur5-snapped": Case(UR5, "tool0", 6, options=dict(snap_angles=1e-8)),
}
# load_model, measured on a 2-core machine: 8-14 s for the 2-joint ones, 64-73 s for the UR5
# (the fastest 6-joint arm: Z1 77 s, Kinova 85 s).


@pytest.mark.parametrize("name", list(GENERATED))
def test_generated_model_against_pinocchio(tmp_path, monkeypatch, name):
    from qrm_toolchain.runtime import load_model

    case = GENERATED[name]
    path, m = convert(case, tmp_path)
    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cache"))  # derived and compiled afresh
    t0 = time.perf_counter()
    model = load_model(model=path)
    seconds = time.perf_counter() - t0
    ref = PinocchioRef(case)
    assert model.nq == 6 + case.joints and list(model.joint_names) == [j.name for j in m.joints] == ref.chain
    worst = compare(model, ref, n=20, seed=1)
    print(f"\n{_line(name, worst)}; load_model {seconds:.1f} s")
    assert max(worst.values()) <= TOL, worst
