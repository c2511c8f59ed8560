"""The Python API explains itself: the model's methods have real signatures and docstrings
(read from the generated set: its SIGNATURES and its header's descriptions), help(model)
lists them, ``params=`` of a call agrees with a model loaded with those parameters, and the
reprs of a model and a run fit on a few lines; a disturbance or noise callable may be
scalar in t or vectorised."""

from __future__ import annotations

import inspect
import math
import pickle
import pydoc

import numpy as np
import pytest

from qrm_toolchain import runtime
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime.model.methods import (
    ARGUMENT_UNITS,
    OUTPUT_UNITS,
    kernel_docs,
    method_doc,
    method_signature,
)
from qrm_toolchain.runtime.simulation.signals import sampled


@pytest.fixture(scope="module")
def models():
    return {b: runtime.load_model(backend=b) for b in ("c", "casadi")}


@pytest.mark.parametrize("model", [None, data_path("models/three_joint.toml")], ids=["paper", "three_joint"])
def test_every_method_has_its_signature_and_a_docstring_naming_its_shapes(model):
    m = runtime.load_model(model)
    docs = kernel_docs(m.directory)
    for name, ins, outs in m.signatures:
        args = [a for a, _ in ins if a != "p"]
        expected = [*args, "params"] if ins[-1][0] == "p" else args
        method = getattr(m, name)
        assert list(inspect.signature(method).parameters) == expected, name
        assert list(inspect.signature(getattr(type(m), name)).parameters) == expected, name
        doc = method.__doc__
        assert doc.startswith(f"{name}({', '.join(args + (['params=None'] if 'params' in expected else []))})")
        assert docs[name].summary in doc, name  # the derivation's description, not a stand-in
        for arg, size in ins:
            if arg != "p":
                assert f"{arg} : array ({size},) or (N, {size})" in doc, (name, arg)
        for out, rows, cols in outs:
            shape = f"({rows},)" if cols == 1 else f"({rows}, {cols})"
            assert f"{out} : ndarray {shape}" in doc, (name, out)
    # every argument of every function is described (forward_dynamics' comment gives sizes only)
    fd = m.forward_dynamics.__doc__
    assert "generalized coordinates [" + " ".join(m.coordinate_names) + "]" in fd
    assert "Units: m/s^2 and rad/s^2" in fd and "Raises ValueError" in fd


@pytest.mark.parametrize("model", [None, data_path("models/three_joint.toml")], ids=["paper", "three_joint"])
def test_every_argument_and_output_of_the_generated_sets_has_units(model):
    """The runtime's units table covers what the derivation emits: a new kernel's argument or
    output fails here until the table says its units (the docstring would go without)."""
    m = runtime.load_model(model, backend="casadi")
    for name, ins, outs in m.signatures:
        assert {a for a, _ in ins} - {"p"} <= set(ARGUMENT_UNITS), name
        assert {o for o, _, _ in outs} <= set(OUTPUT_UNITS), name
        assert "Units: " in getattr(m, name).__doc__


def test_help_lists_the_methods_with_their_signatures(models):
    text = pydoc.render_doc(models["c"], renderer=pydoc.plaintext)
    assert "forward_dynamics(q, qd, tau, params=None)" in text
    assert "mass_matrix(q, params=None)" in text and "attitude(zeta)" in text
    assert "M(q), eq. (9)" in text and "N(zeta) = -Mt12 / m, eq. (17)" in text
    assert str(inspect.signature(models["casadi"].forward_dynamics)) == "(q, qd, tau, params=None)"
    m, q = models["c"], np.full(models["c"].nq, 0.1)
    assert np.array_equal(type(m).mass_matrix(m, q), m.mass_matrix(q))  # called as an unbound method
    with pytest.raises(TypeError, match="a method of a model object"):
        type(m).mass_matrix(q)


def test_a_kernel_the_runtime_does_not_know_is_documented_from_its_signature(tmp_path):
    """A set without the header, or a new kernel with a new argument: the docstring says what
    the signature says, without units, instead of failing."""
    assert kernel_docs(tmp_path) == {}
    sig = ("spin", (("omega", 3), ("p", 4)), (("W", 3, 1),))
    doc = method_doc(sig, None, ("a", "b", "c", "d"))
    assert doc.startswith("spin(omega, params=None)\n\nThe generated function spin.")
    assert "omega : array (3,) or (N, 3)" in doc and "order a b c d" in doc and "W : ndarray (3,)" in doc
    assert "Units" not in doc
    assert str(method_signature(sig)) == "(omega, params=None)"


