"""What is random about one run: its initial state, the mismatched plant, the
disturbances, the measurement noise and the plant options, drawn from the spec's seed.

Run i of scenario s draws everything from numpy.random.SeedSequence(seed,
spawn_key=(s, i)) and is simulated once per controller with the same draws (common
random numbers), so that the controllers are compared on identical scenarios.  Nothing
uses a global RNG: the per-run metrics do not depend on which executor (processes,
threads, Dask) ran them or in which order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from qrm_toolchain.runtime.plant import disturbances as dist_mod
from qrm_toolchain.runtime.plant.options import PlantOptions
from qrm_toolchain.runtime.simulation.mission import Mission, model_link_joints
from qrm_toolchain.runtime.sweep.spec import Scenario, Spec


@dataclass(frozen=True)
class Draw:
    """Everything random about one run (a pure function of spec seed, scenario, run)."""

    com: tuple
    attitude: tuple
    joints: tuple
    plant_factors: dict
    disturbance: dist_mod.Sum  # callable t -> (n, 3)
    noise: dist_mod.WhiteNoise | None  # None or callable t -> (n, 2 nq)
    plant_options: PlantOptions | None = None  # None: the mission's


def plant_keys(n_links: int) -> tuple[str, ...]:
    """The parameters a mismatch scales: every mass, then each body's principal inertias
    (the paper's arm: m0 m1 I0xx I0yy I0zz I1xx I1yy I1zz)."""
    return (
        *(f"m{k}" for k in range(n_links + 1)),
        *(f"I{k}{a}" for k in range(n_links + 1) for a in ("xx", "yy", "zz")),
    )


def _amplitudes(v: float | dict, names: tuple) -> np.ndarray:
    """A scalar or name -> amplitude table as one amplitude per name."""
    if isinstance(v, dict):
        return np.array([float(v.get(n, 0.0)) for n in names])
    return np.full(len(names), float(v))


# U(-a, a) from a run's generator: uniform(amplitudes, n)
Uniform = Callable[[object, int], np.ndarray]


def _seed(seq: np.random.SeedSequence) -> tuple:
    return tuple(int(x) for x in seq.generate_state(4))


@lru_cache(maxsize=16)
def _link_joints(source: str, model) -> tuple[str, ...]:
    # read once per process, not once per run: the sweep's identity (rows.spec_identity)
    # holds the model file as it was when the sweep began
    return model_link_joints(source, "mission", model)


def draw(spec: Spec, si: int, run: int, mission: Mission) -> Draw:
    """Scenario si, run `run`: SeedSequence(spec.seed, spawn_key=(si, run)) (with
    spec.common_draws spawn_key=(0, run): every scenario's run i from the same numbers,
    scaled by its own amplitudes); streams are fixed in order (parameters first, then
    the gust and noise generators' seeds, then the plant options')."""
    sc = spec.scenarios[si]
    seq = np.random.SeedSequence(spec.seed, spawn_key=(0 if spec.common_draws else si, run))
    rng = np.random.default_rng(seq)
    gust_seed, noise_seed = (_seed(child) for child in seq.spawn(2))

    def uniform(amplitude, n: int) -> np.ndarray:  # U(-a, a), always drawn: the stream layout is fixed
        return rng.uniform(-amplitude, amplitude, n)

    n_joints = len(mission.joint_names)
    bodies = ("quadrotor", *_link_joints(spec.source, mission.model))
    keys = plant_keys(len(bodies) - 1)
    com = mission.com0 + uniform(sc.initial.get("com", 0.0), 3)
    attitude = mission.attitude0 + uniform(sc.initial.get("attitude", 0.0), 3)
    joints = mission.joints0 + uniform(_amplitudes(sc.initial.get("joints", 0.0), mission.joint_names), n_joints)
    per_body = _amplitudes(sc.mismatch, bodies)
    amp = np.r_[per_body, np.repeat(per_body, 3)]  # the masses, then 3 inertias per body
    factors = dict(zip(keys, 1.0 + uniform(amp, len(keys))))
    disturbance = _disturbance(sc.disturbance, mission, rng, uniform, gust_seed)
    noise = _noise(sc.noise, n_joints, noise_seed)
    return Draw(
        tuple(com),
        tuple(attitude),
        tuple(joints),
        factors,
        disturbance,
        noise,
        _plant_options(sc, mission, rng, seq, uniform),
    )


def _disturbance(
    table: dict, mission: Mission, rng: np.random.Generator, uniform: Uniform, gust_seed: tuple
) -> dist_mod.Sum:
    """The run's tau_dL: the mission's constant (unless mission = false), then each
    kind the scenario names; every kind's numbers are drawn whether named or not."""
    parts = []
    if table.get("mission", True):
        parts.append(dist_mod.Constant(tuple(np.asarray(mission.disturbance, float))))
    const = uniform(table.get("constant", 0.0), 3)
    step_amp = uniform(table.get("step", 0.0), 3)
    step_t = rng.uniform(*table.get("step_time", (0.0, 0.0)))
    sin_amp = uniform(table.get("sinusoid", 0.0), 3)
    f_lo, f_hi = table.get("frequency", (1.0, 1.0))
    freq = math.exp(rng.uniform(math.log(f_lo), math.log(f_hi)))  # log-uniform
    phase = rng.uniform(0, 2 * np.pi, 3)
    if table.get("constant"):
        parts.append(dist_mod.Constant(tuple(const)))
    if table.get("step"):
        parts.append(dist_mod.Step(tuple(step_amp), step_t))
    if table.get("sinusoid"):
        parts.append(dist_mod.Sinusoid(tuple(sin_amp), freq, tuple(phase)))
    if table.get("gust"):
        parts.append(dist_mod.DrydenGust((table["gust"],) * 3, table.get("gust_time_constant", 1.0), gust_seed))
    return dist_mod.Sum(tuple(parts))


def _noise(table: dict, n_joints: int, noise_seed: tuple) -> dist_mod.WhiteNoise | None:
    """White measurement noise per state (positions, then velocities), None without any."""
    if not any(table.values()):
        return None
    sigma = (
        [table.get("position", 0.0)] * 3
        + [table.get("attitude", 0.0)] * 3
        + [table.get("joints", 0.0)] * n_joints
        + [table.get("velocity", 0.0)] * 3
        + [table.get("rate", 0.0)] * 3
        + [table.get("joint_rate", 0.0)] * n_joints
    )
    return dist_mod.WhiteNoise(tuple(sigma), noise_seed)


def _plant_options(
    sc: Scenario, mission: Mission, rng: np.random.Generator, seq: np.random.SeedSequence, uniform: Uniform
) -> PlantOptions | None:
    """The run's rotor lag, drag and wind: drawn after everything else (so the other
    streams are those of a spec without them); None when the scenario sets none."""
    tau = rng.uniform(*sc.rotors.get("time_constant", (0.0, 0.0)))
    linear = rng.uniform(*sc.drag.get("linear", (0.0, 0.0)), 3)
    quadratic = rng.uniform(*sc.drag.get("quadratic", (0.0, 0.0)), 3)
    wind = uniform(np.asarray(sc.wind.get("constant", 0.0), float), 3)
    gust_seed = _seed(seq.spawn(1)[0])
    if not (sc.rotors or sc.drag or sc.wind):
        return None
    changes = {}
    if sc.rotors:
        changes |= dict(
            rotor_time_constant=float(tau), rotor_initial=sc.rotors.get("initial", mission.plant_options.rotor_initial)
        )
    if sc.drag:
        changes |= dict(drag_linear=tuple(linear.tolist()), drag_quadratic=tuple(quadratic.tolist()))
    if sc.wind:
        changes |= dict(
            wind=tuple(wind.tolist()),
            gust=sc.wind.get("gust", 0.0),
            gust_time_constant=sc.wind.get("gust_time_constant", 1.0),
            gust_seed=gust_seed,
        )
    return replace(mission.plant_options, **changes)


def plant_params(factors: dict, nominal: dict) -> dict:
    """The mismatched plant: masses times their factors; each body's inertia diagonal
    times its three factors, pulled toward their mean just enough to stay a physical
    inertia (positive, principal moments obeying the triangle inequality) -- a slender
    link (a rod: I_zz << I_xx ~ I_yy) breaks it under independent +-30 % factors.  The
    paper's bodies never need it (their draws are unchanged)."""
    out = {k: nominal[k] * f for k, f in factors.items() if k.startswith("m")}
    for body in sorted({k[1:-2] for k in factors if k.startswith("I")}):
        keys = [f"I{body}{a}" for a in ("xx", "yy", "zz")]
        diag = np.array([factors[k] for k in keys])
        shrink = 1.0
        while not _physical(_inertia(nominal, body, diag.mean() + shrink * (diag - diag.mean()))):
            shrink *= 0.5
            if shrink < 1e-6:
                shrink = 0.0
                break
        pulled = diag.mean() + shrink * (diag - diag.mean())
        out |= dict(zip(keys, (nominal[k] * g for k, g in zip(keys, pulled))))
    return out


def _inertia(nominal: dict, body: str, diag_factors: np.ndarray) -> np.ndarray:
    v = {a: nominal[f"I{body}{a}"] for a in ("xx", "yy", "zz", "xy", "xz", "yz")}
    xx, yy, zz = (v[a] * g for a, g in zip(("xx", "yy", "zz"), diag_factors))
    return np.array([[xx, v["xy"], v["xz"]], [v["xy"], yy, v["yz"]], [v["xz"], v["yz"], zz]])


def _physical(J: np.ndarray) -> bool:
    ev = np.linalg.eigvalsh(J)
    return bool(ev[0] > 0 and 2 * ev.max() <= ev.sum() * (1 + 1e-12))
