"""Time-varying disturbances tau_dL(t) and measurement noise for robustness sweeps.

The paper's analysis assumes a constant (or slowly varying, Assumption 1) locked
disturbance tau_dL; a sweep drives the loop with signals that break that assumption:

  Step(amplitude, time)               tau = amplitude * [t >= time]
  Sinusoid(amplitude, frequency, phase)  tau = amplitude * sin(2 pi f t + phase)
  DrydenGust(sigma, time_constant, seed) first-order Dryden form, per axis: the gust
                                      force has PSD  Phi(w) = sigma^2 (2 Tc / pi) / (1 + (Tc w)^2)
                                      (one-sided, w in rad/s; Tc = L / V, scale length over
                                      airspeed), variance sigma^2, autocorrelation
                                      sigma^2 exp(-|tau| / Tc).
  WhiteNoise(sigma(2 nq), seed, rate) sensor noise: independent N(0, sigma_i^2) samples at
                                      `rate` Hz, held in between, on [q (nq), qd (nq)] as
                                      seen by the controller.
  Sum(parts)                          the sum of the above.

Every signal is a vectorized callable t[n] -> (n, 3) (noise: (n, 2 nq)), a pure function
of its parameters and of the sample times: the random ones draw from
numpy.random.default_rng(seed) afresh on every call, so the same t gives the same
values (no global RNG; numpy's normal draws, drawn inline by normal_draws).  The gust
is the exact discretization of its shaping filter on its own fixed grid (spacing
h = min(Tc/50, 1 ms)): x_{k+1} = a x_k + sigma sqrt(1 - a^2) w_k with a = exp(-h / Tc),
x_0 ~ N(0, sigma^2) (stationary from the start), interpolated linearly to the sample times;
the noise and the gust therefore do not depend on the integrator's grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qrm_toolchain.runtime.plant.normal_draws import standard_normal

BLOCK_TIME_CONSTANTS = 30  # gust recursion blocks: 1/A stays < e^30
# The gust's time constant Tc = L / V (s): the Dryden scale lengths and airspeeds of a
# multirotor give ~0.05 .. 1e3 s.  At the lower end the gust grid's spacing Tc/50 reaches
# its 1 ms cap, so the gust holds no more samples than a run at dt = 1 ms; Tc = 1e-300
# asked for an infinite grid (OverflowError).
GUST_TIME_CONSTANT_MIN, GUST_TIME_CONSTANT_MAX = 0.05, 1e4
GUST_TIME_CONSTANT_RULE = (
    f"must be in [{GUST_TIME_CONSTANT_MIN:g}, {GUST_TIME_CONSTANT_MAX:g}] s (the Dryden time constant L / V)"
)


def gust_time_constant_ok(v) -> bool:
    """Tc is a finite real number of seconds in [GUST_TIME_CONSTANT_MIN, _MAX]."""
    try:
        return (
            isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_))
            and GUST_TIME_CONSTANT_MIN <= float(v) <= GUST_TIME_CONSTANT_MAX
        )
    except OverflowError:
        return False


def _times(t) -> np.ndarray:
    return np.atleast_1d(np.asarray(t, dtype=float))


@dataclass(frozen=True)
class Constant:
    value: tuple

    def __call__(self, t):
        t = _times(t)
        return np.broadcast_to(np.asarray(self.value, float), (t.size, len(self.value))).copy()


@dataclass(frozen=True)
class Step:
    amplitude: tuple  # N, per axis
    time: float  # s, switch-on time

    def __call__(self, t):
        t = _times(t)
        return (t >= self.time)[:, None] * np.asarray(self.amplitude, float)[None]


@dataclass(frozen=True)
class Sinusoid:
    amplitude: tuple  # N, per axis
    frequency: float  # Hz
    phase: tuple = (0.0, 0.0, 0.0)  # rad, per axis

    def __call__(self, t):
        t = _times(t)
        arg = 2 * np.pi * self.frequency * t[:, None] + np.asarray(self.phase, float)[None]
        np.sin(arg, out=arg)  # in place: the same values, no second (n, 3) array
        arg *= np.asarray(self.amplitude, float)[None]
        return arg


@dataclass(frozen=True)
class DrydenGust:
    sigma: tuple  # N, per-axis standard deviation of the gust force
    time_constant: float  # s, Tc = L / V
    seed: tuple  # SeedSequence entropy (e.g. (spec seed, run index, stream))

    def __post_init__(self):
        if not gust_time_constant_ok(self.time_constant):
            raise ValueError(f"gust_time_constant = {self.time_constant!r}: {GUST_TIME_CONSTANT_RULE}")

    def __call__(self, t):
        # The process lives on its own fixed grid (spacing Tc / 50, at most 1 ms) and is
        # interpolated linearly: its values do not depend on the simulation's grid, so
        # two integrators (or step sizes) see the same gust.
        t = _times(t)
        h = min(self.time_constant / 50.0, 1e-3)
        n = int(np.ceil(max(t.max(initial=0.0), 0.0) / h)) + 2
        grid = np.arange(n) * h
        rng = np.random.default_rng(np.random.SeedSequence(list(self.seed)))
        sig = np.asarray(self.sigma, float)
        x = ou_recursion(grid, standard_normal(rng, (n, sig.size)), self.time_constant)
        x *= sig[None]
        if t.size <= n and np.array_equal(t, grid[: t.size]):
            # np.interp at a node returns the node's value: the times are the gust's own
            # grid (a sweep's 1 ms rows at Tc >= 50 ms), no interpolation to do
            return x[: t.size]
        return np.column_stack([np.interp(t, grid, c) for c in x.T])


@dataclass(frozen=True)
class WhiteNoise:
    """Sensor noise: independent N(0, sigma^2) samples at ``rate`` Hz, held between
    samples (zero-order hold), so that the noise is the same whatever the integrator's
    grid (per-grid-point noise would change its spectrum with dt)."""

    sigma: tuple  # per column standard deviation (16: q then qd)
    seed: tuple
    rate: float = 1000.0  # Hz

    def __call__(self, t):
        t = _times(t)
        k = np.floor(t * self.rate + 1e-9).astype(np.int64)
        rng = np.random.default_rng(np.random.SeedSequence(list(self.seed)))
        sig = np.asarray(self.sigma, float)
        # Row k of the draw is the same for any horizon: the generator fills rows in order.
        count = int(k.max(initial=0)) + 1
        samples = standard_normal(rng, (count, sig.size))
        samples *= sig[None]  # in place: the same products
        # A grid at the noise's own rate (a sweep's 1 ms rows) reads every sample once, in
        # order: the samples are the rows (no (n, w) gather)
        if k.size == count and np.array_equal(k, np.arange(count)):
            return samples
        return samples[k]


def ou_recursion(t, w, tc):
    """x_0 = w_0, x_k = a_k x_{k-1} + sqrt(1 - a_k^2) w_k, a_k = exp(-(t_k - t_{k-1}) / tc),
    vectorized: within a block x_k = A_k (x_s + sum_j b_j w_j / A_j) with
    A_k = exp(-(t_k - t_s) / tc); blocks span <= 30 tc so that 1/A stays < e^30
    (a Python loop over ~1e5 samples per run would cost more than the run)."""
    b = np.diff(t)
    b *= -2  # the same operations as sqrt(-expm1(-2 * diff(t) / tc)), in place
    b /= tc
    np.negative(np.expm1(b, out=b), out=b)
    np.sqrt(b, out=b)
    x = np.empty_like(w)
    x[0] = w[0]
    s = 0
    while s < t.size - 1:
        e = int(np.searchsorted(t, t[s] + BLOCK_TIME_CONSTANTS * tc, side="right"))
        e = min(max(e, s + 2), t.size)
        A = t[s:e] - t[s]
        np.exp(np.negative(A, out=A) / tc, out=A)
        A = A[:, None]
        # the increments b_j w_j / A_j after x_s, summed in place: x[s:e] = A cumsum(...)
        inc = x[s:e]
        np.multiply(b[s : e - 1, None], w[s + 1 : e], out=inc[1:])
        inc[1:] /= A[1:]
        np.cumsum(inc, axis=0, out=inc)
        inc *= A
        s = e - 1
    return x


@dataclass(frozen=True)
class Sum:
    parts: tuple

    def __call__(self, t):
        t = _times(t)
        out = np.zeros((t.size, 3))
        for p in self.parts:
            out += p(t)  # in place: the same sums, in the same order (from +0.0)
        return out


def dryden_psd(omega, sigma: float, time_constant: float):
    """One-sided PSD of the first-order Dryden form (rad/s): integrates to sigma^2 over w >= 0."""
    return sigma**2 * (2 * time_constant / np.pi) / (1 + (time_constant * np.asarray(omega)) ** 2)
