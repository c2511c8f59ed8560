"""What a mission chooses for its controller, and the one check of that choice.

ControllerOptions: the gains (runtime.control.gains), the law ("ndobc", the paper's, or
"pd", the baseline of docs/robustness.md, or "lqr", docs/lqr.md: its Q and R in ``lqr``,
or "nmpc", docs/nmpc.md: its horizon, solver and weights in ``nmpc``),
the yaw the desired attitude is built at, the attitude derivatives, the observer on/off
and actuator saturation.  ``parse_controller`` reads a mission's ``[controller]`` table;
``check_options`` checks options however they were built; ``check_gains_fit`` checks them
against a model's shape coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from qrm_toolchain.formats.validation import is_real, show
from qrm_toolchain.runtime.control.gains import GAIN_MAX, GAIN_MIN, GAIN_RANGE, Gains
from qrm_toolchain.runtime.control.lqr_options import LQR_KEYS, LQRGain, LQRWeights, check_weights, parse_weights
from qrm_toolchain.runtime.control.nmpc_options import NMPC_KEYS, NMPCOptions, check_nmpc, parse_nmpc
from qrm_toolchain.runtime.model.qrm_model import QRMModel


class ControllerConfigError(ValueError):
    """A controller section is malformed; the message names field, value and rule."""


_SCALAR_KEYS = ("gamma_l", "eps1", "eps2")
_CHOICES = {
    "yaw": ("measured", "desired"),
    "attitude_derivatives": ("analytic", "none"),
    "law": ("ndobc", "pd", "lqr", "nmpc"),
}
_FLAGS = ("observer", "saturation")


@dataclass(frozen=True)
class ControllerOptions:
    gains: Gains = field(default_factory=Gains)
    yaw: str = "measured"  # yaw used in the desired roll/pitch formulas
    attitude_derivatives: str = "analytic"  # "none": y1d' = y1d'' = 0 for roll/pitch
    observer: bool = True  # False: tau_hat = 0 (no disturbance observer)
    law: str = "ndobc"  # "pd": the PD baseline (docs/robustness.md)
    saturation: bool = False  # clip rotor speeds and joint torques to [actuators]
    lqr: LQRWeights = field(default_factory=LQRWeights)  # law "lqr": Bryson's tolerances (lqr_* keys)
    lqr_gain: LQRGain | None = None  # law "lqr": K at the hover trim, computed per run (control.lqr)
    nmpc: NMPCOptions = field(default_factory=NMPCOptions)  # law "nmpc": horizon, solver, weights (nmpc_* keys)

    def key(self) -> str:
        return repr(self)


def has_observer(opts: ControllerOptions) -> bool:
    """The disturbance observer runs: asked for, and part of the law (the PD baseline and the
    LQR have none; the NMPC holds its estimate over the horizon)."""
    return opts.observer and opts.law in ("ndobc", "nmpc")


def parse_controller(
    table: dict | None, src: str = "controller", n_joints: int = 2, paper: bool = True
) -> ControllerOptions:
    """Validate a ``[controller]`` table (mission file) into ControllerOptions for an
    arm of n_joints joints (K_s_bar and lambda_s have 3 + n_joints entries); paper:
    the mission is for the paper's arm (Table I defaults, see Gains.for_arm)."""
    table = {} if table is None else dict(table)
    sizes = {"K_l_bar": 3, "K_s_bar": 3 + n_joints, "lambda_l": 3, "lambda_s": 3 + n_joints}
    allowed = [*sizes, *_SCALAR_KEYS, *_CHOICES, *_FLAGS, *LQR_KEYS, *NMPC_KEYS]
    for k, v in table.items():
        if k not in allowed:
            raise ControllerConfigError(f"{src}.{k} = {v!r}: unknown key (allowed: {', '.join(allowed)})")
    gains = {k: _checked_vector(src, k, table[k], n) for k, n in sizes.items() if k in table}
    gains |= {k: _checked_scalar(src, k, table[k]) for k in _SCALAR_KEYS if k in table}
    opts = {}
    for k, choices in _CHOICES.items():
        if k in table:
            if table[k] not in choices:
                raise ControllerConfigError(f"{src}.{k} = {table[k]!r}: must be one of {', '.join(choices)}")
            opts[k] = table[k]
    for k in _FLAGS:
        if k in table:
            if not isinstance(table[k], bool):
                raise ControllerConfigError(f"{src}.{k} = {table[k]!r}: must be true or false")
            opts[k] = table[k]
    opts["lqr"] = parse_weights(table, src, ControllerConfigError)
    opts["nmpc"] = parse_nmpc(table, src, ControllerConfigError)
    return ControllerOptions(gains=Gains.for_arm(n_joints, paper, **gains), **opts)


