"""One call that derives every model quantity from a model file, in a chosen algebra."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from qrm_toolchain.formats.model_file import Model, load

from .algebra import algebra_for
from .decomposition import Decomposition, derive_decomposition
from .kinematics import Kinematics, derive_kinematics
from .lagrangian import Lagrangian, derive_lagrangian

# Chains up to this many joints are derived in the exact ring by default; longer
# ones at random points of GF(p) (derive/algebra.py), where expansion would explode.
EXACT_MAX_JOINTS = 2


@dataclass(frozen=True)
class Derivation:
    model: Model
    alg: object          # derive.algebra.Algebra or FieldAlgebra
    kin: Kinematics
    lag: Lagrangian
    dec: Decomposition


def default_technique(model: Model) -> str:
    return "exact" if len(model.joints) <= EXACT_MAX_JOINTS else "randomised"


def derive(model: Model, technique: str = "exact", seed: int = 0) -> Derivation:
    A = algebra_for(model, technique, seed)
    kin = derive_kinematics(model, A)
    lag = derive_lagrangian(kin, A)
    return Derivation(model=model, alg=A, kin=kin, lag=lag, dec=derive_decomposition(kin, lag, A))


@lru_cache(maxsize=8)
def derive_file(path: str | None = None, technique: str = "exact", seed: int = 0) -> Derivation:
    return derive(load(Path(path) if path else None), technique, seed)
