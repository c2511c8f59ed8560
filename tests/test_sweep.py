"""The robustness sweep: executor invariance, seeded reproducibility, the statistics
the disturbances claim, and the sweep's outputs (docs/robustness.md)."""

from __future__ import annotations

import concurrent.futures as cf
import json

import numpy as np
import pytest

from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.plant import disturbances as D
from qrm_toolchain.runtime.simulation.mission import load as load_mission
from qrm_toolchain.runtime.sweep import draws, executors
from qrm_toolchain.runtime.sweep.spec import SWEEP_DIR, SweepError, load_spec, parse_spec

SPEC = load_spec("smoke")  # 2 runs x 3 controllers, 2 s, every perturbation


@pytest.fixture(scope="module")
def serial_rows():
    return executors.run_all(SPEC)


def test_processes_threads_and_dask_give_identical_runs(serial_rows):
    """Per-run metrics are a function of (spec, scenario, run, controller) only."""
    with cf.ProcessPoolExecutor(2) as ex:
        procs = executors.run_all(SPEC, ex, chunk=1)
    with cf.ThreadPoolExecutor(2) as ex:
        threads = executors.run_all(SPEC, ex, chunk=2)
    ex, close = executors.make_executor("dask", 2)
    try:
        dask = executors.run_all(SPEC, ex, chunk=3)
    finally:
        close()
    assert procs == threads == dask == serial_rows
    assert len(serial_rows) == 6 and not any(r["crashed"] for r in serial_rows)


def test_draws_are_seeded_and_independent_of_order():
    m = load_mission(SPEC.mission)
    t = np.arange(0, 2.0, 2.5e-4)
    a, b = draws.draw(SPEC, 0, 1, m), draws.draw(SPEC, 0, 1, m)
    assert a.com == b.com and a.plant_factors == b.plant_factors
    assert np.array_equal(a.disturbance(t), b.disturbance(t)) and np.array_equal(a.noise(t), b.noise(t))
    c = draws.draw(SPEC, 0, 0, m)
    assert c.com != a.com and not np.array_equal(c.disturbance(t), a.disturbance(t))
    other = draws.draw(parse_spec(_smoke_dict(seed=8)), 0, 1, m)
    assert other.com != a.com
    # Mismatch really within +-20 %, and every factor drawn.
    f = np.array(list(a.plant_factors.values()))
    assert f.size == 8 and np.all(np.abs(f - 1) <= 0.2) and np.any(f != 1)


def _smoke_dict(**kw):
    import tomllib

    d = tomllib.loads((SWEEP_DIR / "smoke.toml").read_text())
    d.update(kw)
    return d


def test_sinusoid_has_its_amplitude_and_frequency():
    s = D.Sinusoid((0.7, 0.0, 1.3), 0.8, (0.3, 0.0, 2.0))
    t = np.arange(0, 50.0, 1e-3)
    x = s(t)
    assert np.allclose(np.abs(x).max(axis=0), [0.7, 0.0, 1.3], rtol=1e-4)
    spec = np.abs(np.fft.rfft(x[:, 2]))
    f = np.fft.rfftfreq(t.size, 1e-3)
    assert f[np.argmax(spec)] == pytest.approx(0.8, abs=0.02)


def test_dryden_gust_variance_correlation_and_spectrum():
    """Variance sigma^2, autocorrelation exp(-tau/Tc), PSD of the first-order Dryden form."""
    from scipy.signal import welch

    sig, tc, dt = 0.4, 0.5, 1e-2
    t = np.arange(0, 4000.0, dt)
    x = D.DrydenGust((sig, sig, sig), tc, (1, 2, 3))(t)
    assert np.allclose(x.std(axis=0), sig, rtol=0.05)
    lag = int(tc / dt)
    rho = np.mean(x[lag:] * x[:-lag], axis=0) / x.var(axis=0)
    assert np.allclose(rho, np.exp(-1), atol=0.05)
    f, pxx = welch(x[:, 0], fs=1 / dt, nperseg=4096)  # one-sided, per Hz
    w = 2 * np.pi * f
    band = (f > 0.05) & (f < 5.0)
    model = D.dryden_psd(w[band], sig, tc) * 2 * np.pi  # per rad/s -> per Hz
    ratio = pxx[band] / model
    assert 0.8 < np.median(ratio) < 1.25
    # The three axes are independent draws.
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1]) < 0.05


def test_step_switches_at_its_time():
    s = D.Step((1.0, -2.0, 0.0), 0.5)
    x = s(np.array([0.0, 0.4999, 0.5, 3.0]))
    assert np.array_equal(x[:, 1], [0, 0, -2, -2])


