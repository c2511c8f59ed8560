"""The one check of what a run is asked to do (check_run), its field names and the
validation of simulate's scalar overrides."""

from __future__ import annotations

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.formats import validation as V
from qrm_toolchain.runtime.control.options import ControllerConfigError, check_options
from qrm_toolchain.runtime.model.params import load_model_file
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import dynamics as plant_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import limits
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation import mission as missions_mod
from qrm_toolchain.runtime.simulation.integrators import METHODS
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError

# The field each setting is named by in a message, per entry point: simulate's keywords
# by default; the CLI passes its options (--duration ...), a sweep spec its keys.
FIELDS = {
    "name": "mission name",
    "duration": "duration",
    "dt": "dt",
    "method": "method",
    "plant": "plant",
    "substeps": "integrator.substeps",
    "initial": "initial",
    "controller": "controller",
    "disturbance": "disturbance",
    "params": "params",
    "controller_params": "controller_params",
    "model": "model",
    "noise": "noise",
    "plant_options": "plant_options",
    "reference": "reference",
    "ee_tolerance": "success.final_ee_error",
}


def run_bytes(model: QRMModel, mission: Mission, signals: bool, steps: int | None = None) -> int:
    """The memory a run of the mission on the model holds at its peak (runtime.simulation.limits.bytes_per_step)."""
    steps = int(round(mission.duration / mission.dt)) + 1 if steps is None else steps
    per = limits.bytes_per_step(
        cl.log_width(model), cl.ref_width(model), cl.derived_width(model), model.ndist, mission.substeps, signals
    )
    return per * steps


def check_run(
    mission: Mission,
    model: QRMModel,
    *,
    fields=None,
    error=MissionError,
    signals: bool = False,
    workers: int = 1,
    plant_model: model_file.Model | None = None,
) -> Mission:
    """The one check of what a run is asked to do, whatever built it: every entry point
    calls it (simulate, hence runtime.simulate and each sweep run; the CLI before it
    creates --out; a sweep spec when it is parsed), so each refuses the same things with
    the same words:

      name          a plain file name (it names the output files)
      method/plant  known;  substeps an integer in [1, MAX_SUBSTEPS]
      duration, dt  positive finite numbers;  dt within the method's limit (MAX_DT) and
                    >= limits.MIN_DT (1 us); duration <= limits.MAX_DURATION (1e9 s) and
                    >= dt (a run of at least one step)
      steps         duration / dt within what the machine can hold (runtime.simulation.limits:
                    the log, the reference and signal rows of ``workers`` concurrent runs
                    in half the available memory, and <= limits.MAX_STEPS)
      initial       finite com, attitude, joints of the model's sizes; |pitch| modulo 2 pi
                    <= 80 deg (the Euler singularity)
      joint limits  each joint's initial angle and reference over [0, duration] inside its
                    position limits (mission.check_joint_limits; ``plant_model``, the
                    plant's Model, default the model's model file)
      controller    every gain positive and finite, one per shape coordinate
      disturbance   a finite 3-vector or a callable
    One line `<field> = <value>: <rule>` as ``error`` (MissionError; SweepError for a
    spec); ``fields`` renames the fields for the entry point."""
    f = {**FIELDS, **(fields or {})}

    def bad(key, value, rule):
        raise error(f"{f[key]} = {V.show(value)}: {rule}")

    _check_setup(mission, bad)
    _check_time(mission, bad)
    _check_steps(mission, run_bytes(model, mission, signals, 1), workers, bad)
    _check_initial(mission, model.n_joints, bad, error, f)
    try:
        check_options(mission.controller, model.ns, src=f["controller"])
    except ControllerConfigError as e:
        raise error(str(e)) from None
    if not callable(mission.disturbance):
        d = np.asarray(mission.disturbance, dtype=float) if not isinstance(mission.disturbance, str) else None
        if d is None or d.shape != (3,) or not np.all(np.isfinite(d)):
            bad("disturbance", mission.disturbance, "must be 3 finite numbers (tau_dL, N) or a callable of t")
    tol = mission.ee_tolerance
    if not V.is_real(tol) or not np.isfinite(tol) or not 0 < tol <= missions_mod.MAX_EE_TOLERANCE:
        bad("ee_tolerance", tol, missions_mod.EE_TOLERANCE_RULE)
    _check_plant_options(mission, bad, error, f)
    missions_mod.check_joint_limits(
        mission,
        load_model_file(model.model_file) if plant_model is None else plant_model,
        f["initial"],
        f["reference"],
        error,
    )
    return mission


