"""References the controller differentiates: the rest-to-rest blends' boundary conditions,
continuity of the waypoint reference across junctions, and the consequence the paper
claims -- a continuous control -- measured on pick-and-place (docs/reproduction.md)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from qrm_toolchain.runtime.control.references import ORDERS, Waypoints, rest_to_rest
from qrm_toolchain.runtime.simulation.mission import MissionError, load, parse
from qrm_toolchain.runtime.simulation.run import simulate

P = np.polynomial.polynomial


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_rest_to_rest_boundary_conditions(order):
    c = rest_to_rest(order)
    assert c.size == 2 * order + 2
    assert P.polyval(0.0, c) == 0.0 and P.polyval(1.0, c) == 1.0
    for k in range(1, order + 1):
        d = P.polyder(c, k)
        assert P.polyval(0.0, d) == 0.0 and abs(P.polyval(1.0, d)) == 0.0, k
    assert abs(P.polyval(1.0, P.polyder(c, order + 1))) > 1.0  # and no more than that


def test_quintic_is_the_papers_min_jerk_polynomial():
    assert rest_to_rest(2).tolist() == [0, 0, 0, 10, -15, 6]


def _one_sided(w, t0, eps=1e-9):
    left, right = w.sample(np.array([t0 - eps, t0 + eps]))
    return np.abs(right - left).max(axis=1)  # per derivative order, max over xyz


def test_nonic_waypoints_are_C4_across_junctions_and_quintic_is_not():
    pts = np.array([[0, 0, 1.0], [0, 0, 3.0], [5, 0, 3.0]])
    times = np.array([1.0, 4.0, 7.0])
    for t0 in times:
        jump = _one_sided(Waypoints(pts, times, blend="nonic"), t0)
        assert np.all(jump[:ORDERS] <= 1e-6), (t0, jump)  # 0..4: continuous (O(eps) change)
    jq = _one_sided(Waypoints(pts, times, blend="quintic"), times[1])
    assert jq[:3].max() <= 1e-5 and jq[3] > 1.0  # the quintic's jerk jumps


def _max_tau_change(name, blend, dt, t_lo, t_hi):
    m = replace(load(name), blend=blend)
    r = simulate(m, dt=dt, method="rk4", duration=t_hi)
    t, tau = r["t"], r["tau"]
    keep = (t[1:] > t_lo) & (t[1:] <= t_hi)
    return np.abs(np.diff(tau, axis=0))[keep].max(axis=0)


def test_control_is_continuous_through_a_junction_with_the_C4_reference():
    """Pick-and-place around the 12 s junction (pick): the largest change of tau between
    samples halves with the step for the nonic reference (continuous: measured ratio
    2.0), and does not for the quintic on the attitude torques (a jump: ratio ~1)."""
    win = (11.5, 12.5)
    nonic = [_max_tau_change("pick-and-place", "nonic", dt, *win) for dt in (5e-4, 2.5e-4)]
    assert np.all(nonic[0] / nonic[1] > 1.8)
    quintic = [_max_tau_change("pick-and-place", "quintic", dt, *win) for dt in (5e-4, 2.5e-4)]
    ratio = quintic[0] / quintic[1]
    assert ratio[3:5].min() < 1.2 and quintic[0][3:5].max() > 10 * nonic[0][3:5].max()


def test_blend_is_validated():
    data = {
        "name": "x",
        "duration": 1.0,
        "initial": {"com": [0, 0, 1], "attitude": [0, 0, 0], "joints": [0, 0]},
        "disturbance": {"locked": [0, 0, 0]},
        "reference": {
            "kind": "waypoints",
            "end_effector": [[0, 0, 1], [1, 0, 1]],
            "times": [0.0, 1.0],
            "yaw": [0],
            "theta1": [0],
            "theta2": [0],
            "blend": "cubic",
        },
    }
    with pytest.raises(MissionError, match=r"reference.blend = 'cubic': must be one of nonic, quintic"):
        parse(data)
    data["reference"].update(kind="setpoint", end_effector=[0, 0, 1])
    del data["reference"]["times"]
    with pytest.raises(MissionError, match="only allowed with kind"):
        parse(data)
    assert math.isclose(
        parse({**data, "reference": {k: v for k, v in data["reference"].items() if k != "blend"}}).duration, 1.0
    )
