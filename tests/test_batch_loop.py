"""The lock-step batched closed loop (runtime/simulation/batch.py) against the serial one
(driver.ClosedLoop.run): every lane's log rows, rows written and final state within
BATCH_TOLERANCE of the serial loop's (relative to max(1, |value|); measured ~5e-13: the
serial loop is compiled with -ffast-math, the batch IEEE operation by operation), a run
that diverges or finishes early masked while the others go on, and a lane's result
bit-identical whatever its lane and its companions.  Then the sweep's rows with and
without the batch ($QRM_SWEEP_SERIAL=1)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from qrm_toolchain.runtime.simulation import batch_run
from qrm_toolchain.runtime.simulation.batch import BATCH_TOLERANCE, SERIAL_ENV, Lane, batch_loop
from qrm_toolchain.runtime.simulation.batch_c import LANES
from qrm_toolchain.runtime.sweep import one_run
from qrm_toolchain.runtime.sweep.spec import load_spec

STEPS = 300


def _close(a, b) -> float:
    """max |a - b| / max(1, |b|) (inf where one is finite and the other not)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    err = np.where(same, 0.0, np.abs(a - b) / np.maximum(1.0, np.abs(b)))
    return float(np.nan_to_num(err, nan=np.inf).max(initial=0.0))


def _setups(spec_name: str, runs: int, duration: float) -> list:
    spec = dataclasses.replace(load_spec(spec_name), duration=duration)
    return [batch_run.setup(*one_run._task_run(spec, 0, r, spec.controllers[0])) for r in range(runs)]


@pytest.fixture(scope="module")
def paper():
    """Three runs of mission1-mc's draws (noise, gusts, mismatch, saturation), a fourth
    whose disturbance rows turn NaN at step 150 (it diverges there), a fifth of 200
    steps (it finishes early); and the batched loop."""
    setups = _setups("mission1-mc", 3, STEPS * 0.002)
    loop = setups[0].loop
    rows = loop.rows_per_step
    lanes = [Lane(s.x0, s.inputs, STEPS) for s in setups]
    dist = np.array(setups[0].inputs.dist, dtype=float)
    dist[rows * 150 + 1 :, 0] = np.nan
    lanes.append(Lane(setups[0].x0, dataclasses.replace(setups[0].inputs, dist=dist), STEPS))
    lanes.append(Lane(setups[1].x0, setups[1].inputs, 200))
    batch = batch_loop(loop)
    assert batch is not None, "a C compiler is needed for the batched loop"
    return loop, batch, lanes


def _serial(loop, lane: Lane, h: float):
    rows = loop.rows_per_step
    return loop.run(lane.x0, lane.inputs.rows(rows * lane.start, rows * lane.steps + 1), h, lane.steps)


def test_batched_equals_serial_with_a_diverging_and_an_early_run(paper):
    loop, batch, lanes = paper
    results = batch.run(lanes, 0.002)
    for lane, res in zip(lanes, results):
        log, x, done = _serial(loop, lane, 0.002)
        assert res.done == done and res.diverged == (done < lane.steps)
        assert _close(res.log, log) <= BATCH_TOLERANCE and _close(res.x, x) <= BATCH_TOLERANCE
    assert results[3].diverged and results[3].done == 151  # the NaN reaches step 150's stages
    assert not results[4].diverged and results[4].done == 200
    assert all(not r.diverged and r.done == STEPS for r in results[:3])


def test_a_lane_does_not_depend_on_its_lane_or_companions(paper):
    """Bit-identical: the same run alone (the batch of one), with others, in another lane."""
    loop, batch, lanes = paper
    together = batch.run(lanes[:LANES], 0.002)
    alone = batch.run([lanes[2]], 0.002)[0]
    shuffled = batch.run([lanes[3], lanes[2], lanes[0]], 0.002)[1]
    assert np.array_equal(alone.log, together[2].log) and np.array_equal(shuffled.log, together[2].log)
    assert np.array_equal(alone.x, together[2].x) and alone.done == together[2].done
    log, x, done = _serial(loop, lanes[2], 0.002)  # the batch of one is the serial loop's run
    assert alone.done == done and _close(alone.log, log) <= BATCH_TOLERANCE


