"""Rotor dynamics, body drag and wind as options of the plant (runtime/plant/options.py; issue 12
item 3): off = the paper's loop, a vanishing motor lag = ideal rotors, the lag's analytic
step response, the drag formula and its generalized force, the observer's steady estimate
of a constant wind's drag, one-line errors for bad tables."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from qrm_toolchain.runtime.model.params import resolve_params
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import driver
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.integrators import Integrator
from qrm_toolchain.runtime.simulation.mission import MissionError
from qrm_toolchain.runtime.simulation.run import closed_loop_for, simulate
from qrm_toolchain.runtime.simulation.state import state_names
from qrm_toolchain.runtime.sweep import spec as sweep
from qrm_toolchain.runtime.sweep.draws import draw
from qrm_toolchain.runtime.sweep.one_run import run_one

PS = missions.load("point-stabilization")
MODEL = shared_model()
ACT = resolve_params(None, MODEL)[2].actuators


def _mission(**tables):
    """Mission 1's file with tables replaced (None deletes one), parsed in memory."""
    d = copy.deepcopy(PS.data)
    for k, v in tables.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return missions.parse(d)


def _hover(**tables):
    """Mission 1's vehicle hovering level at its end-effector target from t = 0 (no
    disturbance, joints still): only the plant options act."""
    m = _mission(**tables)
    ee0 = np.asarray(MODEL.functions["end_effector"](np.r_[0, 0, 1, 0, 0, 0, 0, 0], MODEL.default_params)).ravel()
    d = copy.deepcopy(m.data)
    d["initial"] = {"com": [0.0, 0.0, 1.0], "attitude": [0.0, 0.0, 0.0], "joints": [0.0, 0.0]}
    d["reference"] = dict(d["reference"], end_effector=ee0.tolist(), theta1=[0.0])
    d["disturbance"] = {"locked": [0.0, 0.0, 0.0]}
    return missions.parse(d)


def rotation(phi):
    """R0 = Rz(yaw) Ry(pitch) Rx(roll), written out (independent of the generated code)."""
    r, p, y = phi
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def drag_formula(q, qd, wind, lin, quad):
    R = rotation(q[3:6])
    vb = R.T @ (np.asarray(qd[0:3]) - wind)
    return R @ -(np.asarray(lin) * vb + np.asarray(quad) * np.abs(vb) * vb)


# --------------------------------------------------------------------------- off
def test_options_off_is_the_paper_loop():
    """No table: the mission's options are OFF, the loop compiled is the one without any
    option (same cached object, no width macro in its source), and an explicit OFF gives
    bit-identical arrays."""
    assert all(missions.load(n).plant_options == physics.OFF for n in missions.names() if n != "pick-and-place-payload")
    assert missions.load("pick-and-place-payload").plant_options.features == physics.Features(payload=True)
    pp = resolve_params(None, MODEL)[0]
    loop = closed_loop_for(PS, MODEL, pp, ACT)
    assert loop.features == physics.NONE and loop.nx == MODEL.nx and loop.ndist == MODEL.ndist
    assert loop is driver.build(MODEL, PS.plant, loop.options, Integrator(PS.method, 1, loop.stiff), ACT)
    assert [n for n, _ in cl.log_fields(MODEL, physics.NONE)] == [n for n, _ in cl.log_fields(MODEL)]
    a = simulate(PS, duration=0.5)
    b = simulate(PS, duration=0.5, plant_options=physics.PlantOptions())
    assert a.arrays.keys() == b.arrays.keys()
    assert all(np.array_equal(a[k], b[k]) for k in a.arrays)
    assert "plant_options" not in a.metrics and "rotor_speed_cmd" not in a.arrays


# --------------------------------------------------------------------------- rotors
def _q_error(a, b):
    return float(np.abs(a["q"] - b["q"]).max())


