"""Bad input at every entry point other than the model file's own table
(tests/test_model_file.py): mission files, sweep specs, CLI arguments, runtime.simulate,
runtime.load_model.  Each is rejected with ONE line naming the field and the value;
the CLI exits 2 without a traceback and writes nothing."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain import runtime
from qrm_toolchain.formats import model_file
from qrm_toolchain.formats.model_file import DEFAULT_MODEL
from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.sweep import spec as sweep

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
    (
        "pitch-at-singularity",
        edited(MISSION, "initial.attitude", [0.0, 1.5707963, 0.0]),
        ["initial.attitude[1]", "1.5707963", "Euler"],
    ),
    ("dt-too-large", edited(MISSION, "integrator.dt", 0.003), ["integrator.dt", "0.003"]),
    ("zero-dt", edited(MISSION, "integrator.dt", 0.0), ["integrator.dt", "0.0"]),
    ("bad-law", edited(MISSION, "controller.law", "mpc"), ["controller.law", "'mpc'", "ndobc"]),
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
    ("unknown-controller", edited(SPEC, "controllers", ["ndobc", "mpc"]), ["controllers", "mpc"]),
    ("unknown-mission", edited(SPEC, "mission", "hover"), ["mission", "hover"]),
    ("mismatch-too-big", edited(SPEC, "scenario.0.mismatch", 0.9), ["scenario[0].mismatch", "0.9"]),
    (
        "zero-frequency",
        edited(SPEC, "scenario.0.disturbance.frequency", [0.0, 1.0]),
        ["scenario[0].disturbance.frequency", "[0.0, 1.0]", "positive"],
    ),
    (
        "reversed-range",
        edited(SPEC, "scenario.0.disturbance.step_time", [2.0, 1.0]),
        ["step_time", "[2.0, 1.0]", "low <= high"],
    ),
    ("noise-string", edited(SPEC, "scenario.0.noise.position", "1mm"), ["scenario[0].noise.position", "'1mm'"]),
    ("unknown-scenario-key", edited(SPEC, "scenario.0.turbulence", 3), ["scenario[0].turbulence", "unknown key"]),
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
    (
        "simulate-negative-duration",
        lambda: runtime.simulate("point-stabilization", duration=-2.0),
        ["duration", "-2.0"],
    ),
    ("simulate-nan-dt", lambda: runtime.simulate("point-stabilization", dt=float("nan")), ["dt", "nan"]),
    ("simulate-unknown-mission", lambda: runtime.simulate("hover"), ["mission", "'hover'"]),
    ("simulate-zero-mass", lambda: runtime.simulate("point-stabilization", params={"m0": 0.0}), ["m0", "0.0"]),
    ("simulate-string-mass", lambda: runtime.simulate("point-stabilization", params={"m1": "1"}), ["m1", "'1'"]),
    (
        "simulate-unknown-param",
        lambda: runtime.simulate("point-stabilization", params={"mass": 5.0}),
        ["mass", "unknown"],
    ),
    (
        "simulate-non-spd-inertia",
        lambda: runtime.simulate("point-stabilization", params={"I0xx": -0.2}),
        ["I0xx", "positive-definite"],
    ),
    (
        "simulate-disturbance-shape",
        lambda: runtime.simulation.run.simulate(
            "point-stabilization", duration=0.01, disturbance=lambda t: np.zeros((t.size, 2))
        ),
        ["disturbance", "shape"],
    ),
    (
        "simulate-nan-noise",
        lambda: runtime.simulate(
            "point-stabilization",
            duration=0.1,
            noise=lambda t: np.where(t[:, None] > 0.05, np.nan, 0.0) * np.ones((1, 16)),
        ),
        ["noise[x]", "nan", "t = 0.05"],
    ),
    ("load-model-unknown-param", lambda: runtime.load_model({"mass": 1.0}), ["mass", "unknown"]),
    ("load-model-nan", lambda: runtime.load_model({"m0": float("nan")}), ["m0", "nan"]),
    ("load-model-short-vector", lambda: runtime.load_model([1.0, 2.0]), ["vector", "16"]),
    ("load-model-non-spd-inertia", lambda: runtime.load_model({"I1xy": 0.01}), ["I1xx..I1yz", "positive-definite"]),
    ("load-model-backend", lambda: runtime.load_model(backend="julia"), ["backend", "'julia'"]),
    ("load-model-negative-length", lambda: runtime.load_model({"l": -0.5}), ["'l'", "-0.5"]),
]


@pytest.mark.parametrize("fn, needles", [c[1:] for c in API_CASES], ids=[c[0] for c in API_CASES])
def test_bad_api_call(fn, needles):
    import qrm_toolchain.runtime.simulation.run  # noqa: F401  (the keyword-rich entry point)

    with pytest.raises(ValueError) as e:
        fn()
    _one_line(str(e.value), needles)


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


CLI_CASES = [
    ("unknown-mission", lambda tp: ["simulate", "hover", "--out", str(tp / "o")], ["hover"]),
    (
        "duration-nan",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "nan"],
        ["--duration", "nan"],
    ),
    (
        "dt-string",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--dt", "fast"],
        ["--dt", "fast"],
    ),
    (
        "params-zero-mass",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", MODEL_TEXT.replace("mass = 5.0", "mass = 0.0")),
        ],
        ["quadrotor.mass", "0.0"],
    ),
    (
        "params-non-spd",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", MODEL_TEXT.replace("[0.2, 0.0, 0.0],", "[-0.2, 0.0, 0.0],")),
        ],
        ["quadrotor.inertia", "positive-definite"],
    ),
    (
        "params-nan-gravity",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", MODEL_TEXT.replace("gravity = 9.81", "gravity = nan")),
        ],
        ["gravity", "nan"],
    ),
    (
        "params-joint-limits-exclude-the-reference",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(
                tp,
                "m.toml",
                MODEL_TEXT.replace(
                    "axis = [0.0, 0.0, 1.0]",
                    "axis = [0.0, 0.0, 1.0]\n[arm.joints.limits]\nlower = -1.0\nupper = 1.0",
                    1,
                ),
            ),
        ],
        ["reference.theta1 = [0.0, 1.0]", "reaches 20 rad", "theta1's limits [-1.0, 1.0] rad"],
    ),
    (
        "mission-file-negative-duration",
        lambda tp: [
            "simulate",
            _write(
                tp,
                "x.toml",
                (missions.MISSION_DIR / "point-stabilization.toml")
                .read_text()
                .replace("duration = 20.0", "duration = -20.0"),
            ),
            "--out",
            str(tp / "o"),
        ],
        ["duration", "-20.0"],
    ),
    (
        "unwritable-out",
        lambda tp: ["simulate", "point-stabilization", "--duration", "0.01", "--out", str(tp / "file" / "sub")],
        ["--out", "not writable"],
    ),
    (
        "too-many-steps",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "1e6"],
        ["--duration", "steps"],
    ),
    ("sweep-missing-spec", lambda tp: ["sweep", "no-such-spec", "--out", str(tp / "o")], ["no-such-spec"]),
    (
        "sweep-bad-spec",
        lambda tp: [
            "sweep",
            _write(tp, "s.toml", (sweep.SWEEP_DIR / "smoke.toml").read_text().replace("runs = 2", "runs = -2")),
            "--out",
            str(tp / "o"),
        ],
        ["runs", "-2"],
    ),
    (
        "sweep-unwritable-out",
        lambda tp: ["sweep", "smoke", "--out", str(tp / "file" / "sub")],
        ["--out", "not writable"],
    ),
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
    assert not (tmp_path / "o").exists()  # nothing written, not even the directory


def _one_line(msg, needles):
    assert len(msg.splitlines()) == 1, msg
    for n in needles:
        assert n in msg, (n, msg)


# ---- hardening (issue 10): names that become paths, checks on every entry point,
# values that used to be accepted and crash later.  One line, field and value named.
import dataclasses  # noqa: E402
import math  # noqa: E402

from qrm_toolchain.runtime.control.options import ControllerOptions  # noqa: E402

PS = missions.load("point-stabilization")
TWO_PI = 2 * math.pi


def _mission_text(**subs):
    t = (missions.MISSION_DIR / "point-stabilization.toml").read_text()
    for old, new in subs.items():
        assert old in t, old
        t = t.replace(old, new)
    return t


NAME_LINE = 'name = "point-stabilization"'

HARDENED_MISSION_CASES = [
    ("name-absolute", edited(MISSION, "name", "/tmp/escape"), ["name", "'/tmp/escape'", "file name"]),
    ("name-subdir", edited(MISSION, "name", "sub/dir"), ["name", "'sub/dir'", "no '/'"]),
    ("name-dotdot", edited(MISSION, "name", ".."), ["name", "'..'", "file name"]),
    ("name-hidden", edited(MISSION, "name", ".hidden"), ["name", "'.hidden'"]),
    ("name-nul", edited(MISSION, "name", "a\0b"), ["name", "'a\\x00b'"]),
    ("name-space", edited(MISSION, "name", "two words"), ["name", "'two words'"]),
    ("name-not-string", edited(MISSION, "name", 3), ["name", "3", "file name"]),
    (
        "pitch-beyond-80-deg-modulo-2pi",
        edited(MISSION, "initial.attitude", [0.0, TWO_PI + 1.5, 0.0]),
        ["initial.attitude[1]", "modulo 2 pi", "80 deg"],
    ),
    (
        "pitch-below-minus-2pi",
        edited(MISSION, "initial.attitude", [0.0, -TWO_PI - 1.5, 0.0]),
        ["initial.attitude[1]", "-7.78"],
    ),
    ("substeps-unbounded", edited(MISSION, "integrator.substeps", 1000), ["integrator.substeps", "1000", "16"]),
    (
        "inf-gain-list",
        edited(MISSION, "controller.K_l_bar", [float("inf"), 2.6, 2.6]),
        ["controller.K_l_bar", "inf", "positive"],
    ),
    ("duration-below-one-step", edited(MISSION, "duration", 0.001), ["duration", "0.001", "integrator.dt"]),
]


@pytest.mark.parametrize(
    "data, needles", [c[1:] for c in HARDENED_MISSION_CASES], ids=[c[0] for c in HARDENED_MISSION_CASES]
)
def test_hardened_mission_file(data, needles):
    with pytest.raises(missions.MissionError) as e:
        missions.parse(data, src="m.toml")
    _one_line(str(e.value), needles)


HARDENED_SPEC_CASES = [
    ("name-absolute", edited(SPEC, "name", "/etc/x"), ["name", "'/etc/x'", "file name"]),
    ("name-dotdot", edited(SPEC, "name", ".."), ["name", "'..'"]),
    ("scenario-name-subdir", edited(SPEC, "scenario.0.name", "a/b"), ["scenario[0].name", "'a/b'"]),
    ("scenario-name-nul", edited(SPEC, "scenario.0.name", "a\0"), ["scenario[0].name", "\\x00"]),
    ("duration-below-one-step", edited(SPEC, "duration", 1e-4), ["duration", "0.0001", "at least one step"]),
    ("huge-duration", edited(SPEC, "duration", 1e9), ["duration", "1000000000.0", "steps", "GiB"]),
    ("rk4-with-too-large-dt", edited(edited(SPEC, "method", "rk4"), "dt", 0.003), ["dt", "0.003", "'rk4'"]),
    ("too-many-runs", edited(SPEC, "runs", 1_000_001), ["runs", "1000001", "1000000"]),
]


@pytest.mark.parametrize("data, needles", [c[1:] for c in HARDENED_SPEC_CASES], ids=[c[0] for c in HARDENED_SPEC_CASES])
def test_hardened_sweep_spec(data, needles):
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(data, src="s.toml")
    _one_line(str(e.value), needles)


def test_spec_attitude_offsets_that_reach_the_singularity_are_refused(tmp_path):
    """A draw's initial pitch passes the run's check (modulo 2 pi): a spec whose offsets
    can leave it is refused when parsed, not by a worker in the middle of the sweep."""
    m = tmp_path / "tilted.toml"
    m.write_text(
        _mission_text(**{"attitude = [0.3141592653589793, 0.28559933214452665, 0.0]": "attitude = [0.0, 1.0, 0.0]"})
    )
    data = edited(edited(SPEC, "mission", str(m)), "scenario.0.initial.attitude", 0.5)
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(data, src="s.toml")
    _one_line(str(e.value), ["scenario[0].initial.attitude", "0.5", "1.5", "80 deg"])


def _geometry_file(tp):
    return _write(tp, "geo.toml", MODEL_TEXT.replace("com = [0.0, 0.0, -0.25]", "com = [0.0, 0.0, -0.3]"))


def _rotors(tau):
    from qrm_toolchain.runtime.plant import options as physics

    return physics.PlantOptions(rotor_time_constant=tau)


def _gains(**kw):
    return ControllerOptions(gains=dataclasses.replace(PS.controller.gains, **kw))


HARDENED_API_CASES = [
    (
        "duration-below-one-step",
        lambda tp: runtime.simulate("point-stabilization", duration=1e-5),
        ["duration", "1e-05", "at least one step"],
    ),
    (
        "duration-1e9",
        lambda tp: runtime.simulate("point-stabilization", duration=1e9),
        ["duration", "1000000000.0", "steps", "GiB"],
    ),
    (
        "rk4-dt-0.003",
        lambda tp: runtime.simulate("point-stabilization", duration=0.01, dt=0.003, method="rk4"),
        ["dt", "0.003", "'rk4'", "0.0008"],
    ),
    (
        "rk4-with-the-missions-etd4-step",
        lambda tp: runtime.simulate("point-stabilization", method="rk4"),
        ["dt (the mission's integrator.dt)", "0.002", "'rk4'"],
    ),
    ("unknown-method", lambda tp: runtime.simulate("point-stabilization", method="euler"), ["method", "'euler'"]),
    (
        "inf-gain",
        lambda tp: runtime.simulate("point-stabilization", controller=_gains(K_l_bar=(math.inf, 2.6, 2.6))),
        ["controller.K_l_bar", "inf"],
    ),
    (
        "nan-gamma",
        lambda tp: runtime.simulate("point-stabilization", controller=_gains(gamma_l=math.nan)),
        ["controller.gamma_l", "nan"],
    ),
    (
        "short-shape-gains",
        lambda tp: runtime.simulate("point-stabilization", controller=_gains(lambda_s=(1.0,) * 4)),
        ["controller.lambda_s", "5 positive"],
    ),
    (
        "pitch-2pi-plus-1.5",
        lambda tp: runtime.simulate(dataclasses.replace(PS, attitude0=np.array([0, TWO_PI + 1.5, 0]))),
        ["initial.attitude[1]", "7.78", "modulo 2 pi"],
    ),
    (
        "nan-initial-com",
        lambda tp: runtime.simulate(dataclasses.replace(PS, com0=np.array([0, np.nan, 1.0]))),
        ["initial", "com0", "finite"],
    ),
    (
        "name-escapes-out",
        lambda tp: runtime.simulate(dataclasses.replace(PS, name="../escape")),
        ["mission name", "'../escape'"],
    ),
    (
        "name-absolute",
        lambda tp: runtime.simulate(dataclasses.replace(PS, name="/tmp/abs")),
        ["mission name", "'/tmp/abs'"],
    ),
    ("substeps-1000", lambda tp: runtime.simulate(dataclasses.replace(PS, substeps=1000)), ["substeps", "1000"]),
    (
        "nan-constant-disturbance",
        lambda tp: runtime.simulate("point-stabilization", disturbance=[np.nan, 0, 0]),
        ["disturbance", "nan"],
    ),
    (
        "params-file-other-geometry",
        lambda tp: runtime.simulate("point-stabilization", params=_geometry_file(tp)),
        ["params", "arm coms", "-0.6", "model="],
    ),
    (
        "params-model-huge-rotor-speed",
        lambda tp: runtime.simulate(
            "point-stabilization",
            params=dataclasses.replace(
                model_file.load(), actuators=dataclasses.replace(model_file.load().actuators, max_rotor_speed=1e308)
            ),
        ),
        ["actuators.max_rotor_speed", "1e+308", "1e+09"],
    ),
    (
        "params-tiny-link-inertia",
        lambda tp: runtime.simulate("point-stabilization", params={"I1xx": 1e-308, "I1yy": 1e-308, "I1zz": 1e-308}),
        ["I1xx..I1yz", "principal moments", "1e-09"],
    ),
    ("params-huge-mass", lambda tp: runtime.simulate("point-stabilization", params={"m0": 1e300}), ["m0", "1e+300"]),
    (
        "model-missing",
        lambda tp: runtime.simulate("point-stabilization", model="/nonexistent.toml"),
        ["model", "'/nonexistent.toml'"],
    ),
    (
        "rk4-step-beyond-the-rotor-lag",
        lambda tp: runtime.simulate("point-stabilization", method="rk4", dt=5e-4, plant_options=_rotors(1e-4)),
        ["rotors.time_constant", "0.0001", "rk4"],
    ),
    (
        "plant-options-not-options",
        lambda tp: runtime.simulate("point-stabilization", plant_options={"tau": 1}),
        ["plant_options", "PlantOptions"],
    ),
    (
        "load-model-tiny-inertia",
        lambda tp: runtime.load_model({"I1zz": 1e-12, "I1xx": 1e-12, "I1yy": 1e-12}),
        ["principal moments", "1e-09"],
    ),
    (
        "load-model-params-other-geometry",
        lambda tp: runtime.load_model(params=_geometry_file(tp)),
        ["params", "arm coms", "load_model(model=...)"],
    ),
]


@pytest.mark.parametrize("fn", [c[1] for c in HARDENED_API_CASES], ids=[c[0] for c in HARDENED_API_CASES])
def test_hardened_api_call(fn, tmp_path):
    needles = {c[1]: c[2] for c in HARDENED_API_CASES}[fn]
    with pytest.raises(ValueError) as e:
        fn(tmp_path)
    _one_line(str(e.value), needles)


def _tree(depth):
    return "x = " + "[\n" * depth  # short lines: the nesting, not the line, is refused


HARDENED_CLI_CASES = [
    (
        "mission-name-absolute",
        lambda tp: [
            "simulate",
            _write(tp, "x.toml", _mission_text(**{NAME_LINE: 'name = "/tmp/abs"'})),
            "--out",
            str(tp / "o"),
        ],
        ["name", "'/tmp/abs'", "file name"],
    ),
    (
        "mission-name-subdir",
        lambda tp: [
            "simulate",
            _write(tp, "x.toml", _mission_text(**{NAME_LINE: 'name = "sub/dir"'})),
            "--out",
            str(tp / "o"),
        ],
        ["name", "'sub/dir'"],
    ),
    (
        "mission-name-dotdot",
        lambda tp: [
            "simulate",
            _write(tp, "x.toml", _mission_text(**{NAME_LINE: 'name = ".."'})),
            "--out",
            str(tp / "o"),
        ],
        ["name", "'..'"],
    ),
    (
        "mission-name-nul",
        lambda tp: [
            "simulate",
            _write(tp, "x.toml", _mission_text(**{NAME_LINE: 'name = "a\\u0000b"'})),
            "--out",
            str(tp / "o"),
        ],
        ["name", "\\x00"],
    ),
    (
        "mission-deeply-nested",
        lambda tp: ["simulate", _write(tp, "x.toml", _tree(50_000)), "--out", str(tp / "o")],
        ["x.toml", "not valid TOML", "nested too deeply"],
    ),
    (
        "mission-huge-file",
        lambda tp: ["simulate", _write(tp, "x.toml", "# " + "x" * (5 << 20) + "\n"), "--out", str(tp / "o")],
        ["x.toml", "larger than"],
    ),
    (
        "duration-below-one-step",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "0.0001"],
        ["--duration", "0.0001", "at least one step"],
    ),
    (
        "duration-1e9",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--duration", "1e9"],
        ["--duration", "steps", "GiB"],
    ),
    (
        "rk4-dt-0.003",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--method", "rk4", "--dt", "0.003"],
        ["--dt", "0.003", "'rk4'"],
    ),
    (
        "params-other-geometry",
        lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o"), "--params", _geometry_file(tp)],
        ["--params", "arm coms", "-0.6"],
    ),
    (
        "params-huge-rotor-speed",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", MODEL_TEXT.replace("max_rotor_speed = 2000.0", "max_rotor_speed = 1e308")),
        ],
        ["actuators.max_rotor_speed", "1e+308"],
    ),
    (
        "params-tiny-inertia",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", MODEL_TEXT.replace("0.002", "1e-308")),
        ],
        ["arm.joints[1].link.inertia", "principal moments"],
    ),
    (
        "params-deeply-nested",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--params",
            _write(tp, "m.toml", _tree(50_000)),
        ],
        ["m.toml", "nested too deeply"],
    ),
    (
        "model-deeply-nested",
        lambda tp: [
            "simulate",
            "point-stabilization",
            "--out",
            str(tp / "o"),
            "--model",
            _write(tp, "m.toml", "y = " + "{a = " * 30_000 + "\n"),
        ],
        ["m.toml", "not valid TOML"],
    ),
    (
        "rk4-step-beyond-the-rotor-lag",
        lambda tp: [
            "simulate",
            _write(
                tp,
                "x.toml",
                _mission_text(**{'method = "etd4"': 'method = "rk4"', "dt = 0.002 ": "dt = 0.0005 "})
                + "\n[rotors]\ntime_constant = 0.0001\n",
            ),
            "--out",
            str(tp / "o"),
        ],
        ["rotors.time_constant", "0.0001", "rk4"],
    ),
    ("out-with-nul", lambda tp: ["simulate", "point-stabilization", "--out", str(tp / "o") + "\0x"], ["--out", "NUL"]),
    (
        "sweep-spec-name-escapes",
        lambda tp: [
            "sweep",
            _write(
                tp, "s.toml", (sweep.SWEEP_DIR / "smoke.toml").read_text().replace('name = "smoke"', 'name = "../../x"')
            ),
            "--out",
            str(tp / "o"),
        ],
        ["name", "'../../x'"],
    ),
    (
        "sweep-scenario-name-absolute",
        lambda tp: [
            "sweep",
            _write(
                tp,
                "s.toml",
                (sweep.SWEEP_DIR / "smoke.toml").read_text().replace('name = "everything"', 'name = "/abs"'),
            ),
            "--out",
            str(tp / "o"),
        ],
        ["scenario[0].name", "'/abs'"],
    ),
    (
        "sweep-deeply-nested",
        lambda tp: ["sweep", _write(tp, "s.toml", _tree(50_000)), "--out", str(tp / "o")],
        ["s.toml", "nested too deeply"],
    ),
    (
        "sweep-duration-below-one-step",
        lambda tp: [
            "sweep",
            _write(
                tp,
                "s.toml",
                (sweep.SWEEP_DIR / "smoke.toml").read_text().replace("duration = 2.0", "duration = 0.0001"),
            ),
            "--out",
            str(tp / "o"),
        ],
        ["duration", "at least one step"],
    ),
    (
        "sweep-too-many-workers-for-memory",
        lambda tp: [
            "sweep",
            _write(
                tp,
                "s.toml",
                (sweep.SWEEP_DIR / "smoke.toml").read_text().replace("duration = 2.0", "duration = 4000.0"),
            ),
            "--workers",
            "4096",
            "--out",
            str(tp / "o"),
        ],
        ["duration", "4096 workers"],
    ),
]


@pytest.mark.parametrize("argv", [c[1] for c in HARDENED_CLI_CASES], ids=[c[0] for c in HARDENED_CLI_CASES])
def test_hardened_cli_input(argv, tmp_path, capsys):
    needles = {c[1]: c[2] for c in HARDENED_CLI_CASES}[argv]
    try:
        code = main(argv(tmp_path))
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "Traceback" not in err
    _one_line(err, needles)
    assert not (tmp_path / "o").exists()  # nothing written, not even the directory
    assert not Path("/tmp/abs.npz").exists()


def test_runs_beyond_what_the_machine_can_summarize_are_refused(monkeypatch):
    """The runs' limit follows the memory (runtime.simulation.limits), as the steps' does: with 64 MiB
    available, 1e6 runs x 3 controllers (46 MiB of journal offsets, 16 bytes a task: the summary
    streams the rows) are refused when the spec is parsed."""
    from qrm_toolchain.runtime.simulation import limits

    monkeypatch.setattr(limits, "available_memory", lambda: 64 << 20)
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(edited(SPEC, "runs", 1_000_000), src="s.toml")
    _one_line(str(e.value), ["runs = 1000000", "3000000 rows", "GiB"])
    assert sweep.parse_spec(edited(SPEC, "runs", 1000), src="s.toml").runs == 1000
