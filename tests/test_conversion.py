"""derive/conversion/: what a real robot description needs, checked against its own reader.

* Locking: a locked joint is the URDF at that angle (yourdfpy's forward kinematics at
  that configuration gives the same rigid bodies); joints off the arm (a second branch,
  gripper fingers, a mimic joint) are locked by default and said so.
* An end-effector point as an offset in a link's frame.
* Limits kept in the model file.
* Composition: an arm file under a vehicle file equals the one URDF holding both.
* Snapping: only on request beyond the doubles' own rounding, and reported.
* The property that let no real arm through: random rotations and axes, converted,
  always pass the generation-time verifier (the derivation and the structured forms
  agree exactly).
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
import yourdfpy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_urdf import _inertial, _joint, composite, model_bodies, rpy_robot, write, yourdfpy_bodies

from qrm_toolchain.derive.conversion import command
from qrm_toolchain.derive.conversion.tree import UrdfError, rpy_matrix
from qrm_toolchain.derive.urdf import urdf_to_model_toml
from qrm_toolchain.formats.model_file import parse

GRIPPER = (
    '<link name="palm">' + _inertial(0.08, "0 0 -0.01") + "</link>"
    '<link name="finger_a">' + _inertial(0.02, "0 0.01 -0.02") + "</link>"
    '<link name="finger_b">'
    + _inertial(0.02, "0 -0.01 -0.02")
    + "</link>"
    + _joint("wrist_roll", "revolute", "tip", "palm", "0 0 -0.02", "0 0 0.3", "0 0 1")
    + _joint("finger_a_joint", "prismatic", "palm", "finger_a", "0 0.02 -0.03", axis="0 1 0").replace(
        'lower="-3"', 'lower="0.01"'
    )
    + _joint(
        "finger_b_joint",
        "prismatic",
        "palm",
        "finger_b",
        "0 -0.02 -0.03",
        axis="0 -1 0",
        extra='<mimic joint="finger_a_joint" multiplier="1" offset="0.005"/>',
    )
)


def convert(path, ee="tip", **kw):
    text = urdf_to_model_toml(path, ee, **kw)
    return text, parse(tomllib.loads(text), src=str(path))


def _worst_against_yourdfpy(path, m, moving, fixed_cfg, ee_link, offset=(0.0, 0.0, 0.0), n=20):
    """The model's bodies and end effector at random angles of its joints against
    yourdfpy's FK at the same angles plus fixed_cfg for the locked joints."""
    u = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    rng = np.random.default_rng(3)
    root = u.base_link
    worst = 0.0
    for _ in range(n):
        theta = rng.uniform(-1.0, 1.0, len(moving))
        cfg = dict(zip(moving, theta)) | fixed_cfg
        bodies, ee = model_bodies(m, theta)
        ref = yourdfpy_bodies(u, cfg)
        mm, cm, Jm = composite(bodies)
        mr, cr, Jr = composite(ref)
        u.update_cfg(cfg)
        T = u.get_transform(ee_link, root)
        ee_ref = T[:3, :3] @ np.asarray(offset) + T[:3, 3]
        # The model's origin is the quadrotor CoM: compare differences to the system CoM.
        worst = max(
            worst,
            abs(mm - mr) / mr,
            np.abs((ee - cm) - (ee_ref - cr)).max() / 0.1,
            np.abs(Jm - Jr).max() / np.abs(Jr).max(),
        )
    return worst


def test_a_locked_joint_is_the_urdf_at_that_angle(tmp_path):
    path = write(tmp_path, rpy_robot())
    _, m = convert(path, lock=["j2=0.7"])
    assert [j.name for j in m.joints] == ["j1", "j3"]
    assert _worst_against_yourdfpy(path, m, ["j1", "j3"], {"j2": 0.7}, "tip") <= 1e-13


def test_joints_beyond_the_end_effector_are_locked_and_said_so(tmp_path, capsys):
    """A gripper past the tool: a revolute wrist, a prismatic finger whose limits exclude 0
    (locked at its lower limit) and a mimic finger (locked at its relation)."""
    path = write(tmp_path, rpy_robot(extra=GRIPPER))
    text, m = convert(path)
    assert [j.name for j in m.joints] == ["j1", "j2", "j3"]
    for needle in (
        "revolute joint 'wrist_roll' locked at 0.0 (default: off the arm)",
        "prismatic joint 'finger_a_joint' locked at 0.01 (default: off the arm)",
        "prismatic joint 'finger_b_joint' locked at 0.015 (its mimic relation)",
    ):
        assert f"# {needle}" in text
    fixed = {"wrist_roll": 0.0, "finger_a_joint": 0.01, "finger_b_joint": 0.015}
    assert _worst_against_yourdfpy(path, m, ["j1", "j2", "j3"], fixed, "tip") <= 1e-13
    # The command says it too, one note per lock.
    assert command.main(command.read_any, path, "tip", tmp_path / "m.toml") == 0
    out = capsys.readouterr().out
    assert out.count("note: ") == 3 and out.endswith(f"wrote {tmp_path / 'm.toml'}\n")