@pytest.mark.parametrize("method, dt", [("etd4", 2e-3), ("rk4", 1e-4)])
def test_vanishing_motor_lag_approaches_ideal_rotors(method, dt):
    """tau_m -> 0: the run approaches the ideal-rotor run in proportion to tau_m (etd4
    integrates the lag exactly at any step; rk4 needs dt <= tau_m)."""
    kw = dict(duration=0.3 if method == "rk4" else 1.0, dt=dt, method=method)
    ideal = simulate(PS, **kw)
    err = {
        tau: _q_error(simulate(PS, plant_options=physics.PlantOptions(rotor_time_constant=tau), **kw), ideal)
        for tau in (1e-3, 1e-4)
    }
    assert err[1e-4] < 3e-4 and 5 < err[1e-3] / err[1e-4] < 20, err  # O(tau_m)


def test_rotor_speed_follows_a_step_command_analytically():
    """A command far above the vehicle saturates every rotor at w_max (a step from the
    hover speeds at t = 0): w(t) = w_max + (w_h - w_max) e^(-t/tau_m), in [0, w_max]."""
    tau = 0.02
    m = _hover(rotors={"time_constant": tau, "initial": "hover"})
    d = copy.deepcopy(m.data)
    d["reference"]["end_effector"] = [0.0, 0.0, 1000.0]
    r = simulate(missions.parse(d), duration=0.1)
    t, w = r["t"], r["rotor_speed"]
    wmax = ACT.max_rotor_speed
    assert np.all(r["rotor_speed_cmd"] == wmax)  # clipped: the step
    w_h = physics.hover_rotor_speeds(float(MODEL.mass(MODEL.default_params)), 9.81, ACT)[0]
    exact = wmax + (w_h - wmax) * np.exp(-t / tau)
    assert np.abs(w - exact[:, None]).max() < 1e-8 * wmax
    assert np.all((w >= 0) & (w <= wmax)) and np.all(np.diff(w, axis=0) > 0)
    # the vehicle applies the lagged thrust: A w^2
    assert np.allclose(r["thrust"], ACT.thrust_coefficient * (w**2).sum(axis=1), rtol=1e-12)


def test_rotor_lag_integrators_agree():
    po = physics.PlantOptions(rotor_time_constant=0.03)
    a = simulate(PS, duration=2.0, plant_options=po)
    b = simulate(PS, duration=2.0, plant_options=po, method="rk4", dt=5e-4)
    # 5e-5 apart after 2 s (without rotors 1e-7: the clipped command of the first
    # ~20 ms is not smooth; both converge to the rk4 run at dt/4)
    assert _q_error(a, b.arrays | {"q": b["q"][::4]}) < 2e-4


# --------------------------------------------------------------------------- drag and wind
def test_drag_force_is_the_formula_and_enters_as_a_locked_force():
    """Logged drag = R0 F_b(R0^T (eta0' - wind)); the loop's x' with drag equals the
    loop's x' without it, given tau_dL + F: the generalized force [F; 0]."""
    lin, quad, wind = (0.3, 0.2, 0.5), (0.05, 0.04, 0.1), np.array([3.0, -2.0, 0.5])
    po = physics.PlantOptions(drag_linear=lin, drag_quadratic=quad, wind=tuple(wind), gust=0.5)
    r = simulate(PS, duration=1.0, plant_options=po)
    for k in (0, 100, 400):
        F = drag_formula(r["q"][k], r["qd"][k], r["wind"][k], lin, quad)
        assert np.allclose(r["drag_force"][k], F, rtol=1e-12, atol=1e-14)
        assert np.allclose(r["tau_d"][k], PS.disturbance + F, rtol=1e-12, atol=1e-14)
    assert np.abs(r["wind"] - wind).max() > 0.1  # the gust is there
    # x' at one state, against the option-free loop fed tau_dL + F
    pp = resolve_params(None, MODEL)[0]
    on = closed_loop_for(PS.with_(plant_options=po), MODEL, pp, ACT)
    off = closed_loop_for(PS, MODEL, pp, ACT)
    x = np.r_[r["q"][100], r["qd"][100], r["z"][100]]
    ref = PS.reference().sample([0.2])[0]
    d_on = np.r_[PS.disturbance, np.zeros(2 * MODEL.nq), wind]
    F = drag_formula(x[: MODEL.nq], x[MODEL.nq : 2 * MODEL.nq], wind, lin, quad)
    xd_on = on.rhs(x, ref, d_on, np.r_[pp, po.parameters()], pp)
    xd_off = off.rhs(x, ref, PS.disturbance + F, pp, pp)
    assert np.allclose(xd_on, xd_off, rtol=1e-12, atol=1e-12)


