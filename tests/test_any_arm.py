"""The closed loop for any arm: no dimension or joint name of the paper's arm is written
in runtime/, and every example arm's missions converge."""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.run import simulate

ROOT = Path(__file__).resolve().parent.parent
# The paper's sizes: ns = 5, nq = 8, np = 16, nx = 19, reference widths 24/27/30, and the
# parameter indices of l and g (14, 15).  Allowed only as the value of a named constant.
PAPER_SIZES = {"5", "8", "14", "15", "16", "19", "24", "27", "30"}
CONSTANT = re.compile(r"^\s*_?[A-Z][A-Z0-9_]*(\s*,\s*_?[A-Z][A-Z0-9_]*)*\s*=")


def _tokens(path):
    return tokenize.generate_tokens(io.StringIO(path.read_text()).readline)


def _joint_names(root: Path) -> set[str]:
    names = set()
    for f in (root / "models").glob("*.toml"):
        names |= set(model_file.load(f).joint_names)
    return names


def literal_dimensions(root: Path) -> list[str]:
    """Places in root/runtime/*.py with a paper-sized literal outside a named constant,
    or a joint name of any model in root/models in code or a string (docstrings aside);
    figures.py's numbers are plot styling."""
    joints = _joint_names(root)
    bad = []
    for path in sorted((root / "runtime").glob("*.py")):
        prev = None
        for t in _tokens(path):
            where = f"{path.relative_to(root)}:{t.start[0]}: {t.line.strip()}"
            if (
                t.type == tokenize.NUMBER
                and t.string in PAPER_SIZES
                and path.name != "figures.py"
                and not CONSTANT.match(t.line)
            ):
                bad.append(where)
            elif t.type == tokenize.NAME and t.string in joints:
                bad.append(where)
            elif (
                t.type == tokenize.STRING
                and prev not in (tokenize.INDENT, tokenize.NEWLINE, None)
                and any(re.search(rf"\b{re.escape(j)}\b", t.string) for j in joints)
            ):
                bad.append(where)
            if t.type not in (tokenize.NL, tokenize.COMMENT):
                prev = t.type
    return bad


def test_no_literal_dimension_or_joint_name_in_runtime():
    """Every size comes from the model's layout (runtime.model.shared)."""
    bad = literal_dimensions(ROOT)
    assert not bad, "literal paper dimensions or joint names in runtime/:\n" + "\n".join(bad)


def test_the_check_sees_a_literal(tmp_path):
    """The scan fails on the forms it is meant to catch, and lets a named constant pass."""
    (tmp_path / "runtime").mkdir()
    (tmp_path / "runtime" / "x.py").write_text('q = x[3:8]\nname = "theta1"\nOK = 16\n')
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "paper.toml").write_bytes((ROOT / "models" / "paper.toml").read_bytes())
    bad = "\n".join(literal_dimensions(tmp_path))
    assert "x.py:1" in bad and "x.py:2" in bad and "x.py:3" not in bad


EXAMPLES = [n for n in missions.names() if missions.load(n).model is not None]


def test_every_example_arm_has_both_missions():
    models = {}
    for n in EXAMPLES:
        models.setdefault(Path(missions.load(n).model).stem, set()).add(n)
    assert {"three_joint", "six_joint", "lsh330"} <= set(models)
    for stem, names in models.items():
        kinds = {
            (
                "point-stabilization"
                if n.endswith("point-stabilization")
                else "pick-and-place"
                if n.endswith("pick-and-place")
                else n
            )
            for n in names
        }
        assert kinds == {"point-stabilization", "pick-and-place"}, (stem, names)


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_mission_converges(name):
    """Final end-effector error <= 5 cm, shape references tracked, gain conditions hold
    (measured: 1.1-3.4 cm)."""
    r = simulate(name)
    m = r.metrics
    S = shared_model(missions.load(name).model)
    assert m["status"] == "completed"
    assert m["final_ee_error"] <= 0.05
    assert r["q"].shape[1] == S.nq and r["zeta_ref"].shape[1] == S.ns
    assert np.abs(r["q"][-1, 6:] - r["zeta_ref"][-1, 3:]).max() <= 0.02
    assert all(v for v in m["gain_conditions"].values() if isinstance(v, bool))
    assert set(m["settling_time_per_axis"]) == {"roll", "pitch", "yaw", *S.joint_names}