def test_truncating_an_arm_locks_its_outer_joints(tmp_path):
    """--end-effector inside the arm: the joints past it are locked at 0, and their links
    ride on the last joint kept."""
    path = write(tmp_path, rpy_robot())
    _, m = convert(path, "l3")
    assert [j.name for j in m.joints] == ["j1", "j2"]
    assert _worst_against_yourdfpy(path, m, ["j1", "j2"], {"j3": 0.0}, "l3") <= 1e-13


def test_an_end_effector_point_in_a_links_frame(tmp_path):
    path = write(tmp_path, rpy_robot())
    off = (0.03, -0.02, 0.11)
    _, m = convert(path, "l4:0.03,-0.02,0.11")
    assert _worst_against_yourdfpy(path, m, ["j1", "j2", "j3"], {}, "l4", offset=off) <= 1e-13


def test_limits_are_kept(tmp_path):
    text, m = convert(write(tmp_path, rpy_robot()))
    lim = m.joints[0].limits
    assert (lim.lower, lim.upper, lim.effort, lim.velocity) == (-3.0, 3.0, 5.0, 5.0)
    assert m.joints[1].limits is None  # continuous, no <limit>
    cont = rpy_robot().replace(
        'type="continuous">', 'type="continuous"><limit lower="-1" upper="1" effort="2" velocity="4"/>', 1
    )
    _, m = convert(write(tmp_path, cont, "cont.urdf"))
    lim = m.joints[1].limits
    assert (lim.lower, lim.upper, lim.effort, lim.velocity) == (None, None, 2.0, 4.0)  # no range when continuous


def test_an_arm_file_under_a_vehicle_file_is_the_one_urdf_of_both(tmp_path):
    """Split rpy_robot at its first joint into a vehicle file and an arm file, compose them
    with --base and --mount: the model file is the one-URDF conversion's, to rounding."""
    whole = write(tmp_path, rpy_robot(), "whole.urdf")
    _, ref = convert(whole)
    vehicle = write(
        tmp_path,
        f"""<robot name="vehicle">
      <link name="body">{
            _inertial(2.0, "0.01 -0.02 0.03", "0.1 -0.2 0.3", (0.021, 0.025, 0.04, 0.001, -0.0005, 0.0007))
        }</link>
      <link name="battery">{_inertial(0.4, "0.01 0 0", "0.2 0 0", (0.0004, 0.0006, 0.0007, 0, 0, 0))}</link>
      <link name="strap">{_inertial(0.03, "0 0.02 0", "0 0 0.9", (0.00001, 0.00002, 0.00002, 0, 0, 0))}</link>
      {_joint("battery_mount", "fixed", "body", "battery", "0.05 0 0.04", "0 0 0.7")}
      {_joint("strap_mount", "fixed", "battery", "strap", "0 0.03 0", "0.3 0 0")}
    </robot>""",
        "vehicle.urdf",
    )
    arm_text = rpy_robot().replace('<link name="body">', '<link name="body_dropped">')
    arm_text = arm_text.split("\n")
    keep = [ln for ln in arm_text if not any(k in ln for k in ("battery", "strap", "body_dropped"))]
    arm_text = "\n".join(keep).replace('<parent link="body"/>', '<parent link="arm_base"/>')
    arm_text = arm_text.replace('<robot name="rpy-robot">', '<robot name="rpy-robot"><link name="arm_base"/>')
    arm = write(tmp_path, arm_text, "arm.urdf")
    _, m = convert(arm, base=vehicle, mount="0 0 0")
    assert m.mass == pytest.approx(ref.mass, rel=1e-15)
    for a, b in zip(m.joints, ref.joints):
        assert np.allclose(a.axis, b.axis, atol=1e-15) and np.allclose(a.origin, b.origin, atol=1e-15)
        assert np.allclose(a.link.inertia, b.link.inertia, atol=1e-15) and np.allclose(
            a.link.com, b.link.com, atol=1e-15
        )
    assert np.allclose(m.mount, ref.mount, atol=1e-15) and np.allclose(m.end_effector, ref.end_effector, atol=1e-15)
    # A vehicle given as numbers, the arm mounted 5 cm below and turned about z.
    _, m2 = convert(arm, base_mass=2.0, base_inertia="0.02 0.02 0.03", mount="0 0 -0.05 0 0 1.5707963267948966")
    # j1's origin (0, 0.02, -0.08) in the arm root, turned by Rz(pi/2), 5 cm down; the vehicle's CoM at 0.
    assert m2.mass == 2.0 and np.allclose(m2.mount, (-0.02, 0.0, -0.13), rtol=0, atol=1e-16)
    # j1's axis: the URDF's z turned by j1's rpy, then by the mount's Rz(pi/2).
    want = rpy_matrix(0, 0, np.pi / 2) @ rpy_matrix(0.3, 0.1, -0.4) @ [0, 0, 1]
    assert np.allclose(m2.joints[0].axis, want, rtol=0, atol=1e-15)


