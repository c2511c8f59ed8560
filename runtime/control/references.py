"""Reference signals of §IV, sampled in numpy with their time derivatives.

A reference gives, at each time, the end-effector target eta_ee^d and its
derivatives 1..4 (the locked law needs x1d'' and, through the desired-attitude
derivatives, x1d''' and x1d'''': Assumption "x1d in C^4") and the reference of the
directly commanded shape variables (yaw and every joint) with derivatives 1..4.
Algorithm 1 (eta_ee^d -> eta_qm^d, ``com_reference``) is applied inside the
compiled closed loop, where its time derivatives are taken by forward AD.

Row layout of ``Reference.sample`` (``reference_columns(1 + n)`` = 15 + 5 (1 + n)):
  [ee, ee', ee'', ee''', ee''''] (5 x 3), then [s, s', s'', s''', s''''] (5 x (1 + n))
  with s = (phi_y^d, joint 1^d, ..., joint n^d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ORDERS = 5  # value and derivatives 1..4
COM_COLUMNS = 3 * ORDERS  # a 3-vector reference and its derivatives 1..4


def reference_columns(n_shape_refs: int) -> int:
    """Width of a reference row: the end effector's 3 and n_shape_refs shape references,
    each with derivatives 0..4."""
    return ORDERS * (3 + n_shape_refs)


def _derivative_coefficients(coefficients) -> list[np.ndarray]:
    """Coefficients (lowest first) of a polynomial and its derivatives 1..4."""
    P = np.polynomial.polynomial
    c = np.asarray(coefficients, dtype=float)
    return [P.polyder(c, k) if k < c.size else np.zeros(1) for k in range(ORDERS)]


def rest_to_rest(order: int) -> np.ndarray:
    """Coefficients (lowest first) of the polynomial s on [0, 1] of degree 2 order + 1 with
    s(0) = 0, s(1) = 1 and derivatives 1..order zero at both ends: a rest-to-rest blend
    whose derivatives up to ``order`` are continuous across junctions and holds.  The
    unique such polynomial is v^(r+1) sum_k binom(r + k, k) (1 - v)^k (r = order),
    expanded in integers (exact; tests/test_controller.py checks the conditions): order 2
    is the paper's minimum-jerk quintic 10 v^3 - 15 v^4 + 6 v^5 (eq. path
    parameterization), order 4 the nonic 126 v^5 - 420 v^6 + 540 v^7 - 315 v^8 + 70 v^9."""
    P = np.polynomial.polynomial
    acc = np.zeros(1, dtype=np.int64)
    for k in range(order + 1):
        acc = P.polyadd(acc, math.comb(order + k, k) * P.polypow(np.array([1, -1], dtype=np.int64), k))
    v_power = np.r_[np.zeros(order + 1, dtype=np.int64), 1]  # v^(r+1)
    return P.polymul(v_power, acc).astype(float)


# The blends a waypoint reference may use: the controller differentiates the reference
# up to the 4th order (desired attitude and its second derivative), so only "nonic" is
# continuous in everything it uses; "quintic" is the paper's (C^2: jerk and snap jump at
# every junction, docs/reproduction.md).  Derivatives by numpy.polynomial; evaluated by
# Horner's rule (``horner``: polyval's operations in place), ~10x faster than Polynomial
# objects on a mission's 20k-row grids.
BLENDS = {"nonic": 4, "quintic": 2}
DEFAULT_BLEND = "nonic"
_BLEND_DERIVATIVES = {name: _derivative_coefficients(rest_to_rest(order)) for name, order in BLENDS.items()}


def horner(c: np.ndarray, t: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """numpy.polynomial.polynomial.polyval(t, c) (same operations, same order), written
    into `out` (may be a strided view) without polyval's temporaries."""
    if c.size == 1:
        if out is None:
            return np.full(t.shape, c[0])
        out[...] = c[0]
        return out
    acc = t * c[-1]
    acc += c[-2]
    for ck in c[-3::-1]:
        acc *= t
        acc += ck
    if out is None:
        return acc
    out[...] = acc
    return out