def test_a_lane_may_start_later_and_keep_only_some_columns(paper):
    loop, batch, lanes = paper
    cols = np.array([0, 5, loop.nlog - 1])
    late = Lane(lanes[0].x0, lanes[0].inputs, STEPS - 100, start=100)
    res = batch.run([late], 0.002, cols)[0]
    log, _, done = _serial(loop, late, 0.002)
    assert res.log.shape == (done, 3) and _close(res.log, log[:, cols]) <= BATCH_TOLERANCE


def test_the_sweeps_pruned_step_computes_only_its_columns(paper):
    """batch_loop(loop, cols), the sweep's (the columns its rows read): within the bound of
    the serial loop's columns and final states, bit-identical in any lane; a column it
    does not compute is one clear error."""
    loop, _, lanes = paper
    cols, _ = batch_run.field_columns(loop, one_run.ROW_FIELDS)
    pruned = batch_loop(loop, cols)
    together = pruned.run(lanes[:LANES], 0.002)
    assert np.array_equal(pruned.run([lanes[2]], 0.002)[0].log, together[2].log)
    for lane, res in zip(lanes, together):
        log, x, done = _serial(loop, lane, 0.002)
        assert res.done == done and res.log.shape == (done, cols.size)
        assert _close(res.log, log[:, cols]) <= BATCH_TOLERANCE and _close(res.x, x) <= BATCH_TOLERANCE
    missing = next(c for c in range(loop.nlog) if c not in cols)
    with pytest.raises(ValueError, match=rf"log columns \[{missing}\]: this batched loop computes"):
        pruned.run(lanes[:1], 0.002, [missing])


def test_bad_lane_rows_are_one_clear_error(paper):
    loop, batch, lanes = paper
    with pytest.raises(ValueError, match=r"ref/dist rows must be at least"):
        batch.run([dataclasses.replace(lanes[0], steps=STEPS + 5)], 0.002)


def test_another_arm_batched_equals_serial():
    setups = _setups_for_mission("three-joint-point-stabilization", 0.2)
    loop = setups[0].loop
    lanes = [Lane(s.x0, s.inputs, 100) for s in setups]
    for lane, res in zip(lanes, batch_loop(loop).run(lanes, setups[0].mission.dt)):
        log, x, done = _serial(loop, lane, setups[0].mission.dt)
        assert res.done == done == 100 and _close(res.log, log) <= BATCH_TOLERANCE
        assert _close(res.x, x) <= BATCH_TOLERANCE


def _setups_for_mission(name: str, duration: float) -> list:
    from qrm_toolchain.runtime.simulation.mission import load
    from qrm_toolchain.runtime.simulation.overrides import RunOptions

    mission = load(name)
    return [
        batch_run.setup(
            dataclasses.replace(mission, com0=mission.com0 + [0.1 * k, 0, 0]),
            RunOptions(duration=duration, disturbance=(k, 0.5, 0.0)),
        )
        for k in range(2)
    ]


@pytest.fixture(scope="module")
def small_spec(tmp_path_factory):
    """mission1-mc's scenario, 4 runs of 0.4 s."""
    from qrm_toolchain.formats.resources import shipped

    text = shipped("sweep", "mission1-mc", field="spec", error=ValueError).read_text()
    text = text.replace("runs = 1000", "runs = 4").replace("dt = 0.002", "dt = 0.002\nduration = 0.4")
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(text)
    return load_spec(path)


def _same_rows(a: list, b: list) -> None:
    assert [r.keys() for r in a] == [r.keys() for r in b]
    for ra, rb in zip(a, b):
        for k in ra:
            if isinstance(ra[k], float) and not isinstance(ra[k], bool):
                assert _close(ra[k], rb[k]) <= BATCH_TOLERANCE, k
            else:
                assert ra[k] == rb[k], k


def test_sweep_rows_are_the_serial_rows(small_spec, monkeypatch):
    tasks = [(0, r, "ndobc") for r in range(small_spec.runs)]
    batched = one_run.run_batch(small_spec, tasks)
    monkeypatch.setenv(SERIAL_ENV, "1")
    serial = one_run.run_batch(small_spec, tasks)
    assert serial == [one_run.run_one(small_spec, *t) for t in tasks]
    _same_rows(batched, serial)


