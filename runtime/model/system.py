"""The generated model as the closed loop sees it: dimensions and names from the
generated layout (``layout.json``), the CasADi functions of the same set.

Every size in the controller, the plants, the closed loop, the missions, the sweeps
and the figures is read from a ``System``; nothing in runtime/ is written for one arm.

  nq = 6 + n        generalized coordinates [x, y, z, phi_r, phi_p, phi_y, joints]
  ns = 3 + n        shape variables zeta = [Phi, Theta] (paper §II-C)
  nx = 2 nq + 3     closed-loop state: the plant's (q, q') and the observer's z
  ndist = 3 + 2 nq  disturbance row: tau_dL, noise on q, noise on q'

``system(model)`` resolves a model the way ``runtime.load_model`` does (None: the
checked-in generated/; a generated directory; a model file, derived on first use
and cached by content); the checked-in set is used for a model file whose content
it was generated from.
"""
from __future__ import annotations

import hashlib
import json
import threading
from functools import cached_property
from pathlib import Path

import numpy as np

from qrm_toolchain.formats.model_file import mass_names
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime.model import loading as model_mod

GENERATED = model_mod.GENERATED


class System:
    """One generated set: its layout (as attributes) and its CasADi functions."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        # The layout read and checked as load_model does: a bounded regular file, against
        # the sizes and parameter names of the CasADi module it belongs to.
        self.layout = model_mod.read_layout(self.directory)
        mod = model_mod.casadi_module(self.directory)
        model_mod.check_layout(self.directory, self.layout, mod.SIGNATURES, mod.PARAM_NAMES)
        L = self.layout
        self.name = L["name"]
        self.nq = int(L["nq"])
        self.ns = int(L["ns"])
        self.n_joints = self.nq - 6
        self.coordinate_names = tuple(L["coordinate_names"])
        self.joint_names = tuple(L["joint_names"])
        self.param_names = tuple(L["param_names"])
        self.n_params = len(self.param_names)
        index = L["param_index"]
        self.mass_index = tuple(index[k] for k in mass_names(len(L["geometry"]["links_on"])))
        self.g_index = index["g"]
        self.nx = 2 * self.nq + 3
        self.ndist = 3 + 2 * self.nq
        self.digest = hashlib.sha256((self.directory / "casadi" / "qrm_casadi.py").read_bytes()).hexdigest()

    def __repr__(self):
        return f"<System {self.name!r} nq={self.nq} at {self.directory}>"

    @cached_property
    def functions(self) -> dict:
        """name -> casadi.Function of the generated CasADi module."""
        return model_mod.casadi_module(self.directory).functions()

    @cached_property
    def default_params(self) -> np.ndarray:
        return np.asarray(model_mod.casadi_module(self.directory).DEFAULT_PARAMS, dtype=float)

    @property
    def shape_names(self) -> tuple[str, ...]:
        """zeta's coordinates: roll, pitch, yaw, then the joints (paper §II-C)."""
        return self.coordinate_names[3:]

    @property
    def reference_names(self) -> tuple[str, ...]:
        """The directly commanded shape coordinates: yaw and every joint (roll and
        pitch follow from the locked law, eqs. pitch/roll desired)."""
        return ("yaw", *self.joint_names)

    def mass(self, p):
        """Total mass m = m0 + m1 + ... + mK (numbers or SX)."""
        return sum(p[i] for i in self.mass_index)

    def gravity(self, p):
        return p[self.g_index]

    @property
    def model_file(self) -> Path:
        """The model file the set was generated from (a copy is kept with derived sets)."""
        copy = self.directory / "model.toml"
        if copy.is_file():
            return copy
        path = Path(self.layout["model_file"])
        return path if path.is_absolute() else data_path(path)


_SYSTEMS: dict = {}
_LOCK = threading.Lock()


def _directory(model) -> Path:
    if model is None:
        return GENERATED
    path = Path(model)
    if path.is_dir():
        return model_mod._generated_dir(path)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        raise ValueError(f"model = {str(model)!r}: cannot read ({e.strerror})") from None
    checked_in = json.loads((GENERATED / "layout.json").read_text(encoding="utf-8"))
    if checked_in.get("model_sha256") == digest:
        return GENERATED
    return model_mod.derived_directory(path)


def system(model=None) -> System:
    """The System of a model (None, a generated directory or a model file), memoized."""
    if isinstance(model, System):
        return model
    directory = _directory(model).resolve()
    with _LOCK:
        if directory not in _SYSTEMS:
            _SYSTEMS[directory] = System(directory)
        return _SYSTEMS[directory]
