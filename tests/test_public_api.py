"""The typed public API: py.typed is shipped, and the model object's methods are exactly
the generated functions, read from the generated set's own signatures (the one list)."""

from __future__ import annotations

import inspect
from importlib.resources import files

import pytest

import qrm_toolchain
from qrm_toolchain import runtime
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime.model import loading as model_mod
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.simulation import run as simulation
from qrm_toolchain.runtime.simulation.result import Result


def test_the_package_is_marked_typed():
    assert files("qrm_toolchain").joinpath("py.typed").is_file()


@pytest.mark.parametrize(
    "fn",
    [
        runtime.load_model,
        runtime.simulate,
        runtime.hover,
        runtime.linearize,
        qrm_toolchain.load_model,
        simulation.simulate,
        model_mod.load_model,
        Result.save,
        Result.to_dataframe,
        Result.plot,
        Result.__getitem__,
    ],
    ids=lambda f: f.__qualname__,
)
def test_public_functions_are_annotated(fn):
    sig = inspect.signature(fn)
    assert sig.return_annotation is not inspect.Signature.empty
    assert all(
        p.annotation is not inspect.Parameter.empty
        for p in sig.parameters.values()
        if p.kind is not p.VAR_KEYWORD and p.name != "self"
    )


@pytest.mark.parametrize("model", [None, data_path("models/three_joint.toml")], ids=["paper", "three_joint"])
def test_the_methods_are_the_generated_functions(model):
    m = runtime.load_model(model)
    assert m.methods == tuple(name for name, _, _ in m.signatures)
    assert all(callable(getattr(m, name)) and getattr(m, name).__doc__.startswith(name) for name in m.methods)
    assert set(m.methods) <= set(dir(m))
    with pytest.raises(AttributeError, match="no attribute 'no_such_kernel'"):
        m.no_such_kernel  # noqa: B018


def test_the_closed_loop_view_never_compiles_the_c_extension():
    """shared_model(model): sizes, names and CasADi functions only (the closed loop's use)."""
    from qrm_toolchain.runtime.model import compiled
    from qrm_toolchain.runtime.model.shared import shared_model

    before = compiled.c_extension.cache_info().currsize
    m = shared_model(data_path("models/three_joint.toml"))
    assert m is shared_model(m) is shared_model(data_path("models/three_joint.toml"))
    assert m.nq == 9 and m.backend == "casadi" and "mass_matrix" in m.functions
    assert compiled.c_extension.cache_info().currsize == before


def test_a_runtime_only_install_names_the_derive_extra(tmp_path):
    """Without sympy (a runtime-only install), deriving a new model file is one line that
    names the extra to install -- from Python and from `qrm derive`."""
    import os
    import subprocess
    import sys

    fake = tmp_path / "site" / "sympy"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'sympy'\", name='sympy')\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site"), "QRM_CACHE_DIR": str(tmp_path / "cache")}
    model = data_path("models/one_joint.toml")
    code = (
        "import qrm_toolchain as q, sys\ntry:\n    q.load_model(sys.argv[1])\nexcept ValueError as e:\n    print(e)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(model)], env=env, capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert r.stdout == (
        f"load_model: model = {str(model)!r}: sympy is not installed: the derivation needs the "
        "[derive] extra (pip install 'qrm-toolchain[derive]')\n"
    ), r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "qrm_toolchain", "derive", "check"],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert r.returncode == 2 and r.stderr.startswith("qrm derive: error: sympy is not installed")


def test_the_checkout_imports_its_own_folders_without_an_install(tmp_path):
    """From the repository root (`python -m qrm_toolchain` there), the subpackages and data are
    the checkout's folders even with no editable install (python -S: no site-packages)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(qrm_toolchain.__file__).resolve().parent.parent
    code = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import qrm_toolchain.runtime as rt, qrm_toolchain.formats.resources as r\n"
        "print(rt.__file__); print(r.data_path('models/paper.toml'))\n"
    )
    r = subprocess.run(
        [sys.executable, "-S", "-c", code, str(root)], capture_output=True, text=True, cwd=tmp_path, timeout=60
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [str(root / "runtime" / "__init__.py"), str(root / "models" / "paper.toml")]


def test_the_model_object_pickles_as_what_is_fixed():
    """A model object crosses a process boundary (a sweep's workers) as its set, layout,
    parameters and backend; its compiled code is loaded again where it lands."""
    import pickle

    import numpy as np

    from qrm_toolchain.runtime.model.shared import shared_model

    for m in (shared_model(), runtime.load_model({"m0": 4.0})):
        m.mass_matrix(np.zeros(m.nq))
        again = pickle.loads(pickle.dumps(m))
        assert (again.directory, again.backend, again.nq) == (m.directory, m.backend, m.nq)
        assert np.array_equal(again.params, m.params)
        assert np.array_equal(again.mass_matrix(np.full(m.nq, 0.2)), m.mass_matrix(np.full(m.nq, 0.2)))


def test_every_public_name_resolves_and_has_a_docstring():
    """runtime.__all__: what a user calls and annotates with, each found and documented;
    the lazy table and the literal list name the same things."""
    assert set(runtime.__all__) == set(runtime._LAZY)
    assert len(set(runtime.__all__)) == len(runtime.__all__)
    for name in runtime.__all__:
        obj = getattr(runtime, name)
        assert (obj.__doc__ or "").strip(), name
        assert name in dir(runtime)
    assert runtime.QRMModel is QRMModel and runtime.Result is Result
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        runtime.no_such_name  # noqa: B018


def test_importing_the_runtime_stays_light():
    """The public names are imported on first use: the import loads neither numpy nor CasADi."""
    import subprocess
    import sys

    code = "import sys, qrm_toolchain.runtime as rt\nprint(sorted({'numpy', 'casadi'} & set(sys.modules)))\n"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", (r.stdout, r.stderr)