def test_without_a_batched_loop_the_rows_are_the_serial_rows_exactly(small_spec, monkeypatch):
    """No compiler (or an operation the emitter lacks): the serial loop, the same rows."""
    tasks = [(0, r, "ndobc") for r in range(2)]
    monkeypatch.setattr(batch_run, "batch_loop", lambda loop, cols=None: None)
    assert one_run.run_batch(small_spec, tasks) == [one_run.run_one(small_spec, *t) for t in tasks]


_KERNEL_CHECK = r"""
#include <stdio.h>
static double ulps(double a, double b)
{
    long long ia, ib;
    if (a == b || (a != a && b != b)) return 0;
    memcpy(&ia, &a, 8); memcpy(&ib, &b, 8);
    return (double)(ia > ib ? ia - ib : ib - ia);
}
int main(void)
{
    unsigned long long s = 88172645463325252ULL;
    double worst[5] = {0, 0, 0, 0, 0};
    static const double sp[] = {0.0, -0.0, 1.0, -1.0, INFINITY, -INFINITY, NAN, 1e6, -1e22, 3.141592653589793,
                                1e-300, 5e-324, 1.5707963267948966, 7.0, 600000.0, -2.5};
    for (long it = 0; it < 200000; ++it) {
        vd x, y, r[5];
        for (int i = 0; i < QRM_BL_LANES; ++i) {
            double u[2], scale = it % 4 == 0 ? 1.0 : it % 4 == 1 ? 40.0 : it % 4 == 2 ? 1e-3 : 1e5;
            for (int j = 0; j < 2; ++j) {
                s ^= s << 13; s ^= s >> 7; s ^= s << 17;
                u[j] = (double)(s >> 11) / 9007199254740992.0 * 2 - 1;
            }
            x[i] = it < 16 ? sp[(it + i) % 16] : u[0] * scale;
            y[i] = it < 16 ? sp[(3 * it + i) % 16] : u[1] * (it % 3 ? 1.0 : scale);
        }
        r[0] = v_sincos(x, 0); r[1] = v_sincos(x, 1); r[2] = v_atan2(y, x);
        v_sincos2(x, &r[3], &r[4]);  /* the emitted form of a sin and a cos of one argument */
        for (int i = 0; i < QRM_BL_LANES; ++i) {
            double e[5] = {ulps(r[0][i], sin(x[i])), ulps(r[1][i], cos(x[i])), ulps(r[2][i], atan2(y[i], x[i])),
                           ulps(r[3][i], sin(x[i])), ulps(r[4][i], cos(x[i]))};
            for (int j = 0; j < 5; ++j) if (e[j] > worst[j]) worst[j] = e[j];
        }
    }
    printf("%g %g %g %g %g\n", worst[0], worst[1], worst[2], worst[3], worst[4]);
    return 0;
}
"""


def test_the_vector_sin_cos_atan2_are_within_one_ulp_of_libm(tmp_path):
    """batch_c's kernels (fdlibm's on vectors), with the batch's flags, against glibc's
    sin, cos and atan2 (and sin and cos from one reduction) on 800,000 arguments of four scales and the special values
    (zeros, infinities, NaN, subnormals, beyond the reduction's range)."""
    import shlex
    import subprocess

    from qrm_toolchain.runtime.model.cache import compiler
    from qrm_toolchain.runtime.simulation.batch import CFLAGS
    from qrm_toolchain.runtime.simulation.batch_c import PRELUDE

    src = tmp_path / "kernels.c"
    src.write_text(PRELUDE + _KERNEL_CHECK)
    subprocess.run([*shlex.split(compiler()), *CFLAGS, "-o", str(tmp_path / "k"), str(src), "-lm"], check=True)
    worst = [float(v) for v in subprocess.run([str(tmp_path / "k")], capture_output=True, text=True).stdout.split()]
    assert len(worst) == 5 and max(worst) <= 1.0, worst  # sin, cos, atan2; sin and cos together
