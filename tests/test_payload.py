"""A payload that has mass (issue 12, item 2): a point mass at the end effector while
attached.  Its terms are checked against the generated model of an arm whose last link
carries the point (parallel-axis rule), and the observer is seen absorbing its weight."""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.mission import MissionError
from qrm_toolchain.runtime.simulation.run import simulate

ROOT = Path(__file__).resolve().parent.parent
MP = 0.2


def _merged_model(tmp_path, mp):
    """models/paper.toml with the point mass mp at the end effector merged into the link:
    mass m1 + mp, CoM the mass-weighted mean, inertia by the parallel-axis rule."""
    from qrm_toolchain.formats.model_file import load

    M = load()
    link, ee = M.joints[-1].link, np.array(M.end_effector)
    c1, I1, m1 = np.array(link.com), np.array(link.inertia), link.mass
    m = m1 + mp
    c = (m1 * c1 + mp * ee) / m

    def shift(mass, d):
        return mass * (d @ d * np.eye(3) - np.outer(d, d))

    I = I1 + shift(m1, c1 - c) + shift(mp, ee - c)
    src = (ROOT / "models" / "paper.toml").read_text()
    r = lambda x: repr(float(x))  # noqa: E731
    rows = ", ".join("[" + ", ".join(r(v) for v in row) + "]" for row in I)
    block = f"mass = {r(m)}\ninertia = [{rows}]\ncom = [{', '.join(r(v) for v in c)}]\n"
    new = re.sub(r"\[arm\.joints\.link\]\n(?:.*\n)*?com = .*\n", "[arm.joints.link]\n" + block, src, count=1)
    assert new != src
    path = tmp_path / "paper_with_payload.toml"
    path.write_text(new.replace('name = "paper"', 'name = "paper_with_payload"'))
    return path


def test_payload_terms_equal_the_merged_models_generated_dynamics(tmp_path):
    """M + mp J^T J and h + mp J^T (J' q' + g e3) equal the generated M and h of the model
    whose link absorbed the point mass (derived independently), at random states."""
    model, merged = shared_model(), shared_model(_merged_model(tmp_path, MP))
    q, qd = ca.SX.sym("q", model.nq), ca.SX.sym("qd", model.nq)
    M, h = physics.payload_terms(model, q, qd, MP, model.default_params)
    f = ca.Function("f", [q, qd], [M, h])
    rng = np.random.default_rng(3)
    for _ in range(5):
        qv, qdv = rng.uniform(-2, 2, model.nq), rng.uniform(-1, 1, model.nq)
        Mp, hp = (np.asarray(x) for x in f(qv, qdv))
        Mm = np.asarray(merged.functions["mass_matrix"](qv, merged.default_params))
        hm = np.asarray(merged.functions["bias"](qv, qdv, merged.default_params)).ravel()
        assert np.allclose(Mp, Mm, rtol=0, atol=1e-12 * np.abs(Mm).max())
        assert np.allclose(hp.ravel(), hm, rtol=0, atol=1e-12 * np.abs(hm).max())
    assert np.abs(Mp - np.asarray(model.functions["mass_matrix"](qv, model.default_params))).max() > 1e-3


@pytest.fixture(scope="module")
def runs():
    return simulate("pick-and-place-payload"), simulate("pick-and-place")


def test_observer_absorbs_the_weight_and_the_run_recovers(runs):
    r, r0 = runs
    t, g = r["t"], r.params["g"]
    est = r["tau_hat"][:, 2] - r["tau_d"][:, 2]
    carry = (t >= 18) & (t <= 21)
    assert np.abs(est[carry] + MP * g).max() <= 0.02 * MP * g  # measured ~0.3 %
    after = t >= 30
    assert np.abs(est[after]).max() <= 1e-2
    before = t < 12
    assert np.abs(r["q"][before] - r0["q"][before]).max() <= 1e-9  # nothing changes before the pick
    assert np.array_equal(r["payload_mass"], np.where((t >= 12) & (t < 26), MP, 0.0))
    assert r.metrics["final_ee_error"] <= 0.05


def test_payload_needs_the_coupled_plant_and_valid_intervals():
    data = {
        "name": "x",
        "duration": 1.0,
        "plant": "decoupled",
        "initial": {"com": [0, 0, 1], "attitude": [0, 0, 0], "joints": [0, 0]},
        "disturbance": {"locked": [0, 0, 0]},
        "reference": {"kind": "setpoint", "end_effector": [0, 0, 1], "yaw": [0], "theta1": [0], "theta2": [0]},
        "payload": {"mass": 0.2, "intervals": [[0.1, 0.5]]},
    }
    with pytest.raises(MissionError, match=r"plant = 'decoupled': must be \"coupled\" with a \[payload\]"):
        simulate(missions.parse(data))
    for bad, needle in (
        ({"mass": -1.0, "intervals": [[0, 1]]}, "payload.mass = -1.0"),
        ({"mass": 0.2, "intervals": [[2.0, 1.0]]}, "payload.intervals[0] = [2.0, 1.0]"),
        ({"mass": 0.2, "intervals": [[0, 2], [1, 3]]}, "payload.intervals[1]"),
        ({"mass": 0.2}, "payload.intervals"),
    ):
        with pytest.raises(MissionError, match=re.escape(needle)):
            missions.parse({**data, "plant": "coupled", "payload": bad})
