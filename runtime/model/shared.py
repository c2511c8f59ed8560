"""shared_model(model): the one model object of a generated set that every run shares -- its
sizes, names and CasADi functions, with the model file's parameters -- memoized per set and
cheap (the C extension is never compiled for it: the closed loop compiles its own library).
``load_model`` gives a model object with other parameters or the C backend; both are a
``QRMModel`` (runtime.model.qrm_model).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from qrm_toolchain.runtime.model.compiled import kernels
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.sets import generated_set

_MODELS: dict[Path, QRMModel] = {}
_LOCK = threading.Lock()


def shared_model(model: QRMModel | str | os.PathLike[str] | None = None) -> QRMModel:
    """The model object of a model (None, a generated directory or a model file: resolved
    as load_model does), memoized per generated set; a QRMModel is returned as it is."""
    if isinstance(model, QRMModel):
        return model
    directory = generated_set(model, who="").resolve()
    with _LOCK:
        if directory not in _MODELS:
            _MODELS[directory] = QRMModel(directory, kernels(directory, "casadi", check_functions=False))
        return _MODELS[directory]
