"""Runtime: loads the generated model and drives closed-loop simulations.

numpy and casadi only -- this package never imports sympy.
"""
from __future__ import annotations


def load_model(model=None, params=None, backend: str = "c"):
    """See runtime.model.load_model."""
    from .model import load_model as _load
    return _load(model, params=params, backend=backend)


def simulate(mission, *, duration=None, dt=None, params=None, **options):
    """See runtime.simulation.simulate (options: controller_params, disturbance, noise,
    observer, plant, controller, method, progress, model, plant_options: rotor dynamics,
    drag and wind as a runtime.physics.PlantOptions)."""
    from .simulation import simulate as _simulate
    return _simulate(mission, duration=duration, dt=dt, params=params, **options)
