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

    Parameters
    ----------
    model : None, a shipped model's name, a model file or a generated directory
        None: the paper's arm (the checked-in generated/).  A name (``"three_joint"``;
        ``qrm models`` lists them) or a model file: the checked-in set if it is the file
        generated/ was derived from, else derived and compiled on first use and cached by
        content hash (the derivation needs the ``[derive]`` extra then).  A value with a
        '/' or a .toml suffix is a path.  For compatibility a dict or vector in first
        position is taken as ``params``.
    params : None, a model-file path, a dict or a vector
        None: the model file's values; a model file of the same arm geometry; overrides
        keyed by ``param_names``; or a full vector in that order.
    backend : {"c", "casadi"}
        "c": the compiled generated C (the fast path; needs a C compiler on first use);
        "casadi": CasADi's evaluation of the same functions.

    Returns
    -------
    QRMModel
        ``help(model)`` lists its methods with their shapes and units."""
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
