"""A large sweep's summary in bounded memory (runtime/sweep/summary.py): its memory does not
grow with the rows (tracemalloc over synthetic rows, 10x apart), its percentiles are
np.percentile's to the bit however the values tie, repeat or are not finite, and a large
group's binned CDF is the exact one within a bin."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from qrm_toolchain.runtime.sweep import summary as S
from qrm_toolchain.runtime.sweep.output import cdf_points
from qrm_toolchain.runtime.sweep.spec import load_spec

SPEC = load_spec("smoke")  # one scenario, three controllers
SCENARIO = SPEC.scenarios[0].name


def _rows(values: dict, n: int):
    """rows() for collect: n rows cycling through the controllers, metric k of row i being
    values[k][i % len]: generated on each call, never held."""

    def rows():
        size = len(values[S.SUMMARY_METRICS[0]])
        for i in range(n):
            j = i % size
            yield dict(
                scenario=SCENARIO,
                controller=SPEC.controllers[i % 3],
                success=bool(i % 2),
                crashed=i % 11 == 0,
                crash_reason="tilt > 85 deg at t = 1.0 s" if i % 11 == 0 else "",
                **{k: float(values[k][j]) for k in S.SUMMARY_METRICS},
            )

    return rows


def _peak(rows) -> int:
    tracemalloc.start()
    try:
        S.collect(SPEC, rows)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_summary_memory_does_not_grow_with_the_rows(monkeypatch):
    """4,000 and 40,000 rows: the same peak, within a tenth.  What it holds is bounded by
    constants, each made small here so that both sizes reach it: a chunk of rows (CHUNK),
    HELD values a metric (past them: the streamed path), COLLECT keys an order statistic
    (past them: a bin is refined), and the occupied bins, at most the distinct values (a
    bank of 503, which both sizes draw in full)."""
    monkeypatch.setattr(S, "HELD", 100)
    monkeypatch.setattr(S, "CHUNK", 1024)
    monkeypatch.setattr(S, "COLLECT", 256)
    rng = np.random.default_rng(0)
    values = {k: rng.lognormal(-3, 1.5, 503) for k in S.SUMMARY_METRICS}  # prime: each controller sees all
    small, large = _peak(_rows(values, 4_000)), _peak(_rows(values, 40_000))
    assert large < 1.1 * small, (small, large)
    assert large < 2 << 20, large  # ~ a chunk of rows, not the sweep


def _cases(n: int, rng) -> dict:
    v = rng.normal(0, 1, n)
    v[rng.random(n) < 0.1] = np.nan
    v[rng.random(n) < 0.05] = np.inf
    return {
        "final_ee_error": rng.lognormal(-3, 2, n),
        "final_com_error": rng.integers(0, 4, n).astype(float),  # ties
        "rms_ee_error": np.full(n, 0.25),  # one value: every level refined down to the key
        "max_tilt_deg": v,  # negative, NaN, inf
        "saturation_time": 1 + rng.random(n) * 1e-12,  # one bin of the first level
    }


@pytest.mark.parametrize("held, collect", [(8, 4), (8, 1 << 16), (S.HELD, S.COLLECT)])
@pytest.mark.parametrize("n", [1, 2, 97, 3001])
def test_streamed_percentiles_are_np_percentile(n, held, collect, monkeypatch):
    """Small HELD and COLLECT force the selection and each of its refinements."""
    monkeypatch.setattr(S, "HELD", held)
    monkeypatch.setattr(S, "COLLECT", collect)
    values = _cases(n, np.random.default_rng(n))
    groups = S.collect(SPEC, _rows(values, n))
    for ci, c in enumerate(SPEC.controllers):
        g = groups[(SCENARIO, c)]
        assert g["runs"] == len(range(ci, n, 3))
        for k in S.SUMMARY_METRICS:
            v = values[k][ci::3]
            v = v[np.isfinite(v)]
            assert g["stats"][k] == S._stats(v), (c, k)


def test_a_large_groups_cdf_is_binned_within_a_bin_of_the_exact_one(monkeypatch):
    monkeypatch.setattr(S, "HELD", 100)
    rng = np.random.default_rng(3)
    values = {k: rng.lognormal(-2, 1, 3000) for k in S.SUMMARY_METRICS}
    groups = S.collect(SPEC, _rows(values, 3000))
    cdf = groups[(SCENARIO, "ndobc")]["final_ee_error"]
    assert isinstance(cdf, S.Cdf) and cdf.x.size == S.CDF_BINS + 1
    x, F = cdf_points(cdf)
    assert F[0] == 0 and F[-1] == 1 and np.all(np.diff(F) >= 0)
    v = np.sort(values["final_ee_error"][0::3])
    exact = np.searchsorted(v, x, side="left") / v.size  # the fraction below each edge,
    exact[-1] = 1.0  # and at the last (the max: np.histogram's last bin is closed)
    assert np.array_equal(F, exact)
    assert np.all(np.diff(np.log(x)) <= np.log(v[-1] / v[0]) / S.CDF_BINS * (1 + 1e-9))
