"""The model's parameters: the one resolution of a params argument (None, a model-file path,
overrides by name, a full vector, a formats Model) into the vector the generated code
takes, and the memo of parsed model files it reads them from.

Every parameter vector passes the model file's physical rules
(formats.model_file.with_parameters: masses and l > 0, g >= 0, inertias symmetric
positive-definite with the triangle inequality), so that it can never describe a body the
file format would refuse; a file or Model of another chain than the generated code's is
refused (formats.model_file.check_chain).  Two callers, one rule: ``load_model``
(``entries`` first: each entry checked and named as load_model's messages name it) and
the simulation (``resolve_params``, with its own error class: MissionError).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from qrm_toolchain.formats import model_file

if TYPE_CHECKING:
    from qrm_toolchain.runtime.model.qrm_model import QRMModel

T = TypeVar("T")
FILE_MEMO = 32  # parsed files kept (a sweep's scenarios name a few)
LOAD_MODEL_HINT = "pass the file as load_model(model=...)"


@dataclass(frozen=True)
class Parameters:
    """A resolved parameter vector (read-only, in the model's param_names order), the same
    by name, and the formats Model they describe (its actuators and joint limits too)."""

    vector: np.ndarray
    by_name: dict[str, float]
    model: model_file.Model


@dataclass(frozen=True)
class Caller:
    """Who asks, as its messages say it: the input's field name, the error class of a
    file or Model of another chain, and the hint that ends that message."""

    field: str = "params"
    error: type[Exception] = ValueError
    hint: str = "pass it as model= instead"


def parameters(params: Any, model: QRMModel, caller: Caller = Caller()) -> Parameters:
    """The parameters of the generated model `model`: None (its model file's) | a model-file
    path (same chain) | a mapping of overrides by param name | a full vector | a Model
    (same chain)."""
    if params is None:
        described = load_model_file(model.model_file)
    elif isinstance(params, (str, Path)):
        described = load_model_file(params)
        model_file.check_chain(described, model.geometry, caller.error, caller.field, caller.hint)
    elif isinstance(params, Mapping):
        described = model_file.with_parameters(load_model_file(model.model_file), params)
    elif isinstance(params, model_file.Model):
        described = model_file.check_model(params)
        model_file.check_chain(described, model.geometry, caller.error, caller.field, caller.hint)
    else:
        described = model_file.with_parameters(load_model_file(model.model_file), list(params))
    names = model.param_names
    if described.param_names != names:
        raise caller.error(
            f"{caller.field}: model {described.source!r} ({len(described.joints)} joints, "
            f"{len(described.links)} links) is not the chain of model {model.name!r}; {caller.hint}"
        )
    values = described.parameters
    vector = np.array([values[k] for k in names], dtype=float)
    vector.setflags(write=False)
    return Parameters(vector, dict(zip(names, vector.tolist())), described)


def resolve_params(
    params: Any, model: QRMModel | None = None, field: str = "params", error: type[Exception] = ValueError
) -> tuple[np.ndarray, dict, model_file.Model]:
    """The simulation's form of ``parameters``: (vector, dict by name, Model) for model
    (default: the paper's, runtime.model.shared.shared_model()); error: the caller's class
    for a file or Model of another chain (the simulation's: MissionError); field names the
    input (the CLI: --params)."""
    if model is None:
        from qrm_toolchain.runtime.model.shared import shared_model

        model = shared_model()
    resolved = parameters(params, model, Caller(field, error))
    return np.array(resolved.vector), dict(resolved.by_name), resolved.model


# --------------------------------------------------------------------------- load_model's entries
def _fail(field: str, value: Any, allowed: str):
    raise ValueError(f"params: {field} = {value!r}: {allowed}")


def _finite(field: str, v: Any) -> float:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(float(v)):
        _fail(field, v, "must be a finite number")
    return float(v)


def entries(params: Any, names) -> Any:
    """load_model's params with each entry checked (a finite number; a known name; a full
    vector in the order of names): None and a file path as they are, a dict of floats, a
    list of floats (any array shape is read in C order)."""
    names = tuple(names)
    if params is None or isinstance(params, (str, Path)):
        return params
    if isinstance(params, dict):
        for k, v in params.items():
            if k not in names:
                _fail(f"[{k!r}]", v, f"unknown parameter (allowed: {', '.join(names)})")
        return {k: _finite(f"[{k!r}]", v) for k, v in params.items()}
    vals = list(np.asarray(params, dtype=object).ravel()) if np.ndim(params) else [params]
    if len(vals) != len(names):
        _fail(
            "vector",
            [float(v) if isinstance(v, Real) else v for v in vals][:20],
            f"must have {len(names)} values in the order {' '.join(names)}, got {len(vals)}",
        )
    return [_finite(f"[{i}] ({n})", v) for i, (n, v) in enumerate(zip(names, vals))]


# --------------------------------------------------------------------------- parsed files
# Parsed model (and the simulation's mission) files, keyed by path and content (a rewritten
# file is re-read): parsing the TOML cost ~0.7 ms per file per run.  Models are immutable;
# the simulation never mutates the Missions it caches.
_FILES: OrderedDict = OrderedDict()
_FILES_LOCK = threading.Lock()


def cached_file(kind: str, path: Path, load: Callable[[], T]) -> T:
    """load(), memoized by (kind, path, the file's bytes); an unreadable file is left to
    load to report."""
    try:
        raw = Path(path).read_bytes()
    except OSError:
        return load()
    key = (kind, str(path), raw)
    with _FILES_LOCK:
        if key in _FILES:
            _FILES.move_to_end(key)
            return _FILES[key]
    val = load()
    with _FILES_LOCK:
        _FILES[key] = val
        while len(_FILES) > FILE_MEMO:
            _FILES.popitem(last=False)
    return val


def load_model_file(path: str | Path | None = None) -> model_file.Model:
    """formats.model_file.load (default: models/paper.toml), memoized by path and content."""
    p = Path(path) if path is not None else model_file.DEFAULT_MODEL
    return cached_file("model", p, lambda: model_file.load(path))
