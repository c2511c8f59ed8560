"""Runtime: loads the generated model and drives closed-loop simulations.

numpy and casadi only -- this package never imports sympy.  The public API (``__all__``):

  load_model(model, params, backend) -> QRMModel   the generated dynamics, numpy in / out
  simulate(mission, ...) -> Result                  a mission through the compiled closed loop
  QRMModel, Result                                  what they return (for annotations)
  Mission, PlantOptions, ControllerOptions          what simulate takes besides a name or path
  signal_grid(mission, duration, dt)                the times array noise is sampled on
  hover(model, ...) -> Hover                        the hover trim, solved (rotor thrusts, joint torques)
  linearize(mission_or_model, x, u) -> (A, B)       the coupled plant linearized (derivative kernels)
  plan(mission, ...) -> Plan                        a mission's trajectory optimized (runtime.planning)
  MissionError, ModelFileError, ControllerConfigError, SweepError
                                                    bad input (all ValueError), one line each

Every name is imported on first use (module ``__getattr__``), so ``import
qrm_toolchain.runtime`` loads neither numpy nor CasADi.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from qrm_toolchain.formats.model_file import ModelFileError
    from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
    from qrm_toolchain.runtime.model.loading import load_model
    from qrm_toolchain.runtime.model.qrm_model import QRMModel
    from qrm_toolchain.runtime.planning.plan import plan
    from qrm_toolchain.runtime.plant.options import PlantOptions
    from qrm_toolchain.runtime.simulation.linearization import hover, linearize
    from qrm_toolchain.runtime.simulation.mission import Mission, MissionError
    from qrm_toolchain.runtime.simulation.result import Result
    from qrm_toolchain.runtime.simulation.run import simulate
    from qrm_toolchain.runtime.simulation.signals import signal_grid
    from qrm_toolchain.runtime.sweep.spec import SweepError

# name -> the module it lives in, imported on first use (load_model and simulate are the
# functions themselves, so help() shows their whole documentation)
_LAZY = {
    "load_model": "qrm_toolchain.runtime.model.loading",
    "simulate": "qrm_toolchain.runtime.simulation.run",
    "QRMModel": "qrm_toolchain.runtime.model.qrm_model",
    "Result": "qrm_toolchain.runtime.simulation.result",
    "Mission": "qrm_toolchain.runtime.simulation.mission",
    "MissionError": "qrm_toolchain.runtime.simulation.mission",
    "PlantOptions": "qrm_toolchain.runtime.plant.options",
    "ControllerOptions": "qrm_toolchain.runtime.control.options",
    "ControllerConfigError": "qrm_toolchain.runtime.control.options",
    "ModelFileError": "qrm_toolchain.formats.model_file",
    "SweepError": "qrm_toolchain.runtime.sweep.spec",
    "signal_grid": "qrm_toolchain.runtime.simulation.signals",
    "hover": "qrm_toolchain.runtime.simulation.linearization",
    "linearize": "qrm_toolchain.runtime.simulation.linearization",
    "plan": "qrm_toolchain.runtime.planning.plan",
}

__all__ = [
    "load_model",
    "simulate",
    "QRMModel",
    "Result",
    "Mission",
    "MissionError",
    "PlantOptions",
    "ControllerOptions",
    "ControllerConfigError",
    "ModelFileError",
    "SweepError",
    "signal_grid",
    "hover",
    "linearize",
    "plan",
]  # a literal (what linters and IDEs read): _LAZY's names


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # found directly from now on
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
