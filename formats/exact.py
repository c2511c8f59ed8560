"""The exact numbers a model file's floats stand for: the one float -> rational rule.

The derivation runs over the rationals (derive/algebra.py), so every number of a
model file's geometry becomes a fraction, here and nowhere else:

* ``rational(x)``: the fraction with the smallest denominator that rounds to the
  double x (the simplest rational in x's rounding interval; an integral double is
  its integer).  It round-trips:
  float(rational(x)) == x for every finite x, so the derivation keeps all of the
  double's ~16 significant digits; 0.1 is 1/10 and 1/3's double is 1/3.
* ``ratio(x, length)``: a coordinate in units of the model's length, exactly the
  quotient of the two rationals.
* ``unit_axis(a)``: a joint axis as an exactly unit rational vector.  Rodrigues'
  Rot(a, t) = I + hat(a) s + hat(a)^2 (1 - c) is a rotation only for |a| = 1, and
  the structured forms (derive/codegen/structured.py) use Rot^T Rot = I where the
  Lagrangian derivation does not: both read the axis from here, so any finite
  nonzero axis gives one rotation to both.  The rational points of the unit sphere
  are the inverse stereographic images of rational points of the plane; the axis
  a / |a| is projected from the pole opposite its largest component (|u| <= 0.42,
  well conditioned), each coordinate made the simplest rational within
  AXIS_TOLERANCE, and mapped back.  Each component of the result is within
  AXIS_BOUND of the double's a / |a| (tests/test_exact.py checks the bound), and
  float noise in a component (a URDF's sin(pi) = 1.2e-16) becomes an exact 0.

Stdlib only (formats/ is the package both derive/ and runtime/ import).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from fractions import Fraction

# Per coordinate of the stereographic point: the absolute precision of a unit
# vector's components in double precision (2^-53, half an ulp of 1).
AXIS_TOLERANCE = Fraction(1, 2**53)
# |unit_axis(a)_i - (a / |a|)_i| <= AXIS_BOUND: the projection back multiplies the
# coordinate error by at most 2, plus the rounding of a / |a| and of u in doubles.
AXIS_BOUND = 6e-16


def simplest_between(lo: Fraction, hi: Fraction) -> Fraction:
    """The fraction with the smallest denominator in [lo, hi] (then the smallest
    |numerator|): the continued-fraction walk of the Stern-Brocot tree."""
    if lo > hi:
        raise ValueError(f"empty interval [{lo}, {hi}]")
    if lo <= 0 <= hi:
        return Fraction(0)
    if hi < 0:
        return -simplest_between(-hi, -lo)
    # 0 < lo <= hi: expand both ends' continued fractions until they part.
    terms = []
    while True:
        fl = math.floor(lo)
        if fl == lo or fl + 1 <= hi:
            terms.append(fl if fl == lo else fl + 1)
            break
        terms.append(fl)
        lo, hi = 1 / (hi - fl), 1 / (lo - fl)
    out = Fraction(terms[-1])
    for t in reversed(terms[:-1]):
        out = t + 1 / out
    return out


def rational(x: float | Fraction) -> Fraction:
    """x (a float, int or Fraction) as the exact rational the derivation uses: a float
    as the simplest fraction that rounds to it (module docstring); finite only."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"{x!r}: must be a float, an int or a Fraction")
    if isinstance(x, int):
        return Fraction(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r}: must be finite")
    if x.is_integer():  # itself (the simplest would be the smallest integer nearby)
        return Fraction(int(x))
    f = Fraction(x)
    lo = (f + Fraction(math.nextafter(x, -math.inf))) / 2
    hi = (f + Fraction(math.nextafter(x, math.inf))) / 2
    r = simplest_between(lo, hi)
    # The interval's ends are ties, which round to even: one of them may not give x.
    return r if float(r) == x else f


def ratio(x: float | Fraction, length: float | Fraction) -> Fraction:
    """x / length exactly, as the two numbers' rationals: a model's geometry in units of
    its length (rational(0.13585) / rational(0.845) = 2717/16900, where the double of the
    quotient would be a 17-digit fraction)."""
    return rational(x) / rational(length)


def unit_axis(axis: Iterable[float | Fraction]) -> tuple[Fraction, Fraction, Fraction]:
    """A finite nonzero 3-vector as the exactly unit rational axis nearest its
    direction (module docstring): sum of squares == 1 exactly."""
    a = [float(v) for v in axis]
    if len(a) != 3 or not all(math.isfinite(v) for v in a):
        raise ValueError(f"axis {axis!r}: must be three finite numbers")
    norm = math.sqrt(math.fsum(v * v for v in a))
    if norm == 0 or not math.isfinite(norm):
        raise ValueError(f"axis {axis!r}: must be nonzero")
    a = [v / norm for v in a]
    k = max(range(3), key=lambda i: abs(a[i]))
    sign = 1 if a[k] > 0 else -1
    u = {
        i: simplest_between(
            Fraction(a[i] / (1 + abs(a[k]))) - AXIS_TOLERANCE, Fraction(a[i] / (1 + abs(a[k]))) + AXIS_TOLERANCE
        )
        for i in range(3)
        if i != k
    }
    r2 = sum((x * x for x in u.values()), Fraction(0))
    out = [Fraction(0)] * 3
    out[k] = sign * (1 - r2) / (1 + r2)
    for i, x in u.items():
        out[i] = 2 * x / (1 + r2)
    return out[0], out[1], out[2]


def unit_axis_floats(axis: Iterable[float | Fraction]) -> tuple[float, float, float]:
    """The doubles of unit_axis(axis): the axis every float consumer (the runtime,
    the MJCF export) sees, the same rotation the derivation was made for."""
    x, y, z = unit_axis(axis)
    return float(x) + 0.0, float(y) + 0.0, float(z) + 0.0
