"""Bad input at every entry point other than the model file's own table
(tests/test_model_file.py): mission files, sweep specs, CLI arguments, runtime.simulate,
runtime.load_model.  Each is rejected with ONE line naming the field and the value;
the CLI exits 2 without a traceback and writes nothing."""
from __future__ import annotations

import copy
import tomllib

import numpy as np
import pytest

import runtime
from formats.model_file import DEFAULT_MODEL
from runtime import missions, sweep
from runtime.__main__ import main

MISSION = tomllib.loads((missions.MISSION_DIR / "point-stabilization.toml").read_text())
SPEC = tomllib.loads((sweep.SWEEP_DIR / "smoke.toml").read_text())
MODEL_TEXT = DEFAULT_MODEL.read_text()


def edited(base, path, value=None, delete=False):
    d = copy.deepcopy(base)
    *head, last = [int(k) if k.isdigit() else k for k in path.split(".")]
    t = d
    for k in head:
        t = t[k]
    if delete:
        del t[last]
    else:
        t[last] = value
    return d


# (id, entry point, argument, needles that the one-line message must contain)
MISSION_CASES = [
    ("negative-duration", edited(MISSION, "duration", -1.0), ["duration", "-1.0"]),
    ("string-duration", edited(MISSION, "duration", "20"), ["duration", "'20'"]),
    ("nan-com", edited(MISSION, "initial.com", [0.0, float("nan"), 1.0]), ["initial.com[1]", "nan"]),
    ("short-com", edited(MISSION, "initial.com", [0.0, 1.0]), ["initial.com", "3 numbers"]),
    ("unknown-key", edited(MISSION, "initial.velocity", [0, 0, 0]), ["initial.velocity", "unknown key"]),
    ("missing-reference", edited(MISSION, "reference", delete=True), ["reference", "missing"]),
    ("pitch-at-singularity", edited(MISSION, "initial.attitude", [0.0, 1.5707963, 0.0]),
     ["initial.attitude[1]", "1.5707963", "Euler"]),
    ("dt-too-large", edited(MISSION, "integrator.dt", 0.003), ["integrator.dt", "0.003"]),
    ("zero-dt", edited(MISSION, "integrator.dt", 0.0), ["integrator.dt", "0.0"]),
    ("bad-law", edited(MISSION, "controller.law", "lqr"), ["controller.law", "'lqr'", "ndobc"]),
    ("saturation-string", edited(MISSION, "controller.saturation", "yes"), ["controller.saturation", "'yes'"]),
    ("negative-gain", edited(MISSION, "controller.gamma_l", -4.0), ["controller.gamma_l", "-4.0"]),
    ("bad-plant", edited(MISSION, "plant", "rigid"), ["plant", "'rigid'", "coupled"]),
]


@pytest.mark.parametrize("data, needles", [c[1:] for c in MISSION_CASES], ids=[c[0] for c in MISSION_CASES])
def test_bad_mission_file(data, needles):
    with pytest.raises(missions.MissionError) as e:
        missions.parse(data, src="m.toml")
    _one_line(str(e.value), needles)


SPEC_CASES = [
    ("zero-runs", edited(SPEC, "runs", 0), ["runs", "0"]),
    ("float-seed", edited(SPEC, "seed", 1.5), ["seed", "1.5"]),
    ("unknown-controller", edited(SPEC, "controllers", ["ndobc", "lqr"]), ["controllers", "lqr"]),
    ("unknown-mission", edited(SPEC, "mission", "hover"), ["mission", "hover"]),
    ("mismatch-too-big", edited(SPEC, "scenario.0.mismatch", 0.9), ["scenario[0].mismatch", "0.9"]),
    ("zero-frequency", edited(SPEC, "scenario.0.disturbance.frequency", [0.0, 1.0]),
     ["scenario[0].disturbance.frequency", "[0.0, 1.0]", "positive"]),
    ("reversed-range", edited(SPEC, "scenario.0.disturbance.step_time", [2.0, 1.0]), ["step_time", "[2.0, 1.0]", "low <= high"]),
    ("noise-string", edited(SPEC, "scenario.0.noise.position", "1mm"), ["scenario[0].noise.position", "'1mm'"]),
    ("unknown-scenario-key", edited(SPEC, "scenario.0.wind", 3), ["scenario[0].wind", "unknown key"]),
    ("no-scenarios", edited(SPEC, "scenario", []), ["scenario", "non-empty"]),
    ("dt-too-large", edited(SPEC, "dt", 0.01), ["dt", "0.01"]),
    ("rk4-with-the-missions-etd4-step", edited(SPEC, "method", "rk4"), ["dt", "'rk4'", "0.002"]),
    ("too-many-steps", edited(SPEC, "duration", 1e5), ["duration", "100000.0", "steps"]),
]


@pytest.mark.parametrize("data, needles", [c[1:] for c in SPEC_CASES], ids=[c[0] for c in SPEC_CASES])
def test_bad_sweep_spec(data, needles):
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(data, src="s.toml")
    _one_line(str(e.value), needles)


