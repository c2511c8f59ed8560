"""Actuator limits and state checks: saturation really clips and is logged, the
vertical floor keeps the desired attitude defined, non-finite inputs are named where
they appear, the Euler singularity is flagged, and the observer removes the
steady-state offset that the same loop without it keeps (docs/robustness.md)."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.control import laws as C
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.run import simulate
from qrm_toolchain.runtime.sweep.one_run import crash_reason, row_metrics
from qrm_toolchain.runtime.sweep.spec import Success

PP = missions.load("pick-and-place")
PS = missions.load("point-stabilization")
ACT = model_file.load().actuators


def _with(m, **kw):
    return dataclasses.replace(m, controller=dataclasses.replace(m.controller, **kw))


@pytest.fixture(scope="module")
def pp_runs():
    """Pick-and-place's first second (peak rotor speed 2696 > 2000 rad/s), both ways."""
    return (simulate(PP, duration=1.0), simulate(_with(PP, saturation=True), duration=1.0))


def test_rotor_limit_exceeded_without_saturation_is_logged(pp_runs):
    off, _ = pp_runs
    assert off["rotor_speed"].max() > 1.2 * ACT.max_rotor_speed
    over = (off["rotor_speed_sq"] > ACT.max_rotor_speed**2).sum(axis=1) + (off["rotor_speed_sq"] < 0).sum(axis=1)
    assert np.array_equal(off["limits"][:, 0], over)  # the counter counts what it says


def test_saturation_clips_rotor_speeds_and_thrust_follows(pp_runs):
    _, on = pp_runs
    w2 = on["rotor_speed_sq"]
    assert w2.min() >= 0 and np.sqrt(w2.max()) <= ACT.max_rotor_speed * (1 + 1e-12)
    assert on["limits"][:, 0].max() >= 1  # it was active, and logged
    # The applied thrust is the mixer of the clipped rotor speeds (Remark 2), and the
    # plant got that thrust along R0 e3.
    assert np.allclose(on["thrust"], ACT.thrust_coefficient * w2.sum(axis=1), rtol=1e-10)
    assert np.allclose(np.linalg.norm(on["tau"][:, 0:3], axis=1), np.abs(on["thrust"]), rtol=1e-9)
    assert on.metrics["status"] == "completed"


def test_joint_torque_limit_clips_and_logs():
    weak = dataclasses.replace(model_file.load(), actuators=dataclasses.replace(ACT, max_joint_torque=0.05))
    r = simulate(_with(PS, saturation=True), duration=0.3, params=weak)
    assert np.abs(r["tau"][:, 6:8]).max() <= 0.05 + 1e-15
    assert r["limits"][:, 1].max() >= 1


def limited(model=None, **per_joint):
    """The model (default: the paper's) with [arm.joints.limits] on the joints named."""
    model = model or model_file.load()
    return dataclasses.replace(
        model,
        joints=tuple(
            dataclasses.replace(j, limits=model_file.JointLimits(**per_joint[j.name])) if j.name in per_joint else j
            for j in model.joints
        ),
    )


def test_each_joint_is_clipped_at_its_own_effort():
    """theta2's effort 0.05 N m clips theta2 there; theta1, without an effort, is clipped at
    [actuators] max_joint_torque (2 N m here; it asks for 4.3 N m unclipped)."""
    act = dataclasses.replace(model_file.load(), actuators=dataclasses.replace(ACT, max_joint_torque=2.0))
    r = simulate(_with(PS, saturation=True), duration=0.3, params=limited(act, theta2={"effort": 0.05}))
    peak = np.abs(r["tau"][:, 6:8]).max(axis=0)
    assert peak[0] == pytest.approx(2.0, rel=1e-12) and peak[1] == pytest.approx(0.05, rel=1e-12)
    assert r["limits"][:, 1].max() == 2  # both joints at their limits at once, counted
    assert r.metrics["joint_torque_limits"] == {"theta1": 2.0, "theta2": 0.05}


