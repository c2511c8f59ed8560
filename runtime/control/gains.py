"""The controller's gains: Table I's defaults, the inertia-scaled defaults of another arm,
and the gain vector an exported law takes at run time (paper §III-C, Table I).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from qrm_toolchain.formats.model_file import PHYSICAL_MAX, PHYSICAL_MIN
from qrm_toolchain.runtime.model.qrm_model import QRMModel

if TYPE_CHECKING:
    from qrm_toolchain.runtime.control.options import ControllerOptions

# Table I's gains.  The shape gains are per shape coordinate [roll, pitch, yaw, joints].
# The paper's arm defaults to Table I.  Another arm's joints default to lambda_s =
# JOINT_LAMBDA and to K_s = JOINT_RATE x (the joint's inertia, M_S's diagonal at the zero
# shape): Table I's 5.8 N m s on a 2e-3 kg m^2 link is a 3000 1/s loop, which no step of
# an explicit integrator survives on a chain of such links (docs/controller.md).
ATTITUDE_K_S, ATTITUDE_LAMBDA_S = (5.7, 5.6, 5.6), (0.5, 0.6, 0.6)
PAPER_JOINT_K_S, PAPER_JOINT_LAMBDA_S = (5.8, 5.9), (0.4, 0.8)
JOINT_RATE = 20.0  # 1/s, K_s / inertia of each joint (inertia-scaled default)
JOINT_LAMBDA = 0.6  # 1/s
# Every gain lies in the model file's physical range [PHYSICAL_MIN, PHYSICAL_MAX]: the
# products the law forms (gamma_l m S_l, K_l / eps1, K_s S_s) then stay far inside double
# range (gamma_l = 1e300 overflowed in z(0) = -gamma_l m S_l(0) with numpy warnings).
GAIN_MIN, GAIN_MAX = PHYSICAL_MIN, PHYSICAL_MAX
GAIN_RANGE = f"in [{GAIN_MIN:g}, {GAIN_MAX:g}]"


@dataclass(frozen=True)
class Gains:
    """Table I's gains plus the proof's eps1, eps2 (K_l = I/(2 eps1) + K_l_bar,
    K_s = (eps2/2) I + K_s_bar, theorem of §III-C).  K_s_bar and lambda_s have one
    entry per shape coordinate (3 + n); the defaults are the paper's arm's (Table I).
    K_s_bar = None (with eps2 = None) is the inertia-scaled default of another arm,
    filled in by ``resolve_gains`` once the model's parameters are known."""

    K_l_bar: tuple = (2.5, 2.6, 2.6)
    K_s_bar: tuple = ATTITUDE_K_S + PAPER_JOINT_K_S
    gamma_l: float = 4.0
    lambda_l: tuple = (0.5, 0.6, 0.6)
    lambda_s: tuple = ATTITUDE_LAMBDA_S + PAPER_JOINT_LAMBDA_S
    eps1: float = 1.0
    eps2: float = 1.0

    @classmethod
    def for_arm(cls, n: int, paper: bool, **kw) -> Gains:
        """The defaults of a mission: Table I for the paper's arm; for another n-joint
        arm lambda_s = JOINT_LAMBDA per joint and K_s_bar, eps2 left to resolve_gains."""
        if paper:
            return cls(**kw)
        base = {"lambda_s": ATTITUDE_LAMBDA_S + (JOINT_LAMBDA,) * n}
        if "K_s_bar" not in kw:
            base |= {"K_s_bar": None, "eps2": kw.get("eps2")}
        return cls(**(base | kw))

    @property
    def resolved(self) -> bool:
        return self.K_s_bar is not None and self.eps2 is not None

    @property
    def K_l(self):
        return 1.0 / (2.0 * self.eps1) + _array(self.K_l_bar)

    @property
    def K_s(self):
        return self.eps2 / 2.0 + _array(self.K_s_bar)

    @property
    def symbolic(self) -> bool:
        """The gains are CasADi symbols (run-time inputs of an exported law)."""
        return isinstance(self.K_l_bar, ca.SX)


# The order of the gains in a gain vector (the exported law's "gains" input).
GAIN_ORDER = ("K_l_bar", "K_s_bar", "lambda_l", "lambda_s", "gamma_l", "eps1", "eps2")


def gain_vector(g: Gains):
    """The gains as one vector in GAIN_ORDER (numbers, or the symbols of symbolic_gains)."""
    if g.symbolic:
        return ca.vertcat(*(getattr(g, k) for k in GAIN_ORDER))
    return np.concatenate([np.atleast_1d(np.asarray(getattr(g, k), dtype=float)) for k in GAIN_ORDER])


def symbolic_gains(ns: int) -> tuple[Gains, ca.SX]:
    """Gains whose entries are CasADi symbols, and the symbol vector they are cut from
    (GAIN_ORDER, 3 + ns + 3 + ns + 3 entries): the law with gains as run-time inputs."""
    sizes = {"K_l_bar": 3, "K_s_bar": ns, "lambda_l": 3, "lambda_s": ns, "gamma_l": 1, "eps1": 1, "eps2": 1}
    symbols = ca.SX.sym("gains", sum(sizes.values()))
    parts, i = {}, 0
    for k in GAIN_ORDER:
        parts[k] = symbols[i : i + sizes[k]]
        i += sizes[k]
    return Gains(**parts), symbols


def _array(v):
    return v if isinstance(v, ca.SX) else np.asarray(v)


def gain_matrix(v):
    """diag(v) of a gain vector: a constant of the graph, or symbols."""
    return ca.diag(v) if isinstance(v, ca.SX) else ca.diag(ca.DM(v))


def resolve_gains(opts: ControllerOptions, model: QRMModel, p) -> ControllerOptions:
    """Fill in the inertia-scaled defaults of Gains.for_arm for the model with parameters
    p: K_s = JOINT_RATE M_S[i, i](0) per joint, eps2 = min(1, smallest such K_s) (so that
    K_s_bar = K_s - eps2/2 >= K_s/2 > 0, Theorem 1), attitude K_s_bar from Table I."""
    g = opts.gains
    if g.resolved:
        return opts
    M = np.asarray(model.functions["shape_mass_matrix"](np.zeros(model.ns), np.asarray(p, dtype=float)))
    k_joint = JOINT_RATE * np.diag(M)[3:]
    eps2 = g.eps2 if g.eps2 is not None else float(min(1.0, k_joint.min(initial=1.0)))
    ks = g.K_s_bar
    if ks is None:
        ks = ATTITUDE_K_S + tuple(float(max(k - eps2 / 2.0, k / 2.0)) for k in k_joint)
    return replace(opts, gains=replace(g, K_s_bar=tuple(ks), eps2=eps2))
