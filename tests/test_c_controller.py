"""The controller alone as freestanding C99 (issue 13, docs/c-controller.md): the export
compiles -std=c99 -pedantic -Wall -Wextra -Werror, calls no libm beyond sqrt/sin/cos/atan2,
has no mutable static data; the C-only closed loop of mission 1 (examples/c/mission1.c:
generated model + exported controller) reproduces runtime.simulate to <= 1e-9 m in every
logged position; the float32 export stays within 1 mm of it.  Compiled once per module."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.runtime.control.gains import gain_vector
from qrm_toolchain.runtime.export import controller_c as ec

ROOT = Path(__file__).resolve().parent.parent
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(not CC or not shutil.which(CC), reason="no C compiler (cc/gcc or $CC)")
LIBM = {"sqrt", "sin", "cos", "atan2"}

# The API's contract, in C: the gains check, step = eval + an Euler step of z, two states
# interleaved = each alone (re-entrant); prints the eval outputs at one point.
API_PROGRAM = r"""
#include <stdio.h>
#include <string.h>
#include "qrm_controller.h"
static void sample(qrm_reference_sample *r, double t) {
    memset(r, 0, sizeof *r);
    r->ee[0][0] = 5; r->ee[0][1] = 6; r->ee[0][2] = 1; r->shape[0][1] = (qrm_real)t; r->shape[1][1] = 1;
}
int main(void) {
    qrm_controller_params prm, bad;
    qrm_controller_state a, b, c, d;
    qrm_controller_output oa, ob, oc, od, oe;
    qrm_reference_sample r;
    qrm_real q[QRM_CTRL_NQ] = {0.1, -0.2, 0.9, 0.3, 0.28, 0.05, 0.7, -0.1};
    qrm_real qd[QRM_CTRL_NQ] = {0.01, 0.02, -0.03, 0.1, -0.1, 0.05, 0.9, 0.2};
    qrm_real qb[QRM_CTRL_NQ], qc[QRM_CTRL_NQ], z0[3], dref[QRM_CTRL_NDREF];
    int i, k;
    qrm_controller_default_params(&prm);
    bad = prm; bad.gamma = -1;
    if (qrm_controller_init(&a, &bad, 0, q, qd, &r) != QRM_CTRL_EGAINS) return 10;
    bad = prm; bad.K_s_bar[QRM_CTRL_NS - 1] = (qrm_real)(1.0 / 0.0 * 0.0);   /* nan */
    if (qrm_controller_init(&a, &bad, 0, q, qd, &r) != QRM_CTRL_EGAINS) return 10;
    sample(&r, 0);
    if (qrm_controller_init(&a, &prm, 0, q, qd, &r) || qrm_controller_init(&b, &prm, 0, q, qd, &r)) return 11;
    c = a;
    memcpy(z0, a.z, sizeof z0);
    if (qrm_controller_reference(&a, &r, dref) || qrm_controller_eval(&a, q, qd, z0, dref, &oe)) return 12;
    if (qrm_controller_step(&a, 0, q, qd, &r, 1e-3, &oa)) return 13;
    for (i = 0; i < 3; ++i)
        if (a.z[i] != z0[i] + (qrm_real)1e-3 * oe.zdot[i] || oa.tau_hat[i] != oe.tau_hat[i]) return 14;
    d = b;                              /* b and d start equal; c is another controller */
    memcpy(qb, q, sizeof q);
    memcpy(qc, q, sizeof q);
    for (k = 0; k < 50; ++k) {          /* b and c interleaved, different inputs */
        sample(&r, 1e-3 * k);
        qb[6] = q[6] + (qrm_real)(1e-3 * k);
        qc[6] = q[6] - (qrm_real)(2e-3 * k);
        if (qrm_controller_step(&b, 0, qb, qd, &r, 1e-3, &ob)) return 15;
        if (qrm_controller_step(&c, 0, qc, qd, &r, 1e-3, &oc)) return 16;
    }
    for (k = 0; k < 50; ++k) {          /* d alone, b's inputs */
        sample(&r, 1e-3 * k);
        qb[6] = q[6] + (qrm_real)(1e-3 * k);
        if (qrm_controller_step(&d, 0, qb, qd, &r, 1e-3, &od)) return 16;
    }
    if (memcmp(b.z, d.z, sizeof b.z) || memcmp(&ob, &od, sizeof ob) || !memcmp(c.z, d.z, sizeof c.z)) return 17;
    for (i = 0; i < 3; ++i) printf("%.17g ", (double)z0[i]);
    for (i = 0; i < QRM_CTRL_NQ; ++i) printf("%.17g ", (double)oe.tau[i]);
    printf("%.17g ", (double)oe.thrust);
    for (i = 0; i < 3; ++i) printf("%.17g ", (double)oe.tau_b[i]);
    for (i = 0; i < 4; ++i) printf("%.17g %.17g ", (double)oe.rotor_speed_sq[i], (double)oe.rotor_speed[i]);
    for (i = 0; i < 3; ++i) printf("%.17g ", (double)oe.tau_hat[i]);
    for (i = 0; i < 3; ++i) printf("%.17g ", (double)oe.zdot[i]);
    /* other gains at run time: the same point with gamma x 2, K_l_bar[0] x 1.5, lambda_s[last] / 2 */
    bad = prm; bad.gamma *= 2; bad.K_l_bar[0] *= (qrm_real)1.5; bad.lambda_s[QRM_CTRL_NS - 1] /= 2;
    sample(&r, 0);
    if (qrm_controller_init(&d, &bad, 0, q, qd, &r)) return 18;
    memcpy(d.z, z0, sizeof z0);
    if (qrm_controller_reference(&d, &r, dref) || qrm_controller_eval(&d, q, qd, z0, dref, &oe)) return 19;
    for (i = 0; i < QRM_CTRL_NQ; ++i) printf("%.17g ", (double)oe.tau[i]);
    for (i = 0; i < 3; ++i) printf("%.17g ", (double)oe.zdot[i]);
    printf("\n");
    return 0;
}
"""
# examples/c/qrm_reference.c on stdin's waypoints, blend, shape polynomials and times.
REF_PROGRAM = r"""
#include <stdio.h>
#include "qrm_reference.h"
int main(void) {
    qrm_real pts[64 * 3], times[64], coef[QRM_CTRL_NR][QRM_REF_MAX_COEF], t;
    qrm_polynomial shape[QRM_CTRL_NR];
    qrm_waypoints ee;
    qrm_reference_sample r;
    int i, j, k, m;
    if (scanf("%d %d", &ee.n_points, &ee.blend_order) != 2 || ee.n_points > 64) return 2;
    for (i = 0; i < 3 * ee.n_points; ++i) if (scanf("%lf", &pts[i]) != 1) return 2;
    for (i = 0; i < ee.n_points; ++i) if (scanf("%lf", &times[i]) != 1) return 2;
    ee.points = pts; ee.times = times;
    for (j = 0; j < QRM_CTRL_NR; ++j) {
        if (scanf("%d", &shape[j].n_coef) != 1 || shape[j].n_coef > QRM_REF_MAX_COEF) return 2;
        for (i = 0; i < shape[j].n_coef; ++i) if (scanf("%lf", &coef[j][i]) != 1) return 2;
        shape[j].coef = coef[j];
    }
    if (scanf("%d", &m) != 1) return 2;
    for (k = 0; k < m; ++k) {
        if (scanf("%lf", &t) != 1 || qrm_reference_fill(&ee, shape, t, &r)) return 3;
        for (i = 0; i < 5; ++i) for (j = 0; j < 3; ++j) printf("%.17g ", r.ee[i][j]);
        for (i = 0; i < 5; ++i) for (j = 0; j < QRM_CTRL_NR; ++j) printf("%.17g ", r.shape[i][j]);
        printf("\n");
    }
    return 0;
}
"""
Q = [0.1, -0.2, 0.9, 0.3, 0.28, 0.05, 0.7, -0.1]
QD = [0.01, 0.02, -0.03, 0.1, -0.1, 0.05, 0.9, 0.2]


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    out = {}
    for variant, f32 in (("float64", False), ("float32", True)):
        d = tmp_path_factory.mktemp(variant)
        ec.export(d / "ctrl", "point-stabilization", float32=f32)
        progs = ec.build_programs(d / "ctrl", ROOT / "generated" / "c", d / "bin", cc=CC)
        traj = d / "traj.bin"
        run = subprocess.run([str(progs["mission1"]), str(traj)], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        src = d / "api_check.c"
        src.write_text(API_PROGRAM)
        exe = d / "api_check"
        subprocess.run(
            [
                CC,
                "-O2",
                *ec.STRICT_CFLAGS,
                f"-I{d / 'ctrl'}",
                "-o",
                str(exe),
                str(src),
                *map(str, progs["objects"]),
                "-lm",
            ],
            check=True,
            capture_output=True,
            text=True,
        )
        api = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
        out[variant] = dict(progs, stdout=run.stdout, traj=np.fromfile(traj).reshape(-1, 7), api=api)
    return out


@pytest.fixture(scope="module")
def reference():
    from qrm_toolchain import runtime

    return runtime.simulate("point-stabilization", method="rk4", dt=0.0005)


@pytest.mark.skipif(not shutil.which("nm") or not shutil.which("size"), reason="binutils (nm, size) not installed")
@pytest.mark.parametrize("variant", ["float64", "float32"])
def test_export_is_freestanding(builds, variant):
    suffix = "f" if variant == "float32" else ""
    for obj in builds[variant]["objects"]:
        undefined = set(
            subprocess.run(
                ["nm", "-u", "--format=just-symbols", str(obj)], check=True, capture_output=True, text=True
            ).stdout.split()
        )
        external = undefined - {"qrm_ctrl_alg1", "qrm_ctrl_law"}
        assert external <= {f + suffix for f in LIBM}, f"{obj.name} calls {sorted(external)}"
        text, data, bss = (
            subprocess.run(["size", str(obj)], check=True, capture_output=True, text=True)
            .stdout.splitlines()[1]
            .split()[:3]
        )
        assert int(data) == 0 and int(bss) == 0, f"{obj.name}: mutable static data ({data} data, {bss} bss)"
        assert int(text) <= 64 * 1024
    assert ec.stack_bound(builds[variant]["stack_usage"]) <= 4096


def test_float32_export_computes_in_float(builds):
    """No double arithmetic hides in the float32 variant (a double literal would promote)."""
    ctrl = builds["float32"]["mission1"].parent.parent / "ctrl"
    for src in ("qrm_controller.c", "qrm_controller_casadi.c"):
        r = subprocess.run(
            [
                CC,
                *ec.STRICT_CFLAGS,
                "-Wdouble-promotion",
                "-Wfloat-conversion",
                "-fsyntax-only",
                f"-I{ctrl}",
                str(ctrl / src),
            ],
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr[:2000]


@pytest.mark.parametrize("variant", ["float64", "float32"])
def test_api_contract_and_the_law(builds, variant):
    """init refuses a non-positive or nan gain; other gains at run time give control_law's
    outputs with those gains; step = eval + z += dt z'; two interleaved states = each alone;
    the outputs are runtime.control.laws.control_law's (CasADi, in Python) at one point, and the
    rotor speeds reproduce thrust and body torques through Remark 2's mixer."""
    from qrm_toolchain.runtime.control.mixer import mixer_matrix
    from qrm_toolchain.runtime.simulation import loop as cl
    from qrm_toolchain.runtime.simulation.overrides import prepare

    api = builds[variant]["api"]
    assert api.returncode == 0, f"C API check failed with code {api.returncode}"
    v = np.array(api.stdout.split(), dtype=float)
    P = prepare("point-stabilization")
    S, act = P.model, P.plant_model.actuators
    ref = np.zeros(cl.ref_width(S))
    ref[0:3] = [5, 6, 1]
    ref[15 + 1], ref[15 + 3 + 1] = 0.0, 1.0
    dref = np.asarray(cl.reference_row_function(S)(ref, P.controller_params)).ravel()
    law = ec.law_function(S, P.mission.controller, act)
    z0 = v[0:3]
    gains = gain_vector(P.mission.controller.gains)
    tau, zdot, u_t, tau_b, w2, tau_hat = (
        np.asarray(o).ravel() for o in law(Q, QD, z0, dref, P.controller_params, gains)
    )
    tol = 1e-9 if variant == "float64" else 2e-3
    got = dict(tau=v[3:11], u_t=v[11:12], tau_b=v[12:15], w2=v[15:23:2], tau_hat=v[23:26], zdot=v[26:29])
    want = dict(tau=tau, u_t=u_t, tau_b=tau_b, w2=w2, tau_hat=tau_hat, zdot=zdot)
    for k in want:
        np.testing.assert_allclose(got[k], want[k], rtol=tol, atol=tol * 1e-2, err_msg=k)
    z_at_zero = np.asarray(law(Q, QD, np.zeros(3), dref, P.controller_params, gains)[5]).ravel()
    np.testing.assert_allclose(z0, -z_at_zero, rtol=tol)  # tau_hat(0) = 0
    np.testing.assert_allclose(v[16:24:2], np.sqrt(np.maximum(got["w2"], 0)), rtol=1e-6)
    A = mixer_matrix(act.thrust_coefficient, act.drag_coefficient, act.rotor_arm)
    np.testing.assert_allclose(A @ got["w2"], np.r_[got["u_t"], got["tau_b"]], rtol=tol, atol=1e-6)
    # Gains are run-time inputs: other gains in C = the law in Python with those gains.
    g = replace(P.mission.controller.gains, gamma_l=2 * P.mission.controller.gains.gamma_l)
    g = replace(g, K_l_bar=(1.5 * g.K_l_bar[0], *g.K_l_bar[1:]), lambda_s=(*g.lambda_s[:-1], g.lambda_s[-1] / 2))
    tau2, zdot2 = (np.asarray(o).ravel() for o in law(Q, QD, z0, dref, P.controller_params, gain_vector(g))[0:2])
    np.testing.assert_allclose(v[29:37], tau2, rtol=tol, atol=tol * 1e-2)
    np.testing.assert_allclose(v[37:40], zdot2, rtol=tol, atol=tol * 1e-2)
    assert np.abs(tau2 - tau).max() > 1e-3  # the gains matter


