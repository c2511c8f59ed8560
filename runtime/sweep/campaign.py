"""Monte Carlo robustness campaigns: ``qrm sweep SPEC [--out DIR] [--executor ...]``.

A spec (sweeps/*.toml, format in docs/robustness.md) names a mission, a number of
runs, a seed, the controllers to compare and one or more scenarios: what is
randomized (initial state, plant-controller mismatch, time-varying disturbances,
measurement noise) and whether the actuators saturate.  Run i of scenario s draws
everything from numpy.random.SeedSequence(seed, spawn_key=(s, i)) and is simulated
once per controller with the same draws (common random numbers), so that the
controllers are compared on identical scenarios.  Nothing uses a global RNG: the
per-run metrics do not depend on which executor (processes, threads, Dask) ran them
or in which order.

The controllers: "ndobc" (the paper's law with its observer), "no-observer" (the
same law, tau_hat = 0: observer=False) and "pd" (ControllerOptions(law="pd")).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import hashlib
import io
import json
import logging
import math
import os
import re
import signal
import sys
import threading
import time
from array import array
from dataclasses import dataclass, field, replace
from functools import cache, partial
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.resources import data_dir
from qrm_toolchain.formats.terminal import bar
from qrm_toolchain.runtime.plant import disturbances as dist_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import limits
from qrm_toolchain.runtime.simulation.mission import METHODS, PITCH_RULE, MissionError, model_link_joints, pitch_ok
from qrm_toolchain.runtime.simulation.mission import load as load_mission

CONTROLLERS = ("ndobc", "no-observer", "pd")
EXECUTORS = ("processes", "threads", "dask")
SWEEP_DIR = data_dir("sweeps")
MAX_CHUNK, CHUNKS_PER_RUN = 25, 16   # tasks per submission: <= 25, >= 16 submissions
MAX_STEPS = limits.MAX_STEPS   # see runtime.simulation.limits: the step limit is the machine's memory
ROW_BYTES = 1024               # a result row held while a sweep is summarized (CSV line, keys)
# A run has crashed when the attitude leaves the region where the ZYX Euler
# coordinates are usable (T(Phi) is singular at |pitch| = 90 deg) or the vehicle flips.
CRASH_PITCH_DEG = 85.0
CRASH_TILT_DEG = 85.0
CRASH_COM_ERROR = 20.0         # m: the CoM is lost


# A --resume notice names this many set-aside lines, then counts the rest.
NOTICE_LINES = 5


class SweepError(ValueError):
    """A sweep spec is malformed; one line naming field, value and rule."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the pending runs were cancelled, the finished ones are in
    DIR/runs.csv (the message says how many and how to resume)."""


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class Scenario:
    name: str
    saturation: bool = False
    mismatch: object = 0.0                 # plant masses/inertias x U(1 - d, 1 + d)
    initial: dict = field(default_factory=dict)       # com, attitude, joints: U(-a, a) offsets
    # (joints: one amplitude, or joint name -> amplitude; mismatch: one factor, or
    # body -> factor with bodies "quadrotor" and the joints that carry a link)
    disturbance: dict = field(default_factory=dict)   # see _DIST_KEYS
    noise: dict = field(default_factory=dict)         # see _NOISE_KEYS
    # plant options (runtime.plant.options), each replacing the mission's table of that name:
    rotors: dict = field(default_factory=dict)        # time_constant: (lo, hi) s, initial
    drag: dict = field(default_factory=dict)          # linear, quadratic: (lo, hi) per body axis
    wind: dict = field(default_factory=dict)          # constant: per-axis amplitudes (m/s), gust, gust_time_constant


@dataclass(frozen=True)
class Success:
    final_ee_error: float = 0.10          # m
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
    method: str | None = None              # integrator (default: the mission's)
    source: str = "<memory>"
    common_draws: bool = False             # run i of every scenario from the same seed (a parameter study)


_TOP = ("name", "mission", "runs", "seed", "controllers", "scenario", "success", "duration", "dt",
        "method", "description", "common_draws")
_SCENARIO = ("name", "saturation", "mismatch", "initial", "disturbance", "noise", "rotors", "drag", "wind")
_INITIAL = ("com", "attitude", "joints")
# mission: keep the mission's own constant tau_dL; constant / step / sinusoid / gust:
# per-axis amplitude bounds (N); their timing ranges.
_DIST_KEYS = ("mission", "constant", "step", "step_time", "sinusoid", "frequency", "gust",
              "gust_time_constant")
_NOISE_KEYS = ("position", "attitude", "joints", "velocity", "rate", "joint_rate")
_ROTOR_KEYS = ("time_constant", "initial")
_DRAG_KEYS = ("linear", "quadratic")
_WIND_KEYS = ("constant", "gust", "gust_time_constant")


# The shared checks (derive/validation.py) raising SweepError, worded as specs always
# were: unknown keys list `allowed` in its own order, an absent key shows None, a
# number breaks one "finite number" rule and every bound is a range [0, inf] by default.
_fail = partial(V.fail, SweepError)


def _check_keys(src, path, table, allowed, required=()):
    V.check_keys(SweepError, src, path, table, required, allowed, listed=allowed, missing=None, top="")


def _number(src, path, v, lo=0.0, hi=math.inf, lo_open=False):
    return V.number(SweepError, src, path, v, lo=lo, hi=hi, lo_open=lo_open, terse=True)


def _range(src, path, v, lo=0.0):
    if not isinstance(v, list) or len(v) != 2:
        _fail(src, path, v, "must be a list [low, high] of two numbers")
    a, b = (_number(src, f"{path}[{i}]", x, lo) for i, x in enumerate(v))
    if b < a:
        _fail(src, path, v, "must have low <= high")
    return (a, b)


def _per_name(src, path, v, names, hi):
    """One amplitude for every name, or a table name -> amplitude (absent names: 0)."""
    if isinstance(v, dict):
        _check_keys(src, path, v, names)
        return {k: _number(src, f"{path}.{k}", x, hi=hi) for k, x in v.items()}
    return _number(src, path, v, hi=hi)


def _scenario(src, path, t, *, joints, bodies) -> Scenario:
    _check_keys(src, path, t, _SCENARIO, ("name",))
    V.file_name(SweepError, src, f"{path}.name", t["name"])     # it names figures/<name>-errors.png
    sat = t.get("saturation", False)
    if not isinstance(sat, bool):
        _fail(src, f"{path}.saturation", sat, "must be true or false")
    ini = t.get("initial", {})
    _check_keys(src, f"{path}.initial", ini, _INITIAL)
    ini = {k: (_per_name(src, f"{path}.initial.{k}", v, joints, 1.0) if k == "joints" else
               _number(src, f"{path}.initial.{k}", v, hi=1.0 if k != "com" else 10.0)) for k, v in ini.items()}
    d = dict(t.get("disturbance", {}))
    _check_keys(src, f"{path}.disturbance", d, _DIST_KEYS)
    for k, v in d.items():
        p = f"{path}.disturbance.{k}"
        if k == "mission":
            if not isinstance(v, bool):
                _fail(src, p, v, "must be true or false")
        elif k in ("step_time", "frequency"):
            d[k] = _range(src, p, v)
        elif k == "gust_time_constant":
            d[k] = _gust_time_constant(src, p, v)
        else:
            d[k] = _number(src, p, v, hi=100.0)
    if "frequency" in d and d["frequency"][0] <= 0:
        _fail(src, f"{path}.disturbance.frequency", list(d["frequency"]), "must be positive frequencies (Hz)")
    n = t.get("noise", {})
    _check_keys(src, f"{path}.noise", n, _NOISE_KEYS)
    n = {k: _number(src, f"{path}.noise.{k}", v, hi=1.0) for k, v in n.items()}
    return Scenario(name=t["name"], saturation=sat,
                    mismatch=_per_name(src, f"{path}.mismatch", t.get("mismatch", 0.0), bodies, 0.5),
                    initial=ini, disturbance=d, noise=n, **_plant_tables(src, path, t))


def _value_or_range(src, path, v, lo, hi, lo_open=False):
    """A number (that value) or [low, high] (drawn uniformly) as (low, high)."""
    if isinstance(v, list):
        a, b = _range(src, path, v, lo)
        for i, x in enumerate((a, b)):
            _number(src, f"{path}[{i}]", x, lo=lo, hi=hi, lo_open=lo_open)
        return (a, b)
    x = _number(src, path, v, lo=lo, hi=hi, lo_open=lo_open)
    return (x, x)


def _plant_tables(src, path, t) -> dict:
    """A scenario's [scenario.rotors], [scenario.drag], [scenario.wind] (runtime.plant.options)."""
    out = {}
    r = t.get("rotors", {})
    _check_keys(src, f"{path}.rotors", r, _ROTOR_KEYS)
    if r:
        if "time_constant" not in r:
            _fail(src, f"{path}.rotors.time_constant", None, "missing required key (s: a number or [low, high])")
        out["rotors"] = {"time_constant": _value_or_range(src, f"{path}.rotors.time_constant", r["time_constant"],
                                                          0.0, physics.MAX_TIME_CONSTANT, lo_open=True)}
        if "initial" in r:
            if r["initial"] not in physics.ROTOR_INITIAL:
                _fail(src, f"{path}.rotors.initial", r["initial"], f"must be one of {', '.join(physics.ROTOR_INITIAL)}")
            out["rotors"]["initial"] = r["initial"]
    d = t.get("drag", {})
    _check_keys(src, f"{path}.drag", d, _DRAG_KEYS)
    if d:
        out["drag"] = {k: _value_or_range(src, f"{path}.drag.{k}", v, 0.0, physics.MAX_DRAG) for k, v in d.items()}
    w = t.get("wind", {})
    _check_keys(src, f"{path}.wind", w, _WIND_KEYS)
    if w:
        wind = {}
        for k, v in w.items():
            p = f"{path}.wind.{k}"
            if k == "constant" and isinstance(v, list):
                if len(v) != 3:
                    _fail(src, p, v, "must be one amplitude (m/s) or a list of 3 (x, y, z)")
                wind[k] = tuple(_number(src, f"{p}[{i}]", x, hi=physics.MAX_WIND) for i, x in enumerate(v))
            elif k == "gust_time_constant":
                wind[k] = _gust_time_constant(src, p, v)
            else:
                wind[k] = _number(src, p, v, hi=physics.MAX_WIND)
        out["wind"] = wind
    return out


