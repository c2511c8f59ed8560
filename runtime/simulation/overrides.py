"""A run's overrides of its mission, checked and applied (prepare)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.resources import shipped
from qrm_toolchain.runtime.control.gains import resolve_gains
from qrm_toolchain.runtime.control.options import ControllerOptions
from qrm_toolchain.runtime.model.params import resolve_params
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import mission as missions_mod
from qrm_toolchain.runtime.simulation.checks import FIELDS, check_method, check_positive, check_run, check_vector3
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError


@dataclass(frozen=True)
class RunOptions:
    """What a caller overrides of a mission for one run (simulate's and prepare's
    keywords; None: the mission's own).  Built once from the keywords; ``apply`` checks
    the scalar overrides and returns the mission with all of them applied at once."""

    duration: float | None = None
    dt: float | None = None
    params: Any = None  # the plant's parameters (inputs.resolve_params)
    controller_params: Any = None  # the controller's (default: the plant's)
    disturbance: Any = None  # tau_dL: a 3-vector or a callable of t
    noise: Any = None  # measurement noise (signals.noise_at)
    observer: bool | None = None
    plant: str | None = None
    controller: ControllerOptions | None = None
    method: str | None = None
    model: str | Path | None = None  # a model file or a generated directory
    plant_options: physics.PlantOptions | None = None

    def field_names(self, fields: dict) -> dict:
        """fields, with a setting the caller did not pass named as the mission's."""
        names = dict(fields)
        for key, where in (("duration", "duration"), ("dt", "integrator.dt"), ("method", "integrator.method")):
            if getattr(self, key) is None:
                names[key] = f"{fields[key]} (the mission's {where})"
        return names

    def apply(self, mission: Mission, fields: dict) -> Mission:
        """The mission with every override applied (the scalars checked first, in
        keyword order: duration, dt, method, disturbance)."""
        changes: dict[str, Any] = {}
        if self.duration is not None:
            changes["duration"] = check_positive(fields["duration"], self.duration)
        if self.dt is not None:
            changes["dt"] = check_positive(fields["dt"], self.dt)
        if self.method is not None:
            changes["method"] = check_method(self.method, fields["method"])
        d = self.disturbance
        if d is not None:
            changes["disturbance"] = d if callable(d) else check_vector3(fields["disturbance"], d)
        if self.plant is not None:
            changes["plant"] = self.plant
        if self.plant_options is not None:
            changes["plant_options"] = self.plant_options
        controller = mission.controller if self.controller is None else self.controller
        if self.observer is not None:
            # not bool(observer): "false" is truthy; check_run's check_options refuses a non-bool
            controller = replace(controller, observer=self.observer)
        return replace(mission, controller=controller, **changes)


@dataclass(frozen=True)
class Prepared:
    """A checked run: the mission with every override applied, its model and parameters."""

    mission: Mission
    model: QRMModel
    plant_params: np.ndarray  # the plant's parameters, in the model's param_names order
    plant_values: dict  # the same by name (Result.params)
    plant_model: model_file.Model  # the plant's model file (actuators, joint limits)
    controller_params: np.ndarray  # the controller's model's parameters
    controller_values: dict  # the same by name (Result.controller_params)
    judged: bool = True  # the run covers the mission's duration: its status says if it met it


def prepare(mission, *, fields=None, workers: int = 1, **overrides) -> Prepared:
    """Everything simulate does before it runs, and every check (check_run, the
    parameters' resolve_params): the CLI calls it with its own field names before it
    creates --out, simulate calls it first.  Bad input is one MissionError /
    ModelFileError / ControllerConfigError line.  overrides: RunOptions' fields (simulate's
    keywords: duration, dt, params, controller_params, disturbance, noise, observer, plant,
    controller, method, model, plant_options)."""
    return prepare_run(mission, RunOptions(**overrides), fields=fields, workers=workers)


def prepare_run(mission, options: RunOptions, *, fields=None, workers: int = 1) -> Prepared:
    """prepare, given its keywords as RunOptions (simulate's path)."""
    fields = {**FIELDS, **(fields or {})}
    model_arg = _model_arg(options.model, fields)
    original = missions_mod.read(mission, model=model_arg)  # a mission for another arm is read for it
    bound = original.for_model(model_arg)
    try:
        model = shared_model(bound.model)
    except ValueError as e:
        raise MissionError(str(e)) from None
    names = options.field_names(fields)
    run_mission = options.apply(bound, fields)
    plant_params, plant_values, plant_model = resolve_params(options.params, model, fields["params"], MissionError)
    # the plant's model: its joints' limits are the ones the run is checked against
    check_run(
        run_mission,
        model,
        fields=names,
        workers=workers,
        plant_model=plant_model,
        signals=options.noise is not None or callable(run_mission.disturbance),
    )
    if options.controller_params is None:
        controller_params, controller_values = plant_params, plant_values
    else:
        controller_params, controller_values, _ = resolve_params(
            options.controller_params, model, fields["controller_params"], MissionError
        )
    # the same attitude in (-pi, pi]: the controller does not wrap its errors (mission.wrap_angles)
    run_mission = replace(
        run_mission,
        attitude0=missions_mod.wrap_angles(run_mission.attitude0),
        controller=resolve_gains(run_mission.controller, model, controller_params),
    )
    return Prepared(
        run_mission,
        model,
        plant_params,
        plant_values,
        plant_model,
        controller_params,
        controller_values,
        judged=not run_mission.duration < original.duration,
    )


def _model_arg(model, fields: dict):
    """The model a caller names (model=: a shipped name or a path, formats.resources.shipped),
    which must exist; None for the mission's own."""
    if model is None:
        return None
    if isinstance(model, (str, Path)) and "\0" not in str(model):
        model = shipped("model", model, field=fields["model"], error=MissionError)
    if not isinstance(model, (str, Path)) or "\0" in str(model) or not Path(model).exists():
        raise MissionError(
            f"{fields['model']} = {V.show(str(model) if isinstance(model, Path) else model)}: "
            "no such model file or generated directory"
        )
    return model