@pytest.fixture(scope="module")
def reference_program(builds, tmp_path_factory):
    d = tmp_path_factory.mktemp("reference")
    ctrl = builds["float64"]["mission1"].parent.parent / "ctrl"
    (d / "ref_check.c").write_text(REF_PROGRAM)
    exe = d / "ref_check"
    subprocess.run(
        [
            CC,
            "-O2",
            *ec.STRICT_CFLAGS,
            f"-I{ctrl}",
            f"-I{ec.EXAMPLES}",
            "-o",
            str(exe),
            str(d / "ref_check.c"),
            str(ec.EXAMPLES / "qrm_reference.c"),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return exe


@pytest.mark.parametrize("case", ["pick-and-place", "quintic", "setpoint"])
def test_c_reference_generator_is_runtime_references(reference_program, case):
    """examples/c/qrm_reference.c gives runtime.control.references' rows (pick-and-place's nonic
    waypoints from the initial end-effector point; the quintic blend and a polynomial with
    every derivative; mission 1's setpoint) at times before, inside, on and after the knots."""
    from qrm_toolchain.runtime.control.references import Polynomials, Reference, Waypoints, setpoint
    from qrm_toolchain.runtime.simulation.mission import read as read_mission
    from qrm_toolchain.runtime.simulation.overrides import prepare
    from qrm_toolchain.runtime.simulation.state import ee_start

    if case == "pick-and-place":
        P = prepare("pick-and-place")
        ref = read_mission("pick-and-place").reference(ee_start(P.mission, P.controller_params, P.model))
    elif case == "quintic":
        ref = Reference(
            Waypoints(
                np.array([[0.0, 0.0, 1.0], [1.5, -2.0, 3.0], [1.5, -2.0, 3.0], [4.0, 0.5, 0.25]]),
                np.array([0.5, 2.0, 3.0, 7.5]),
                blend="quintic",
            ),
            Polynomials(((0.1, -0.2, 0.03, 0.004, -5e-4, 1e-5), (0.0, 1.0), (0.3,))),
        )
    else:
        ref = Reference(setpoint([5.0, 6.0, 1.0]), Polynomials(((0.0,), (0.0, 1.0), (0.0,))))
    W, sh = ref.end_effector, ref.shape.coefficients
    knots = np.asarray(W.times, float)
    t = np.unique(np.r_[np.linspace(-1.0, knots[-1] + 3.0, 997), knots, knots + 1e-9, knots - 1e-9])
    order = {"nonic": 4, "quintic": 2}[W.blend]

    def reals(v):
        return [repr(float(x)) for x in np.ravel(v)]

    words = [str(len(W.points)), str(order), *reals(W.points), *reals(knots)]
    for c in sh:
        words += [str(len(c)), *reals(c)]
    words += [str(t.size), *reals(t)]
    r = subprocess.run(
        [str(reference_program)], input=" ".join(words) + "\n", capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    got = np.array(r.stdout.split(), dtype=float).reshape(t.size, -1)
    want = ref.sample(t)
    err = np.abs(got - want).max()
    print(case, "max diff", err, "max |value|", np.abs(want).max())
    assert err <= 1e-12 * max(1.0, np.abs(want).max()), err


def test_c_loop_reproduces_simulate(builds, reference):
    a = reference.arrays
    T = builds["float64"]["traj"]
    assert T.shape[0] == a["q"].shape[0] == 40001
    np.testing.assert_array_equal(T[:, 0], a["t"])
    assert np.abs(T[:, 1:4] - a["q"][:, 0:3]).max() <= 1e-9
    assert np.abs(T[:, 4:7] - a["eta_ee"]).max() <= 1e-9
    words = builds["float64"]["stdout"].replace(",", " ").split()
    com, ee = float(words[words.index("CoM") + 2]), float(words[words.index("EE") + 2])
    assert abs(com - reference.metrics["final_com_error"]) < 1e-6
    assert abs(ee - reference.metrics["final_ee_error"]) < 1e-6
    assert ee < 0.05  # the mission is solved, not only reproduced


def test_float32_within_a_millimetre(builds):
    d = np.abs(builds["float32"]["traj"][:, 1:] - builds["float64"]["traj"][:, 1:]).max()
    assert 0 < d <= 1e-3  # float32 did run in float (not bit-identical), within 1 mm


def test_sampled_flight_loop(builds, tmp_path):
    """The flight-computer use: qrm_controller_step once per 0.5 ms period (law held, z by the
    controller's Euler step), the plant by RK4: mission 1 is solved and stays within 1 mm
    of the continuous-time loop (measured 0.36 mm)."""
    traj = tmp_path / "sampled.bin"
    r = subprocess.run(
        [str(builds["float64"]["mission1"]), str(traj), "20", "sampled"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 0, r.stderr
    T = np.fromfile(traj).reshape(-1, 7)
    assert T.shape == builds["float64"]["traj"].shape
    d = np.abs(T[:, 1:] - builds["float64"]["traj"][:, 1:]).max()
    assert 0 < d <= 1e-3
    words = r.stdout.replace(",", " ").split()
    assert float(words[words.index("EE") + 2]) < 0.05


def test_step_benchmark_runs(builds):
    run = subprocess.run([str(builds["float64"]["bench_step"]), "2000"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.split()[1]) > 0


def test_any_arm_exports_freestanding(tmp_path):
    """Another arm (3 joints, its own mission's gains): the export compiles under the strict
    flags, calls only the four libm functions, and its step runs."""
    from qrm_toolchain.runtime.simulation.overrides import prepare

    mission = ROOT / "missions" / "three-joint-point-stabilization.toml"
    S = prepare(mission).model
    ec.export(tmp_path / "ctrl", mission)
    cfg = (tmp_path / "ctrl" / "qrm_controller_config.h").read_text()
    assert f"#define QRM_CTRL_NQ {S.nq}" in cfg and S.nq == 9
    b = ec.build_programs(tmp_path / "ctrl", S.directory / "c", tmp_path / "bin", cc=CC, programs=("bench_step",))
    if shutil.which("nm"):
        for obj in b["objects"]:
            undefined = set(
                subprocess.run(
                    ["nm", "-u", "--format=just-symbols", str(obj)], check=True, capture_output=True, text=True
                ).stdout.split()
            )
            assert undefined - {"qrm_ctrl_alg1", "qrm_ctrl_law"} <= LIBM
    r = subprocess.run([str(b["bench_step"]), "100"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


def test_cli_bad_mission_is_one_line(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "qrm_toolchain.runtime",
            "export-controller",
            "--mission",
            "no-such-mission",
            "--out",
            str(tmp_path / "x"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x").exists()
