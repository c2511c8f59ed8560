"""The typed public API: py.typed is shipped, and the model object's declared methods are
exactly the generated functions (a new kernel without its annotation fails here)."""
from __future__ import annotations

import inspect
import typing
from importlib.resources import files

import pytest

import qrm_toolchain
from qrm_toolchain import runtime
from qrm_toolchain.resources import data_path
from qrm_toolchain.runtime.model import QRMModel


def test_the_package_is_marked_typed():
    assert files("qrm_toolchain").joinpath("py.typed").is_file()


@pytest.mark.parametrize("fn", [runtime.load_model, runtime.simulate, qrm_toolchain.load_model])
def test_public_functions_are_annotated(fn):
    sig = inspect.signature(fn)
    assert sig.return_annotation is not inspect.Signature.empty
    assert all(p.annotation is not inspect.Parameter.empty for p in sig.parameters.values()
               if p.kind is not p.VAR_KEYWORD)


@pytest.mark.parametrize("model", [None, data_path("models/three_joint.toml")], ids=["paper", "three_joint"])
def test_declared_methods_are_the_generated_functions(model):
    m = runtime.load_model(model)
    hints = typing.get_type_hints(QRMModel)
    declared = {k for k, v in hints.items() if typing.get_origin(v) is not None and "Callable" in str(v)}
    assert declared == {name for name, _, _ in m.signatures}
    assert all(callable(getattr(m, name)) for name in declared)
