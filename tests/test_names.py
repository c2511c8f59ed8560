"""Names and paths (issue 22 item 1): every command and API that takes a model, a mission or
a sweep takes a shipped NAME or a PATH by one rule (formats.resources.shipped), from any
working directory; `qrm models` and `qrm sweeps` list the names as `qrm missions` does; a
mission's relative `model =` is read from the mission file's directory; a mission for
another arm run without its model says which model it fell back to."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from qrm_toolchain import runtime
from qrm_toolchain.formats.model_file import ModelFileError
from qrm_toolchain.formats.resources import SHIPPED, data_dir, data_path, is_path, shipped, shipped_names
from qrm_toolchain.runtime.export.animation import user_model_file
from qrm_toolchain.runtime.export.mjcf import model_file
from qrm_toolchain.runtime.model.sets import GENERATED, generated_set
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.sweep.spec import SweepError, load_spec

QRM = [sys.executable, "-m", "qrm_toolchain"]
THREE_JOINT_MISSION = data_path("missions/three-joint-point-stabilization.toml")


def qrm(cwd: Path, *argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*QRM, *argv], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def without_model_line(text: str) -> str:
    return "".join(ln for ln in text.splitlines(keepends=True) if not ln.startswith("model ="))


# --------------------------------------------------------------------------- the rule
@pytest.mark.parametrize("kind", sorted(SHIPPED))
def test_every_shipped_name_resolves_to_its_file_from_an_empty_directory(kind, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    names = shipped_names(kind)
    assert names, kind
    for name in names:
        assert not is_path(name), name  # a shipped name is never read as a path
        assert shipped(kind, name) == data_dir(SHIPPED[kind]) / f"{name}.toml"


@pytest.mark.parametrize("value", ["arm.toml", "sub/arm", "./paper", "/abs/arm.toml"])
def test_a_value_written_as_a_path_is_a_path_even_when_missing(value, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert is_path(value)
    assert shipped("model", value) == Path(value)


def test_an_existing_file_wins_over_a_shipped_name_and_a_bare_directory_does_not(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text(data_path("models/one_joint.toml").read_text())
    assert shipped("model", "paper") == Path("paper")
    r = qrm(tmp_path, "model", "paper")
    assert r.returncode == 0 and r.stdout.startswith("model one_joint"), r.stdout + r.stderr
    # `qrm simulate point-stabilization --out point-stabilization` leaves such a directory
    (tmp_path / "point-stabilization").mkdir()
    assert missions.mission_path("point-stabilization") == data_path("missions/point-stabilization.toml")


@pytest.mark.parametrize(
    "argv, kind",
    [
        (["model", "nope"], "model"),
        (["export-mjcf", "nope", "--out", "arm.xml"], "model"),
        (["simulate", "point-stabilization", "--model", "nope", "--out", "out"], "model"),
        (["simulate", "nope", "--out", "out"], "mission"),
        (["sweep", "nope", "--out", "out"], "sweep"),
        (["derive", "check", "--model", "nope", "--out", "out"], "model"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else v,
)
def test_an_unknown_name_is_one_line_listing_the_shipped_names(argv, kind, tmp_path):
    r = qrm(tmp_path, *argv)
    err = r.stderr.strip()
    assert r.returncode == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "'nope'" in err and f"unknown {kind}" in err and f"qrm {SHIPPED[kind]}" in err, err
    assert all(name in err for name in shipped_names(kind)), err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_api_names_an_unknown_model_and_lists_the_shipped_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"load_model: model = 'nope': unknown model.*three_joint"):
        runtime.load_model(model="nope")
    with pytest.raises(missions.MissionError, match=r"model = 'nope': unknown model.*six_joint"):
        runtime.simulate("point-stabilization", model="nope", duration=0.01)
    with pytest.raises(SweepError, match=r"spec = 'nope': unknown sweep.*mission1-mc"):
        load_spec("nope")


# --------------------------------------------------------------------------- by name, anywhere
def test_qrm_model_and_export_mjcf_take_a_name_from_an_empty_directory(tmp_path):
    r = qrm(tmp_path, "model", "six_joint")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("model six_joint") and "wrist_roll" in r.stdout
    r = qrm(tmp_path, "export-mjcf", "three_joint", "--out", "arm.xml")
    assert r.returncode == 0, r.stderr
    xml = (tmp_path / "arm.xml").read_text()
    assert all(f'name="{j}"' in xml for j in ("base_yaw", "shoulder", "elbow"))


def test_derive_check_takes_a_name(tmp_path):
    pytest.importorskip("sympy")
    r = qrm(tmp_path, "derive", "check", "--model", "one_joint", "--out", "lemmas")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "lemmas" / "lemmas.json").is_file()


def test_load_model_by_name_is_the_model_file_and_the_paper_reuses_generated(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert generated_set("paper") == GENERATED  # by hash, as for models/paper.toml
    by_name = runtime.load_model(model="three_joint", backend="casadi")
    by_path = runtime.load_model(model=data_path("models/three_joint.toml"), backend="casadi")
    assert by_name.joint_names == by_path.joint_names == ("base_yaw", "shoulder", "elbow")
    assert by_name.model_file.resolve() == by_path.model_file.resolve()


def test_simulate_binds_a_mission_for_another_arm_to_a_model_given_by_name(tmp_path, monkeypatch):
    """A mission without `model =` naming the 3-joint arm's joints runs with model= /
    --model NAME (it used to be refused: it was first read for the paper's arm)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.toml").write_text(without_model_line(THREE_JOINT_MISSION.read_text()))
    res = runtime.simulate("m.toml", model="three_joint", duration=0.05)
    assert res["q"].shape[1] == 9
    r = qrm(tmp_path, "simulate", "m.toml", "--model", "three_joint", "--duration", "0.05", "--out", "out")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "three-joint-point-stabilization.npz").is_file()