def test_snapping_is_asked_for_and_reported(tmp_path):
    """An author's rounded pi/2 (1.5708) stays what the file says unless --snap-angles asks;
    the doubles of exact multiples of pi/2 are always exact."""
    text = rpy_robot().replace('rpy="0 0.4 0"', 'rpy="0 1.5708 0"')
    path = write(tmp_path, text)
    plain, m = convert(path)
    assert "made exact" not in plain
    snapped, ms = convert(path, snap_angles=1e-4)
    assert "fixed rotations made exact (--snap-angles 0.0001): joint 'bracket_mount' <origin>" in snapped
    assert not np.allclose(m.joints[1].axis, ms.joints[1].axis, atol=1e-7)
    exact = write(tmp_path, rpy_robot().replace('rpy="0 0.4 0"', 'rpy="0 1.5707963267948966 0"'), "exact.urdf")
    t, _ = convert(exact)
    assert "made exact" not in t  # the double's own rounding is cleaned silently: no author's number moved


angles = st.floats(min_value=-np.pi, max_value=np.pi, allow_nan=False)
directions = st.tuples(*[st.floats(min_value=-1, max_value=1, allow_nan=False)] * 3).filter(
    lambda v: np.linalg.norm(v) > 0.1
)


@given(st.tuples(angles, angles, angles), st.tuples(angles, angles, angles), directions, directions, st.booleans())
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_random_rotations_and_axes_pass_the_verifier(tmp_path, rpy1, rpy2, a1, a2, quantized):
    """Any rotations and axes through from-urdf: the generated kernels equal the
    derivation exactly (derive/codegen/verify.py), as derive generate checks."""
    from qrm_toolchain.derive.codegen import verify
    from qrm_toolchain.derive.codegen.kernels import build_kernels
    from qrm_toolchain.derive.codegen.lowering import lower

    if quantized:  # the doubles of multiples of pi/2 (sin pi = 1.2e-16 noise)
        rpy1 = tuple(round(x / (np.pi / 2)) * (np.pi / 2) for x in rpy1)
    fmt = " ".join
    text = f"""<robot name="rand">
      <link name="body">{_inertial(1.5, I=(0.02, 0.02, 0.03, 0, 0, 0))}</link>
      <link name="l1"/>
      <link name="l2">{_inertial(0.3, "0.01 0 -0.1", fmt(map(repr, rpy2)))}</link>
      {_joint("j1", "revolute", "body", "l1", "0 0 0", fmt(map(repr, rpy1)), fmt(map(repr, a1)))}
      {_joint("j2", "revolute", "l1", "l2", "0 0 0", fmt(map(repr, rpy2)), fmt(map(repr, a2)))}
    </robot>"""
    path = write(tmp_path, text, "rand.urdf")
    try:
        _, m = convert(path, "l2")
    except UrdfError as e:
        assert "inertia" in str(e)  # a degenerate draw; nothing to derive
        return
    if abs(np.dot(m.joints[0].axis, m.joints[1].axis)) > 0.999:
        return  # parallel axes at a common point: M is singular
    verify.check(m, [lower(k) for k in build_kernels(m)])


