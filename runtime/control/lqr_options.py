"""The LQR law's data: Q and R by Bryson's rule from stated tolerances (LQRWeights, the
``lqr_*`` keys of a mission's [controller] table) and the gain a run computes (LQRGain).

Bryson's rule: Q = diag(1 / x_tol^2), R = diag(1 / u_tol^2), each tolerance the largest
deviation one would accept on its own.  The state tolerances are per coordinate kind; the
input tolerances are relative to the hover trim so that they fit any arm:
  rotor i:  lqr_thrust x its hover thrust f_i*            (0.2: a rotor may swing 20 %)
  joint j:  lqr_joint_acceleration / (M^-1)[j, j](q*)     (the torque that, alone, accelerates
            the joint at that rate, the rest of the system moving with it: a fixed torque
            would make a light link's loop hundreds of times faster than a heavy one's, too
            fast for the missions' steps).
lqr_position_limit is not a weight: the position error the gain sees is limited to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from qrm_toolchain.formats.model_file import PHYSICAL_MAX
from qrm_toolchain.formats.validation import is_real, show

UNITS = {
    "position": "m",
    "attitude": "rad",
    "joint": "rad",
    "velocity": "m/s",
    "rate": "rad/s",
    "joint_rate": "rad/s",
    "thrust": "fraction of each rotor's hover thrust",
    "joint_acceleration": "rad/s^2",
    "position_limit": "m, the largest position error the gain sees",
}


@dataclass(frozen=True)
class LQRWeights:
    """Bryson's-rule tolerances of the LQR law (module docstring); keys lqr_<field>."""

    position: float = 0.1  # m, x y z of the base
    attitude: float = 0.2  # rad, roll pitch yaw
    joint: float = 0.2  # rad, each joint
    velocity: float = 0.5  # m/s
    rate: float = 1.0  # rad/s, Euler rates
    joint_rate: float = 1.0  # rad/s
    thrust: float = 0.2  # x each rotor's hover thrust
    joint_acceleration: float = 20.0  # rad/s^2, over (M^-1)[j, j] at the trim
    # Not a weight: the base's position error is scaled down to this norm before the gain
    # (a linear law commands a tilt in proportion to the error: mission 1 starts 7.8 m away,
    # and from 3 m the linear law flips the vehicle; docs/lqr.md).
    position_limit: float = 0.5  # m


LQR_KEYS = tuple(f"lqr_{f.name}" for f in fields(LQRWeights))  # tolerance_keys("lqr_")


@dataclass(frozen=True)
class LQRGain:
    """u = u*(ref) - K (x - x_ref): K (rows: 4 rotor thrusts then the joints; columns:
    [q, qd]) computed at the hover trim q*, u* (runtime.control.lqr.design)."""

    K: tuple
    q: tuple
    u: tuple


def _ok(v) -> bool:
    try:
        return is_real(v) and math.isfinite(float(v)) and 0 < v <= PHYSICAL_MAX
    except OverflowError:
        return False


def check_tolerance(src: str, key: str, v, error: type[Exception], prefix: str = "lqr_") -> float:
    """One lqr_* (or nmpc_*: prefix) value: a positive finite number, or one line naming it."""
    if not _ok(v):
        unit = UNITS[key.removeprefix(prefix)]
        raise error(f"{src}.{key} = {show(v)}: must be a positive number <= {PHYSICAL_MAX:g} ({unit}; Bryson's rule)")
    return float(v)


def tolerance_keys(prefix: str) -> tuple[str, ...]:
    """The [controller] keys of Bryson's tolerances under a prefix ("lqr_", "nmpc_")."""
    return tuple(f"{prefix}{f.name}" for f in fields(LQRWeights))


def parse_weights(table: dict, src: str, error: type[Exception], prefix: str = "lqr_", base=None) -> LQRWeights:
    """The lqr_* (prefix) keys of a [controller] table (the others are the caller's),
    over base's values (default LQRWeights())."""
    keys = tolerance_keys(prefix)
    given = {k.removeprefix(prefix): check_tolerance(src, k, table[k], error, prefix) for k in keys if k in table}
    return replace(LQRWeights() if base is None else base, **given)


def check_weights(w, src: str, error: type[Exception], prefix: str = "lqr_") -> None:
    """LQRWeights however built (ControllerOptions.lqr, NMPCOptions.tolerances)."""
    if not isinstance(w, LQRWeights):
        raise error(f"{src}.{prefix[:-1]} = {show(w)}: must be runtime.control.lqr_options.LQRWeights")
    for f in fields(LQRWeights):
        check_tolerance(src, f"{prefix}{f.name}", getattr(w, f.name), error, prefix)