def test_a_mission_runs_on_a_model_given_by_file_or_directory(tmp_path):
    """simulate(mission, model=...) re-validates the mission for that model: its derived
    directory gives the same run as its file; a model whose joints the mission does not
    name is one error line listing the model's joints."""
    name = "three-joint-point-stabilization"
    S = shared_model(missions.load(name).model)
    a = simulate(name, duration=0.2)
    b = simulate(name, duration=0.2, model=S.directory)
    assert np.array_equal(a["q"], b["q"])
    with pytest.raises(missions.MissionError) as e:
        simulate("point-stabilization", duration=0.2, model=ROOT / "models" / "three_joint.toml")
    msg = str(e.value)
    assert len(msg.splitlines()) == 1 and "base_yaw" in msg and "theta1" in msg


def test_cli_simulate_takes_a_model(tmp_path, capsys):
    from qrm_toolchain.runtime.__main__ import main

    code = main(
        [
            "simulate",
            "point-stabilization",
            "--model",
            str(ROOT / "models" / "tilted.toml"),
            "--out",
            str(tmp_path),
            "--no-figures",
            "--duration",
            "0.1",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "tilt1" in err
    code = main(
        [
            "simulate",
            "three-joint-point-stabilization",
            "--model",
            str(ROOT / "models" / "three_joint.toml"),
            "--out",
            str(tmp_path),
            "--no-figures",
            "--duration",
            "0.1",
        ]
    )
    assert code == 0 and (tmp_path / "three-joint-point-stabilization.npz").is_file()


def test_logged_chain_points_draw_the_arm():
    """The logged chain (generated chain_points) starts at the quadrotor's CoM, ends at the
    end effector, and its consecutive points are the chain's fixed lengths apart."""
    r = simulate("three-joint-point-stabilization", duration=0.5)
    S = shared_model(missions.load("three-joint-point-stabilization").model)
    P = r["chain_points"].reshape(len(r["t"]), S.n_joints + 2, 3)
    assert np.abs(P[:, 0] - r["eta0"]).max() <= 1e-12
    assert np.abs(P[:, -1] - r["eta_ee"]).max() <= 1e-12
    seg = np.linalg.norm(np.diff(P, axis=1), axis=2)  # (steps, n + 1) segment lengths
    assert np.abs(seg - seg[0]).max() <= 1e-12 and seg[0, 1] > 0.01  # rigid links, real lengths


def test_closed_loop_source_has_no_mutable_static_data():
    """Re-entrant by construction (the sweep's thread executor relies on it): the compiled
    loop's C source -- CasADi's code and the rendered driver -- declares no static object
    that is not const (work arrays are the caller's stack or allocated per call)."""
    from qrm_toolchain.runtime.control.gains import resolve_gains
    from qrm_toolchain.runtime.simulation import driver
    from qrm_toolchain.runtime.simulation.integrators import Integrator

    m = missions.load("point-stabilization")
    S = shared_model(m.model)
    opts = resolve_gains(m.controller, S, S.default_params)
    loop = driver.build(S, m.plant, opts, Integrator(m.method, m.substeps, (3,)))
    src = driver._c_source(S, loop.step_function, loop.rhs_function, loop.reference_function)
    decl = re.compile(r"^\s*static\s+(?!const\b)(?!inline\b)[^()]*(;|=)")
    mutable = [ln for ln in src.splitlines() if decl.match(ln)]
    assert not mutable, mutable[:5]
    assert decl.match("static double w[12];") and not decl.match("static const casadi_int s0[3] = {1, 2, 3};")