def test_constant_wind_observer_estimates_the_drag():
    """Hovering in a constant wind: at steady state the observer's tau_hat is the drag
    (the vehicle, blown off, returns at the locked loop's slow rate: 3e-6 N at 30 s)."""
    m = _hover(drag={"linear": [0.3, 0.3, 0.5], "quadratic": [0.05, 0.05, 0.1]}, wind={"velocity": [3.0, -2.0, 0.5]})
    r = simulate(m, duration=30.0)
    F = drag_formula(r["q"][-1], r["qd"][-1], np.array([3.0, -2.0, 0.5]), [0.3, 0.3, 0.5], [0.05, 0.05, 0.1])
    assert np.linalg.norm(F) > 1.0
    assert np.allclose(r["tau_hat"][-1], F, rtol=0, atol=1e-5 * np.linalg.norm(F))
    assert np.allclose(r["drag_force"][-1], F, rtol=1e-12, atol=1e-14)
    assert r.metrics["final_com_error"] < 1e-3


# --------------------------------------------------------------------------- bad input
BAD_MISSION = [
    ({"rotors": {"time_constant": 0.0}}, "rotors.time_constant = 0.0"),
    ({"rotors": {"time_constant": -0.01}}, "rotors.time_constant = -0.01"),
    ({"rotors": {"time_constant": 2.0}}, "rotors.time_constant = 2.0: must be in (0.0, 1.0]"),
    ({"rotors": {"time_constant": "fast"}}, "rotors.time_constant = 'fast': must be a finite number"),
    ({"rotors": {}}, "rotors.time_constant = None: missing required key"),
    ({"rotors": {"time_constant": 0.02, "initial": "spinning"}}, "rotors.initial = 'spinning'"),
    ({"rotors": {"time_constant": 0.02, "lag": 1}}, "rotors.lag = 1: unknown key"),
    ({"drag": {"linear": [0.1, 0.2]}}, "drag.linear = [0.1, 0.2]: must be a list of 3"),
    ({"drag": {"quadratic": [0.1, -0.2, 0.0]}}, "drag.quadratic[1] = -0.2"),
    ({"drag": {}}, "drag = {}: must give linear and/or quadratic"),
    ({"wind": {"velocity": [1.0, 0.0, 0.0]}}, "wind = {'velocity': [1.0, 0.0, 0.0]}: needs a [drag] table"),
    ({"drag": {"linear": [0.1] * 3}, "wind": {"velocity": [1.0, float("nan"), 0.0]}}, "wind.velocity[1] = nan"),
    ({"drag": {"linear": [0.1] * 3}, "wind": {"gust": -1.0}}, "wind.gust = -1.0"),
    ({"drag": {"linear": [0.1] * 3}, "wind": {"gust_time_constant": 0}}, "wind.gust_time_constant = 0"),
    ({"drag": {"linear": [0.1] * 3}, "wind": {"gust_seed": -3}}, "wind.gust_seed = -3"),
]


@pytest.mark.parametrize("tables, needle", BAD_MISSION)
def test_bad_plant_tables_are_one_line(tables, needle):
    with pytest.raises(MissionError) as e:
        _mission(**tables)
    msg = str(e.value)
    assert "\n" not in msg and needle in msg and msg.startswith("<memory>: "), msg


def test_rk4_step_longer_than_the_motor_lag_is_refused():
    with pytest.raises(MissionError, match=r"rotors.time_constant = 0.0001: must be >= the rk4 step") as e:
        simulate(_mission(rotors={"time_constant": 1e-4}), method="rk4", dt=5e-4, duration=0.01)
    assert "\n" not in str(e.value)


