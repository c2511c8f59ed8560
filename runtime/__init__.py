"""Runtime: loads the generated model and drives closed-loop simulations.

numpy and casadi only -- this package never imports sympy.  The public API:
``load_model`` (the generated dynamics as a numpy model object) and ``simulate``
(a mission through the compiled closed loop, returning a ``Result``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from qrm_toolchain.runtime.model.qrm_model import QRMModel
    from qrm_toolchain.runtime.simulation.mission import Mission
    from qrm_toolchain.runtime.simulation.result import Result

__all__ = ["load_model", "simulate"]


def load_model(
    model: str | Path | None = None,
    params: str | Path | Mapping[str, float] | Sequence[float] | None = None,
    backend: str = "c",
) -> QRMModel:
    """The generated dynamics as numpy-in / numpy-out methods (runtime.model.loading.load_model).

    model: None (the shipped generated/ of the paper's arm), a generated directory, or a
    model file (derived and compiled on first use, cached by content hash).  params: None
    (the model file's values), a model-file path, overrides by parameter name, or a full
    vector.  backend: "c" or "casadi"."""
    from qrm_toolchain.runtime.model.loading import load_model as _load

    return _load(model, params=params, backend=backend)


def simulate(
    mission: str | Path | Mission,
    *,
    duration: float | None = None,
    dt: float | None = None,
    params: Any = None,
    **options: Any,
) -> Result:
    """A mission (a shipped name, a .toml path or a Mission) through the compiled closed
    loop, logged every step (runtime.simulation.run.simulate).  options: controller_params,
    disturbance, noise, observer, plant, controller, method, progress, model, plant_options
    (rotor dynamics, drag and wind as a runtime.plant.options.PlantOptions)."""
    from qrm_toolchain.runtime.simulation.run import simulate as _simulate

    return _simulate(mission, duration=duration, dt=dt, params=params, **options)
