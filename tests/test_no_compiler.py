"""Without a C compiler the closed loop runs in CasADi's evaluator (runtime/simulation/driver.py):
the same step function, the same inputs, log rows and divergence handling as the compiled
loop, results equal to rounding (driver.EVALUATOR_TOLERANCE), one line on stderr once."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.runtime.model.cache import CompilerNotFound
from qrm_toolchain.runtime.model.params import resolve_params
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation import driver
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.run import simulate
from qrm_toolchain.runtime.simulation.state import initial_state

PS = missions.load("point-stabilization")
NOTICE = "no C compiler found"
QRM = Path(sys.executable).with_name("qrm")


@pytest.fixture
def no_compiler(monkeypatch):
    """This process without a compiler nor a compiled loop in the cache: every loop built
    from here on is the evaluator's (the compiled ones memoized so far are set aside)."""

    def refuse(source):
        raise CompilerNotFound("no C compiler found (test)")

    monkeypatch.setattr(driver, "compile_library", refuse)
    monkeypatch.setattr(driver, "_CACHE", {})
    monkeypatch.delenv(driver.NOTICE_ENV, raising=False)


def _close(a, b, what: str) -> None:
    """a and b agree within the evaluator's bound, relative to max(1, |a|)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, what
    assert np.array_equal(np.isfinite(a), np.isfinite(b)), what
    ok = np.isfinite(a)
    err = np.abs(a[ok] - b[ok]) / np.maximum(1.0, np.abs(a[ok]))
    assert not err.size or err.max() <= driver.EVALUATOR_TOLERANCE, (what, err.max())


def _same_results(compiled, evaluated) -> None:
    assert compiled.metrics["status"] == evaluated.metrics["status"]
    assert compiled.arrays.keys() == evaluated.arrays.keys()
    for k, a in compiled.arrays.items():
        _close(a, evaluated.arrays[k], k)
    for k, a in compiled.metrics.items():
        b = evaluated.metrics[k]
        if k == "wall_time_s":
            continue
        if isinstance(a, float) or (isinstance(a, list) and a and isinstance(a[0], float)):
            _close(a, b, k)
        else:
            assert a == b, k


def _with_plant_options():
    """Mission 1 with rotor lag, body drag and wind: a wider state, disturbance row and log."""
    d = copy.deepcopy(PS.data)
    d["rotors"] = {"time_constant": 0.03}
    d["drag"] = {"linear": [0.2, 0.2, 0.4], "quadratic": [0.03, 0.03, 0.06]}
    d["wind"] = {"velocity": [3.0, -2.0, 0.5]}
    return missions.parse(d)


@pytest.mark.parametrize(
    ("mission", "duration"), [("point-stabilization", None), ("pick-and-place", None), ("plant options", 2.0)]
)
def test_the_evaluator_reproduces_the_compiled_loop(mission, duration, request):
    """Both paper missions, whole, and one with the plant options: every logged array and
    metric (measured: 6e-13 at most on the paper's missions)."""
    mission = _with_plant_options() if mission == "plant options" else mission
    compiled = simulate(mission, duration=duration)
    request.getfixturevalue("no_compiler")
    evaluated = simulate(mission, duration=duration)
    assert driver._CACHE and all(loop.library is None for loop in driver._CACHE.values())
    assert compiled.metrics["status"] == "completed"
    _same_results(compiled, evaluated)


def test_a_diverging_run_stops_at_the_same_step_with_the_same_status(request):
    """tests/test_limits.py's run beyond RK4's edge: the evaluator stops where the compiled
    loop does (the diverging step's row logged, no NaN), at the same time."""
    g = PS.controller.gains
    gains = dataclasses.replace(g, K_s_bar=(*g.K_s_bar[:3], 100 * g.K_s_bar[3], g.K_s_bar[4]))
    bad = dataclasses.replace(PS, controller=dataclasses.replace(PS.controller, gains=gains), method="rk4", dt=8e-4)
    compiled = simulate(bad, duration=0.5)
    request.getfixturevalue("no_compiler")
    evaluated = simulate(bad, duration=0.5)
    assert compiled.metrics["status"].startswith("diverged") and " (x[" in compiled.metrics["status"]
    assert len(evaluated.arrays["t"]) == len(compiled.arrays["t"]) < 0.5 / 8e-4
    assert np.isfinite(evaluated.arrays["q"]).all()
    # the same step; which component leaves first at 1e50 is rounding's choice
    when = compiled.metrics["status"].split(": ")[0]
    assert evaluated.metrics["status"].split(": ")[0] == when and "t = " in when
    early = len(compiled.arrays["t"]) // 2  # before the blow-up amplifies the rounding
    for k in ("q", "qd", "tau", "eta_ee"):
        _close(compiled.arrays[k][:early], evaluated.arrays[k][:early], k)


def test_run_alg1_rows_and_rhs_take_the_compiled_loops_arguments():
    """ClosedLoop(library=None) against the compiled loop: each disturbance form (one 1-D
    row of 3 or ndist values, rows of 3 or ndist), a strided out, a divergence at the
    first step (nothing but its row, x unchanged), Algorithm 1's rows and x'."""
    pp, _, plant_model = resolve_params(None)
    model = shared_model()
    compiled = driver.build(model, PS.plant, PS.controller, actuators=plant_model.actuators)
    evaluated = dataclasses.replace(compiled, library=None)
    n, rows, h = 7, compiled.rows_per_step, 5e-4  # rk4: within its edge (0.875 ms)
    need = rows * n + 1
    t = np.arange(need) * (h / rows)
    ref = PS.reference().sample(t)
    alg1 = compiled.alg1_rows(ref, pp)
    _close(alg1, evaluated.alg1_rows(ref, pp), "alg1 rows")
    x0 = initial_state(PS, ref[0], pp, pp)
    rng = np.random.default_rng(0)
    forms = {
        "1-D 3": np.array([1.0, 1.0, 0.8]),
        "1-D ndist": np.r_[1.0, 1.0, 0.8, rng.normal(0, 1e-3, compiled.ndist - 3)],
        "rows 3": np.c_[np.sin(t), np.cos(t), 0 * t],
        "rows ndist": np.c_[np.sin(t), np.cos(t), 0 * t, rng.normal(0, 1e-3, (need, compiled.ndist - 3))],
    }
    for name, dist in forms.items():
        inputs = driver.LoopInputs(alg1, dist, pp, pp)
        out_c, out_e = np.empty((compiled.nlog, n)).T, np.empty((compiled.nlog, n)).T
        log_c, x_c, done_c = compiled.run(x0, inputs, h, n, out=out_c)
        log_e, x_e, done_e = evaluated.run(x0, inputs, h, n, out=out_e)
        assert done_c == done_e == n, name
        _close(log_c, log_e, name)
        _close(out_c, out_e, name)
        _close(x_c, x_e, name)
        assert not np.array_equal(x_e, x0)
    broken = driver.LoopInputs(alg1, forms["1-D 3"], np.full_like(pp, np.nan), pp)
    log_c, x_c, done_c = compiled.run(x0, broken, h, n)
    log_e, x_e, done_e = evaluated.run(x0, broken, h, n)
    assert done_c == done_e == 1 and np.array_equal(x_e, x0) and np.array_equal(x_c, x0)
    _close(log_c, log_e, "the diverging step's row")
    for k in range(1, driver.ACCUM_KEPT + 3):  # every chunk length its own mapaccum, a bounded memo
        longer = np.resize(alg1, (rows * k + 1, alg1.shape[1]))  # the rows repeated: any rows will do
        evaluated.run(x0, driver.LoopInputs(longer, forms["1-D 3"], pp, pp), h, k)
    assert len(evaluated._accum) == driver.ACCUM_KEPT
    with pytest.raises(ValueError, match="rows"):
        evaluated.run(x0, driver.LoopInputs(alg1[:-1], forms["1-D 3"], pp, pp), h, n)
    _close(
        compiled.rhs(x0, ref[0], forms["rows 3"][0], pp, pp),
        evaluated.rhs(x0, ref[0], forms["rows 3"][0], pp, pp),
        "rhs",
    )


def test_the_notice_is_one_line_once_per_process(no_compiler, capsys):
    """Two loops built without a compiler: one line on stderr, naming the evaluator and
    the slowdown; a process that inherits the marker (a sweep's worker) prints none."""
    driver.build(shared_model(), PS.plant, PS.controller)
    driver.build(shared_model(), "decoupled", PS.controller)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and NOTICE in err and "CasADi's evaluator" in err, err
    assert f"~{driver.EVALUATOR_SLOWDOWN}x slower" in err
    assert os.environ[driver.NOTICE_ENV]


def _no_compiler_env(tmp_path: Path) -> dict:
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != driver.NOTICE_ENV}
    env |= {"CC": str(tmp_path / "no-such-cc"), "PATH": str(empty), "QRM_CACHE_DIR": str(tmp_path / "cold")}
    return env


def test_qrm_simulate_without_a_compiler_runs_with_the_notice(tmp_path):
    """`qrm simulate point-stabilization --duration 1` with $CC missing, no cc/gcc on PATH
    and a cold cache: exit 0, the notice once, the compiled run's metrics within the bound;
    load_model(backend="c") there is refused, suggesting backend='casadi'."""
    env = _no_compiler_env(tmp_path)
    out = tmp_path / "out"
    argv = [str(QRM), "simulate", "point-stabilization", "--duration", "1", "--out", str(out), "--no-figures"]
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count(NOTICE) == 1 and "Traceback" not in r.stderr, r.stderr
    got = json.loads((out / "point-stabilization.json").read_text())
    want = simulate("point-stabilization", duration=1.0).metrics
    assert got["status"] == want["status"] == "completed"
    for k, v in want.items():
        if isinstance(v, float) and k != "wall_time_s":
            _close(v, got[k], k)
    code = "from qrm_toolchain import load_model; load_model(backend='c')"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "backend='casadi'" in r.stderr, r.stderr
