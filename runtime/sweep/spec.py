"""The sweep spec file (sweeps/*.toml, format in docs/robustness.md): parsed, validated,
checked against the runs it asks for, and the (scenario, run, controller) tasks it names.

A spec names a mission, a number of runs, a seed, the controllers to compare and one or
more scenarios: what is randomized (initial state, plant-controller mismatch,
time-varying disturbances, measurement noise, rotor lag, drag, wind) and whether the
actuators saturate.  The controllers: "ndobc" (the paper's law with its observer),
"no-observer" (the same law, tau_hat = 0: observer=False), "pd"
(ControllerOptions(law="pd")) and "lqr" (ControllerOptions(law="lqr"), docs/lqr.md).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from functools import partial
from os import PathLike

from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.resources import data_dir, shipped
from qrm_toolchain.runtime.plant import disturbances as dist_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import limits
from qrm_toolchain.runtime.simulation.mission import (
    METHODS,
    PITCH_RULE,
    Mission,
    MissionError,
    model_link_joints,
    pitch_ok,
)
from qrm_toolchain.runtime.simulation.mission import load as load_mission

CONTROLLERS = ("ndobc", "no-observer", "pd", "lqr", "nmpc")
SWEEP_DIR = data_dir("sweeps")
# what a sweep holds per task: the journal's line offset, and on --resume the line number of
# its kept row (int64 each); the summary streams the rows (runtime.sweep.summary)
ROW_BYTES = 16
Task = tuple[int, int, str]  # (scenario index, run, controller): one row of the sweep


class SweepError(ValueError):
    """A sweep's input is refused (the spec, --executor, --out, --resume's journal); one
    line naming field, value and rule."""


@dataclass(frozen=True)
class Scenario:
    name: str
    saturation: bool = False
    mismatch: float | dict = 0.0  # plant masses/inertias x U(1 - d, 1 + d)
    initial: dict = field(default_factory=dict)  # com, attitude, joints: U(-a, a) offsets
    # (joints: one amplitude, or joint name -> amplitude; mismatch: one factor, or
    # body -> factor with bodies "quadrotor" and the joints that carry a link)
    disturbance: dict = field(default_factory=dict)  # see _DIST_KEYS
    noise: dict = field(default_factory=dict)  # see _NOISE_KEYS
    # plant options (runtime.plant.options), each replacing the mission's table of that name:
    rotors: dict = field(default_factory=dict)  # time_constant: (lo, hi) s, initial
    drag: dict = field(default_factory=dict)  # linear, quadratic: (lo, hi) per body axis
    wind: dict = field(default_factory=dict)  # constant: per-axis amplitudes (m/s), gust, gust_time_constant


@dataclass(frozen=True)
class Success:
    final_ee_error: float = 0.10  # m
    max_tilt_deg: float = 60.0


@dataclass(frozen=True)
class Spec:
    name: str
    mission: str
    runs: int
    seed: int
    controllers: tuple
    scenarios: tuple
    success: Success = field(default_factory=Success)
    duration: float | None = None
    dt: float | None = None
    method: str | None = None  # integrator (default: the mission's)
    source: str = "<memory>"
    common_draws: bool = False  # run i of every scenario from the same seed (a parameter study)


_TOP = (
    "name",
    "mission",
    "runs",
    "seed",
    "controllers",
    "scenario",
    "success",
    "duration",
    "dt",
    "method",
    "description",
    "common_draws",
)
_SCENARIO = ("name", "saturation", "mismatch", "initial", "disturbance", "noise", "rotors", "drag", "wind")
_INITIAL = ("com", "attitude", "joints")
# mission: keep the mission's own constant tau_dL; constant / step / sinusoid / gust:
# per-axis amplitude bounds (N); their timing ranges.
_DIST_KEYS = ("mission", "constant", "step", "step_time", "sinusoid", "frequency", "gust", "gust_time_constant")
_NOISE_KEYS = ("position", "attitude", "joints", "velocity", "rate", "joint_rate")
_ROTOR_KEYS = ("time_constant", "initial")
_DRAG_KEYS = ("linear", "quadratic")
_WIND_KEYS = ("constant", "gust", "gust_time_constant")


# The shared checks (formats/validation.py) raising SweepError, worded as specs always
# were: unknown keys list `allowed` in its own order, an absent key shows None, a
# number breaks one "finite number" rule and every bound is a range [0, inf] by default.
_fail = partial(V.fail, SweepError)


def _check_keys(src: str, path: str, table, allowed: tuple, required: tuple = ()) -> None:
    V.check_keys(SweepError, src, path, table, required, allowed, listed=allowed, missing=None, top="")


def _number(src: str, path: str, v, lo: float = 0.0, hi: float = math.inf, lo_open: bool = False) -> float:
    return V.number(SweepError, src, path, v, lo=lo, hi=hi, lo_open=lo_open, terse=True)


def _flag(src: str, path: str, v) -> bool:
    if not isinstance(v, bool):
        _fail(src, path, v, "must be true or false")
    return v


def _range(src: str, path: str, v, lo: float = 0.0) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        _fail(src, path, v, "must be a list [low, high] of two numbers")
    low, high = (_number(src, f"{path}[{i}]", x, lo) for i, x in enumerate(v))
    if high < low:
        _fail(src, path, v, "must have low <= high")
    return (low, high)


def _value_or_range(src: str, path: str, v, lo: float, hi: float, lo_open: bool = False) -> tuple[float, float]:
    """A number (that value) or [low, high] (drawn uniformly) as (low, high)."""
    if isinstance(v, list):
        low, high = _range(src, path, v, lo)
        for i, x in enumerate((low, high)):
            _number(src, f"{path}[{i}]", x, lo=lo, hi=hi, lo_open=lo_open)
        return (low, high)
    x = _number(src, path, v, lo=lo, hi=hi, lo_open=lo_open)
    return (x, x)


def _per_name(src: str, path: str, v, names: tuple, hi: float) -> float | dict:
    """One amplitude for every name, or a table name -> amplitude (absent names: 0)."""
    if isinstance(v, dict):
        _check_keys(src, path, v, names)
        return {k: _number(src, f"{path}.{k}", x, hi=hi) for k, x in v.items()}
    return _number(src, path, v, hi=hi)


def _gust_time_constant(src: str, path: str, v) -> float:
    """The one rule of the Dryden time constant (runtime/plant/disturbances.py), in a spec."""
    x = _number(src, path, v, lo_open=True)
    if not dist_mod.gust_time_constant_ok(x):
        _fail(src, path, v, dist_mod.GUST_TIME_CONSTANT_RULE)
    return x


def _opt_seconds(src: str, key: str, v) -> float | None:
    return None if v is None else _number(src, key, v, lo_open=True)


# --------------------------------------------------------------------------- a scenario
def _scenario(src: str, path: str, table: dict, *, joints: tuple, bodies: tuple) -> Scenario:
    _check_keys(src, path, table, _SCENARIO, ("name",))
    V.file_name(SweepError, src, f"{path}.name", table["name"])  # it names figures/<name>-errors.png
    # checked in this order: the first broken rule is the one reported
    saturation = _flag(src, f"{path}.saturation", table.get("saturation", False))
    initial = _initial(src, f"{path}.initial", table.get("initial", {}), joints)
    disturbance = _disturbance(src, f"{path}.disturbance", table.get("disturbance", {}))
    noise = _noise(src, f"{path}.noise", table.get("noise", {}))
    mismatch = _per_name(src, f"{path}.mismatch", table.get("mismatch", 0.0), bodies, 0.5)
    return Scenario(
        name=table["name"],
        saturation=saturation,
        mismatch=mismatch,
        initial=initial,
        disturbance=disturbance,
        noise=noise,
        **_plant_tables(src, path, table),
    )


def _initial(src: str, path: str, table: dict, joints: tuple) -> dict:
    _check_keys(src, path, table, _INITIAL)
    return {
        k: (
            _per_name(src, f"{path}.{k}", v, joints, 1.0)
            if k == "joints"
            else _number(src, f"{path}.{k}", v, hi=1.0 if k != "com" else 10.0)
        )
        for k, v in table.items()
    }


def _disturbance(src: str, path: str, table: dict) -> dict:
    _check_keys(src, path, table, _DIST_KEYS)
    out = dict(table)
    for k, v in table.items():
        key_path = f"{path}.{k}"
        if k == "mission":
            _flag(src, key_path, v)
        elif k in ("step_time", "frequency"):
            out[k] = _range(src, key_path, v)
        elif k == "gust_time_constant":
            out[k] = _gust_time_constant(src, key_path, v)
        else:
            out[k] = _number(src, key_path, v, hi=100.0)
    if "frequency" in out and out["frequency"][0] <= 0:
        _fail(src, f"{path}.frequency", list(out["frequency"]), "must be positive frequencies (Hz)")
    return out


def _noise(src: str, path: str, table: dict) -> dict:
    _check_keys(src, path, table, _NOISE_KEYS)
    return {k: _number(src, f"{path}.{k}", v, hi=1.0) for k, v in table.items()}


def _plant_tables(src: str, path: str, table: dict) -> dict:
    """A scenario's [scenario.rotors], [scenario.drag], [scenario.wind] (runtime.plant.options)."""
    out = {}
    for key, keys, parse in (
        ("rotors", _ROTOR_KEYS, _rotors),
        ("drag", _DRAG_KEYS, _drag),
        ("wind", _WIND_KEYS, _wind),
    ):
        sub = table.get(key, {})
        _check_keys(src, f"{path}.{key}", sub, keys)
        if sub:
            out[key] = parse(src, f"{path}.{key}", sub)
    return out