def parse_spec(data: dict, src: str = "<memory>") -> Spec:
    """Validate a decoded sweep TOML document."""
    _check_keys(src, "", data, _TOP, ("name", "mission", "runs", "seed", "scenario"))
    V.file_name(SweepError, src, "name", data["name"])          # the default DIR is out/sweeps/<name>
    try:
        mission = load_mission(data["mission"]) if isinstance(data["mission"], str) else None
    except MissionError as e:
        _fail(src, "mission", data["mission"], str(e))
    if mission is None:
        _fail(src, "mission", data["mission"], "must be a mission name or .toml path (a string)")
    runs, seed = data["runs"], data["seed"]
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= limits.MAX_RUNS:
        _fail(src, "runs", runs, f"must be an integer in [1, {limits.MAX_RUNS}]")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail(src, "seed", seed, "must be a non-negative integer")
    ctrls = data.get("controllers", ["ndobc"])
    if (not isinstance(ctrls, list) or not ctrls or any(c not in CONTROLLERS for c in ctrls)
            or len(set(ctrls)) != len(ctrls)):
        _fail(src, "controllers", ctrls, f"must be a non-empty list of distinct names from {', '.join(CONTROLLERS)}")
    joints, bodies = mission.joint_names, ("quadrotor", *model_link_joints(src, "mission", mission.model))
    scenarios, _ = V.named_tables(SweepError, src, "scenario", data["scenario"],
                                  partial(_scenario, joints=joints, bodies=bodies), "scenario",
                                  hint=" ([[scenario]])")
    for i, sc in enumerate(scenarios):          # every draw must pass the run's initial-pitch check
        amp = sc.initial.get("attitude", 0.0)
        p0 = float(mission.attitude0[1])
        if amp and not (pitch_ok(p0 - amp) and pitch_ok(p0 + amp)):
            _fail(src, f"scenario[{i}].initial.attitude", amp,
                  f"with the mission's initial pitch {p0:.4g} rad a draw reaches pitch {p0 + amp:.4g} or "
                  f"{p0 - amp:.4g} rad; {PITCH_RULE}")
    succ = data.get("success", {})
    _check_keys(src, "success", succ, ("final_ee_error", "max_tilt_deg"))
    success = Success(**{k: _number(src, f"success.{k}", v, lo_open=True) for k, v in succ.items()})
    method = data.get("method")
    if method is not None and method not in METHODS:
        _fail(src, "method", method, f"must be one of {', '.join(METHODS)}")
    duration = _opt_seconds(src, "duration", data.get("duration"))
    dt = _opt_seconds(src, "dt", data.get("dt"))
    common = data.get("common_draws", False)
    if not isinstance(common, bool):
        _fail(src, "common_draws", common, "must be true or false")
    spec = Spec(name=data["name"], mission=data["mission"], runs=runs, seed=seed, controllers=tuple(ctrls),
                scenarios=scenarios, success=success, duration=duration, dt=dt, method=method, source=src,
                common_draws=common)
    check_runs(spec, mission)
    _check_plant_tables(spec, mission)
    return spec


def check_runs(spec: Spec, mission=None, workers: int = 1) -> None:
    """A spec's runs through the one check every run passes (simulation.check_run, the
    words of simulate and the CLI), as SweepError lines naming the spec's keys: the
    integrator and step, the step count against the memory of ``workers`` concurrent
    runs, and each scenario's controllers."""
    from qrm_toolchain.runtime.model.system import system
    from qrm_toolchain.runtime.simulation.checks import check_run
    mission = load_mission(spec.mission) if mission is None else mission
    src = spec.source
    fields = {k: f"{src}: {k}" if getattr(spec, k) is not None else f"{src}: {k} (the mission's {where})"
              for k, where in (("duration", "duration"), ("dt", "integrator.dt"), ("method", "integrator.method"))}
    fields |= {"name": f"{src}: mission {spec.mission!r}: name", "initial": f"{src}: mission initial",
               "controller": f"{src}: mission controller", "reference": f"{src}: mission reference"}
    m = replace(mission, duration=spec.duration or mission.duration, dt=spec.dt or mission.dt,
                method=spec.method or mission.method)
    try:
        S = system(mission.model)
    except ValueError as e:
        raise SweepError(f"{src}: mission = {spec.mission!r}: {e}") from None
    # A sweep run's disturbance is always a callable of time (runtime.plant.disturbances.Sum).
    check_run(m, S, fields=fields, error=SweepError, signals=True, workers=workers)
    rows = task_count(spec)           # the summarized metrics of every row are held (exact percentiles)
    need, budget = rows * ROW_BYTES, limits.MEMORY_FRACTION * limits.available_memory()
    if need > budget:
        _fail(src, "runs", spec.runs, f"{rows} rows ({spec.runs} runs x {len(spec.scenarios)} scenarios x "
              f"{len(spec.controllers)} controllers) need ~{limits.gib(need)} to summarize; "
              f"{limits.gib(budget)} is {limits.MEMORY_FRACTION:.0%} of the memory available")


