"""The LQR baseline (issue 23, part 4): the Riccati gain stabilizes the hover linearization of
every example arm, the closed loop's steady offset under mission 1's constant tau_dL is the
one the linearization predicts, missions and sweeps run it, and a bad Q/R tolerance is one
line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from sweep_smoke import rows_of

from qrm_toolchain import runtime
from qrm_toolchain.runtime.control import lqr, trim
from qrm_toolchain.runtime.control.lqr_options import LQRWeights
from qrm_toolchain.runtime.control.options import ControllerConfigError, check_options, parse_controller
from qrm_toolchain.runtime.model.params import load_model_file
from qrm_toolchain.runtime.simulation.mission import load as load_mission

# mission 1 under law = "lqr": measured 0.060 m (the offset the constant tau_dL leaves a
# law without integral action; NDOBC's is 0.022 m); a change of law or defaults shows here
MISSION1_FINAL_EE = (0.03, 0.10)


def _lqr(mission):
    return replace(mission.controller, law="lqr", observer=False)


@pytest.mark.parametrize("name", ["paper", "three_joint", "six_joint"])
def test_the_riccati_gain_makes_the_hover_linearization_hurwitz(name):
    m = runtime.load_model(name, backend="casadi")
    act = load_model_file(m.model_file).actuators
    gain, A, B = lqr.design(m, act, m.params, LQRWeights(), trim.TrimPoint(joints=(0.2,) * m.n_joints))
    K = np.array(gain.K)
    assert K.shape == (4 + m.n_joints, 2 * m.nq)
    assert np.linalg.eigvals(A).real.max() > -1e-9  # the open loop is not (double integrators)
    assert np.linalg.eigvals(A - B @ K).real.max() < -0.5
    # an LQR gain's margins (diagonal R): A - B (a K) stays Hurwitz for every a in [1/2, inf)
    for a in (0.55, 3.0, 30.0):
        assert np.linalg.eigvals(A - a * B @ K).real.max() < 0, a


def test_mission1_completes_with_the_offset_the_linearization_predicts():
    mission = load_mission("point-stabilization")
    res = runtime.simulate(mission, controller=_lqr(mission))
    a = res.arrays
    assert res.metrics["status"] == "completed"
    ee = float(np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1]))
    assert MISSION1_FINAL_EE[0] < ee < MISSION1_FINAL_EE[1]
    # the linear closed loop's steady state under tau_dL: x_ss = -(A - B K)^-1 [0; M^-1 [tau_dL; 0]]
    m = runtime.load_model("paper", backend="casadi")
    act = load_model_file(m.model_file).actuators
    h = runtime.hover("point-stabilization")
    gain, A, B = lqr.design(m, act, m.params, LQRWeights(), trim.TrimPoint(tuple(h.q[:3]), h.q[5], tuple(h.q[6:])))
    Minv = np.linalg.inv(np.asarray(m.mass_matrix(h.q)))
    d = np.r_[np.zeros(m.nq), Minv @ np.r_[mission.disturbance, np.zeros(m.nq - 3)]]
    x_ss = -np.linalg.solve(A - B @ np.array(gain.K), d)
    com_ss = np.asarray(m.system_com_jacobian(h.q)) @ x_ss[: m.nq]
    assert np.allclose(a["eta_qm"][-1] - a["eta_qm_ref"][-1], com_ss, atol=2e-3)


@pytest.mark.parametrize("mission", ["three-joint-point-stabilization", "six-joint-point-stabilization"])
def test_other_arms_complete_their_point_stabilization(mission):
    m = load_mission(mission)
    res = runtime.simulate(m, controller=_lqr(m))
    a = res.arrays
    assert res.metrics["status"] == "completed"
    assert np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1]) < 0.10


def test_a_sweep_runs_the_lqr_law_on_the_same_draws():
    rows = rows_of(["pd", "lqr"], "lqr-smoke")
    assert [r["controller"] for r in rows] == ["pd", "lqr"]
    assert rows[1]["status"] == "completed" and rows[1]["final_ee_error"] != rows[0]["final_ee_error"]


@pytest.mark.parametrize(
    ("key", "value"),
    [("lqr_position", -1.0), ("lqr_thrust", 0), ("lqr_joint_acceleration", float("nan")), ("lqr_rate", "fast")],
)
def test_a_bad_tolerance_is_one_line(key, value):
    with pytest.raises(ControllerConfigError, match=rf"^controller\.{key} = .*: must be a positive number") as e:
        parse_controller({"law": "lqr", key: value})
    assert "\n" not in str(e.value) and "Bryson" in str(e.value)


def test_options_built_in_code_are_checked_the_same_way():
    bad = replace(parse_controller({"law": "lqr"}), lqr=LQRWeights(position=float("inf")))
    with pytest.raises(ControllerConfigError, match=r"^controller\.lqr_position = inf: must be a positive number"):
        check_options(bad, 5)
    assert parse_controller({"law": "lqr", "lqr_position": 0.2}).lqr.position == 0.2


def test_a_mission_file_chooses_the_law_and_export_controller_refuses_it_in_one_line(tmp_path, capsys):
    from qrm_toolchain.cli import main
    from qrm_toolchain.formats.resources import data_path

    text = data_path("missions/point-stabilization.toml").read_text(encoding="utf-8")
    mission = tmp_path / "ps-lqr.toml"
    mission.write_text(text.replace("observer = true", 'observer = false\nlaw = "lqr"\nlqr_position = 0.2'))
    assert load_mission(mission).controller.lqr.position == 0.2
    out = tmp_path / "exported"
    assert main(["export-controller", "--mission", str(mission), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("qrm: error: law = 'lqr': no gain K") and "\n" not in err
    assert not out.exists()