def _rotors(src: str, path: str, table: dict) -> dict:
    if "time_constant" not in table:
        _fail(src, f"{path}.time_constant", None, "missing required key (s: a number or [low, high])")
    out = {
        "time_constant": _value_or_range(
            src, f"{path}.time_constant", table["time_constant"], 0.0, physics.MAX_TIME_CONSTANT, lo_open=True
        )
    }
    if "initial" in table:
        if table["initial"] not in physics.ROTOR_INITIAL:
            _fail(src, f"{path}.initial", table["initial"], f"must be one of {', '.join(physics.ROTOR_INITIAL)}")
        out["initial"] = table["initial"]
    return out


def _drag(src: str, path: str, table: dict) -> dict:
    return {k: _value_or_range(src, f"{path}.{k}", v, 0.0, physics.MAX_DRAG) for k, v in table.items()}


def _wind(src: str, path: str, table: dict) -> dict:
    wind = {}
    for k, v in table.items():
        key_path = f"{path}.{k}"
        if k == "constant" and isinstance(v, list):
            if len(v) != 3:
                _fail(src, key_path, v, "must be one amplitude (m/s) or a list of 3 (x, y, z)")
            wind[k] = tuple(_number(src, f"{key_path}[{i}]", x, hi=physics.MAX_WIND) for i, x in enumerate(v))
        elif k == "gust_time_constant":
            wind[k] = _gust_time_constant(src, key_path, v)
        else:
            wind[k] = _number(src, key_path, v, hi=physics.MAX_WIND)
    return wind