def _check_plant_tables(spec: Spec, mission) -> None:
    """Wind needs drag (the scenario's or the mission's); classical RK4 needs a step no
    longer than the shortest rotor time constant (runtime.plant.options.check_step)."""
    method, dt = spec.method or mission.method, spec.dt or mission.dt
    for i, sc in enumerate(spec.scenarios):
        path = f"scenario[{i}]"
        if sc.wind and not sc.drag and mission.plant_options.drag_linear is None:
            _fail(spec.source, f"{path}.wind", dict(sc.wind), "needs [scenario.drag] or the mission's [drag] "
                  "(the wind acts through the body drag)")
        tau = sc.rotors.get("time_constant", (mission.plant_options.rotor_time_constant,) * 2)[0]
        if tau is not None:
            physics.check_step(physics.PlantOptions(rotor_time_constant=tau), method, dt / mission.substeps,
                               SweepError, f"{spec.source}: {path}.rotors.time_constant (low end)")


def _opt_seconds(src, key, v):
    return None if v is None else _number(src, key, v, lo_open=True)


def load_spec(path) -> Spec:
    """A Spec from a path or a name in sweeps/ (e.g. "mission1-mc")."""
    p = Path(path)
    if not p.exists() and not str(path).endswith(".toml"):
        p = SWEEP_DIR / f"{path}.toml"
    def unreadable(e):       # a name, not a path, was probably meant: list the names
        return (f"spec = {str(path)!r}: cannot read sweep spec ({e.strerror}; "
                f"specs in sweeps/: {', '.join(sorted(q.stem for q in SWEEP_DIR.glob('*.toml')))})")
    _, data = V.load_toml(SweepError, p, "sweep spec", unreadable)
    return parse_spec(data, src=str(p))


# --------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class Draw:
    """Everything random about one run (a pure function of spec seed, scenario, run)."""
    com: tuple
    attitude: tuple
    joints: tuple
    plant_factors: dict
    disturbance: object      # callable t -> (n, 3)
    noise: object            # None or callable t -> (n, 2 nq)
    plant_options: object = None   # runtime.plant.options.PlantOptions, None: the mission's


def plant_keys(n_links: int) -> tuple[str, ...]:
    """The parameters a mismatch scales: every mass, then each body's principal inertias
    (the paper's arm: m0 m1 I0xx I0yy I0zz I1xx I1yy I1zz)."""
    return (*(f"m{k}" for k in range(n_links + 1)),
            *(f"I{k}{a}" for k in range(n_links + 1) for a in ("xx", "yy", "zz")))


def _amplitudes(v, names) -> np.ndarray:
    """A scalar or name -> amplitude table as one amplitude per name."""
    if isinstance(v, dict):
        return np.array([float(v.get(n, 0.0)) for n in names])
    return np.full(len(names), float(v))


def draw(spec: Spec, si: int, run: int, mission) -> Draw:
    """Scenario si, run `run`: SeedSequence(spec.seed, spawn_key=(si, run)) (with
    spec.common_draws spawn_key=(0, run): every scenario's run i from the same numbers,
    scaled by its own amplitudes); streams are fixed in order (parameters first, then
    the gust and noise generators' seeds, then the plant options')."""
    sc = spec.scenarios[si]
    ss = np.random.SeedSequence(spec.seed, spawn_key=(0 if spec.common_draws else si, run))
    rng = np.random.default_rng(ss)
    gust_seed, noise_seed = (tuple(int(x) for x in c.generate_state(4)) for c in ss.spawn(2))
    u = lambda a, n: rng.uniform(-a, a, n)    # noqa: E731  (always drawn: fixed stream layout)
    n_joints = len(mission.joint_names)
    bodies = ("quadrotor", *model_link_joints(spec.source, "mission", mission.model))
    keys = plant_keys(len(bodies) - 1)
    com = mission.com0 + u(sc.initial.get("com", 0.0), 3)
    att = mission.attitude0 + u(sc.initial.get("attitude", 0.0), 3)
    jnt = mission.joints0 + u(_amplitudes(sc.initial.get("joints", 0.0), mission.joint_names), n_joints)
    per_body = _amplitudes(sc.mismatch, bodies)
    amp = np.r_[per_body, np.repeat(per_body, 3)]          # the masses, then 3 inertias per body
    factors = dict(zip(keys, 1.0 + u(amp, len(keys))))
    d = sc.disturbance
    parts = []
    if d.get("mission", True):
        parts.append(dist_mod.Constant(tuple(np.asarray(mission.disturbance, float))))
    const = u(d.get("constant", 0.0), 3)
    step_amp = u(d.get("step", 0.0), 3)
    step_t = rng.uniform(*d.get("step_time", (0.0, 0.0)))
    sin_amp = u(d.get("sinusoid", 0.0), 3)
    f_lo, f_hi = d.get("frequency", (1.0, 1.0))
    freq = math.exp(rng.uniform(math.log(f_lo), math.log(f_hi)))      # log-uniform
    phase = rng.uniform(0, 2 * np.pi, 3)
    if d.get("constant"):
        parts.append(dist_mod.Constant(tuple(const)))
    if d.get("step"):
        parts.append(dist_mod.Step(tuple(step_amp), step_t))
    if d.get("sinusoid"):
        parts.append(dist_mod.Sinusoid(tuple(sin_amp), freq, tuple(phase)))
    if d.get("gust"):
        parts.append(dist_mod.DrydenGust((d["gust"],) * 3, d.get("gust_time_constant", 1.0), gust_seed))
    noise = None
    if any(sc.noise.values()):
        n = sc.noise
        sig = ([n.get("position", 0.0)] * 3 + [n.get("attitude", 0.0)] * 3 + [n.get("joints", 0.0)] * n_joints
               + [n.get("velocity", 0.0)] * 3 + [n.get("rate", 0.0)] * 3 + [n.get("joint_rate", 0.0)] * n_joints)
        noise = dist_mod.WhiteNoise(tuple(sig), noise_seed)
    return Draw(tuple(com), tuple(att), tuple(jnt), factors, dist_mod.Sum(tuple(parts)), noise,
                _plant_options(sc, mission, rng, ss, u))


def _plant_options(sc: Scenario, mission, rng, ss, u):
    """The run's rotor lag, drag and wind: drawn after everything else (so the other
    streams are those of a spec without them); None when the scenario sets none."""
    tau = rng.uniform(*sc.rotors.get("time_constant", (0.0, 0.0)))
    lin = rng.uniform(*sc.drag.get("linear", (0.0, 0.0)), 3)
    quad = rng.uniform(*sc.drag.get("quadratic", (0.0, 0.0)), 3)
    wind = u(np.asarray(sc.wind.get("constant", 0.0), float), 3)
    gust_seed = tuple(int(x) for x in ss.spawn(1)[0].generate_state(4))
    if not (sc.rotors or sc.drag or sc.wind):
        return None
    kw = {}
    if sc.rotors:
        kw |= dict(rotor_time_constant=float(tau),
                   rotor_initial=sc.rotors.get("initial", mission.plant_options.rotor_initial))
    if sc.drag:
        kw |= dict(drag_linear=tuple(lin.tolist()), drag_quadratic=tuple(quad.tolist()))
    if sc.wind:
        kw |= dict(wind=tuple(wind.tolist()), gust=sc.wind.get("gust", 0.0),
                   gust_time_constant=sc.wind.get("gust_time_constant", 1.0), gust_seed=gust_seed)
    return replace(mission.plant_options, **kw)