def test_snapping_rounded_quarter_turns_beside_a_real_tilt(tmp_path):
    """rpy = (1.5708, 0.4, -3.1416): the rounded quarter and half turns are snapped one by
    one (the 0.4 rad tilt is kept): the model equals the one with exact pi/2 and pi."""
    rounded = write(tmp_path, rpy_robot().replace('rpy="0 0.4 0"', 'rpy="1.5708 0.4 -3.1416"'), "r.urdf")
    exact = write(tmp_path, rpy_robot().replace('rpy="0 0.4 0"', f'rpy="{np.pi / 2!r} 0.4 {-np.pi!r}"'), "e.urdf")
    text, m = convert(rounded, snap_angles=1e-4)
    assert "joint 'bracket_mount' <origin> (its rpy angles)" in text
    _, ref = convert(exact)
    for a, b in zip(m.joints, ref.joints):
        assert np.allclose(a.axis, b.axis, rtol=0, atol=1e-15)
        assert np.allclose(a.origin, b.origin, rtol=0, atol=1e-16)
    _, plain = convert(rounded)
    assert not np.allclose(plain.joints[1].axis, ref.joints[1].axis, rtol=0, atol=1e-6)


def test_composition_keeps_links_and_joints_apart_and_prefixes_clashes(tmp_path):
    """A URDF may name a joint like a link (Unitree Z1's 'gripperStator'); an arm name the
    vehicle uses is prefixed arm_ and said so."""
    arm = write(
        tmp_path,
        f"""<robot name="a">
      <link name="quadrotor"/>
      <link name="tip">{_inertial(0.2, "0 0 -0.1")}</link>
      {_joint("tip", "revolute", "quadrotor", "tip", "0 0 -0.02", axis="0 1 0")}
    </robot>""",
        "arm.urdf",
    )
    text, m = convert(arm, base_mass=1.5, base_inertia="0.02 0.02 0.03", mount="0 0 -0.1")
    assert "names of the arm that the vehicle uses, prefixed: 'quadrotor' -> 'arm_quadrotor'" in text
    assert [j.name for j in m.joints] == ["tip"] and m.mass == 1.5
    assert np.allclose(m.mount, (0.0, 0.0, -0.12), rtol=0, atol=1e-16)


@pytest.mark.parametrize("bad", ["&#10;", "&#13;", "\x7f", "&#10;[quadrotor]&#10;mass = 50.0&#10;#"])
def test_names_from_the_description_never_become_toml(tmp_path, bad):
    """A newline, CR or DEL in a robot, link or joint name (a crafted URDF): the model file
    is the same model as without it, and parses; the names reach comments as printable
    ASCII only."""
    clean = rpy_robot()
    text = (
        clean.replace('<robot name="rpy-robot">', f'<robot name="rpy{bad}robot">')
        .replace('name="battery"', f'name="bat{bad}tery"')
        .replace('link="battery"', f'link="bat{bad}tery"')
        .replace('name="camera_mount"', f'name="camera{bad}mount"')
    )
    tainted, m = convert(write(tmp_path, text, "tainted.urdf"))
    _, ref = convert(write(tmp_path, clean, "clean.urdf"))
    doc = tomllib.loads(tainted)
    assert set(doc) == {"name", "gravity", "quadrotor", "arm", "actuators"}
    assert set(doc["quadrotor"]) == {"mass", "inertia"} and m.mass == ref.mass
    assert (m.inertia, m.joints, m.mount) == (ref.inertia, ref.joints, ref.mount)
    assert all(0x20 <= ord(c) < 0x7F for line in tainted.splitlines() for c in line)


def test_the_converter_refuses_what_the_model_file_refuses(tmp_path):
    """A link mass of 1e-12 kg converts to a file `qrm model` would refuse: refused here,
    naming the rule, and nothing is written."""
    text = rpy_robot().replace('<mass value="0.25"/>', '<mass value="1e-12"/>')
    out = tmp_path / "m.toml"
    with pytest.raises(UrdfError, match=r"link\.mass = 1e-12: must be in \[1e-09"):
        command.main(command.read_any, write(tmp_path, text), "tip", out)
    assert not out.exists()


def test_a_deep_actuators_file_is_one_line(tmp_path):
    act = tmp_path / "a.toml"
    act.write_text("x = " + "[\n" * 50000 + "]\n" * 50000)  # short lines, 50,000 deep
    with pytest.raises(UrdfError, match=r"a\.toml: not valid TOML \(.*nested too deeply") as e:
        convert(write(tmp_path, rpy_robot()), actuators=act)
    assert "\n" not in str(e.value)