# --------------------------------------------------------------------------- the spec
def parse_spec(data: dict, src: str = "<memory>") -> Spec:
    """Validate a decoded sweep TOML document."""
    _check_keys(src, "", data, _TOP, ("name", "mission", "runs", "seed", "scenario"))
    V.file_name(SweepError, src, "name", data["name"])  # the default DIR is out/sweeps/<name>
    mission = _mission(src, data["mission"])
    runs, seed = _runs_and_seed(src, data["runs"], data["seed"])
    controllers = _controllers(src, data.get("controllers", ["ndobc"]))
    joints, bodies = mission.joint_names, ("quadrotor", *model_link_joints(src, "mission", mission.model))
    scenarios, _ = V.named_tables(
        SweepError,
        src,
        "scenario",
        data["scenario"],
        partial(_scenario, joints=joints, bodies=bodies),
        "scenario",
        hint=" ([[scenario]])",
    )
    _check_initial_pitch(src, scenarios, mission)
    success_table = data.get("success", {})
    _check_keys(src, "success", success_table, ("final_ee_error", "max_tilt_deg"))
    success = Success(**{k: _number(src, f"success.{k}", v, lo_open=True) for k, v in success_table.items()})
    method = data.get("method")
    if method is not None and method not in METHODS:
        _fail(src, "method", method, f"must be one of {', '.join(METHODS)}")
    spec = Spec(
        name=data["name"],
        mission=data["mission"],
        runs=runs,
        seed=seed,
        controllers=controllers,
        scenarios=scenarios,
        success=success,
        duration=_opt_seconds(src, "duration", data.get("duration")),
        dt=_opt_seconds(src, "dt", data.get("dt")),
        method=method,
        source=src,
        common_draws=_flag(src, "common_draws", data.get("common_draws", False)),
    )
    check_runs(spec, mission)
    _check_plant_tables(spec, mission)
    return spec