def controller_options(name: str, base, saturation: bool):
    """ControllerOptions of a named controller on top of the mission's."""
    opts = replace(base, saturation=saturation)
    if name == "no-observer":
        return replace(opts, observer=False)
    if name == "pd":
        return replace(opts, law="pd", observer=False)
    return replace(opts, observer=True, law="ndobc")


def _plant_params(factors: dict, nominal: dict) -> dict:
    """The mismatched plant: masses times their factors; each body's inertia diagonal
    times its three factors, pulled toward their mean just enough to stay a physical
    inertia (positive, principal moments obeying the triangle inequality) -- a slender
    link (a rod: I_zz << I_xx ~ I_yy) breaks it under independent +-30 % factors.  The
    paper's bodies never need it (their draws are unchanged)."""
    out = {k: nominal[k] * f for k, f in factors.items() if k.startswith("m")}
    for body in sorted({k[1:-2] for k in factors if k.startswith("I")}):
        keys = [f"I{body}{a}" for a in ("xx", "yy", "zz")]
        f = np.array([factors[k] for k in keys])
        shrink = 1.0
        while not _physical(_inertia(nominal, body, f.mean() + shrink * (f - f.mean()))):
            shrink *= 0.5
            if shrink < 1e-6:
                shrink = 0.0
                break
        out |= dict(zip(keys, (nominal[k] * g for k, g in zip(keys, f.mean() + shrink * (f - f.mean())))))
    return out


def _inertia(nominal: dict, body: str, diag_factors) -> np.ndarray:
    v = {a: nominal[f"I{body}{a}"] for a in ("xx", "yy", "zz", "xy", "xz", "yz")}
    xx, yy, zz = (v[a] * g for a, g in zip(("xx", "yy", "zz"), diag_factors))
    return np.array([[xx, v["xy"], v["xz"]], [v["xy"], yy, v["yz"]], [v["xz"], v["yz"], zz]])


def _physical(J: np.ndarray) -> bool:
    ev = np.linalg.eigvalsh(J)
    return bool(ev[0] > 0 and 2 * ev.max() <= ev.sum() * (1 + 1e-12))


@cache
def _nominal(model) -> dict:
    """The nominal parameters of a mission's model (by param name)."""
    from qrm_toolchain.runtime.model.system import system
    from qrm_toolchain.runtime.simulation.inputs import resolve_params
    return resolve_params(None, system(model))[1]


@cache
def _mission(name):
    return load_mission(name)        # parsed once per process, not once per run


def run_one(spec: Spec, si: int, run: int, controller: str) -> dict:
    """Simulate one (scenario, run, controller) and return its metrics row."""
    from qrm_toolchain.runtime.simulation.run import simulate
    mission = _mission(spec.mission)
    sc = spec.scenarios[si]
    dr = draw(spec, si, run, mission)
    m = replace(mission, com0=np.array(dr.com), attitude0=np.array(dr.attitude), joints0=np.array(dr.joints),
                controller=controller_options(controller, mission.controller, sc.saturation))
    res = simulate(m, duration=spec.duration, dt=spec.dt,
                   params=_plant_params(dr.plant_factors, _nominal(mission.model)),
                   controller_params={}, disturbance=dr.disturbance, noise=dr.noise, method=spec.method,
                   plant_options=dr.plant_options)
    row = dict(scenario=sc.name, run=run, controller=controller)
    row.update(run_metrics(res, spec.success))
    return row


def run_metrics(res, success: Success) -> dict:
    """Per-run metrics: final CoM/EE errors, RMS EE error over the last quarter of the
    run, max tilt and |pitch|, time with an actuator at (or past) a limit, crashed flag
    with reason, success (docs/robustness.md, "Metrics")."""
    a, m = res.arrays, res.metrics
    t = a["t"]
    ee_err = np.linalg.norm(a["eta_ee"] - a["eta_ee_ref"], axis=1)
    com_err = np.linalg.norm(a["eta_qm"] - a["eta_qm_ref"], axis=1)
    roll = a["q"][:, 3]
    pitch = np.remainder(a["q"][:, 4] + np.pi, 2 * np.pi) - np.pi      # angles compare modulo 2 pi
    tilt = np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1, 1)))
    lim = a["limits"]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    # The last quarter: mission 1's own approach (7.8 m at lambda_l = 0.5) is still
    # ~0.3 m at mid-run, so a half-run window would measure the nominal transient.
    tail = t >= 0.75 * t[-1]
    row = dict(
        status=m.get("status", "completed"),
        t_end=float(t[-1]),
        final_com_error=float(com_err[-1]),
        final_ee_error=float(ee_err[-1]),
        rms_ee_error=float(np.sqrt(np.mean(ee_err[tail] ** 2))),
        max_tilt_deg=float(tilt.max()),
        max_pitch_deg=float(np.degrees(np.abs(pitch).max())),
        saturation_time=float(np.count_nonzero(lim[:, 0] + lim[:, 1]) * dt),
        rotor_limit_time=float(np.count_nonzero(lim[:, 0]) * dt),
        joint_limit_time=float(np.count_nonzero(lim[:, 1]) * dt),
        vertical_floor_time=float(np.count_nonzero(lim[:, 2]) * dt),
        peak_rotor_speed=float(a["rotor_speed"].max()),
    )
    row["crash_reason"] = crash_reason(row, t, pitch, tilt, com_err)
    row["crashed"] = bool(row["crash_reason"])
    row["success"] = bool(not row["crashed"] and row["final_ee_error"] <= success.final_ee_error
                          and row["max_tilt_deg"] <= success.max_tilt_deg)
    return row


def _gust_time_constant(src, path, v) -> float:
    """The one rule of the Dryden time constant (runtime/plant/disturbances.py), in a spec."""
    x = _number(src, path, v, lo_open=True)
    if not dist_mod.gust_time_constant_ok(x):
        _fail(src, path, v, dist_mod.GUST_TIME_CONSTANT_RULE)
    return x


def crash_reason(row, t, pitch, tilt, com_err) -> str:
    """'' for a run that stayed valid; otherwise why it did not (first cause in time).
    A run that ran its course but missed its target ("missed: ...") is unsuccessful, not
    crashed: its success column says so."""
    if row["status"] != "completed" and not row["status"].startswith("missed"):
        return f"{row['status']}; {_last_state(t, pitch)}"
    causes = []     # (time, priority, text): at equal times the Euler check comes first
    checks = (("|pitch|", np.degrees(np.abs(pitch)), CRASH_PITCH_DEG, "deg (Euler singularity at 90)"),
              ("tilt", tilt, CRASH_TILT_DEG, "deg (flipped)"),
              ("CoM error", com_err, CRASH_COM_ERROR, "m (lost)"))
    for prio, (name, series, limit, unit) in enumerate(checks):
        idx = np.flatnonzero(series > limit)
        if idx.size:
            causes.append((t[idx[0]], prio, f"{name} > {limit} {unit} at t = {t[idx[0]]:.3f} s"))
    return min(causes)[2] if causes else ""