@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_params_of_a_call_agree_with_a_model_loaded_with_them(models, backend):
    m = models[backend]
    rng = np.random.default_rng(3)
    q, qd, tau = rng.normal(size=(3, m.nq)) * 0.3
    other = runtime.load_model(params={"m0": 3.0, "l": 0.4}, backend=backend)
    expected = other.forward_dynamics(q, qd, tau)
    assert np.array_equal(m.forward_dynamics(q, qd, tau, params={"m0": 3.0, "l": 0.4}), expected)
    assert np.array_equal(m.forward_dynamics(q, qd, tau, other.params), expected)
    assert np.array_equal(m.forward_dynamics(tau=tau, q=q, qd=qd, params=other.params), expected)
    assert np.array_equal(m.forward_dynamics(q, qd, tau), models[backend].forward_dynamics(q, qd, tau))
    # a batch of parameter sets: row i evaluated with params[i]
    P = np.vstack([m.params, other.params])
    batch = m.forward_dynamics(q, qd, tau, P)
    assert batch.shape == (2, m.nq)
    np.testing.assert_allclose(batch[1], expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(batch[0], m.forward_dynamics(q, qd, tau), rtol=1e-13, atol=1e-13)
    M1, h1 = m.mass_matrix_and_bias(q, qd, params={"m0": 3.0, "l": 0.4})
    np.testing.assert_allclose(M1, other.mass_matrix(q), rtol=1e-12, atol=1e-12)
    assert not np.allclose(M1, m.mass_matrix(q))


@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_bad_calls_name_the_argument(models, backend):
    m = models[backend]
    q = np.zeros(m.nq)
    with pytest.raises(ValueError, match=r"unknown parameter \(allowed: m0 m1|unknown parameter \(allowed: m0, m1"):
        m.mass_matrix(q, params={"mass": 1.0})
    with pytest.raises(ValueError, match=rf"mass_matrix: params has shape \(3,\), expected \({m.n_params},\)"):
        m.mass_matrix(q, params=[1.0, 2.0, 3.0])
    with pytest.raises(TypeError, match=r"multiple values for argument 'params'"):
        m.mass_matrix(q, m.params, params=m.params)
    with pytest.raises(TypeError, match=r"takes 3 arguments \(q, qd, tau\), got 2 \(missing 'tau'\)"):
        m.forward_dynamics(q, q, tua=q)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'params'"):
        m.attitude(q[3:], params=m.params)  # pure kinematics: no parameters


def test_the_model_repr_fits_on_a_line_and_pickles_with_its_methods(models):
    m = models["c"]
    text = repr(m)
    assert len(text) < 160 and "\n" not in text
    assert all(s in text for s in ("'paper'", "nq=8", "backend='c'", str(m.directory)))
    again = pickle.loads(pickle.dumps(m))
    assert type(again) is type(m) and isinstance(again, runtime.QRMModel)
    assert str(inspect.signature(again.forward_dynamics)) == "(q, qd, tau, params=None)"


def test_the_result_repr_is_its_headline():
    res = runtime.simulate("point-stabilization", duration=1.0)
    text = repr(res)
    assert len(text.splitlines()) <= 4 and len(text) < 400, text
    assert "point-stabilization" in text and "'paper'" in text and "1 s, " in text
    assert f"{res['t'].size} steps" in text and str(res.metrics["status"]) in text


def test_a_disturbance_callable_scalar_in_t_gives_the_run_of_its_vectorised_form():
    """simulate's rule: the callable on the times array first, per sample when that raises or
    has another shape; a per-sample lambda and its vectorised twin give identical runs."""
    per_sample = runtime.simulate("point-stabilization", duration=0.3, disturbance=lambda t: [0.5, 0.0, np.sin(9 * t)])
    vectorised = runtime.simulate(
        "point-stabilization", duration=0.3, disturbance=lambda t: np.c_[0.5 + 0 * t, 0 * t, np.sin(9 * t)]
    )
    assert set(per_sample.arrays) == set(vectorised.arrays)
    assert all(np.array_equal(per_sample[k], vectorised[k]) for k in per_sample.arrays)
    assert not np.array_equal(per_sample["q"], runtime.simulate("point-stabilization", duration=0.3)["q"])


def test_a_noise_callable_follows_the_same_rule():
    m = runtime.load_model()
    scale = 1e-3 * np.arange(1, 2 * m.nq + 1)
    a = runtime.simulate("point-stabilization", duration=0.2, noise=lambda t: scale * math.cos(40 * t))
    b = runtime.simulate("point-stabilization", duration=0.2, noise=lambda t: np.cos(40 * t)[:, None] * scale)
    assert all(np.array_equal(a[k], b[k]) for k in a.arrays)


def test_sampling_a_callable_of_time():
    t = np.linspace(0.0, 1.0, 5)
    branchy = sampled("disturbance", lambda s: [1.0 if s > 0.5 else 0.0, 0.0, 0.0], t, 3)  # raises on an array
    assert np.array_equal(branchy[:, 0], [0, 0, 0, 1, 1])
    constant = sampled("disturbance", lambda s: [1.0, 2.0, 3.0], t, 3)  # (3,) on the array too
    assert constant.shape == (5, 3) and np.array_equal(constant[4], [1, 2, 3])
    assert np.array_equal(sampled("d", lambda s: np.c_[s, s, s], t, 3), np.c_[t, t, t])
    with pytest.raises(runtime.MissionError, match=r"raised ZeroDivisionError on the times array and raised Zero") as e:
        sampled("noise", lambda s: 1 / 0, t, 3)  # a bug in the callable: one line, the cause chained
    assert isinstance(e.value.__cause__, ZeroDivisionError)


def test_a_callable_of_the_wrong_shape_is_one_clear_error():
    with pytest.raises(runtime.MissionError, match=r"disturbance: callable returned shape \(2,\) on the times array"):
        runtime.simulate("point-stabilization", duration=0.1, disturbance=lambda t: [0.0, 1.0])
    with pytest.raises(
        runtime.MissionError,
        match=r"returned shape \(\d+, 2\) on the times array and returned shape \(1, 2\) per sample",
    ):
        runtime.simulate("point-stabilization", duration=0.1, disturbance=lambda t: np.c_[t, t])
    with pytest.raises(runtime.MissionError, match=r"noise: callable .* expected \(\d+, 16\) .* or \(16,\)"):
        runtime.simulate("point-stabilization", duration=0.1, noise=lambda t: np.zeros(3))
