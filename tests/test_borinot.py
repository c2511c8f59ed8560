"""Borinot, a real aerial manipulator (models/urdf/borinot_flying_arm_2.urdf, from
example-robot-data / PepMS/hidro_robots), through the whole toolchain.

* models/borinot.toml is a fresh conversion of the shipped URDF copy, and that copy has the
  physics of example-robot-data's file (only <visual>/<collision> removed).
* The model's total mass and hover thrust are the URDF's (its links' masses, read here
  with xml.etree, not by the converter), in the model file, in the generated code and in
  the force the closed loop applies at the end of pick-and-place.
* Both missions converge and their rotor commands stay feasible (0 <= w^2 <= w_max^2 at
  every step, no saturation count); without the observer they do not converge, and with
  Table I's attitude gains the first steps need a negative squared rotor speed.
"""

from __future__ import annotations

import math
import sysconfig
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.derive.urdf import urdf_to_model_toml
from qrm_toolchain.formats.model_file import parse
from qrm_toolchain.runtime.commands import model_summary
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.overrides import prepare
from qrm_toolchain.runtime.simulation.run import simulate

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "models" / "urdf" / "borinot_flying_arm_2.urdf"
ACT = ROOT / "models" / "urdf" / "borinot_actuators.toml"
TOML = ROOT / "models" / "borinot.toml"
EE = "flying_arm_2__ee"
SNAP = 1e-4
CMD = (
    "qrm derive from-urdf models/urdf/borinot_flying_arm_2.urdf --end-effector flying_arm_2__ee "
    "--actuators models/urdf/borinot_actuators.toml --snap-angles 1e-4 --out models/borinot.toml"
)
ERD = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix"
    / "share"
    / "example-robot-data"
    / "robots"
    / "borinot_description"
    / "urdf"
    / "borinot_flying_arm_2.urdf"
)
PS, PP = "borinot-point-stabilization", "borinot-pick-and-place"
G = 9.81


def urdf_mass(path: Path) -> float:
    """The sum of the URDF's link masses (every <link><inertial><mass value>)."""
    return sum(float(m.get("value")) for m in ET.parse(path).getroot().iterfind("link/inertial/mass"))


def model():
    return parse(tomllib.loads(TOML.read_text()), src=str(TOML))


# --- the model ---------------------------------------------------------------------------


def test_borinot_toml_is_a_fresh_conversion():
    fresh = urdf_to_model_toml(URDF, EE, actuators=ACT, snap_angles=SNAP)
    assert TOML.read_text() == fresh, f"models/borinot.toml is stale: regenerate it with\n  {CMD}"


def test_the_shipped_urdf_has_example_robot_datas_physics():
    """Converting the original file gives the same model (all but the header's sha256 line):
    removing the meshes changed no inertial, joint or limit."""
    if not ERD.is_file():
        pytest.skip(f"example-robot-data is not installed ({ERD}; pip install '.[dev]')")
    ours, theirs = (urdf_to_model_toml(p, EE, actuators=ACT, snap_angles=SNAP) for p in (URDF, ERD))
    assert ours.splitlines()[2:] == theirs.splitlines()[2:]
    assert not list(ET.parse(URDF).getroot().iter("visual")) and not list(ET.parse(URDF).getroot().iter("collision"))


def test_total_mass_and_hover_thrust_are_the_urdfs():
    m_urdf = urdf_mass(URDF)
    assert m_urdf == pytest.approx(2.647 + 0.14853845 + 0.115, rel=1e-15)
    mdl = model()
    total = mdl.mass + sum(j.link.mass for j in mdl.joints if j.link is not None)
    assert total == pytest.approx(m_urdf, rel=1e-14)
    assert mdl.gravity == G
    summary = "\n".join(model_summary(mdl))
    assert f"total mass: {m_urdf:g} kg; hover thrust m g = {m_urdf * G:.2f} N" in summary
    P = prepare(missions.load(PP))  # the generated code's system mass
    assert float(P.model.mass(P.plant_params)) == pytest.approx(m_urdf, rel=1e-14)
    # hover: 56 % of the rotor speed limit on the four stand-in rotors (borinot_actuators.toml)
    a = mdl.actuators
    w_hover = math.sqrt(m_urdf * G / (4 * a.thrust_coefficient))
    assert 0.5 < w_hover / a.max_rotor_speed < 0.6