def _last_state(t, pitch) -> str:
    """Where a diverged run was when its state stopped being finite: the Euler
    singularity (cos(pitch) -> 0 makes T(Phi) singular) is named when it is the cause."""
    c = abs(math.cos(pitch[-1]))
    cause = "Euler singularity, T(Phi) singular" if c < 0.05 else "not at the Euler singularity"
    return f"last finite state at t = {t[-1]:.4f} s: pitch = {math.degrees(pitch[-1]):.2f} deg ({cause})"


# --------------------------------------------------------------------------- executing
_WARM_LOCK = threading.Lock()
_WARM: set = set()


def warm(spec: Spec) -> None:
    """Build (or load from the compile cache) every closed loop the spec needs, once per
    process: a worker then only runs simulations."""
    key = (spec.mission, spec.controllers, tuple(s.saturation for s in spec.scenarios),
           tuple(repr(s) for s in spec.scenarios))
    with _WARM_LOCK:
        if key in _WARM:
            return
        from qrm_toolchain.runtime.model.system import system
        from qrm_toolchain.runtime.simulation.inputs import resolve_params
        from qrm_toolchain.runtime.simulation.run import closed_loop_for
        mission = load_mission(spec.mission)
        S = system(mission.model)
        pc, _, model = resolve_params(None, S)
        # one loop per saturation flag, plant options compiled in (runtime.plant.options.Features)
        # and controller; the options' values are run-time inputs
        needs = {}
        for si, sc in enumerate(spec.scenarios):
            po = draw(spec, si, 0, mission).plant_options or mission.plant_options
            needs.setdefault((sc.saturation, po.features), po)
        for (sat, _), po in needs.items():
            for c in spec.controllers:
                m = replace(mission, controller=controller_options(c, mission.controller, sat),
                            method=spec.method or mission.method, dt=spec.dt or mission.dt, plant_options=po)
                closed_loop_for(m, S, pc, model.actuators, model.joint_torque_limits)

        _WARM.add(key)


# Set on Ctrl-C in the parent: a thread worker stops after its current run (a process
# worker is terminated; it ignores SIGINT, which the terminal sends to the whole group).
_CANCEL = threading.Event()


def run_chunk(spec: Spec, tasks: list) -> list:
    """A batch of (scenario, run, controller) tasks: one submission per batch amortizes
    the executor's per-task overhead."""
    warm(spec)
    rows = []
    for si, r, c in tasks:
        if _CANCEL.is_set():
            break
        rows.append(run_one(spec, si, r, c))
    return rows


def task_count(spec: Spec) -> int:
    return len(spec.scenarios) * spec.runs * len(spec.controllers)


def iter_tasks(spec: Spec):
    """(scenario index, run, controller) in the order of the rows, lazily (a 1e6-run
    sweep never holds its task list)."""
    for si in range(len(spec.scenarios)):
        for r in range(spec.runs):
            for c in spec.controllers:
                yield (si, r, c)


