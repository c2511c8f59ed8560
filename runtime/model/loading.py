"""load_model(): the generated dynamics as a model object with numpy-in / numpy-out methods
(issue 3): the model resolved to a generated set (runtime.model.sets), its compiled code
loaded and checked (runtime.model.compiled), its parameters resolved (runtime.model.params).
Never imports sympy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from qrm_toolchain.runtime.model.compiled import BACKENDS, kernels
from qrm_toolchain.runtime.model.params import LOAD_MODEL_HINT, Caller, entries, parameters
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.sets import generated_set, read_layout


def load_model(
    model: str | Path | None = None,
    params: str | Path | Mapping[str, float] | Sequence[float] | None = None,
    backend: str = "c",
) -> QRMModel:
    """The generated dynamics as a numpy model object.

    model: None (the checked-in generated/), a generated directory, or a model file
    (the checked-in set if it is the file generated/ was derived from, else derived and
    compiled on first use, cached by content hash).  For compatibility a dict or vector in
    first position is taken as ``params``.
    params: None (the model file's values), a model-file path (same arm geometry),
    a dict of overrides keyed by param_names, or a full vector.
    backend: "c" (compiled generated C, the fast path) or "casadi"."""
    if model is not None and not isinstance(model, (str, Path)):
        model, params = None, model if params is None else params
    if backend not in BACKENDS:
        raise ValueError(f"load_model: backend = {backend!r}: must be one of {', '.join(BACKENDS)}")
    directory = generated_set(model)
    layout = read_layout(directory)
    code = kernels(directory, backend)
    with_defaults = QRMModel(directory, code, layout=layout)
    checked = entries(params, code.param_names)
    resolved = parameters(checked, with_defaults, Caller("params", ValueError, LOAD_MODEL_HINT))
    return QRMModel(directory, code, resolved.vector, layout)
