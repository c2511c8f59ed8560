"""Values that used to be accepted and then failed (issue 20, class 7): each is refused
by the one check of its input (the API, the CLI and the sweep workers call it alike)
with ONE line naming the field and the value, or now does what it says.

  duration, dt          finite; duration <= limits.MAX_DURATION, dt >= limits.MIN_DT
                        (runtime.simulation.checks.check_run); dt = 5e-324 was an OverflowError
  gains                 in [GAIN_MIN, GAIN_MAX] (the model file's physical range;
                        control.options' _checked_scalar / _checked_vector, parse and check_options)
  gust_time_constant    in [0.05, 1e4] s (disturbances.gust_time_constant_ok: physics.parse,
                        physics.check_values from check_run, DrydenGust itself)
  observer              a bool (control.options.check_options); "false" was taken as true
  numbers               any numbers.Real but bool / np.bool_ (formats.validation.number)
  initial attitude      compared modulo 2 pi and wrapped into (-pi, pi] before the run
  status                "completed" only if the final EE error <= the mission's
                        [success] final_ee_error (default 0.10 m), else "missed: ..."
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from qrm_toolchain.formats import model_file as MF
from qrm_toolchain.formats import validation as V
from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.control import gains as C
from qrm_toolchain.runtime.plant import disturbances as D
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import limits
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation import run as sim
from qrm_toolchain.runtime.simulation.overrides import prepare

PS = missions.load("point-stabilization")
DATA = PS.data


def _one_line(msg, needles):
    assert len(msg.splitlines()) == 1, msg
    for n in needles:
        assert n in msg, (n, msg)


def _gains(**kw):
    return dataclasses.replace(PS.controller, gains=dataclasses.replace(PS.controller.gains, **kw))


def _file(**top):
    d = {k: v for k, v in DATA.items()}
    for k, v in top.items():
        d[k] = v
    return d


def _controller(**kw):
    return _file(controller={**DATA.get("controller", {}), **kw})


def _wind(**kw):
    return _file(drag={"linear": [0.1, 0.1, 0.1]}, wind={"gust": 0.5, **kw})


# (id, call, needles of the one line)
REFUSED = [
    # duration and dt: bounded before any step count is formed
    ("dt-5e-324", lambda: prepare("point-stabilization", dt=5e-324), ["dt", "5e-324", ">= 1e-06"]),
    ("dt-1e-9", lambda: prepare("point-stabilization", dt=1e-9), ["dt", "1e-09", "MIN_DT"]),
    ("duration-inf", lambda: prepare("point-stabilization", duration=math.inf), ["duration", "inf", "finite"]),
    ("duration-1e308", lambda: prepare("point-stabilization", duration=1e308), ["duration", "1e+308", "<= 1e+09"]),
    (
        "mission-duration-1e308",
        lambda: prepare(missions.parse(_file(duration=1e308), "x.toml")),
        ["duration", "1e+308", "MAX_DURATION"],
    ),
    (
        "mission-dt-5e-324",
        lambda: prepare(missions.parse(_file(integrator={**DATA.get("integrator", {}), "dt": 5e-324}), "x.toml")),
        ["dt", "5e-324"],
    ),
    ("memory-duration-inf", lambda: prepare(PS.with_(duration=math.inf)), ["duration", "inf"]),
    ("memory-dt-5e-324", lambda: prepare(PS.with_(dt=5e-324)), ["dt", "5e-324"]),
    # gains: the physical range
    (
        "gamma_l-1e300",
        lambda: prepare(PS.with_(controller=_gains(gamma_l=1e300))),
        ["controller.gamma_l", "1e+300", "[1e-09, 1e+09]"],
    ),
    ("gamma_l-1e-300", lambda: prepare(PS.with_(controller=_gains(gamma_l=1e-300))), ["controller.gamma_l", "1e-300"]),
    ("gamma_l-huge-int", lambda: prepare(PS.with_(controller=_gains(gamma_l=10**400))), ["controller.gamma_l", "1000"]),
    ("eps1-1e-300", lambda: prepare(PS.with_(controller=_gains(eps1=1e-300))), ["controller.eps1", "1e-300"]),
    (
        "K_l_bar-1e300",
        lambda: prepare(PS.with_(controller=_gains(K_l_bar=(1e300, 1.0, 1.0)))),
        ["controller.K_l_bar", "1e+300"],
    ),
    (
        "file-gamma_l-1e300",
        lambda: missions.parse(_controller(gamma_l=1e300), "x.toml"),
        ["x.toml", "controller.gamma_l", "1e+300"],
    ),
    (
        "file-lambda_s-1e12",
        lambda: missions.parse(_controller(lambda_s=[1e12] * 5), "x.toml"),
        ["x.toml", "controller.lambda_s", "1000000000000.0"],
    ),
    # the gust's time constant
    (
        "file-gust-tc-1e-300",
        lambda: missions.parse(_wind(gust_time_constant=1e-300), "x.toml"),
        ["x.toml", "wind.gust_time_constant", "1e-300", "0.05"],
    ),
    (
        "file-gust-tc-1e300",
        lambda: missions.parse(_wind(gust_time_constant=1e300), "x.toml"),
        ["wind.gust_time_constant", "1e+300"],
    ),
    (
        "api-gust-tc-1e-300",
        lambda: prepare(
            PS, plant_options=physics.PlantOptions(drag_linear=(0.1,) * 3, gust=0.5, gust_time_constant=1e-300)
        ),
        ["plant_options.gust_time_constant", "1e-300", "[0.05, 10000] s"],
    ),
    (
        "api-gust-tc-string",
        lambda: prepare(
            PS, plant_options=physics.PlantOptions(drag_linear=(0.1,) * 3, gust=0.5, gust_time_constant="1")
        ),
        ["plant_options.gust_time_constant", "'1'"],
    ),
    (
        "api-wind-inf",
        lambda: prepare(PS, plant_options=physics.PlantOptions(drag_linear=(0.1,) * 3, wind=(math.inf, 0.0, 0.0))),
        ["plant_options.wind", "inf"],
    ),
    ("dryden-tc-1e-300", lambda: D.DrydenGust((0.5,) * 3, 1e-300, (1,)), ["gust_time_constant", "1e-300"]),
    # booleans are bools
    (
        "observer-string-false",
        lambda: prepare("point-stabilization", observer="false"),
        ["observer", "'false'", "true or false"],
    ),
    ("observer-int", lambda: prepare("point-stabilization", observer=0), ["observer", "0", "true or false"]),
    (
        "options-saturation-string",
        lambda: prepare(PS.with_(controller=dataclasses.replace(PS.controller, saturation="no"))),
        ["saturation", "'no'"],
    ),
    # numbers: bools stay refused
    ("params-bool", lambda: prepare("point-stabilization", params={"m0": True}), ["m0", "True"]),
    ("params-np-bool", lambda: prepare("point-stabilization", params={"m0": np.bool_(True)}), ["m0", "True"]),
    ("params-huge-int", lambda: prepare("point-stabilization", params={"m0": 10**400}), ["m0", "finite"]),
    # the mission's tolerance
    (
        "success-negative",
        lambda: missions.parse(_file(success={"final_ee_error": -1.0}), "x.toml"),
        ["x.toml", "success.final_ee_error", "-1.0"],
    ),
    (
        "success-unknown-key",
        lambda: missions.parse(_file(success={"tilt": 1.0}), "x.toml"),
        ["success.tilt", "unknown key"],
    ),
    ("success-memory-nan", lambda: prepare(PS.with_(ee_tolerance=math.nan)), ["success.final_ee_error", "nan"]),
    # the initial pitch, modulo 2 pi (unchanged rule)
    (
        "pitch-2pi-plus-1.5",
        lambda: prepare(PS.with_(attitude0=np.array([0.0, 2 * math.pi + 1.5, 0.0]))),
        ["initial.attitude[1]", "modulo 2 pi"],
    ),
]


@pytest.mark.parametrize("fn", [c[1] for c in REFUSED], ids=[c[0] for c in REFUSED])
def test_refused_in_one_line(fn):
    needles = {c[1]: c[2] for c in REFUSED}[fn]
    with pytest.raises(ValueError) as e:
        fn()
    assert type(e.value) is not ValueError or "gust_time_constant" in str(e.value)
    _one_line(str(e.value), needles)


CLI = [
    ("dt-5e-324", ["--dt", "5e-324"], ["dt", "5e-324"]),
    ("duration-1e308", ["--duration", "1e308"], ["--duration", "1e+308"]),
]


@pytest.mark.parametrize("extra,needles", [c[1:] for c in CLI], ids=[c[0] for c in CLI])
def test_cli_refuses_in_one_line(extra, needles, tmp_path, capsys):
    try:
        code = main(["simulate", "point-stabilization", "--out", str(tmp_path / "o"), *extra])
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err
    _one_line(err, needles)
    assert not (tmp_path / "o").exists()


def test_the_bounds_are_those_stated():
    assert limits.MIN_DT == 1e-6 and limits.MAX_DURATION == 1e9
    assert limits.MAX_DURATION / limits.MIN_DT < 2**53  # duration / dt is an exact integer
    assert (C.GAIN_MIN, C.GAIN_MAX) == (MF.PHYSICAL_MIN, MF.PHYSICAL_MAX)
    assert missions.DEFAULT_EE_TOLERANCE == 0.10


@pytest.mark.parametrize("value", [np.float32(5.0), np.float64(5.0), np.int64(5), np.int32(5)])
def test_numpy_scalars_are_numbers(value):
    P = prepare("point-stabilization", params={"m0": value})
    assert P.plant_values["m0"] == 5.0
    assert V.number(ValueError, "s", "p", value) == 5.0
    assert V.number(ValueError, "s", "p", value, terse=True, positive=True) == 5.0


@pytest.mark.parametrize("value", [True, np.bool_(False), "1", None])
def test_bools_and_strings_are_not_numbers(value):
    for terse in (True, False):
        with pytest.raises(ValueError, match="must be a"):
            V.number(ValueError, "s", "p", value, terse=terse)


def test_numpy_gains_and_seconds_are_accepted():
    P = prepare(
        PS.with_(controller=_gains(gamma_l=np.float32(4.0))),
        duration=np.float32(1.0),
        dt=np.float64(5e-4),
        observer=np.bool_(True),
    )
    assert P.mission.controller.gains.gamma_l == 4.0 and P.mission.duration == 1.0


def test_extreme_gains_in_range_diverge_without_numpy_warnings():
    """gamma_l = 1e300 overflowed numpy in z(0); at the range's end the run is a
    divergence reported in its status, and numpy warns of nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = sim.simulate(PS.with_(controller=_gains(gamma_l=C.GAIN_MAX)), duration=0.2)
    assert r.metrics["status"].startswith("diverged")