def _mission(src: str, name) -> Mission:
    try:
        mission = load_mission(name) if isinstance(name, str) else None
    except MissionError as e:
        _fail(src, "mission", name, str(e))
    if mission is None:
        _fail(src, "mission", name, "must be a mission name or .toml path (a string)")
    return mission


def _runs_and_seed(src: str, runs, seed) -> tuple[int, int]:
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= limits.MAX_RUNS:
        _fail(src, "runs", runs, f"must be an integer in [1, {limits.MAX_RUNS}]")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail(src, "seed", seed, "must be a non-negative integer")
    return runs, seed


def _controllers(src: str, names) -> tuple:
    if (
        not isinstance(names, list)
        or not names
        or any(c not in CONTROLLERS for c in names)
        or len(set(names)) != len(names)
    ):
        _fail(src, "controllers", names, f"must be a non-empty list of distinct names from {', '.join(CONTROLLERS)}")
    return tuple(names)


def _check_initial_pitch(src: str, scenarios: tuple, mission: Mission) -> None:
    """Every draw must pass the run's initial-pitch check."""
    pitch0 = float(mission.attitude0[1])
    for i, sc in enumerate(scenarios):
        amp = sc.initial.get("attitude", 0.0)
        if amp and not (pitch_ok(pitch0 - amp) and pitch_ok(pitch0 + amp)):
            _fail(
                src,
                f"scenario[{i}].initial.attitude",
                amp,
                f"with the mission's initial pitch {pitch0:.4g} rad a draw reaches pitch {pitch0 + amp:.4g} or "
                f"{pitch0 - amp:.4g} rad; {PITCH_RULE}",
            )


