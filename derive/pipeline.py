"""One call that derives every model quantity from a model file, in a chosen algebra."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from qrm_toolchain.formats.exact import ratio, unit_axis
from qrm_toolchain.formats.model_file import Model, load

from .algebra import algebra_for
from .decomposition import Decomposition, derive_decomposition
from .kinematics import Kinematics, derive_kinematics
from .lagrangian import Lagrangian, derive_lagrangian

# Chains up to this many joints are derived in the exact ring by default; longer
# ones at random points of GF(p) (derive/algebra.py), where expansion would explode.
EXACT_MAX_JOINTS = 2
# ... and only when the structure's rationals are short: their sizes, summed, at most
# this many bits.  The exact ring's cost grows with the coefficients' size, not only the
# chain's length: measured on 2-joint arms, the paper's 5 bits check in 0.9 s, Borinot's
# 171 in ~4 s, a Unitree Z1 truncation's 266 in 9.5 s, an SO-101's 1331 derive alone in 43 s
# (docs/verification.md); beyond the limit the randomised test with its recorded bound.
EXACT_MAX_BITS = 200


@dataclass(frozen=True)
class Derivation:
    model: Model
    alg: object  # derive.algebra.Algebra or FieldAlgebra
    kin: Kinematics
    lag: Lagrangian
    dec: Decomposition


def structure_bits(model: Model) -> int:
    """The summed sizes (bits of numerator or denominator, the larger) of the exact
    rationals the structure enters the derivation as: the unit axes and the geometry in
    units of the length (formats/exact.py)."""
    nums = [c for j in model.joints for c in unit_axis(j.axis)]
    vecs = [model.mount, model.end_effector, *(j.origin for j in model.joints[1:]), *(b.com for b in model.links)]
    nums += [ratio(x, model.length) for v in vecs for x in v]
    return sum(max(abs(f.numerator).bit_length(), f.denominator.bit_length()) for f in nums if f)


def default_technique(model: Model) -> str:
    """exact for short chains of short rationals, else randomised (the constants above)."""
    short = len(model.joints) <= EXACT_MAX_JOINTS and structure_bits(model) <= EXACT_MAX_BITS
    return "exact" if short else "randomised"


def derive(model: Model, technique: str = "exact", seed: int = 0) -> Derivation:
    """The derivation's one entry: kinematics -> lagrangian -> decomposition of a model in
    the algebra of ``technique`` (exact; or randomised at the point ``seed`` of GF(p)).  The
    code generator's structured forms (derive/codegen/structured.py) are checked against it."""
    A = algebra_for(model, technique, seed)
    kin = derive_kinematics(model, A)
    lag = derive_lagrangian(kin, A)
    return Derivation(model=model, alg=A, kin=kin, lag=lag, dec=derive_decomposition(kin, lag, A))


@lru_cache(maxsize=8)
def derive_file(path: str | None = None, technique: str = "exact", seed: int = 0) -> Derivation:
    return derive(load(Path(path) if path else None), technique, seed)