@pytest.mark.parametrize("tc", [D.GUST_TIME_CONSTANT_MIN, D.GUST_TIME_CONSTANT_MAX])
def test_gust_time_constants_at_the_range_ends_run(tc):
    po = physics.PlantOptions(drag_linear=(0.1,) * 3, gust=0.5, gust_time_constant=tc)
    r = sim.simulate(PS, duration=0.5, plant_options=po)
    assert r.metrics["status"] == "completed" and np.isfinite(r["q"]).all()


def test_observer_false_is_false():
    P = prepare("point-stabilization", observer=False)
    assert P.mission.controller.observer is False


def test_initial_attitude_is_wrapped_and_the_run_converges():
    """Pitch 2 pi + 0.1 is pitch 0.1: the run starts there (it used to unwind a whole
    turn through the Euler singularity and diverge) and meets its target."""
    att = np.array([2 * math.pi - 0.2, 2 * math.pi + 0.1, -3 * math.pi])
    P = prepare(PS.with_(attitude0=att))
    assert np.allclose(P.mission.attitude0, [-0.2, 0.1, math.pi])
    assert np.allclose(missions.wrap_angles([math.pi, -math.pi, 3 * math.pi]), math.pi)
    r = sim.simulate(PS.with_(attitude0=np.array([0.0, 2 * math.pi + 0.1, 0.0])))
    assert r["q"][0, 4] == pytest.approx(0.1)
    assert r.metrics["status"] == "completed" and r.metrics["mission_met"] is True
    assert r.metrics["final_ee_error"] <= 0.05


