"""One call that derives every model quantity from a model file."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .decomposition import Decomposition, derive_decomposition
from .kinematics import Kinematics, derive_kinematics
from .lagrangian import Lagrangian, derive_lagrangian
from .model_file import Model, load


@dataclass(frozen=True)
class Derivation:
    model: Model
    kin: Kinematics
    lag: Lagrangian
    dec: Decomposition


def derive(model: Model) -> Derivation:
    kin = derive_kinematics(model)
    lag = derive_lagrangian(kin)
    return Derivation(model=model, kin=kin, lag=lag, dec=derive_decomposition(kin, lag))


@lru_cache(maxsize=4)
def derive_file(path: str | None = None) -> Derivation:
    return derive(load(Path(path) if path else None))