def test_qrm_models_and_sweeps_list_one_line_each_like_missions(tmp_path):
    helped = qrm(tmp_path, "--help").stdout
    for kind in ("mission", "model", "sweep"):
        r = qrm(tmp_path, SHIPPED[kind])
        assert r.returncode == 0, r.stderr
        lines = r.stdout.splitlines()
        assert [ln.split()[0] for ln in lines] == shipped_names(kind)
        assert f"{SHIPPED[kind]} " in helped  # listed by `qrm --help`
    models = {ln.split()[0]: ln for ln in qrm(tmp_path, "models").stdout.splitlines()}
    assert "3 joints" in models["three_joint"] and "base_yaw, shoulder, elbow" in models["three_joint"]
    sweeps = {ln.split()[0]: ln for ln in qrm(tmp_path, "sweeps").stdout.splitlines()}
    assert "point-stabilization" in sweeps["smoke"] and "6 runs" in sweeps["smoke"]


def test_a_sweep_and_a_mission_by_name_from_an_empty_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = load_spec("three-joint-smoke")
    assert spec.name == "three-joint-smoke" and Path(spec.source) == data_path("sweeps/three-joint-smoke.toml")
    assert missions.read("three-joint-point-stabilization").joint_names == ("base_yaw", "shoulder", "elbow")


# --------------------------------------------------------------------------- a mission's model =
def _mission_naming(tmp_path: Path, model_value: str) -> Path:
    d = tmp_path / "missions"
    d.mkdir(exist_ok=True)
    text = without_model_line(THREE_JOINT_MISSION.read_text())
    path = d / "arm.toml"
    path.write_text(f"model = {model_value!r}\n" + text)
    return path


def test_a_relative_model_path_is_read_from_the_mission_files_directory(tmp_path, monkeypatch):
    (tmp_path / "arm.toml").write_text(data_path("models/three_joint.toml").read_text())
    mission = _mission_naming(tmp_path, "../arm.toml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # neither the mission's directory nor the model's
    m = missions.load(mission)
    assert Path(m.model).resolve() == (tmp_path / "arm.toml").resolve()
    assert m.joint_names == ("base_yaw", "shoulder", "elbow")


def test_a_relative_model_path_not_found_says_where_it_looked(tmp_path, monkeypatch):
    mission = _mission_naming(tmp_path, "../arm.toml")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(missions.MissionError) as e:
        missions.load(mission)
    msg = str(e.value)
    assert "model = '../arm.toml': not found at " + str(tmp_path / "arm.toml") in msg, msg
    assert f"relative to the mission file: {mission}" in msg, msg


def test_a_mission_names_a_shipped_model_or_gets_the_list(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert missions.load(_mission_naming(tmp_path, "three_joint")).model == str(data_path("models/three_joint.toml"))
    with pytest.raises(missions.MissionError, match=r"arm.toml: model = 'four_joint': unknown model.*three_joint"):
        missions.load(_mission_naming(tmp_path, "four_joint"))


def test_a_mission_for_another_arm_without_its_model_names_the_fallback(tmp_path):
    (tmp_path / "m.toml").write_text(without_model_line(THREE_JOINT_MISSION.read_text()))
    with pytest.raises(missions.MissionError) as e:
        missions.load(tmp_path / "m.toml")
    msg = str(e.value)
    assert "no `model =`" in msg and "paper" in msg and "theta1, theta2" in msg, msg
    assert 'model = "NAME"' in msg and "--model" in msg, msg
    r = qrm(tmp_path, "simulate", "m.toml", "--out", "out")
    assert r.returncode == 2 and "no `model =`" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    # a mission for the paper's arm keeps its plain error (no hint about another model)
    bad = data_path("missions/point-stabilization.toml").read_text().replace("kind =", "kind = 'x'\nold_kind =", 1)
    (tmp_path / "p.toml").write_text(bad)
    with pytest.raises(missions.MissionError) as e:
        missions.load(tmp_path / "p.toml")
    assert "model =" not in str(e.value)


def test_animate_and_the_mjcf_export_take_a_model_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert user_model_file("three_joint") == model_file("three_joint") == data_path("models/three_joint.toml")
    with pytest.raises(ModelFileError, match=r"model = 'nope': unknown model.*`qrm models`"):
        user_model_file("nope")
