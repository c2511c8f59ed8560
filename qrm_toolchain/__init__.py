"""qrm-toolchain: the dynamics of a quadrotor carrying a serial arm, derived from the
Lagrangian, machine-checked, generated as C and CasADi, and driven by the
disturbance-observer-based controller of Pandey & Gajbhiye, "Observer-Based Robust
Control for an Aerial Manipulator System under Unknown External Disturbances", in
closed-loop simulation.

Subpackages: ``formats`` (model, mission and sweep files, validated), ``derive``
(SymPy; needs the ``[derive]`` extra), ``runtime`` (numpy and casadi),
and the package data ``generated``, ``templates``, ``models``, ``missions``, ``sweeps``,
``examples`` (located by ``qrm_toolchain.resources``).  The command is ``qrm``.
"""
from __future__ import annotations

__version__ = "0.2.0"
__all__ = ["__version__", "load_model", "simulate"]


def __getattr__(name):
    # The runtime is imported on first use: `qrm --version` and `derive` need none of it.
    if name in ("load_model", "simulate"):
        from . import runtime
        return getattr(runtime, name)
    raise AttributeError(f"module 'qrm_toolchain' has no attribute {name!r}")
