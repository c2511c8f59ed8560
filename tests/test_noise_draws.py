"""runtime/plant/normal_draws: numpy's standard normal draws (Generator.standard_normal on
PCG64), PCG64 and the ziggurat's fast path inline in C, numpy's own function for the
draws the fast path rejects.  Held to numpy's numbers bit for bit: millions of draws
(tens of thousands rejected, hundreds in the tail beyond r = 3.654), the sweep's noise
and gust shapes, and the fallback when nothing is compiled."""

from __future__ import annotations

import numpy as np
import pytest

from qrm_toolchain.runtime.plant import disturbances, normal_draws
from qrm_toolchain.runtime.plant.normal_draws import standard_normal


def _numpy(seed, shape):
    return np.random.default_rng(np.random.SeedSequence(seed)).standard_normal(shape)


def test_the_compiled_draws_are_numpys_bit_for_bit():
    if normal_draws._filler() is None:
        pytest.skip("no C compiler or no libnpyrandom: the draws are numpy's own call (tested below)")
    tails = 0
    for seed in ([20240501, 0, 7], [1, 2, 3, 4], 5, [2**63 + 11, 3]):
        ours = standard_normal(np.random.default_rng(np.random.SeedSequence(seed)), (1_000_000,))
        ref = _numpy(seed, 1_000_000)
        assert ours.tobytes() == ref.tobytes(), seed
        tails += int((np.abs(ref) > 3.6541528853610088).sum())
    assert tails > 100  # the tail (numpy's code, via the replayed word) was exercised


@pytest.mark.parametrize("shape", [(20003, 16), (7, 3), (0, 16), (1,)])
def test_shapes_fill_in_c_order(shape):
    seed = [11, 22]
    assert standard_normal(np.random.default_rng(np.random.SeedSequence(seed)), shape).tobytes() == (
        _numpy(seed, shape).tobytes()
    )


def test_the_generator_is_not_advanced_and_other_bit_generators_are_numpys():
    rng = np.random.default_rng(3)
    first = standard_normal(rng, (5,))
    assert np.array_equal(standard_normal(rng, (5,)), first)  # the same state, the same draws
    other = np.random.Generator(np.random.MT19937(3))
    assert np.array_equal(standard_normal(other, (5,)), np.random.Generator(np.random.MT19937(3)).standard_normal(5))


def test_without_the_compiled_filler_the_signals_are_the_same(monkeypatch):
    """The noise and the gust of a sweep run, with the filler and with numpy's own call."""
    t = np.arange(4003) * 0.001
    noise = disturbances.WhiteNoise((0.002,) * 8 + (0.01,) * 8, (20240501, 1, 2, 3))
    gust = disturbances.DrydenGust((0.3,) * 3, 1.0, (20240501, 4, 5, 6))
    fast = noise(t), gust(t)
    monkeypatch.setattr(normal_draws, "_FILL", [None])
    assert all(a.tobytes() == b.tobytes() for a, b in zip(fast, (noise(t), gust(t))))


def test_the_gust_on_its_own_grid_is_its_interpolation():
    """On the gust's grid (the sweep's 1 ms rows) the values are read, not interpolated:
    the same as the interpolated path's (times one past the grid's end force it)."""
    gust = disturbances.DrydenGust((0.3, 0.2, 0.1), 1.0, (20240501, 4, 5, 6))
    t = np.arange(20003) * 0.001
    assert gust(t).tobytes() == gust(np.r_[t, t[-1] + 5.0])[: t.size].tobytes()