def blend(s: np.ndarray, name: str = DEFAULT_BLEND) -> np.ndarray:
    """The blend ``name`` (BLENDS) and its derivatives 1..4 in v at s, as a (5, n) array."""
    s = np.asarray(s, dtype=float)
    coefs = _BLEND_DERIVATIVES[name]
    out = np.empty((len(coefs), s.size))
    for k, c in enumerate(coefs):
        horner(c, s.ravel(), out[k])
    return out.reshape((len(coefs),) + s.shape)


def min_jerk_blend(s: np.ndarray) -> np.ndarray:
    """The paper's minimum-jerk quintic and its derivatives 1..4 (blend "quintic")."""
    return blend(s, "quintic")


@dataclass(frozen=True)
class Waypoints:
    """Rest-to-rest segments p_i -> p_{i+1} over [t_i, t_{i+1}], each p_i + s(v) (p_{i+1} - p_i)
    with the blend s of ``blend`` (BLENDS: "nonic", C^4, default; "quintic", the paper's
    eq. minjerk).  Before t_0 the reference holds p_0, after the last time it holds the
    last waypoint."""

    points: np.ndarray  # (k, 3)
    times: np.ndarray  # (k,), strictly increasing
    blend: str = DEFAULT_BLEND

    def sample(self, t: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(n, 5, 3): position and derivatives 1..4 at times t (written into `out` if given)."""
        t = np.asarray(t, dtype=float)
        P, T = np.asarray(self.points, float), np.asarray(self.times, float)
        out = np.empty((t.size, ORDERS, 3)) if out is None else out
        if np.all(P == P[0]):  # a hold (setpoint): p0, zero derivatives
            out[:, 0] = P[0]
            out[:, 1:] = 0.0
            return out
        seg = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(T) - 2)
        dT = T[seg + 1] - T[seg]
        v = np.clip((t - T[seg]) / dT, 0.0, 1.0)
        inside = (t >= T[0]) & (t <= T[-1])
        rate = np.where(inside, 1.0 / dT, 0.0)  # d v / d t; zero on the holds
        s = blend(v, self.blend)  # (5, n): s(v) and its derivatives in v
        dP = P[seg + 1] - P[seg]  # (n, 3)
        scale = s.copy()
        for k in range(1, ORDERS):  # chain rule: d^k/dt^k = rate^k d^k/dv^k
            scale[k:] *= rate
        np.multiply(dP[:, None, :], scale.T[:, :, None], out=out)
        out[:, 0] += P[seg]
        return out


@dataclass(frozen=True)
class Polynomials:
    """Each shape reference (yaw, then every joint) as a polynomial in t, coefficients
    lowest order first (the paper's Theta^d = [w t, 0] is [[0, w], [0]])."""

    coefficients: tuple  # 1 + n tuples of floats

    def sample(self, t: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.empty((t.size, ORDERS, len(self.coefficients))) if out is None else out
        for j, c in enumerate(self.coefficients):
            for k, ck in enumerate(_derivative_coefficients(c)):
                horner(ck, t, out[:, k, j])
        return out


@dataclass(frozen=True)
class Reference:
    """End-effector target (setpoint or waypoints) plus shape references."""

    end_effector: Waypoints
    shape: Polynomials

    def sample(self, t) -> np.ndarray:
        """(n, reference_columns(1 + joints)) rows, layout in the module docstring."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        nr = len(self.shape.coefficients)
        # Written in place: the rows of a mission are ~5 MB, and copying them (hstack)
        # cost more than computing them.
        rows = np.empty((t.size, reference_columns(nr)))
        ee, sh = rows[:, : 3 * ORDERS].view(), rows[:, 3 * ORDERS :].view()
        ee.shape, sh.shape = (t.size, ORDERS, 3), (t.size, ORDERS, nr)  # views, never copies
        self.end_effector.sample(t, out=ee)
        self.shape.sample(t, out=sh)
        return rows


def setpoint(point) -> Waypoints:
    """A constant target as a degenerate waypoint sequence (one zero-length hold)."""
    p = np.asarray(point, dtype=float)
    return Waypoints(points=np.stack([p, p]), times=np.array([0.0, 1.0]))