def test_a_missed_mission_says_so():
    """Roll pi is accepted (no singularity) but does not end within 0.10 m of its
    target: the status says missed, with the error and the tolerance."""
    r = sim.simulate(PS.with_(attitude0=np.array([math.pi, 0.0, 0.0])))
    m = r.metrics
    err = m["final_ee_error"]
    assert err > missions.DEFAULT_EE_TOLERANCE
    assert m["mission_met"] is False and m["ee_tolerance"] == missions.DEFAULT_EE_TOLERANCE
    assert m["status"].startswith("missed: final EE error") and f"{err:.4g} m" in m["status"]
    _one_line(m["status"], ["success.final_ee_error", "0.1 m"])
    # a mission that allows that error is met
    loose = missions.parse(_file(success={"final_ee_error": 2 * err}), "loose.toml")
    assert loose.ee_tolerance == 2 * err
    r = sim.simulate(loose.with_(attitude0=np.array([math.pi, 0.0, 0.0])))
    assert r.metrics["status"] == "completed" and r.metrics["mission_met"] is True


def test_the_bundled_mission_is_met_and_a_shortened_run_is_not_judged():
    r = sim.simulate("point-stabilization")
    assert r.metrics["status"] == "completed" and r.metrics["mission_met"] is True
    r = sim.simulate("point-stabilization", duration=0.5)  # stops before the mission's end
    assert r.metrics["status"] == "completed" and r.metrics["mission_met"] is None


def test_model_file_nan_inertia_names_the_inertia(tmp_path):
    """Class 8's misnaming is the URDF converter's; the model file names the entry."""
    text = MF.DEFAULT_MODEL.read_text().replace("inertia = [[0.002,", "inertia = [[nan,", 1)
    assert "[[nan," in text
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(MF.ModelFileError) as e:
        MF.load(p)
    _one_line(str(e.value), ["inertia[0][0]", "nan", "finite"])
    assert "mass" not in str(e.value).split("=")[0]


@pytest.mark.parametrize(
    "key,value,needles",
    [
        ("dt", 5e-324, ["x.toml: dt", "5e-324", "MIN_DT"]),
        ("duration", 1e308, ["x.toml: duration", "1e+308", "MAX_DURATION"]),
        ("duration", math.inf, ["duration", "inf"]),
    ],
)
def test_sweep_spec_seconds_are_bounded_by_the_same_check(key, value, needles):
    import copy
    import tomllib

    from qrm_toolchain.runtime.sweep import spec as sweep

    spec = tomllib.loads((sweep.SWEEP_DIR / "smoke.toml").read_text())
    d = copy.deepcopy(spec)
    d[key] = value
    with pytest.raises(sweep.SweepError) as e:
        sweep.parse_spec(d, "x.toml")
    _one_line(str(e.value), needles)