def test_joint_limit_metrics_flag_a_run_that_leaves_them_and_not_one_that_keeps_them():
    """Mission 1's first 0.3 s: theta1 peaks at 0.72 rad/s, theta2 stays within 6e-4 rad."""
    bad = simulate(PS, duration=0.3, params=limited(theta1={"velocity": 0.5}, theta2={"lower": -1e-4, "upper": 1e-4}))
    m, t = bad.metrics, bad["t"]
    speed, theta2 = np.abs(bad["qd"][:, 6]), bad["q"][:, 7]
    assert m["joint_velocity_excess"] == {"theta1": pytest.approx(speed.max() - 0.5)}
    assert m["joint_position_excess"] == {"theta2": pytest.approx(np.abs(theta2).max() - 1e-4)}
    first_fast, first_out = t[np.argmax(speed > 0.5)], t[np.argmax(np.abs(theta2) > 1e-4)]
    assert [line.split(":")[0] for line in m["joint_limit_violations"]] == [
        "theta1 exceeded its velocity limit 0.5 rad/s",
        "theta2 left its position limits [-0.0001, 0.0001] rad",
    ]
    assert f"at t = {first_fast:.4f} s" in m["joint_limit_violations"][0]
    assert f"at t = {first_out:.4f} s" in m["joint_limit_violations"][1]
    kept = simulate(
        PS,
        duration=0.3,
        params=limited(theta1={"velocity": 1.0, "lower": -0.5, "upper": 1.5}, theta2={"lower": -0.01, "upper": 0.01}),
    )
    assert kept.metrics["joint_limit_violations"] == []
    assert kept.metrics["joint_position_excess"] == {"theta1": 0.0, "theta2": 0.0}
    assert kept.metrics["joint_velocity_excess"] == {"theta1": 0.0}
    assert np.array_equal(kept["q"], bad["q"])  # limits only observe: the same run


@pytest.mark.parametrize(
    "limits, duration, needles",
    [
        (
            {"lower": -1.0, "upper": 1.0},
            None,
            ["reference.theta1 = [0.0, 1.0]", "reaches 20 rad at t = 20 s", "[-1.0, 1.0] rad"],
        ),
        ({"lower": 0.0, "upper": 0.5}, 0.1, ["initial.joints.theta1 = 0.7853981633974483", "[0.0, 0.5] rad"]),
    ],
)
def test_a_mission_outside_a_joints_position_limits_is_refused(limits, duration, needles):
    with pytest.raises(missions.MissionError) as e:
        simulate(PS, duration=duration, params=limited(theta1=limits))
    msg = str(e.value)
    assert "\n" not in msg and all(n in msg for n in needles), msg


def test_the_reference_is_checked_between_its_ends():
    """theta2 = 2 t - t^2 starts and ends (t = 2 s) at 0 but peaks at 1 rad at t = 1 s."""
    m = dataclasses.replace(PS, shape_poly=(*PS.shape_poly[:2], (0.0, 2.0, -1.0)))
    assert missions.reference_range(m.shape_poly[2], 2.0) == ((0.0, 0.0), (1.0, 1.0))
    with pytest.raises(
        missions.MissionError,
        match=r"^reference\.theta2 = \[0\.0, 2\.0, -1\.0\]: the reference "
        r"reaches 1 rad at t = 1 s; must stay within theta2's limits \[-0\.5, 0\.9\] rad",
    ):
        simulate(m, duration=2.0, params=limited(theta2={"lower": -0.5, "upper": 0.9}))
    r = simulate(PS, duration=0.05, params=limited(theta1={"lower": -1.0, "upper": 1.0}))  # w t <= 0.05 rad
    assert r.metrics["status"] == "completed"


def test_vertical_floor_keeps_the_desired_attitude_defined():
    """<u_ct, e3> <= 0 (paper's atan formulas undefined): without the floor atan2 asks for
    a flip through pitch 90 deg; with it the thrust axis stays up."""
    u, y, f = ca.SX.sym("u", 3), ca.SX.sym("y"), ca.SX.sym("f")
    raw = ca.Function("raw", [u, y], [C.desired_roll_pitch(u, y)])
    floored = ca.Function("fl", [u, y, f], [C.desired_roll_pitch(u, y, f)])
    cmd = [0.5, 0.0, -10.0]
    assert abs(float(raw(cmd, 0)[1])) > np.radians(170)
    assert abs(float(floored(cmd, 0, 5.9)[1])) < np.radians(6)


