"""system(model): the model object of a generated set as the closed loop uses it -- its
sizes, names and CasADi functions, with the model file's parameters -- memoized per set
and cheap (the C extension is never compiled for it).
"""
from __future__ import annotations

import os
import threading
from pathlib import Path

from qrm_toolchain.runtime.model.compiled import kernels
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.sets import generated_set

System = QRMModel       # the consumers' annotations; the integrator renames them to QRMModel

_MODELS: dict[Path, QRMModel] = {}
_LOCK = threading.Lock()


def system(model: QRMModel | str | os.PathLike[str] | None = None) -> QRMModel:
    """The model object of a model (None, a generated directory or a model file: resolved
    as load_model does), memoized per generated set; a QRMModel is returned as it is."""
    if isinstance(model, QRMModel):
        return model
    directory = generated_set(model, who="").resolve()
    with _LOCK:
        if directory not in _MODELS:
            _MODELS[directory] = QRMModel(directory, kernels(directory, "casadi", check_functions=False))
        return _MODELS[directory]
