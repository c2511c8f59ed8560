"""A run's overrides of its mission, checked and applied (prepare)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.formats import validation as V
from qrm_toolchain.runtime.control.gains import resolve_gains
from qrm_toolchain.runtime.model.system import System, system
from qrm_toolchain.runtime.simulation import mission as missions_mod
from qrm_toolchain.runtime.simulation.checks import FIELDS, check_method, check_positive, check_run, check_vector3
from qrm_toolchain.runtime.simulation.inputs import read_mission, resolve_params
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError


@dataclass(frozen=True)
class Prepared:
    """A checked run: the mission with every override applied, its model and parameters."""
    mission: Mission
    system: System
    pp: np.ndarray
    pdict: dict
    pmodel: model_file.Model
    pc: np.ndarray
    pcdict: dict
    judged: bool = True      # the run covers the mission's duration: its status says if it met it


def prepare(mission, *, duration=None, dt=None, params=None, controller_params=None,
            disturbance=None, noise=None, observer=None, plant=None, controller=None,
            method=None, model=None, fields=None, workers: int = 1, plant_options=None) -> Prepared:
    """Everything simulate does before it runs, and every check (check_run, the
    parameters' resolve_params): the CLI calls it with its own field names before it
    creates --out, simulate calls it first.  Bad input is one MissionError /
    ModelFileError / ControllerConfigError line."""
    f = {**FIELDS, **(fields or {})}
    m = read_mission(mission)
    own_duration = m.duration
    if model is not None:
        if not isinstance(model, (str, Path)) or "\0" in str(model) or not Path(model).exists():
            raise MissionError(f"{f['model']} = {V.show(str(model) if isinstance(model, Path) else model)}: "
                               "no such model file or generated directory")
        m = m.for_model(model)
    try:
        S = system(m.model)
    except ValueError as e:
        raise MissionError(str(e)) from None
    # A setting the caller did not pass is named as the mission's.
    names = dict(f)
    for key, where, given in (("duration", "duration", duration), ("dt", "integrator.dt", dt),
                              ("method", "integrator.method", method)):
        if given is None:
            names[key] = f"{f[key]} (the mission's {where})"
    if duration is not None:
        m = replace(m, duration=check_positive(f["duration"], duration))
    if dt is not None:
        m = replace(m, dt=check_positive(f["dt"], dt))
    if method is not None:
        m = replace(m, method=check_method(method, f["method"]))
    if disturbance is not None:
        m = replace(m, disturbance=disturbance if callable(disturbance)
                    else check_vector3(f["disturbance"], disturbance))
    if plant is not None:
        m = replace(m, plant=plant)
    if controller is not None:
        m = replace(m, controller=controller)
    if observer is not None:
        # not bool(observer): "false" is truthy; check_run's check_options refuses a non-bool
        m = replace(m, controller=replace(m.controller, observer=observer))
    if plant_options is not None:
        m = replace(m, plant_options=plant_options)
    pp, pdict, pmodel = resolve_params(params, S, f["params"])
    # the plant's model: its joints' limits are the ones the run is checked against
    check_run(m, S, fields=names, signals=noise is not None or callable(m.disturbance), workers=workers,
              model=pmodel)
    # the same attitude in (-pi, pi]: the controller does not wrap its errors (missions.wrap_angles)
    m = replace(m, attitude0=missions_mod.wrap_angles(m.attitude0))
    pc, pcdict, _ = ((pp, pdict, pmodel) if controller_params is None
                     else resolve_params(controller_params, S, f["controller_params"]))
    m = replace(m, controller=resolve_gains(m.controller, S, pc))
    return Prepared(m, S, pp, pdict, pmodel, pc, pcdict, judged=not m.duration < own_duration)