def _spec(**scenario):
    return {
        "name": "lag",
        "mission": "point-stabilization",
        "runs": 2,
        "seed": 1,
        "duration": 0.2,
        "scenario": [dict({"name": "a"}, **scenario)],
    }


BAD_SPEC = [
    (
        {"rotors": {"time_constant": [0.05, 0.01]}},
        "scenario[0].rotors.time_constant = [0.05, 0.01]: must have low <= high",
    ),
    ({"rotors": {"time_constant": 0}}, "scenario[0].rotors.time_constant = 0"),
    ({"rotors": {"initial": "hover"}}, "scenario[0].rotors.time_constant = None: missing required key"),
    ({"drag": {"linear": -1.0}}, "scenario[0].drag.linear = -1.0"),
    ({"drag": {"area": 1.0}}, "scenario[0].drag.area = 1.0: unknown key"),
    ({"wind": {"constant": 2.0}}, "scenario[0].wind = {'constant': 2.0}: needs [scenario.drag]"),
    ({"drag": {"linear": 0.1}, "wind": {"constant": [1.0, 2.0]}}, "scenario[0].wind.constant = [1.0, 2.0]"),
]


@pytest.mark.parametrize("scenario, needle", BAD_SPEC)
def test_bad_sweep_plant_tables_are_one_line(scenario, needle):
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(_spec(**scenario))
    msg = str(e.value)
    assert "\n" not in msg and needle in msg, msg


def test_sweep_rk4_with_a_shorter_motor_lag_is_refused():
    d = dict(_spec(rotors={"time_constant": [1e-4, 0.02]}), method="rk4", dt=5e-4)
    with pytest.raises(sweep.SweepError, match=r"scenario\[0\].rotors.time_constant \(low end\) = 0.0001"):
        sweep.parse_spec(d)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_diverging_run_with_the_options_names_its_state():
    """A 300 ms lag destabilizes mission 1 (docs/robustness.md); the status names the
    component of the widened state (rotor speeds after z) that left the finite range."""
    po = physics.PlantOptions(rotor_time_constant=0.3, drag_linear=(0.0, 0.0, 0.0))
    pp = resolve_params(None, MODEL)[0]
    loop = closed_loop_for(PS.with_(plant_options=po), MODEL, pp, ACT)
    assert len(state_names(MODEL, PS.plant, loop.features)) == loop.nx
    status = simulate(PS, plant_options=po).metrics["status"]
    assert status.startswith("diverged (non-finite state) at t = ") and " (x[" in status, status


# --------------------------------------------------------------------------- sweeps
def test_sweep_draws_the_plant_options_and_runs_them():
    """tau_m, drag and wind drawn within their ranges, after (and without changing) the
    other draws; common_draws gives every scenario the same numbers; one run each."""
    spec = sweep.parse_spec(
        {
            **_spec(
                rotors={"time_constant": [0.01, 0.08]},
                drag={"linear": [0.1, 0.3], "quadratic": 0.05},
                wind={"constant": 2.0, "gust": 0.5},
                initial={"com": 0.5},
            ),
            "scenario": [
                {"name": "plain", "initial": {"com": 0.5}},
                {
                    "name": "lag",
                    "rotors": {"time_constant": [0.01, 0.08]},
                    "drag": {"linear": [0.1, 0.3], "quadratic": 0.05},
                    "wind": {"constant": 2.0, "gust": 0.5},
                    "initial": {"com": 0.5},
                },
            ],
            "common_draws": True,
        }
    )
    plain, lag = (draw(spec, si, 1, PS) for si in (0, 1))
    assert plain.plant_options is None and plain.com == lag.com
    po = lag.plant_options
    assert 0.01 <= po.rotor_time_constant <= 0.08 and po.drag_quadratic == (0.05,) * 3
    assert all(0.1 <= c <= 0.3 for c in po.drag_linear) and all(abs(v) <= 2.0 for v in po.wind)
    assert po.gust == 0.5 and po.features == physics.Features(rotors=True, drag=True)
    row = run_one(spec, 1, 1, "ndobc")
    assert row["status"] == "completed" and not row["crashed"]
