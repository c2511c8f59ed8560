"""The run's inputs read from files: the parameters of a model (resolve_params) and
the parsed model and mission files, kept per path and content."""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.model.system import System, system
from qrm_toolchain.runtime.simulation import mission as missions_mod
from qrm_toolchain.runtime.simulation.mission import Mission, MissionError
from qrm_toolchain.runtime.simulation.mission import load as load_mission

_CACHE_LOCK = threading.Lock()


def resolve_params(params, S: System | None = None, field: str = "params") -> tuple[np.ndarray, dict, model_file.Model]:
    """The parameters of model S (default: the paper's): None (its model file's) | a
    model-file path (same chain) | a dict of overrides by param name | a full vector
    | a Model (same chain)  ->  (vector in S.param_names order, dict, Model).  A file
    or Model describing another chain than S's generated code is refused
    (formats.model_file.check_chain: the one check, also load_model's); field names
    the input in the message (the CLI: --params)."""
    S = system() if S is None else S
    base = S.model_file
    if params is None:
        model = read_model(base)
    elif isinstance(params, (str, Path)):
        model = read_model(params)
        model_file.check_chain(model, S.layout["geometry"], MissionError, field, "pass it as model= instead")
    elif isinstance(params, dict):
        model = model_file.with_parameters(read_model(base), params)
    elif isinstance(params, model_file.Model):
        model = model_file.check_model(params)
        model_file.check_chain(model, S.layout["geometry"], MissionError, field, "pass it as model= instead")
    else:
        model = model_file.with_parameters(read_model(base), list(params))
    names = S.param_names
    if model.param_names != names:
        raise MissionError(f"{field}: model {model.source!r} ({len(model.joints)} joints, "
                           f"{len(model.links)} links) is not the chain of model {S.name!r}; "
                           f"pass it as model= instead")
    values = model.parameters
    vec = np.array([values[k] for k in names], dtype=float)
    return vec, dict(zip(names, vec.tolist())), model


# Parsed model and mission files, keyed by path and content (a rewritten file is
# re-read): parsing the TOML cost ~0.7 ms per file per run.  Models are immutable; the
# cached Missions stay inside simulate (it never mutates them, and returns none).
_FILES: OrderedDict = OrderedDict()


def _cached_file(kind: str, path: Path, load):
    try:
        raw = path.read_bytes()
    except OSError:
        return load()               # the loader reports the error
    key = (kind, str(path), raw)
    with _CACHE_LOCK:
        if key in _FILES:
            _FILES.move_to_end(key)
            return _FILES[key]
    val = load()
    with _CACHE_LOCK:
        _FILES[key] = val
        while len(_FILES) > 32:
            _FILES.popitem(last=False)
    return val


def read_model(path=None) -> model_file.Model:
    p = Path(path) if path is not None else model_file.DEFAULT_MODEL
    return _cached_file("model", p, lambda: model_file.load(path))


def read_mission(mission) -> Mission:
    """missions.load, memoized on the file's path and content."""
    if isinstance(mission, Mission):
        return mission
    path = missions_mod.mission_path(mission)
    return _cached_file("mission", path, lambda: load_mission(path))