def test_upward_disturbance_beyond_weight_floors_and_stays_level():
    r = simulate(_with(PS, saturation=True), duration=2.0, disturbance=[0.0, 0.0, 80.0])  # > m g = 58.9 N
    assert r.metrics["status"] == "completed"
    assert r["limits"][:, 2].max() == 1  # floor active, logged
    tilt = np.degrees(np.arccos(np.cos(r["q"][:, 3]) * np.cos(r["q"][:, 4])))
    assert tilt[r["t"] > 1.0].max() < 30


def test_nonfinite_disturbance_is_named_with_time_and_axis():
    def bad(t):
        d = np.zeros((t.size, 3))
        d[t >= 0.1, 1] = np.nan
        return d

    with pytest.raises(missions.MissionError, match=r"disturbance\[y\] = nan at t = 0\.1 s"):
        simulate(PS, duration=0.2, disturbance=bad)


def test_unstable_step_diverges_with_time_not_silently():
    """A run that fails on its own: at RK4's largest allowed step, theta1's shape gain
    100x Table I's puts the stiff loop beyond RK4's edge (a dt beyond it is refused up
    front, test_bad_input).  The compiled loop's non-finite check stops the run and the
    status names the time and the state component; no NaN is logged."""
    g = PS.controller.gains
    stiff = _with(PS, gains=dataclasses.replace(g, K_s_bar=(*g.K_s_bar[:3], 100 * g.K_s_bar[3], g.K_s_bar[4])))
    r = simulate(stiff, duration=0.5, dt=8e-4, method="rk4")
    assert r.metrics["status"].startswith("diverged") and "t = " in r.metrics["status"]
    assert "left the finite range" in r.metrics["status"]
    component = r.metrics["status"].split(": ")[1].split(" ")[0]
    assert component in {f"{c}_dot" for c in ("x", "y", "z", "phi_r", "phi_p", "phi_y", "theta1", "theta2")} | {
        "x",
        "y",
        "z",
        "phi_r",
        "phi_p",
        "phi_y",
        "theta1",
        "theta2",
    }, r.metrics["status"]
    assert np.isfinite(r["q"]).all() and r["t"][-1] < 0.5
    row = row_metrics(r, Success())
    assert row["crashed"] and "last finite state at t = " in row["crash_reason"]
    assert not row["success"]


def test_euler_singularity_is_flagged_first_in_time():
    t = np.linspace(0, 1, 101)
    pitch = np.radians(np.linspace(0, 89, 101))
    reason = crash_reason({"status": "completed"}, t, pitch, np.degrees(pitch), np.zeros(101))
    assert "Euler singularity" in reason and "t = 0.960 s" in reason


def test_observer_removes_the_offset_that_the_loop_without_it_keeps():
    """Constant tau_dL (Assumption 1): NDOBC converges; tau_hat = 0 leaves an offset
    (locked PD: d / (K_l lambda_l), plus the tilt from the uncompensated N^T tau_dL)."""
    kw = dict(duration=16.0, disturbance=[1.5, -1.0, 0.0])
    # Start at rest on the reference (CoM [5, 6, 1.458], level, arm down): only the
    # disturbance moves the vehicle.
    m = dataclasses.replace(
        PS, com0=np.array([5.0, 6.0, 1.0 + 0.5 * 11 / 12]), attitude0=np.zeros(3), joints0=np.zeros(2)
    )
    with_obs = simulate(m, **kw)
    without = simulate(m, observer=False, **kw)
    e_obs = with_obs.metrics["final_com_error"]
    e_no = without.metrics["final_com_error"]
    assert e_obs < 0.03
    assert e_no > 1.0 and e_no > 30 * e_obs
    # The offset is steady: the last 2 s of the no-observer run move < 5 % of it.
    d = np.linalg.norm(without["eta_qm"] - without["eta_qm_ref"], axis=1)
    assert np.ptp(d[without["t"] > 14.0]) < 0.05 * e_no
