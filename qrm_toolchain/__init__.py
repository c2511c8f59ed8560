"""qrm-toolchain: the dynamics of a quadrotor carrying a serial arm, derived from the
Lagrangian, machine-checked, generated as C and CasADi, and driven by the
disturbance-observer-based controller of Pandey & Gajbhiye, "Observer-Based Robust
Control for an Aerial Manipulator System under Unknown External Disturbances", in
closed-loop simulation.

Subpackages: ``formats`` (model, mission and sweep files, validated), ``derive``
(SymPy; needs the ``[derive]`` extra), ``runtime`` (numpy and casadi),
and the package data ``generated``, ``templates``, ``models``, ``missions``, ``sweeps``,
``examples`` (located by ``qrm_toolchain.formats.resources``).  The command is ``qrm``.

This module is also the composition root: the layers below never import it, and it
wires the one dependency the layering forbids them, the runtime deriving a new model
file through the derivation (``_derived_set``).
"""

from __future__ import annotations

from pathlib import Path as _Path

__version__ = "0.2.0"

# In a checkout the subpackages are the repository's top-level folders (the wheel maps them
# under qrm_toolchain/).  Searching the checkout too makes `python -m qrm_toolchain` run
# from the repository root use the checkout's folders, whatever is installed, instead of
# finding this package without its subpackages.
_checkout = _Path(__file__).resolve().parent.parent
if (_checkout / "pyproject.toml").is_file() and (_checkout / "runtime" / "__init__.py").is_file():
    __path__.append(str(_checkout))
__all__ = ["__version__", "load_model", "simulate"]


def _derived_set(model_file):
    # derive.on_demand is imported on the first model file to derive, not with the package
    from .derive.on_demand import derived_set

    return derived_set(model_file)


def _install_deriver() -> None:
    from .runtime.model import sets

    sets.set_deriver(_derived_set)


_install_deriver()


def __getattr__(name):
    # The runtime is imported on first use: `qrm --version` and `derive` need none of it.
    if name in ("load_model", "simulate"):
        from . import runtime

        return getattr(runtime, name)
    raise AttributeError(f"module 'qrm_toolchain' has no attribute {name!r}")
