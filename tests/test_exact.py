"""The float -> rational rule (formats/exact.py): round-trips, simplest, exactly unit axes.

A model file's numbers reach the exact derivation through these two functions only; an
axis that is unit in floating point but not as a rational made the structured forms and
the Lagrangian derivation disagree (the verifier refused every converted URDF).
"""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qrm_toolchain.formats.exact import AXIS_BOUND, rational, simplest_between, unit_axis, unit_axis_floats

finite = st.floats(allow_nan=False, allow_infinity=False)


@given(finite)
@settings(max_examples=3000, deadline=None)
def test_rational_round_trips_every_double(x):
    assert float(rational(x)) == x


@given(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False))
@settings(max_examples=500, deadline=None)
def test_rational_is_the_simplest_that_rounds_to_the_double(x):
    """No fraction with a smaller denominator rounds to x: the one below r's denominator
    nearest x (for each smaller q) rounds elsewhere."""
    r = rational(x)
    for q in range(1, min(r.denominator, 200)):
        for p in (math.floor(x * q), math.ceil(x * q)):
            assert float(Fraction(p, q)) != x


@pytest.mark.parametrize(
    "x, want",
    [
        (0.1, Fraction(1, 10)),
        (1 / 3, Fraction(1, 3)),
        (-0.01, Fraction(-1, 100)),
        (0.5, Fraction(1, 2)),
        (2.0**60, Fraction(2**60)),
        (-0.0, Fraction(0)),
    ],
)
def test_rational_of_typed_decimals(x, want):
    assert rational(x) == want


@pytest.mark.parametrize("x", [0.999999999966269, -0.010000000001011146, 1.22e-16])
def test_the_issue_numbers_keep_every_digit(x):
    """nsimplify made the first 1 and the second -1/100 (1e-10 relative)."""
    r = rational(x)
    assert float(r) == x and r != round(r, 8)


def test_rational_refuses_what_is_no_finite_number():
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="finite"):
            rational(bad)
    with pytest.raises(TypeError):
        rational("0.1")


def test_simplest_between():
    assert simplest_between(Fraction(3, 10), Fraction(4, 10)) == Fraction(1, 3)
    assert simplest_between(Fraction(-4, 10), Fraction(-3, 10)) == Fraction(-1, 3)
    assert simplest_between(Fraction(-1, 10), Fraction(1, 10)) == 0
    assert simplest_between(Fraction(7, 3), Fraction(7, 3)) == Fraction(7, 3)
    with pytest.raises(ValueError):
        simplest_between(Fraction(1), Fraction(0))


vectors = st.tuples(finite, finite, finite).filter(lambda v: 1e-150 < math.sqrt(math.fsum(x * x for x in v)) < 1e150)


@given(vectors)
@settings(max_examples=3000, deadline=None)
def test_unit_axis_is_exactly_unit_and_within_its_bound(a):
    u = unit_axis(a)
    assert sum(c * c for c in u) == 1
    n = math.sqrt(math.fsum(x * x for x in a))
    assert max(abs(float(c) - x / n) for c, x in zip(u, a)) <= AXIS_BOUND


@pytest.mark.parametrize(
    "axis, want",
    [
        ((0.0, 1.0, 1.22e-16), (0, 1, 0)),  # the issue's one_joint axis: sin(pi) noise
        ((0.0, 0.0, -3.0), (0, 0, -1)),  # any length
        ((0.6, 0.0, 0.8), (Fraction(3, 5), 0, Fraction(4, 5))),  # a rational point stays itself
        ((6.123233995736766e-17, -1.0, 0.0), (0, -1, 0)),  # cos(pi/2) in a converted URDF
    ],
)
def test_unit_axis_of_real_file_axes(axis, want):
    assert unit_axis(axis) == tuple(Fraction(w) for w in want)


def test_unit_axis_of_the_docs_example_axis():
    """docs/model-file.md's [0.7071067811865476, 0.7071067811865476, 0]: exactly unit, 1 ulp off."""
    u = unit_axis((0.7071067811865476, 0.7071067811865476, 0.0))
    assert sum(c * c for c in u) == 1 and u[2] == 0
    assert max(abs(float(c) - math.sqrt(0.5)) for c in u[:2]) <= 2.3e-16


def test_unit_axis_floats_are_what_the_model_file_holds():
    assert unit_axis_floats((0.0, 2.0, 2.0)) == pytest.approx((0.0, math.sqrt(0.5), math.sqrt(0.5)), abs=3e-16)
    for bad in ((0.0, 0.0, 0.0), (math.nan, 1.0, 0.0), (1.0, 2.0)):
        with pytest.raises(ValueError):
            unit_axis(bad)