def _check_setup(mission: Mission, bad) -> None:
    """The name, method, plant and substeps."""
    if not isinstance(mission.name, str) or not V.FILE_NAME.fullmatch(mission.name):
        bad("name", mission.name, V.FILE_NAME_RULE)
    if mission.method not in METHODS:
        bad("method", mission.method, f"must be one of {', '.join(METHODS)}")
    if mission.plant not in plant_mod.PLANTS:
        bad("plant", mission.plant, f"must be one of {', '.join(plant_mod.PLANTS)}")
    if (
        isinstance(mission.substeps, bool)
        or not isinstance(mission.substeps, int)
        or not 1 <= mission.substeps <= limits.MAX_SUBSTEPS
    ):
        bad("substeps", mission.substeps, missions_mod.SUBSTEPS_RULE)


def _check_time(mission: Mission, bad) -> None:
    """duration and dt: positive, finite, within the method's and the step budget's limits."""
    for key in ("duration", "dt"):
        v = getattr(mission, key)
        if not V.is_real(v) or not np.isfinite(v) or v <= 0:
            bad(key, v, "must be a positive finite number of seconds")
    if mission.dt > missions_mod.MAX_DT[mission.method]:
        bad("dt", mission.dt, missions_mod.step_rule(mission.method))
    if mission.dt < limits.MIN_DT:
        bad(
            "dt",
            mission.dt,
            f"must be >= {limits.MIN_DT:g} s (limits.MIN_DT: duration / dt steps must fit "
            f"the step budget, at most {limits.MAX_STEPS} steps)",
        )
    if mission.duration > limits.MAX_DURATION:
        bad(
            "duration",
            mission.duration,
            f"must be <= {limits.MAX_DURATION:g} s (limits.MAX_DURATION; the step "
            f"budget allows at most {limits.MAX_STEPS} steps of dt = {mission.dt!r} s)",
        )
    if mission.duration < mission.dt or int(round(mission.duration / mission.dt)) < 1:
        bad("duration", mission.duration, f"must be >= dt = {mission.dt!r} s (a run of at least one step)")


def _check_steps(mission: Mission, per: int, workers: int, bad) -> None:
    """duration / dt steps of ``per`` bytes each, for ``workers`` concurrent runs, in memory."""
    steps = int(round(mission.duration / mission.dt))
    limit = limits.max_steps(per, workers)
    if steps + 1 > limit:
        bad(
            "duration",
            mission.duration,
            f"duration / dt = {steps} steps must be <= {limit} steps (a step holds {per} bytes of log and "
            f"signal rows: {limits.gib(per * (steps + 1.0))} asked, {limits.gib(per * limit)} fit in "
            f"{limits.MEMORY_FRACTION:.0%} of the {limits.gib(limits.available_memory())} available"
            + (f" for {workers} workers" if workers > 1 else "")
            + ")",
        )


def _check_initial(mission: Mission, n_joints: int, bad, error, f: dict) -> None:
    """The initial CoM, attitude and joints: finite, of the model's sizes; the pitch off the singularity."""
    for key, n in (("com0", 3), ("attitude0", 3), ("joints0", n_joints)):
        v = np.asarray(getattr(mission, key), dtype=float) if not isinstance(getattr(mission, key), str) else None
        if v is None or v.shape != (n,) or not np.all(np.isfinite(v)):
            bad("initial", getattr(mission, key), f"{key}: must be {n} finite numbers")
    if not missions_mod.pitch_ok(float(mission.attitude0[1])):
        raise error(f"{f['initial']}.attitude[1] = {float(mission.attitude0[1])!r}: {missions_mod.PITCH_RULE}")


def _check_plant_options(mission: Mission, bad, error, f: dict) -> None:
    """The plant options' values, the payload's plant, and (rk4) the step against the rotor lag."""
    po = mission.plant_options
    if not isinstance(po, physics.PlantOptions):
        bad("plant_options", po, "must be a runtime.plant.options.PlantOptions")
    physics.check_values(po, error, f["plant_options"])
    if po.payload_mass is not None and mission.plant != "coupled":
        bad("plant", mission.plant, "must be \"coupled\" with a [payload] (the payload's terms are added to M q'' + h)")
    if po.features.any:  # rk4 must resolve the rotor lag (runtime.plant.options)
        physics.check_step(
            po, mission.method, mission.dt / mission.substeps, error, f.get("rotors", "rotors.time_constant")
        )


def check_method(v, name="method"):
    if not isinstance(v, str) or v not in METHODS:
        raise MissionError(f"{name} = {V.show(v)}: must be one of {', '.join(METHODS)}")
    return v


def check_positive(name, v):
    if (
        isinstance(v, (bool, np.bool_))
        or not isinstance(v, (int, float, np.integer, np.floating))
        or not np.isfinite(v)
        or v <= 0
    ):
        raise MissionError(f"{name} = {V.show(v)}: must be a positive finite number of seconds")
    return float(v)


def check_vector3(name, v):
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise MissionError(f"{name} = {V.show(v)}: must be 3 finite numbers (tau_dL, N) or a callable of t")
    return a