def test_cli_sweep_writes_outputs_and_summary(tmp_path, capsys):
    assert main(["sweep", "smoke", "--out", str(tmp_path), "--executor", "threads", "--no-progress"]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert {g["controller"] for g in s["groups"]} == {"ndobc", "no-observer", "pd"}
    assert "success_definition" in s and s["groups"][0]["runs"] == 2
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(rows) == 7 and rows[0].startswith("scenario,run,controller")
    assert (tmp_path / "figures" / "everything-errors.png").stat().st_size > 10_000
    assert not list(tmp_path.glob(".*.tmp"))  # nothing left half-written


def test_noise_and_gust_do_not_depend_on_the_integrators_grid():
    """Two step sizes (RK4 at 0.5 ms, etd4 at 2 ms) must see the same signals at the
    times they share; per-grid-point white noise would not."""
    fine, coarse = np.arange(0, 1.0, 1.25e-4), np.arange(0, 1.0, 1e-3)
    common = np.isin(np.round(fine, 9), np.round(coarse, 9))
    n = D.WhiteNoise((0.1,) * 16, (5, 6))
    g = D.DrydenGust((0.5,) * 3, 0.2, (5, 7))
    assert np.array_equal(n(fine)[common], n(coarse))
    assert np.allclose(g(fine)[common], g(coarse), rtol=0, atol=1e-15)
    # Held at 1 kHz: constant within a sample period, independent between periods.
    x = n(np.arange(0, 5.0, 2.5e-4))
    assert np.array_equal(x[0], x[3]) and not np.array_equal(x[3], x[4])
    assert np.std(x[::4, 0]) == pytest.approx(0.1, rel=0.05)


def test_sweep_on_another_arm_draws_per_joint_and_per_body():
    """A spec on the 3-joint arm: initial offsets and mismatch keyed by the model's joints
    and bodies land where they are named (and nowhere else), and the runs complete."""
    spec = load_spec("three-joint-smoke")
    m = load_mission(spec.mission)
    assert m.joint_names == ("base_yaw", "shoulder", "elbow")
    d = draws.draw(spec, 0, 0, m)
    off = np.array(d.joints) - m.joints0
    assert off[0] == 0.0 and 0 < abs(off[1]) <= 0.2 and 0 < abs(off[2]) <= 0.4
    f = d.plant_factors  # m0, m1 (upper arm), m2 (forearm), then inertias
    assert set(f) == {"m0", "m1", "m2", *(f"I{k}{a}" for k in range(3) for a in ("xx", "yy", "zz"))}
    assert f["m1"] == 1.0 and f["I1xx"] == 1.0  # shoulder's link: no mismatch named
    assert 0 < abs(f["m0"] - 1) <= 0.1 and 0 < abs(f["m2"] - 1) <= 0.3
    rows = executors.run_all(spec)
    assert len(rows) == 4 and all(r["status"] == "completed" for r in rows)


@pytest.mark.parametrize(
    "key, value, needle",
    [
        ("joints", {"theta1": 0.1}, "joints.theta1 = 0.1: unknown key (allowed: base_yaw, shoulder, elbow)"),
        ("mismatch", {"base_yaw": 0.1}, "mismatch.base_yaw = 0.1: unknown key (allowed: quadrotor, shoulder, elbow)"),
    ],
)
def test_per_joint_tables_name_the_model(key, value, needle):
    import tomllib

    d = tomllib.loads((SWEEP_DIR / "three-joint-smoke.toml").read_text())
    if key == "joints":
        d["scenario"][0]["initial"]["joints"] = value
    else:
        d["scenario"][0]["mismatch"] = value
    with pytest.raises(SweepError) as e:
        parse_spec(d, src="spec.toml")
    assert needle in str(e.value) and len(str(e.value).splitlines()) == 1


def test_mismatch_keeps_a_slender_link_physical():
    """Independent diagonal factors on a rod (I_zz << I_xx = I_yy) can break the triangle
    inequality; the factors are pulled toward their mean just enough, and a valid draw
    is left exactly as drawn."""
    nominal = {"m0": 1.0, "I0xx": 1e-3, "I0yy": 1e-3, "I0zz": 1e-4, "I0xy": 0.0, "I0xz": 0.0, "I0yz": 0.0}
    bad = {"m0": 1.1, "I0xx": 1.3, "I0yy": 0.7, "I0zz": 0.7}  # 1.3e-3 > 0.7e-3 + 0.07e-3
    assert not draws._physical(draws._inertia(nominal, "0", [1.3, 0.7, 0.7]))
    p = draws.plant_params(bad, nominal)
    J = np.diag([p["I0xx"], p["I0yy"], p["I0zz"]])
    assert draws._physical(J) and p["m0"] == 1.1 and p["I0xx"] > p["I0yy"]
    good = {"m0": 1.0, "I0xx": 1.0, "I0yy": 1.05, "I0zz": 1.2}
    assert draws.plant_params(good, nominal) == {k: nominal[k] * f for k, f in good.items()}
