"""The NMPC law's data (issue 24, part 2): the ``nmpc_*`` keys of a mission's [controller].

nmpc_steps, nmpc_step     the horizon: N intervals of h seconds (h is also the control period:
                          one real-time iteration per period, its input held over it)
nmpc_iterations           SQP iterations per period (1: the real-time iteration)
nmpc_start_iterations     SQP iterations at t = 0 from the hover guess (the cold start)
nmpc_solver               the QP solver CasADi runs on the condensed QP (docs/nmpc.md: measured)
nmpc_end_effector         Bryson's tolerance on the end-effector position, m
nmpc_terminal             the terminal cost's weight over a stage's (x N's state and end effector)
nmpc_<tolerance>          the state and input tolerances of Bryson's rule, as the LQR's
                          (runtime.control.lqr_options: position ... joint_acceleration), and
                          nmpc_position_limit: the reference is moved to within that distance
                          of the measured end effector (a 7.8 m step asks for a flip otherwise)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from qrm_toolchain.formats.validation import is_real, show
from qrm_toolchain.runtime.control.lqr_options import LQRWeights, check_weights, parse_weights, tolerance_keys

PREFIX = "nmpc_"
SOLVERS = ("daqp", "qpoases", "proxqp", "osqp")  # daqp: the daqp package; the others through CasADi
MAX_STEPS = 200  # intervals: the condensed QP is dense in N (4 + n)
MAX_ITERATIONS = 100


def default_tolerances() -> LQRWeights:
    """The NMPC's Bryson tolerances (docs/nmpc.md): the LQR's, the position looser (the
    end effector carries the task)."""
    return LQRWeights(position=0.5, attitude=0.3, joint=0.3, velocity=1.0, rate=1.0, joint_rate=2.0, position_limit=1.0)


@dataclass(frozen=True)
class NMPCOptions:
    """The NMPC's horizon, iterations, solver and weights (module docstring)."""

    steps: int = 20
    step: float = 0.05  # s
    iterations: int = 1
    start_iterations: int = 10
    solver: str = "daqp"
    end_effector: float = 0.05  # m
    terminal: float = 10.0
    tolerances: LQRWeights = field(default_factory=default_tolerances)


_INTS = {"steps": (1, MAX_STEPS), "iterations": (1, MAX_ITERATIONS), "start_iterations": (0, MAX_ITERATIONS)}
_POSITIVE = {"step": "s, the horizon's interval and the control period", "end_effector": "m"}
NMPC_KEYS = tuple(PREFIX + f.name for f in fields(NMPCOptions) if f.name != "tolerances") + tolerance_keys(PREFIX)


def _check(src: str, name: str, v, error: type[Exception]):
    key = f"{src}.{PREFIX}{name}"
    if name in _INTS:
        lo, hi = _INTS[name]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise error(f"{key} = {show(v)}: must be an integer in [{lo}, {hi}]")
        return v
    if name == "solver":
        if v not in SOLVERS:
            raise error(f"{key} = {show(v)}: must be one of {', '.join(SOLVERS)}")
        return v
    ok = is_real(v) and math.isfinite(float(v))
    if name == "terminal":
        if not (ok and 0 <= v <= 1e6):
            raise error(f"{key} = {show(v)}: must be a number in [0, 1e6] (the terminal cost over a stage's)")
        return float(v)
    if not (ok and 0 < v <= (1.0 if name == "step" else 1e6)):
        bound = 1.0 if name == "step" else 1e6
        raise error(f"{key} = {show(v)}: must be a positive number <= {bound:g} ({_POSITIVE[name]})")
    return float(v)


def parse_nmpc(table: dict, src: str, error: type[Exception]) -> NMPCOptions:
    """The nmpc_* keys of a [controller] table (the others are the caller's)."""
    given = {
        f.name: _check(src, f.name, table[PREFIX + f.name], error)
        for f in fields(NMPCOptions)
        if f.name != "tolerances" and PREFIX + f.name in table
    }
    tolerances = parse_weights(table, src, error, PREFIX, default_tolerances())
    return NMPCOptions(**given, tolerances=tolerances)


def check_nmpc(o, src: str, error: type[Exception]) -> None:
    """NMPCOptions however built (ControllerOptions.nmpc)."""
    if not isinstance(o, NMPCOptions):
        raise error(f"{src}.nmpc = {show(o)}: must be runtime.control.nmpc_options.NMPCOptions")
    for f in fields(NMPCOptions):
        if f.name != "tolerances":
            _check(src, f.name, getattr(o, f.name), error)
    check_weights(o.tolerances, src, error, PREFIX)