def tasks_of(spec: Spec) -> list:
    return list(iter_tasks(spec))


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def make_executor(kind: str, workers: int = 2):
    """(executor, closer).  processes: ProcessPoolExecutor (workers ignore SIGINT: the
    parent decides); threads; dask: a LocalCluster's client.get_executor()
    (dask[distributed] must be installed).  closer(cancel=False) waits for the work;
    closer(cancel=True) stops now: queued work cancelled, worker processes terminated,
    threads stopped after their current run."""
    if kind == "processes":
        ex = cf.ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)

        def close(cancel=False):
            if not cancel:
                ex.shutdown()
                return
            procs = list((getattr(ex, "_processes", None) or {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            for p in procs:
                p.join(timeout=1.0)
                if p.is_alive():
                    p.kill()
        return ex, close
    if kind == "threads":
        ex = cf.ThreadPoolExecutor(max_workers=workers)

        def close(cancel=False):
            if cancel:
                _CANCEL.set()
            ex.shutdown(wait=not cancel, cancel_futures=cancel)
        return ex, close
    if kind == "dask":
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise SweepError("--executor = 'dask': dask.distributed is not installed "
                             "(pip install \"dask[distributed]\")") from None
        # The cluster's processes are started with SIGINT ignored (an ignored signal stays
        # ignored across exec, and Python then installs no handler): Ctrl-C reaches the
        # parent only, which cancels and closes the cluster -- no worker tracebacks.
        main_thread = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
        try:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
        finally:
            if main_thread:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
        ex = client.get_executor()

        def close(cancel=False):
            if cancel:
                ex.shutdown(wait=False)
            client.close()
            cluster.close()
        return ex, close
    raise SweepError(f"--executor = {kind!r}: must be one of {', '.join(EXECUTORS)}")


def _batches(spec: Spec, chunk: int, skip):
    batch = []
    for task in iter_tasks(spec):
        if task in skip:
            continue
        batch.append(task)
        if len(batch) == chunk:
            yield batch
            batch = []
    if batch:
        yield batch


def execute(spec: Spec, executor, sink, *, chunk: int | None = None, skip=frozenset(),
            progress: bool = False, window: int | None = None) -> int:
    """Run every task not in ``skip``, feeding each finished batch's rows to sink(rows)
    (completion order), with at most ``window`` batches submitted at a time -- so that
    Ctrl-C leaves nothing queued: on KeyboardInterrupt the submitted batches are
    cancelled and it propagates (the caller stops the workers).  Returns the rows run.
    progress: a bar of finished runs on a terminal (qrm_toolchain.formats.terminal)."""
    total = task_count(spec) - sum(1 for t in skip if _is_task(spec, t))
    with bar(total, spec.name, "run", requested=progress) as meter:
        return _execute(spec, executor, sink, total, chunk, skip, window, meter.update)


def _execute(spec, executor, sink, total, chunk, skip, window, tick) -> int:
    chunk = chunk or max(1, min(MAX_CHUNK, total // CHUNKS_PER_RUN or 1))
    batches = _batches(spec, chunk, skip)
    done = 0
    if executor is None:
        for b in batches:
            rows = run_chunk(spec, b)
            sink(rows)
            done += len(rows)
            tick(len(rows))
        return done
    window = window or max(2, 2 * int(getattr(executor, "_max_workers", 2) or 2))
    pending = {}
    try:
        for b in batches:
            pending[executor.submit(run_chunk, spec, b)] = len(b)
            if len(pending) >= window:
                break
        while pending:
            finished, _ = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            failed = None
            for fut in finished:           # every finished batch is kept before a failure is raised
                pending.pop(fut)
                if fut.exception() is not None:
                    failed = failed or fut
                    continue
                rows = fut.result()
                sink(rows)
                done += len(rows)
                tick(len(rows))
                nxt = next(batches, None)
                if nxt is not None:
                    pending[executor.submit(run_chunk, spec, nxt)] = len(nxt)
            if failed is not None:
                failed.result()
    except BaseException:
        for fut in pending:
            if not fut.cancel() and fut.done() and not fut.cancelled() and fut.exception() is None:
                sink(fut.result())         # finished meanwhile: kept
        raise
    return done


def _is_task(spec: Spec, t) -> bool:
    si, r, c = t
    return 0 <= si < len(spec.scenarios) and 0 <= r < spec.runs and c in spec.controllers


def run(spec: Spec, executor=None, chunk: int | None = None, progress: bool = False) -> list:
    """All per-run rows, ordered by (scenario, run, controller) whatever ran them."""
    rows = []
    execute(spec, executor, rows.extend, chunk=chunk, progress=progress)
    return sorted(rows, key=partial(row_order, spec))


def row_order(spec: Spec, row: dict) -> tuple:
    names = [sc.name for sc in spec.scenarios]
    return (names.index(row["scenario"]), int(row["run"]), spec.controllers.index(row["controller"]))


# --------------------------------------------------------------------------- summary
PERCENTILES = (50, 90, 95, 99)
SUMMARY_METRICS = ("final_ee_error", "final_com_error", "rms_ee_error", "max_tilt_deg", "saturation_time")


def _collect(spec: Spec, rows) -> dict:
    """Per (scenario, controller): counts, crash reasons and the metrics as float arrays
    (one pass over any iterable of rows: the journal of a large sweep is streamed)."""
    groups = {(sc.name, c): {"runs": 0, "success": 0, "crashes": 0, "reasons": set(),
                             **{k: array("d") for k in SUMMARY_METRICS}}   # 8 bytes a value
              for sc in spec.scenarios for c in spec.controllers}
    for r in rows:
        g = groups[(r["scenario"], r["controller"])]
        g["runs"] += 1
        g["success"] += bool(r["success"])
        if r["crashed"]:
            g["crashes"] += 1
            g["reasons"].add(r["crash_reason"].split(" at t")[0])
        for k in SUMMARY_METRICS:
            g[k].append(float(r[k]))
    for g in groups.values():
        for k in SUMMARY_METRICS:
            g[k] = np.frombuffer(g[k], dtype=float).copy()
    return groups


def _stats(v: np.ndarray) -> dict:
    """Percentiles and max of the finite values (null when there are none)."""
    v = v[np.isfinite(v)]
    if not v.size:
        return {f"p{p}": None for p in PERCENTILES} | {"max": None}
    return {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES} | {"max": float(v.max())}


def summarize(spec: Spec, rows, groups: dict | None = None) -> dict:
    """Per (scenario, controller): success rate, crash count and reasons, percentiles.
    A group without runs (an interrupted sweep) has success_rate null."""
    groups = _collect(spec, rows) if groups is None else groups
    out = {"spec": spec.name, "mission": spec.mission, "runs_per_scenario": spec.runs, "seed": spec.seed,
           "success_definition": (f"not crashed, final EE error <= {spec.success.final_ee_error} m, "
                                  f"max tilt <= {spec.success.max_tilt_deg} deg"),
           "crash_definition": (f"non-finite state, |pitch| > {CRASH_PITCH_DEG} deg, tilt > {CRASH_TILT_DEG} deg "
                                f"or CoM error > {CRASH_COM_ERROR} m"),
           "groups": []}
    for sc in spec.scenarios:
        for c in spec.controllers:
            g = groups[(sc.name, c)]
            entry = dict(scenario=sc.name, controller=c, runs=g["runs"],
                         success_rate=g["success"] / g["runs"] if g["runs"] else None,
                         crashes=g["crashes"], crash_reasons=sorted(g["reasons"]))
            for k in SUMMARY_METRICS:
                entry[k] = _stats(g[k])
            out["groups"].append(entry)
    return out


def markdown_table(summary: dict) -> str:
    def f3(v):
        return "n/a" if v is None else f"{v:.3f}"

    def f1(v, fmt=".1f"):
        return "n/a" if v is None else format(v, fmt)
    lines = ["| scenario | controller | success | crashes | final EE p50 / p95 [m] | RMS EE p50 / p95 [m] "
             "| max tilt p95 [deg] | saturated p95 [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for g in summary["groups"]:
        f, r = g["final_ee_error"], g["rms_ee_error"]
        rate = "n/a" if g["success_rate"] is None else f"{100 * g['success_rate']:.1f} %"
        lines.append(f"| {g['scenario']} | {g['controller']} | {rate} | {g['crashes']} "
                     f"| {f3(f['p50'])} / {f3(f['p95'])} | {f3(r['p50'])} / {f3(r['p95'])} "
                     f"| {f1(g['max_tilt_deg']['p95'])} | {f1(g['saturation_time']['p95'], '.2f')} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- output
def check_output_dir(out) -> Path:
    """Create DIR and prove it writable before anything is simulated."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        _fs.write_bytes(out / f".write-probe-{os.getpid()}", b"").unlink()
    except OSError as e:
        raise SweepError(f"--out = {str(out)!r}: output directory is not writable ({e.strerror})") from None
    return out


ROW_KEYS = ("scenario", "run", "controller", "success", "crashed", "crash_reason", "status", "final_ee_error",
            "final_com_error", "rms_ee_error", "max_tilt_deg", "max_pitch_deg", "saturation_time",
            "rotor_limit_time", "joint_limit_time", "vertical_floor_time", "peak_rotor_speed", "t_end")
_BOOL_KEYS, _TEXT_KEYS = ("success", "crashed"), ("scenario", "controller", "crash_reason", "status")
# runs.csv: the row's fields, then row_sha256 = sha256(spec identity + "\n" + the row's
# other fields as written) -- a record checksum as git's objects and SQLite's journal
# pages carry: a row edited by hand, copied from another spec's journal or corrupted
# does not verify, and --resume reruns its run (Journal._load).
DIGEST_KEY = "row_sha256"
CSV_KEYS = (*ROW_KEYS, DIGEST_KEY)
CSV_HEADER = ",".join(CSV_KEYS) + "\n"


_HEX64 = re.compile(r"[0-9a-f]{64}")


def _row_digest(identity: str, body: str) -> str:
    return hashlib.sha256(f"{identity}\n{body}".encode()).hexdigest()


def _row_body(row) -> str:
    """A row's fields as one CSV line, without its digest or end of line (a text field's
    line breaks become spaces: one row is always one line)."""
    buf = io.StringIO()
    vals = [" ".join(str(row[k]).splitlines()) if k in _TEXT_KEYS else row[k] for k in ROW_KEYS]
    csv.writer(buf, lineterminator="\n").writerow(vals)
    return buf.getvalue()[:-1]


def csv_line(row, identity: str) -> str:
    """One runs.csv line: the fields, the row's digest, "\\n"."""
    body = _row_body(row)
    return f"{body},{_row_digest(identity, body)}\n"


def csv_lines(rows, identity: str) -> str:
    return "".join(csv_line(r, identity) for r in rows)


def verify_line(line: str, identity: str):
    """(row, '') for a runs.csv line (without its end of line) whose digest verifies and
    whose fields parse, else (None, why) -- never an exception."""
    body, _, digest = line.rpartition(",")
    if not body or not _HEX64.fullmatch(digest):
        return None, f"no {DIGEST_KEY}: not a row this tool wrote"
    if digest != _row_digest(identity, body):
        return None, f"{DIGEST_KEY} does not match: edited, corrupted or another spec's row"
    try:
        (rec,) = list(csv.reader([body]))
        if len(rec) != len(ROW_KEYS):
            return None, f"{len(rec)} fields, expected {len(ROW_KEYS)}"
        return parse_row(dict(zip(ROW_KEYS, rec))), ""
    except (ValueError, csv.Error):
        return None, "fields do not parse"


def write_outputs(spec: Spec, rows, summary: dict, out: Path, wall: float | None = None,
                  groups: dict | None = None, csv_text: str | None = None, csv_write=None) -> list:
    """DIR/runs.csv, DIR/summary.json, DIR/summary.md, DIR/figures/<scenario>-errors.png,
    written as one unit (formats.outputs.Unit: staged, moved into place under DIR's lock,
    DIR/sweep.manifest.json last).  Strict JSON: a non-finite statistic is null.
    runs.csv: csv_write(f) writes it (the journal, streamed), else csv_text, else rows."""
    groups = _collect(spec, rows) if groups is None else groups
    if csv_write is None:
        text = CSV_HEADER + csv_lines(rows, spec_identity(spec)) if csv_text is None else csv_text
        csv_write = partial(_write_encoded, text)
    with _fs.Unit(out, "sweep") as u:
        with _fs.atomic_file(u.stage("runs.csv")) as f:
            csv_write(f)
        _fs.write_json(u.stage("summary.json"), dict(summary, wall_time_s=wall))
        _fs.write_text(u.stage("summary.md"), markdown_table(summary))
        for p in plot_sweep(groups, summary, u.stage_dir("figures")):
            u.add(f"figures/{p.name}")
    return u.paths


def _write_encoded(text: str, f) -> None:
    f.write(text.encode("utf-8"))


def plot_sweep(groups, summary: dict, fig_dir: Path) -> list:
    """Per scenario: the empirical CDF of the final EE error and of the RMS EE error, one
    curve per controller (log x), with the success threshold; PNGs via temp + rename.
    groups: the per-(scenario, controller) arrays of _collect (or the rows)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if not isinstance(groups, dict):
        rows = list(groups)
        scen = list(dict.fromkeys(r["scenario"] for r in rows))
        ctrl = list(dict.fromkeys(r["controller"] for r in rows))
        groups = {(s, c): {k: np.array([r[k] for r in rows if r["scenario"] == s and r["controller"] == c], float)
                           for k in ("final_ee_error", "rms_ee_error")} | {"runs": 1} for s in scen for c in ctrl}
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    scenarios = list(dict.fromkeys(s for s, _ in groups))
    for sc in scenarios:
        path = _fs.output_path(fig_dir, sc, "-errors.png", "scenario")
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        try:
            for ax, key, label in ((axes[0], "final_ee_error", "final EE error [m]"),
                                   (axes[1], "rms_ee_error", "RMS EE error, last quarter [m]")):
                for (s, c), g in groups.items():
                    if s != sc:
                        continue
                    v = g[key][np.isfinite(g[key])]
                    v = np.sort(np.maximum(v, 1e-6))
                    if v.size:
                        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=c)
                ax.set_xscale("log")
                ax.set_xlabel(label)
                ax.set_ylabel("fraction of runs")
                ax.grid(True, which="both", alpha=0.3)
            thr = summary["success_definition"].split("<= ")[1].split(" m")[0]
            axes[0].axvline(float(thr), color="k", ls="--", lw=1, label=f"success <= {thr} m")
            axes[0].legend(loc="lower right")
            fig.suptitle(f"{summary['spec']}: scenario {sc} ({summary['runs_per_scenario']} runs)")
            fig.tight_layout()
            with _fs.atomic_file(path) as f:
                fig.savefig(f, dpi=100, format="png")
        finally:
            plt.close(fig)
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- journal
STATE_NAME = "sweep-state.json"


def spec_identity(spec: Spec) -> str:
    """What the rows of a sweep depend on besides the run count: the spec (seed,
    scenarios, controllers, integrator, success), the mission file and the model (its
    generated code and its parameter file).  Equal identities: --resume may reuse rows."""
    from qrm_toolchain.runtime.model.system import system
    from qrm_toolchain.runtime.simulation.mission import mission_path
    mission = load_mission(spec.mission)
    S = system(mission.model)
    h = hashlib.sha256()
    h.update(repr((spec.name, spec.seed, spec.controllers, spec.scenarios, spec.success, spec.duration,
                   spec.dt, spec.method, ROW_KEYS)).encode())
    h.update(mission_path(spec.mission).read_bytes())
    h.update(S.digest.encode() + S.model_file.read_bytes())
    return h.hexdigest()


@contextlib.contextmanager
def _sigint_deferred():
    """A SIGINT during the block is held and acted on when it ends (the handler in force
    runs then), in the main thread; elsewhere (no handler can be set) a no-op.  A mask
    would not do: the process-directed signal goes to another thread, and Python still
    raises in the main one."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if caught and old is not signal.SIG_IGN:
            if callable(old):
                old(signal.SIGINT, None)        # default_int_handler: KeyboardInterrupt
            else:
                raise KeyboardInterrupt


class Done:
    """The finished tasks of a journal: one int64 per task of the spec (the offset of its
    line in DIR/runs.csv, -1: not finished), so that a 1e6-run sweep holds 8 bytes per
    task, not its rows.  A container of (scenario index, run, controller) tasks."""

    def __init__(self, spec: Spec):
        self.spec, self.nc = spec, len(spec.controllers)
        self.ci = {c: i for i, c in enumerate(spec.controllers)}
        self.offsets = np.full(task_count(spec), -1, dtype=np.int64)

    def index(self, task) -> int:
        si, r, c = task
        return (si * self.spec.runs + r) * self.nc + self.ci[c]

    def task(self, idx: int) -> tuple:
        q, ci = divmod(int(idx), self.nc)
        si, r = divmod(q, self.spec.runs)
        return (si, r, self.spec.controllers[ci])

    def __contains__(self, task) -> bool:
        return _is_task(self.spec, task) and self.offsets[self.index(task)] >= 0

    def __len__(self) -> int:
        return int(np.count_nonzero(self.offsets >= 0))

    def __iter__(self):
        return (self.task(i) for i in np.flatnonzero(self.offsets >= 0))

    def add(self, task, offset: int) -> None:
        self.offsets[self.index(task)] = offset


class Journal:
    """DIR/runs.csv while a sweep runs: the header, then each finished batch's rows
    appended as complete lines (each with its row_sha256), flushed and fsync'ed -- an
    interrupted sweep keeps every finished run.  DIR/sweep-state.json names the spec the
    rows are for (spec_identity); rows of another spec are refused.  resume=True keeps
    the rows of this spec that verify; every other line -- torn (a hard kill), edited,
    garbage, a duplicate -- is set aside (``rejected``: its line number and why) and its
    run is rerun, and the journal is rewritten (atomically) with the kept lines only.
    Only the lines' offsets are held (Done); the rows are read back from the file."""

    def __init__(self, out: Path, spec: Spec, resume: bool):
        self.spec, self.path, self.state = spec, out / "runs.csv", out / STATE_NAME
        self.identity = spec_identity(spec)
        self.done = Done(spec)
        self.rejected: list = []          # (line number, reason)
        if resume and self.path.exists():
            self._load()
        else:
            _fs.write_json(self.state, {"spec": spec.name, "seed": spec.seed, "identity": self.identity})
            _fs.write_text(self.path, CSV_HEADER)
        self.f = open(self.path, "ab")

    def _load(self):
        src = f"--resume: {self.path}"
        try:
            state = json.loads(self.state.read_text(encoding="utf-8"))
            same = state.get("identity") == self.identity
        except (OSError, ValueError, AttributeError, RecursionError):
            same = False
        if not same:
            raise SweepError(f"{src}: holds runs of another spec, seed, mission or model ({STATE_NAME} "
                             f"differs or is missing); use another --out, or drop --resume to start afresh")
        scen = {sc.name: i for i, sc in enumerate(self.spec.scenarios)}
        first = np.zeros_like(self.done.offsets)     # task index -> line number of its kept row
        with open(self.path, "rb") as src_f:
            if src_f.readline() != CSV_HEADER.encode():
                raise SweepError(f"{src}: not a runs.csv of this version (header differs); drop --resume")
            with _fs.atomic_file(self.path) as out:        # the kept lines only, in their order
                out.write(CSV_HEADER.encode())
                pos = len(CSV_HEADER.encode())
                for n, raw in enumerate(src_f, start=2):
                    why, task = self._check(raw, scen)
                    if task is not None and not _is_task(self.spec, task):
                        continue                           # a run beyond a reduced run count
                    if task is not None and task in self.done:
                        why = f"duplicates line {first[self.done.index(task)]}"
                    if why:
                        self.rejected.append((n, why))
                        continue
                    self.done.add(task, pos)
                    first[self.done.index(task)] = n
                    out.write(raw)
                    pos += len(raw)

    def _check(self, raw: bytes, scen: dict):
        """(why, task): why '' for a line that verifies; task None when it does not."""
        if not raw.endswith(b"\n"):
            return "torn: no end of line (killed while writing it)", None
        try:
            line = raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            return "not UTF-8", None
        row, why = verify_line(line, self.identity)
        if row is None:
            return why, None
        if row["scenario"] not in scen or row["controller"] not in self.spec.controllers:
            return "not a run of this spec", None
        return "", (scen[row["scenario"]], row["run"], row["controller"])

    def notice(self, shown: int = NOTICE_LINES) -> str:
        """One line: the lines set aside on --resume and why ('' when none)."""
        if not self.rejected:
            return ""
        parts = [f"line {n}: {why}" for n, why in self.rejected[:shown]]
        more = len(self.rejected) - shown
        tail = f"; and {more} more" if more > 0 else ""
        n = len(self.rejected)
        return (f"--resume: {self.path}: {n} line{'s' if n != 1 else ''} set aside, runs without a verified "
                f"row are rerun ({'; '.join(parts)}{tail})")

    def append(self, rows) -> None:
        if not rows:
            return
        lines = [csv_line(r, self.identity).encode("utf-8") for r in rows]
        # Ctrl-C is held back while a batch is written and counted: the interrupt's
        # "N runs finished and kept" is then always the rows on disk (a SIGINT landing
        # during the fsync left a written batch uncounted).
        with _sigint_deferred():
            pos = self.f.tell()
            self.f.write(b"".join(lines))
            self.f.flush()
            os.fsync(self.f.fileno())
            for r, line in zip(rows, lines):
                self.done.add((row_order(self.spec, r)[0], int(r["run"]), r["controller"]), pos)
                pos += len(line)

    def close(self):
        self.f.close()

    def _lines(self):
        """The kept lines (bytes), in (scenario, run, controller) order, read back
        (append flushes every batch)."""
        with open(self.path, "rb") as f:
            for off in self.done.offsets[self.done.offsets >= 0]:
                f.seek(int(off))
                yield f.readline()

    def rows(self):
        """The finished rows, parsed, in (scenario, run, controller) order."""
        for raw in self._lines():
            body = raw.decode("utf-8")[:-1].rpartition(",")[0]
            yield parse_row(dict(zip(ROW_KEYS, next(csv.reader([body])))))

    def write_csv(self, f) -> None:
        """runs.csv in (scenario, run, controller) order onto a binary file, streamed."""
        f.write(CSV_HEADER.encode())
        for raw in self._lines():
            f.write(raw)

    def csv_text(self) -> str:
        buf = io.BytesIO()
        self.write_csv(buf)
        return buf.getvalue().decode("utf-8")


def parse_row(rec: dict) -> dict:
    """A runs.csv row with its types (the exact floats: csv writes repr)."""
    row = {}
    for k in ROW_KEYS:
        v = rec[k]
        if k in _BOOL_KEYS:
            if v not in ("True", "False"):
                raise ValueError(f"{k} = {v!r}: not True or False")
            row[k] = v == "True"
        elif k in _TEXT_KEYS:
            row[k] = v
        elif k == "run":
            row[k] = int(v)
        else:
            row[k] = float(v)
    return row


def check_executor(kind: str) -> None:
    """The executor exists and can be made here (dask importable): checked with the
    spec, before --out is touched."""
    if kind not in EXECUTORS:
        raise SweepError(f"--executor = {kind!r}: must be one of {', '.join(EXECUTORS)}")
    if kind == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise SweepError("--executor = 'dask': dask.distributed is not installed "
                             "(pip install \"dask[distributed]\")") from None


def _notice(message: str) -> None:
    if message:
        print(f"qrm: notice: {' '.join(message.split())}", file=sys.stderr, flush=True)


def _stop(close) -> None:
    """Stop the workers now, on an error path: whatever the stop itself raises, the
    error that got here is the one reported."""
    if close is not None:
        with contextlib.suppress(Exception):
            close(cancel=True)


def main_sweep(spec_path, out=None, executor="processes", workers=2, progress=True, resume=False) -> tuple:
    """The CLI's work: validate (the spec, its runs, the executor), then check DIR, run
    (journalled in DIR/runs.csv), summarize, write.  Returns (summary, paths, wall).
    Ctrl-C: the workers are stopped at once and SweepInterrupted says how many runs are
    kept (rerun with resume=True to finish).  Any other error (a full disk) stops the
    workers too and propagates, the journal closed."""
    spec = load_spec(spec_path)
    check_runs(spec, workers=workers if executor != "dask" else 1)
    check_executor(executor)                 # every refusal before --out is opened
    out_dir = check_output_dir(out if out is not None else Path("out") / "sweeps" / spec.name)
    t0 = time.perf_counter()
    # Compile every loop once here, so that the workers load them from the cache instead
    # of each running gcc on the same source -- before the journal is opened: a compiler
    # that fails leaves the previous sweep's runs.csv as it was.
    warm(spec)
    journal = Journal(out_dir, spec, resume)
    _notice(journal.notice())
    total = task_count(spec)

    def interrupted():
        return SweepInterrupted(f"interrupted (SIGINT): {len(journal.done)} of {total} runs finished and kept in "
                                f"{journal.path}; rerun with --resume to finish")
    close = None
    try:
        _CANCEL.clear()
        ex, close = make_executor(executor, workers)
        execute(spec, ex, journal.append, skip=journal.done, progress=progress)
        close()
        close = None
    except KeyboardInterrupt as e:
        _stop(close)
        with contextlib.suppress(OSError):
            journal.close()
        if isinstance(e, SweepInterrupted):
            raise
        raise interrupted() from None
    except OSError as e:                     # a full disk: the runs on disk are kept
        _stop(close)
        with contextlib.suppress(OSError):
            journal.close()
        kept = f"{len(journal.done)} of {total} runs kept in {journal.path}; rerun with --resume to finish"
        raise type(e)(e.errno, f"{e.strerror or e}; {kept}", e.filename) from None
    except BaseException:
        _stop(close)
        with contextlib.suppress(OSError):
            journal.close()
        raise
    journal.close()
    wall = time.perf_counter() - t0
    groups = _collect(spec, journal.rows())
    summary = summarize(spec, (), groups=groups)
    return summary, write_outputs(spec, (), summary, out_dir, wall, groups=groups,
                                  csv_write=journal.write_csv), wall