def _gain_ok(x) -> bool:
    try:
        return is_real(x) and math.isfinite(float(x)) and GAIN_MIN <= x <= GAIN_MAX
    except OverflowError:  # an int beyond the double range
        return False


def _checked_vector(src, k, v, n) -> tuple:
    if (isinstance(v, np.ndarray) and v.ndim == 1) or isinstance(v, tuple):
        v = list(v)
    if not isinstance(v, list) or len(v) != n or not all(_gain_ok(x) for x in v):
        what = "one per shape coordinate: roll, pitch, yaw, then each joint" if n > 3 else "a diagonal"
        raise ControllerConfigError(
            f"{src}.{k} = {show(v)}: must be a list of {n} positive numbers {GAIN_RANGE} ({what})"
        )
    return tuple(float(x) for x in v)


def _checked_scalar(src, k, v) -> float:
    if not _gain_ok(v):
        raise ControllerConfigError(f"{src}.{k} = {show(v)}: must be a positive number {GAIN_RANGE}")
    return float(v)


def check_options(opts: ControllerOptions, n_shape: int, src: str = "controller") -> ControllerOptions:
    """The one check of controller options, however they were built (a mission's
    [controller] table, ControllerOptions passed to simulate, a sweep's controllers):
    every gain positive and finite with one entry per shape coordinate (K_s_bar and
    eps2 may be None, the inertia-scaled defaults still to resolve), known choices and
    boolean flags.  The wording is parse_controller's."""
    if not isinstance(opts, ControllerOptions):
        raise ControllerConfigError(f"{src} = {show(opts)}: must be runtime.control.options.ControllerOptions")
    g = opts.gains
    if not isinstance(g, Gains):
        raise ControllerConfigError(f"{src}.gains = {show(g)}: must be runtime.control.gains.Gains")
    for k, n in (("K_l_bar", 3), ("lambda_l", 3), ("K_s_bar", n_shape), ("lambda_s", n_shape)):
        v = getattr(g, k)
        if not (k == "K_s_bar" and v is None):
            _checked_vector(src, k, v, n)
    for k in _SCALAR_KEYS:
        v = getattr(g, k)
        if not (k == "eps2" and v is None):
            _checked_scalar(src, k, v)
    for k, choices in _CHOICES.items():
        if getattr(opts, k) not in choices:
            raise ControllerConfigError(f"{src}.{k} = {show(getattr(opts, k))}: must be one of {', '.join(choices)}")
    for k in _FLAGS:
        if not isinstance(getattr(opts, k), (bool, np.bool_)):
            raise ControllerConfigError(f"{src}.{k} = {show(getattr(opts, k))}: must be true or false")
    check_weights(opts.lqr, src, ControllerConfigError)
    check_nmpc(opts.nmpc, src, ControllerConfigError)
    if opts.lqr_gain is not None and not isinstance(opts.lqr_gain, LQRGain):
        raise ControllerConfigError(f"{src}.lqr_gain = {show(opts.lqr_gain)}: must be None (computed per run)")
    return opts


def check_gains_fit(gains: Gains, model: QRMModel, src: str = "controller") -> None:
    """The shape gains have one entry per shape coordinate of the model."""
    if not gains.resolved:
        raise ControllerConfigError(f"{src}: the shape gains are unresolved (runtime.control.gains.resolve_gains)")
    for k in ("K_s_bar", "lambda_s"):
        v = getattr(gains, k)
        if len(v) != model.ns:
            raise ControllerConfigError(
                f"{src}.{k} = {list(v)!r}: must be a list of {model.ns} positive numbers for model "
                f"{model.name!r} (roll, pitch, yaw, {', '.join(model.joint_names)})"
            )