def test_the_loop_holds_the_urdfs_weight():
    """At the end of pick-and-place (hovering at p5, CoM error 3e-8 m) the applied locked
    force plus the disturbance is the URDF's weight m g e3 (the thrust alone is m g e3 - tau_d)."""
    r = simulate(PP)
    assert np.linalg.norm(r["qd"][-1]) < 1e-6
    force = r["tau"][-1, :3] + r["tau_d"][-1]
    assert force == pytest.approx([0.0, 0.0, urdf_mass(URDF) * G], abs=1e-5)


# --- the missions --------------------------------------------------------------------------

# measured: point stabilization 5.5 mm (CoM 4.5 mm), pick-and-place 16.9 mm (CoM 3e-8 m);
# lowest rotor speed 890 / 456 rad/s, highest 1437 / 1771 of 2236 rad/s
LIMITS = {PS: dict(ee=0.015, com=0.015, w_min=300.0, w_max=0.75), PP: dict(ee=0.03, com=0.005, w_min=300.0, w_max=0.9)}


@pytest.mark.parametrize("name", [PS, PP])
def test_mission_converges_with_feasible_rotor_commands(name):
    lim = LIMITS[name]
    r = simulate(name)
    m = r.metrics
    mdl = model()
    assert m["status"] == "completed" and m["duration"] == missions.load(name).duration
    assert m["final_ee_error"] <= lim["ee"] and m["final_com_error"] <= lim["com"]
    assert np.abs(r["q"][-1, 6:] - r["zeta_ref"][-1, 3:]).max() <= 1e-3
    w2 = r["rotor_speed_sq"]
    assert m["min_rotor_speed_sq"] == w2.min() >= lim["w_min"] ** 2  # no rotor asked to turn backwards
    assert m["peak_rotor_speed"] <= lim["w_max"] * mdl.actuators.max_rotor_speed
    assert m["max_rotor_speed_limit"] == mdl.actuators.max_rotor_speed == 2236.0
    assert not r["limits"][:, 0].any() and not r["limits"][:, 1].any()  # rotors, joints never saturated
    assert m["peak_joint_torque"] <= 0.2 * min(mdl.joint_torque_limits)
    assert m["joint_limit_violations"] == []
    assert all(v for v in m["gain_conditions"].values() if isinstance(v, bool))


@pytest.mark.parametrize("name", [PS, PP])
def test_without_the_observer_the_disturbance_wins(name):
    """The thresholds have teeth: tau_hat = 0 leaves the scaled disturbance uncompensated."""
    assert simulate(name, observer=False).metrics["final_ee_error"] > 1.0


@pytest.mark.parametrize("name", [PS, PP])
def test_table_one_attitude_gains_ask_for_infeasible_rotor_speeds(name):
    """Why the missions scale Table I's attitude K_s_bar by Borinot's shape inertia: with
    5.7, 5.6, 5.6 on this vehicle the first step needs a negative squared rotor speed."""
    c = missions.load(name).controller
    table_one = replace(c, gains=replace(c.gains, K_s_bar=(5.7, 5.6, 5.6, *c.gains.K_s_bar[3:])))
    r = simulate(name, duration=0.1, controller=table_one)
    assert r.metrics["min_rotor_speed_sq"] < 0 and r["limits"][0, 0] > 0
    assert simulate(name, duration=0.1).metrics["min_rotor_speed_sq"] > 0


def test_missions_keep_borinots_joints_inside_their_limits_with_margin():
    """Both joints' URDF range is +-1.6708 rad: the initial angles and the references over
    the run stay >= 0.4 rad inside it (the runtime refuses a reference outside it)."""
    mdl = model()
    assert mdl.joint_names == ("flying_arm_2__j_bl_link1", "flying_arm_2__j_link1_link2")
    assert mdl.joint_position_limits == ((-1.6707963267948966, 1.6707963267948966),) * 2
    for name in (PS, PP):
        m = missions.load(name)
        assert Path(m.model).resolve() == TOML.resolve() and m.joint_names == mdl.joint_names
        for i, (lo, hi) in enumerate(mdl.joint_position_limits):
            values = [m.joints0[i]] + [v for _, v in missions.reference_range(m.shape_poly[1 + i], m.duration)]
            assert lo + 0.4 <= min(values) and max(values) <= hi - 0.4, (name, i, values)