API_CASES = [
    ("simulate-negative-duration", lambda: runtime.simulate("point-stabilization", duration=-2.0), ["duration", "-2.0"]),
    ("simulate-nan-dt", lambda: runtime.simulate("point-stabilization", dt=float("nan")), ["dt", "nan"]),
    ("simulate-unknown-mission", lambda: runtime.simulate("hover"), ["mission", "'hover'"]),
    ("simulate-zero-mass", lambda: runtime.simulate("point-stabilization", params={"m0": 0.0}), ["m0", "0.0"]),
    ("simulate-string-mass", lambda: runtime.simulate("point-stabilization", params={"m1": "1"}), ["m1", "'1'"]),
    ("simulate-unknown-param", lambda: runtime.simulate("point-stabilization", params={"mass": 5.0}), ["mass", "unknown"]),
    ("simulate-non-spd-inertia", lambda: runtime.simulate("point-stabilization", params={"I0xx": -0.2}),
     ["I0xx", "positive-definite"]),
    ("simulate-disturbance-shape", lambda: runtime.simulation.simulate(
        "point-stabilization", duration=0.01, disturbance=lambda t: np.zeros((t.size, 2))), ["disturbance", "shape"]),
    ("simulate-nan-noise", lambda: runtime.simulate(
        "point-stabilization", duration=0.1,
        noise=lambda t: np.where(t[:, None] > 0.05, np.nan, 0.0) * np.ones((1, 16))), ["noise[x]", "nan", "t = 0.05"]),
    ("load-model-unknown-param", lambda: runtime.load_model({"mass": 1.0}), ["mass", "unknown"]),
    ("load-model-nan", lambda: runtime.load_model({"m0": float("nan")}), ["m0", "nan"]),
    ("load-model-short-vector", lambda: runtime.load_model([1.0, 2.0]), ["vector", "16"]),
    ("load-model-non-spd-inertia", lambda: runtime.load_model({"I1xy": 0.01}), ["I1xx..I1yz", "positive-definite"]),
    ("load-model-backend", lambda: runtime.load_model(backend="julia"), ["backend", "'julia'"]),
    ("load-model-negative-length", lambda: runtime.load_model({"l": -0.5}), ["'l'", "-0.5"]),
]


@pytest.mark.parametrize("fn, needles", [c[1:] for c in API_CASES], ids=[c[0] for c in API_CASES])
def test_bad_api_call(fn, needles):
    import runtime.simulation  # noqa: F401  (the keyword-rich entry point)
    with pytest.raises(ValueError) as e:
        fn()
    _one_line(str(e.value), needles)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


CLI_CASES = [
    ("unknown-mission", lambda tp: ["simulate", "hover", "--out", str(tp / "o")], ["hover"]),
    ("duration-nan", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "nan"],
     ["--duration", "nan"]),
    ("dt-string", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--dt", "fast"], ["--dt", "fast"]),
    ("params-zero-mass", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--params",
                                     _write(tp, "m.toml", MODEL_TEXT.replace("mass = 5.0", "mass = 0.0"))],
     ["quadrotor.mass", "0.0"]),
    ("params-non-spd", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--params",
                                   _write(tp, "m.toml", MODEL_TEXT.replace("[0.2, 0.0, 0.0],", "[-0.2, 0.0, 0.0],"))],
     ["quadrotor.inertia", "positive-definite"]),
    ("params-nan-gravity", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--params",
                                       _write(tp, "m.toml", MODEL_TEXT.replace("gravity = 9.81", "gravity = nan"))],
     ["gravity", "nan"]),
    ("mission-file-negative-duration", lambda tp: ["simulate", _write(tp, "x.toml", (
        missions.MISSION_DIR / "point-stabilization.toml").read_text().replace("duration = 20.0", "duration = -20.0")),
        "--out", str(tp / "o")], ["duration", "-20.0"]),
    ("unwritable-out", lambda tp: ["simulate", "point-stabilization", "--duration", "0.01",
                                   "--out", str(tp / "file" / "sub")], ["--out", "not writable"]),
    ("too-many-steps", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "1e6"],
     ["--duration", "steps"]),
    ("sweep-missing-spec", lambda tp: ["sweep", "no-such-spec", "--out", str(tp / "o")], ["no-such-spec"]),
    ("sweep-bad-spec", lambda tp: ["sweep", _write(tp, "s.toml", (sweep.SWEEP_DIR / "smoke.toml").read_text()
                                                   .replace("runs = 2", "runs = -2")), "--out", str(tp / "o")],
     ["runs", "-2"]),
    ("sweep-unwritable-out", lambda tp: ["sweep", "smoke", "--out", str(tp / "file" / "sub")], ["--out", "not writable"]),
    ("sweep-zero-workers", lambda tp: ["sweep", "smoke", "--workers", "0"], ["--workers", "'0'"]),
    ("sweep-bad-executor", lambda tp: ["sweep", "smoke", "--executor", "mpi"], ["--executor", "mpi"]),
]


@pytest.mark.parametrize("argv", [c[1] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_bad_cli_input(argv, tmp_path, capsys):
    needles = {c[1]: c[2] for c in CLI_CASES}[argv]
    (tmp_path / "file").write_text("a file, not a directory")
    try:
        code = main(argv(tmp_path))
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "Traceback" not in err
    _one_line(err, needles)
    assert not (tmp_path / "o").exists()          # nothing written, not even the directory


def _one_line(msg, needles):
    assert len(msg.splitlines()) == 1, msg
    for n in needles:
        assert n in msg, (n, msg)