def check_runs(spec: Spec, mission: Mission | None = None, workers: int = 1) -> None:
    """A spec's runs through the one check every run passes (simulation.checks.check_run,
    the words of simulate and the CLI), as SweepError lines naming the spec's keys: the
    integrator and step, the step count against the memory of ``workers`` concurrent
    runs, and each scenario's controllers."""
    from qrm_toolchain.runtime.model.shared import shared_model
    from qrm_toolchain.runtime.simulation.checks import check_run

    mission = load_mission(spec.mission) if mission is None else mission
    src = spec.source
    fields = {
        k: f"{src}: {k}" if getattr(spec, k) is not None else f"{src}: {k} (the mission's {where})"
        for k, where in (("duration", "duration"), ("dt", "integrator.dt"), ("method", "integrator.method"))
    }
    fields |= {
        "name": f"{src}: mission {spec.mission!r}: name",
        "initial": f"{src}: mission initial",
        "controller": f"{src}: mission controller",
        "reference": f"{src}: mission reference",
    }
    as_run = replace(
        mission,
        duration=spec.duration or mission.duration,
        dt=spec.dt or mission.dt,
        method=spec.method or mission.method,
    )
    try:
        model = shared_model(mission.model)
    except ValueError as e:
        raise SweepError(f"{src}: mission = {spec.mission!r}: {e}") from None
    # A sweep run's disturbance is always a callable of time (runtime.plant.disturbances.Sum).
    check_run(as_run, model, fields=fields, error=SweepError, signals=True, workers=workers)
    rows = task_count(spec)  # the journal's offsets (journal.Done), 16 bytes a task
    need, budget = rows * ROW_BYTES, limits.MEMORY_FRACTION * limits.available_memory()
    if need > budget:
        _fail(
            src,
            "runs",
            spec.runs,
            f"{rows} rows ({spec.runs} runs x {len(spec.scenarios)} scenarios x "
            f"{len(spec.controllers)} controllers) need ~{limits.gib(need)} to journal; "
            f"{limits.gib(budget)} is {limits.MEMORY_FRACTION:.0%} of the memory available",
        )


def _check_plant_tables(spec: Spec, mission: Mission) -> None:
    """Wind needs drag (the scenario's or the mission's); classical RK4 needs a step no
    longer than the shortest rotor time constant (runtime.plant.options.check_step)."""
    method, dt = spec.method or mission.method, spec.dt or mission.dt
    for i, sc in enumerate(spec.scenarios):
        path = f"scenario[{i}]"
        if sc.wind and not sc.drag and mission.plant_options.drag_linear is None:
            _fail(
                spec.source,
                f"{path}.wind",
                dict(sc.wind),
                "needs [scenario.drag] or the mission's [drag] (the wind acts through the body drag)",
            )
        tau = sc.rotors.get("time_constant", (mission.plant_options.rotor_time_constant,) * 2)[0]
        if tau is not None:
            physics.check_step(
                physics.PlantOptions(rotor_time_constant=tau),
                method,
                dt / mission.substeps,
                SweepError,
                f"{spec.source}: {path}.rotors.time_constant (low end)",
            )


def load_spec(path: str | PathLike[str]) -> Spec:
    """A Spec from a shipped spec's name (sweeps/<name>.toml, e.g. "mission1-mc") or a path,
    by formats.resources.shipped's rule (one for models, missions and sweeps)."""
    file = shipped("sweep", path, field="spec", error=SweepError)

    def unreadable(e: OSError) -> str:
        return f"spec = {str(path)!r}: cannot read sweep spec ({e.strerror}; `qrm sweeps` lists the shipped ones)"

    _, data = V.load_toml(SweepError, file, "sweep spec", unreadable)
    return parse_spec(data, src=str(file))


# --------------------------------------------------------------------------- its tasks
def task_count(spec: Spec) -> int:
    return len(spec.scenarios) * spec.runs * len(spec.controllers)


def iter_tasks(spec: Spec) -> Iterator[Task]:
    """(scenario index, run, controller) in the order of the rows, lazily (a 1e6-run
    sweep never holds its task list)."""
    for si in range(len(spec.scenarios)):
        for r in range(spec.runs):
            for c in spec.controllers:
                yield (si, r, c)


def is_task(spec: Spec, task: Task) -> bool:
    si, r, c = task
    return 0 <= si < len(spec.scenarios) and 0 <= r < spec.runs and c in spec.controllers


def row_order(spec: Spec, row: dict) -> tuple:
    """A row's (scenario index, run, controller index): the order of the tasks."""
    names = [sc.name for sc in spec.scenarios]
    return (names.index(row["scenario"]), int(row["run"]), spec.controllers.index(row["controller"]))
