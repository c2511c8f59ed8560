"""The paper's observer-based controller, written once on CasADi SX symbols (§III).

Everything here builds SX expressions from the *generated* model functions
(``generated/casadi/qrm_casadi.py``: ``locked_map`` N, ``shape_mass_matrix`` M_S,
``shape_coriolis_matrix`` C_S (Christoffel), ``system_com`` ...); no model equation
is typed here.  The closed loop (runtime.simulation.loop) evaluates or compiles these
expressions; the same graph is used by the C loop and by the Python reference.

Pieces (paper equation numbers):
  * locked law       u_ct = m g e3 - tau_hat + m x1d'' - m lambda_l e_x1' - K_l S_l   (eq. ps_locked_ctrl, z up)
  * observer         tau_hat = z + gamma m S_l                                       (eq. error estimation)
                     z' = -gamma (tau_L - m g e3 - m x1d'' + tau_hat + m lambda_l e_x1')  (eq. OB dynamics)
                     fed with the locked force actually applied, tau_L = u_t R0 e3.
  * desired attitude roll/pitch from u_ct (eqs. pitch desired / roll desired) with a
                     yaw chosen by ``yaw`` ("measured": the vehicle's yaw, "desired": the
                     reference yaw, as printed in the paper).
  * shape law        tau_S = C_S(-lambda_s e_y1 + y1d') - N^T tau_hat + M_S y1d''
                             - M_S lambda_s e_y1' - K_s S_s                            (eq. ps_shape_ctrl)
  * vehicle map      u_t = <u_ct, R0 e3>,  [u_Phi; u_Theta] = tau_S - N^T (u_t R0 e3)  (tau_bar, §II-D)
                     tau_b = T(Phi)^-T u_Phi,  rotor speeds from Remark 2's mixer.
  * limits           ``saturation``: rotor speeds clipped to [0, max_rotor_speed], joint
                     torques to +- each joint's torque limit (its [arm.joints.limits] effort,
                     else max_joint_torque), thrust/torque recomputed from the clipped
                     rotors, the observer fed the applied force; the desired attitude uses
                     max(<u_ct, e3>, 0.1 m g).  Logged as ``limits`` (LIMIT_FIELDS).
  * PD baseline      ``law="pd"``: the same locked PD (no observer) and attitude generation,
                     tau_S = -K_s S_s without model terms.  docs/robustness.md.

The desired-attitude derivatives y1d', y1d'' (READING-THE-PAPER item 6) are
obtained by forward automatic differentiation of u_ct along the controller's
own model of the closed-loop vector field (``attitude_derivatives="analytic"``):
x1' = x2, x2' = (u_t R0 e3 + tau_hat)/m - g e3 (the disturbance replaced by its
estimate), z' from the observer, Phi' measured.  u_ct' needs x'', u_ct'' the jerk;
neither needs an angular acceleration, so there is no algebraic loop.  The one
term that does, the measured yaw's acceleration in y1d'', is predicted from the
shape dynamics in which the M_S y1d'' feed-forward cancels exactly
(``_yaw_acceleration``).  docs/controller.md has the derivation and numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cache, lru_cache

import casadi as ca
import numpy as np

from qrm_toolchain.formats.model_file import PHYSICAL_MAX, PHYSICAL_MIN
from qrm_toolchain.formats.validation import is_real
from qrm_toolchain.runtime.control.references import COM_COLUMNS, ORDERS
from qrm_toolchain.runtime.model.system import System

YAW = 5             # q[YAW] = phi_y: q = [x, y, z, phi_r, phi_p, phi_y, joints]
SAMPLED_CACHE = 16  # parameter vectors whose sampled M_S bound is kept

E3 = ca.DM([0.0, 0.0, 1.0])


class ControllerConfigError(ValueError):
    """A controller section is malformed; the message names field, value and rule."""


# --------------------------------------------------------------------------- gains
_SCALAR_KEYS = ("gamma_l", "eps1", "eps2")
_OPTIONS = {"yaw": ("measured", "desired"), "attitude_derivatives": ("analytic", "none"),
            "law": ("ndobc", "pd")}
_FLAGS = ("observer", "saturation")
LAWS = _OPTIONS["law"]
# The desired attitude needs <u_ct, e3> > 0 (paper eqs. pitch/roll desired divide by it).
# Below this fraction of m g the vertical component is floored for the attitude only
# (docs/robustness.md, "Limits and state checks"); the paper's missions never reach it.
MIN_VERTICAL_FRACTION = 0.1
# The log field "limits" (3): rotors outside [0, max_rotor_speed], joints over their
# torque limit, vertical floor active (0/1).  Counted whether or not saturation is on.
LIMIT_FIELDS = ("rotors_saturated", "joints_saturated", "vertical_floor")

# Table I's gains.  The shape gains are per shape coordinate [roll, pitch, yaw, joints].
# The paper's arm defaults to Table I.  Another arm's joints default to lambda_s =
# JOINT_LAMBDA and to K_s = JOINT_RATE x (the joint's inertia, M_S's diagonal at the zero
# shape): Table I's 5.8 N m s on a 2e-3 kg m^2 link is a 3000 1/s loop, which no step of
# an explicit integrator survives on a chain of such links (docs/controller.md).
ATTITUDE_K_S, ATTITUDE_LAMBDA_S = (5.7, 5.6, 5.6), (0.5, 0.6, 0.6)
PAPER_JOINT_K_S, PAPER_JOINT_LAMBDA_S = (5.8, 5.9), (0.4, 0.8)
JOINT_RATE = 20.0           # 1/s, K_s / inertia of each joint (inertia-scaled default)
JOINT_LAMBDA = 0.6          # 1/s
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
    G = ca.SX.sym("gains", sum(sizes.values()))
    parts, i = {}, 0
    for k in GAIN_ORDER:
        parts[k] = G[i:i + sizes[k]]
        i += sizes[k]
    return Gains(**parts), G


def _array(v):
    return v if isinstance(v, ca.SX) else np.asarray(v)


def _diag(v):
    """diag(v) of a gain vector: a constant of the graph, or symbols."""
    return ca.diag(v) if isinstance(v, ca.SX) else ca.diag(ca.DM(v))


@dataclass(frozen=True)
class ControllerOptions:
    gains: Gains = field(default_factory=Gains)
    yaw: str = "measured"                    # yaw used in the desired roll/pitch formulas
    attitude_derivatives: str = "analytic"   # "none": y1d' = y1d'' = 0 for roll/pitch
    observer: bool = True                    # False: tau_hat = 0 (no disturbance observer)
    law: str = "ndobc"                       # "pd": the PD baseline (docs/robustness.md)
    saturation: bool = False                 # clip rotor speeds and joint torques to [actuators]

    def key(self) -> str:
        return repr(self)


def parse_controller(table: dict | None, src: str = "controller", n_joints: int = 2,
                     paper: bool = True) -> ControllerOptions:
    """Validate a ``[controller]`` table (mission file) into ControllerOptions for an
    arm of n_joints joints (K_s_bar and lambda_s have 3 + n_joints entries); paper:
    the mission is for the paper's arm (Table I defaults, see Gains.for_arm)."""
    table = {} if table is None else dict(table)
    sizes = {"K_l_bar": 3, "K_s_bar": 3 + n_joints, "lambda_l": 3, "lambda_s": 3 + n_joints}
    gains = {}
    allowed = [*sizes, *_SCALAR_KEYS, *_OPTIONS, *_FLAGS]
    for k, v in table.items():
        if k not in allowed:
            raise ControllerConfigError(f"{src}.{k} = {v!r}: unknown key (allowed: {', '.join(allowed)})")
    for k, n in sizes.items():
        if k in table:
            gains[k] = _gain_vector(src, k, table[k], n)
    for k in _SCALAR_KEYS:
        if k in table:
            gains[k] = _gain_scalar(src, k, table[k])
    opts = {}
    for k, choices in _OPTIONS.items():
        if k in table:
            if table[k] not in choices:
                raise ControllerConfigError(f"{src}.{k} = {table[k]!r}: must be one of {', '.join(choices)}")
            opts[k] = table[k]
    for k in _FLAGS:
        if k in table:
            if not isinstance(table[k], bool):
                raise ControllerConfigError(f"{src}.{k} = {table[k]!r}: must be true or false")
            opts[k] = table[k]
    return ControllerOptions(gains=Gains.for_arm(n_joints, paper, **gains), **opts)


def _gain_ok(x) -> bool:
    try:
        return is_real(x) and math.isfinite(float(x)) and GAIN_MIN <= x <= GAIN_MAX
    except OverflowError:       # an int beyond the double range
        return False


def _gain_vector(src, k, v, n) -> tuple:
    if (isinstance(v, np.ndarray) and v.ndim == 1) or isinstance(v, tuple):
        v = list(v)
    if not isinstance(v, list) or len(v) != n or not all(_gain_ok(x) for x in v):
        what = "one per shape coordinate: roll, pitch, yaw, then each joint" if n > 3 else "a diagonal"
        raise ControllerConfigError(f"{src}.{k} = {_show(v)}: must be a list of {n} positive numbers "
                                    f"{GAIN_RANGE} ({what})")
    return tuple(float(x) for x in v)


def _gain_scalar(src, k, v) -> float:
    if not _gain_ok(v):
        raise ControllerConfigError(f"{src}.{k} = {_show(v)}: must be a positive number {GAIN_RANGE}")
    return float(v)


def _show(v) -> str:
    from qrm_toolchain.formats.validation import show
    return show(v)


def check_options(opts: ControllerOptions, n_shape: int, src: str = "controller") -> ControllerOptions:
    """The one check of controller options, however they were built (a mission's
    [controller] table, ControllerOptions passed to simulate, a sweep's controllers):
    every gain positive and finite with one entry per shape coordinate (K_s_bar and
    eps2 may be None, the inertia-scaled defaults still to resolve), known choices and
    boolean flags.  The wording is parse_controller's."""
    if not isinstance(opts, ControllerOptions):
        raise ControllerConfigError(f"{src} = {_show(opts)}: must be runtime.control.controller.ControllerOptions")
    g = opts.gains
    if not isinstance(g, Gains):
        raise ControllerConfigError(f"{src}.gains = {_show(g)}: must be runtime.control.controller.Gains")
    for k, n in (("K_l_bar", 3), ("lambda_l", 3), ("K_s_bar", n_shape), ("lambda_s", n_shape)):
        v = getattr(g, k)
        if not (k == "K_s_bar" and v is None):
            _gain_vector(src, k, v, n)
    for k in _SCALAR_KEYS:
        v = getattr(g, k)
        if not (k == "eps2" and v is None):
            _gain_scalar(src, k, v)
    for k, choices in _OPTIONS.items():
        if getattr(opts, k) not in choices:
            raise ControllerConfigError(f"{src}.{k} = {_show(getattr(opts, k))}: must be one of {', '.join(choices)}")
    for k in _FLAGS:
        if not isinstance(getattr(opts, k), (bool, np.bool_)):
            raise ControllerConfigError(f"{src}.{k} = {_show(getattr(opts, k))}: must be true or false")
    return opts


def resolve_gains(opts: ControllerOptions, S: System, p) -> ControllerOptions:
    """Fill in the inertia-scaled defaults of Gains.for_arm for model S with parameters
    p: K_s = JOINT_RATE M_S[i, i](0) per joint, eps2 = min(1, smallest such K_s) (so that
    K_s_bar = K_s - eps2/2 >= K_s/2 > 0, Theorem 1), attitude K_s_bar from Table I."""
    g = opts.gains
    if g.resolved:
        return opts
    M = np.asarray(S.functions["shape_mass_matrix"](np.zeros(S.ns), np.asarray(p, dtype=float)))
    k_joint = JOINT_RATE * np.diag(M)[3:]
    eps2 = g.eps2 if g.eps2 is not None else float(min(1.0, k_joint.min(initial=1.0)))
    ks = g.K_s_bar
    if ks is None:
        ks = ATTITUDE_K_S + tuple(float(max(k - eps2 / 2.0, k / 2.0)) for k in k_joint)
    return replace(opts, gains=replace(g, K_s_bar=tuple(ks), eps2=eps2))


def check_gains_fit(gains: Gains, S: System, src: str = "controller") -> None:
    """The shape gains have one entry per shape coordinate of the model."""
    if not gains.resolved:
        raise ControllerConfigError(f"{src}: the shape gains are unresolved (runtime.control.controller.resolve_gains)")
    for k in ("K_s_bar", "lambda_s"):
        v = getattr(gains, k)
        if len(v) != S.ns:
            raise ControllerConfigError(
                f"{src}.{k} = {list(v)!r}: must be a list of {S.ns} positive numbers for model "
                f"{S.name!r} (roll, pitch, yaw, {', '.join(S.joint_names)})")


def check_gain_conditions(gains: Gains, p, S: System) -> dict:
    """The theorem's gain conditions, evaluated (§III-C, Claim 1).

    Locked part: V_l' <= -(lambda_min(K_l) - 1/(2 eps1)) |S_l|^2 - (gamma_l - eps1/2) |tau~|^2.
    Shape part adds +|N|^2 |tau~|^2 / (2 eps2); the composite V' is negative definite
    iff gamma_bar = gamma_l - eps1/2 > |N|^2/(2 eps2).  The paper writes
    (gamma_bar - |N|^2)/(2 eps2); we check the inequality the algebra gives, with a
    constant bound on |N|^2 from the chain's geometry (``locked_map_bound``: Claim 1's
    5 m1^2 l^2 / (4 m^2) for the paper's arm).
    """
    p = np.asarray(p, dtype=float)
    m = float(S.mass(p))
    n2 = locked_map_bound(S, p)
    gbar = gains.gamma_l - gains.eps1 / 2.0
    gamma = gbar - n2 / (2 * gains.eps2)
    # V = 1/2 m |S_l|^2 + 1/2 |tau~|^2 + 1/2 S_s^T M_S S_s: the decay rate carries the
    # weights m and lambda_max(M_S) (docs/paper-errata.md item 10), sampled over zeta.
    ms_max = _max_shape_inertia(S, tuple(p))
    rate = 2.0 * min(min(gains.K_l_bar) / m, min(gains.K_s_bar) / ms_max, gamma)
    return {
        "N_norm_sq_bound": n2,
        "gamma_bar": gbar,
        "gamma_l > eps1/2": bool(gains.gamma_l > gains.eps1 / 2.0),
        "gamma_bar > |N|^2/(2 eps2)": bool(gbar > n2 / (2.0 * gains.eps2)),
        "K_l - I/(2 eps1) > 0": bool(min(gains.K_l) - 1 / (2 * gains.eps1) > 0),
        "K_s - eps2/2 I > 0": bool(min(gains.K_s) - gains.eps2 / 2 > 0),
        "Gamma, paper's formula 2 min(Kbar_l, Kbar_s, gamma) (1/s)":
            2.0 * min(min(gains.K_l_bar), min(gains.K_s_bar), gamma),
        "lambda_max(M_S), max over 512 sampled zeta": ms_max,
        "Gamma with the weights of V, 2 min(Kbar_l/m, Kbar_s/lambda_max(M_S), gamma) (1/s)": rate,
    }


def locked_map_bound(S: System, p) -> float:
    """A bound on |N|_F^2 >= |N|_2^2 for every shape, from the chain's lengths and masses.

    N's columns are the derivatives of the CoM offset (1/m) sum_i m_i r_i(zeta) from the
    quadrotor's CoM.  An attitude column is a unit axis crossed with that offset, so
    it is at most rho = (1/m) sum_i m_i D_i, D_i bounding |r_i| by the triangle inequality
    along the chain (mount, joint origins, link CoM); joint j's column is
    (1/m) sum_{i after j} m_i a_j x (r_i - o_j), at most (1/m) sum_i m_i d_ij with d_ij the
    chain length from joint j to link i's CoM.  |N|_F^2 <= 3 rho^2 + sum_j (...)^2.
    For the paper's arm (mount 0, CoM at l/2 on the axis of theta1) this is Claim 1's
    5 m1^2 l^2 / (4 m^2), attained at the gimbal lock."""
    geo = S.layout["geometry"]
    L = float(p[S.layout["param_index"]["l"]])
    m = float(S.mass(p))
    hop = [np.linalg.norm(geo["mount"])] + [np.linalg.norm(o) for o in geo["origins"]]
    links = [(j, np.linalg.norm(c), float(p[S.mass_index[k + 1]]) / m)
             for k, (j, c) in enumerate(zip(geo["links_on"], geo["coms"]))]
    rho = sum(w * (sum(hop[:j + 1]) + c) for j, c, w in links) * L
    cols = [sum(w * (sum(hop[jj + 1:j + 1]) + c) for j, c, w in links if j >= jj) * L
            for jj in range(S.n_joints)]
    return float(3.0 * rho ** 2 + sum(c ** 2 for c in cols))


@lru_cache(maxsize=SAMPLED_CACHE)
def _max_shape_inertia(S: System, p: tuple) -> float:
    """Largest eigenvalue of M_S over the sampled shapes (a sampled bound)."""
    return float(np.linalg.eigvalsh(sampled_shape_mass(S, p)).max())


SHAPE_SAMPLES = 512


@lru_cache(maxsize=SAMPLED_CACHE)
def sampled_shape_mass(S: System, p: tuple) -> np.ndarray:
    """M_S at SHAPE_SAMPLES seeded random shapes (pitch kept off the Euler singularity),
    (samples, ns, ns), read-only: the sampled bounds of the gain conditions and of
    etd4's stiff axes."""
    zeta = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(SHAPE_SAMPLES, S.ns))
    zeta[:, 1] = np.clip(zeta[:, 1], -1.5, 1.5)
    F = S.functions["shape_mass_matrix"].map(SHAPE_SAMPLES)
    Ms = np.asarray(F(zeta.T, np.asarray(p, dtype=float))).reshape(S.ns, SHAPE_SAMPLES, S.ns).transpose(1, 0, 2)
    Ms.flags.writeable = False
    return Ms


# --------------------------------------------------------------------------- kinematics
def _attitude_argument(S: System, phi):
    return ca.vertcat(phi, ca.SX.zeros(S.n_joints))


def rotation_zyx(S: System, phi):
    """R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r): the generated ``attitude`` (Appendix A)."""
    return S.functions["attitude"](_attitude_argument(S, phi))


def euler_rate_map(S: System, phi):
    """T(Phi), body angular velocity = T(Phi) Phi': the generated ``euler_rate_map``
    (the Jacobian in Phi' of vee(R0^T R0'), derived in derive/kinematics.py)."""
    return S.functions["euler_rate_map"](_attitude_argument(S, phi))


def desired_roll_pitch(u, yaw, floor=None):
    """Paper eqs. (pitch desired), (roll desired): invert R0 e3 = u/|u| at a given yaw.
    atan2 equals the paper's atan for <u, e3> > 0.  The formulas are undefined for
    <u, e3> <= 0 (a commanded downward acceleration above g would flip the vehicle
    through the Euler singularity): with ``floor`` the vertical component is taken as
    max(<u, e3>, floor) -- the thrust axis stays in the upper half-space."""
    uz = u[2] if floor is None else ca.fmax(u[2], floor)
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    pitch = ca.atan2(cy * u[0] + sy * u[1], uz)
    roll = ca.atan2(ca.cos(pitch) * (sy * u[0] - cy * u[1]), uz)
    return ca.vertcat(roll, pitch)


def mixer_matrix(a: float, b: float, arm: float) -> np.ndarray:
    """Remark 2: [u_t; tau_b] = A [w1^2 .. w4^2]."""
    return np.array([[a, a, a, a],
                     [a * arm, 0.0, -a * arm, 0.0],
                     [0.0, -a * arm, 0.0, a * arm],
                     [b, -b, b, -b]])


# --------------------------------------------------------------------------- the law
def _locked_pieces(S: System, x1, x2, z, phi, refs, p, opts: ControllerOptions):
    """u_ct, tau_hat, the applied locked force u_t R0 e3, z' and the model's x2'.

    refs = [x1d, x1d', x1d'', ...] (3-vectors).  Returns SX expressions."""
    g = opts.gains
    m = S.mass(p)
    grav = S.gravity(p)
    lam = _diag(g.lambda_l)
    Kl = _diag(g.K_l)
    x1d, x1dd, x1ddd = refs[0], refs[1], refs[2]
    e1 = x1 - x1d
    e2 = x2 - x1dd
    S_l = e2 + lam @ e1
    # Without the observer (and for the PD law) this is the gravity-compensated PD
    # u_ct = m g e3 + m x1d'' - (K_l + m lambda_l) e' - K_l lambda_l e.
    tau_hat = z + g.gamma_l * m * S_l if has_observer(opts) else ca.SX.zeros(3)
    u_ct = m * grav * E3 - tau_hat + m * x1ddd - m * (lam @ e2) - Kl @ S_l
    r3 = rotation_zyx(S, phi)[:, 2]
    u_t = ca.dot(u_ct, r3)
    tau_L = u_t * r3
    zdot = observer_rate(S, tau_L, tau_hat, e2, x1ddd, p, opts)
    x2dot = (tau_L + tau_hat) / m - grav * E3        # the controller's model, tau_d -> tau_hat
    return dict(u_ct=u_ct, tau_hat=tau_hat, S_l=S_l, u_t=u_t, tau_L=tau_L, zdot=zdot, x2dot=x2dot,
                e2=e2, x1dd=x1ddd, r3=r3)


def has_observer(opts: ControllerOptions) -> bool:
    return opts.observer and opts.law == "ndobc"


def observer_rate(S: System, tau_L, tau_hat, e2, x1dd, p, opts: ControllerOptions):
    """z' = -gamma (tau_L - m g e3 - m x1d'' + tau_hat + m lambda_l e_x1') (eq. OB dynamics),
    fed with the locked force tau_L actually applied (after saturation, if any)."""
    if not has_observer(opts):
        return ca.SX.zeros(3)
    g = opts.gains
    m = S.mass(p)
    lam = _diag(g.lambda_l)
    return -g.gamma_l * (tau_L - m * S.gravity(p) * E3 - m * x1dd + tau_hat + m * (lam @ e2))


def _uct_derivatives(S: System, opts: ControllerOptions):
    """A Function (x1, x2, z, phi, phid, R[5]) -> u_ct, u_ct', u_ct'' by forward AD along
    the controller's model of the closed loop (no finite differences, no filter)."""
    x1, x2, z, phi, phid = (ca.SX.sym(n, 3) for n in ("x1", "x2", "z", "phi", "phid"))
    R = [ca.SX.sym(f"r{k}", 3) for k in range(ORDERS)]   # x1d and its derivatives 1..4
    P = ca.SX.sym("p", S.n_params)
    extra = []
    if opts.gains.symbolic:      # the gains become this Function's input too
        G, Gv = symbolic_gains(S.ns)
        opts, extra = replace(opts, gains=G), [Gv]
    L = _locked_pieces(S, x1, x2, z, phi, R, P, opts)
    var = ca.vertcat(x1, x2, z, phi, *R[:4])
    direction = ca.vertcat(x2, L["x2dot"], L["zdot"], phid, *R[1:ORDERS])
    u1 = ca.jtimes(L["u_ct"], var, direction)
    # u_ct' depends on the attitude (through x2', z') but not on its rate: the
    # second derivative needs no angular acceleration.  Checked, not assumed.
    if ca.depends_on(u1, phid):
        raise AssertionError("u_ct' depends on the attitude rate: u_ct'' would need Phi''")
    u2 = ca.jtimes(u1, var, direction)
    return ca.Function("uct_derivatives", [x1, x2, z, phi, phid, ca.vertcat(*R), P, *extra], [L["u_ct"], u1, u2])


def _roll_pitch_derivatives():
    """(u, yaw, u', yaw', u'', yaw'', floor) -> (roll, pitch) and its first two time
    derivatives (floor: the vertical floor of desired_roll_pitch)."""
    v, v1, v2 = ca.SX.sym("v", 4), ca.SX.sym("v1", 4), ca.SX.sym("v2", 4)
    floor = ca.SX.sym("floor")
    h = desired_roll_pitch(v[0:3], v[3], floor)
    h1 = ca.jtimes(h, v, v1)
    h2 = ca.jtimes(h1, ca.vertcat(v, v1), ca.vertcat(v1, v2))
    return ca.Function("roll_pitch_derivatives", [v, v1, v2, floor], [h, h1, h2])


def joint_torque_limits(actuators, joint_torque=None) -> tuple | None:
    """The per-joint torque limits a loop is built with, or None where every joint has the
    [actuators] max_joint_torque: such a loop keeps the scalar bound (the same graph, hence
    the same compiled library and cache key, as before joints had their own efforts)."""
    if joint_torque is None or actuators is None:
        return None
    tmax = tuple(float(t) for t in joint_torque)
    return None if all(t == actuators.max_joint_torque for t in tmax) else tmax


def control_law(S: System, q, qd, z, ref, p, opts: ControllerOptions, actuators=None,
                rotor_command: bool = False, joint_torque=None) -> dict:
    """The whole controller as SX expressions of the measured state.

    q, qd: generalized coordinates and velocities (nq); z: observer state (3);
    ref: [x1d, x1d', x1d'', x1d''', x1d''''] (15, CoM reference and derivatives)
         followed by the references of S.reference_names (yaw and every joint), orders
         0, 1, 2 (3 (1 + n));
    p: the controller's model parameters (may differ from the plant's).
    opts.law = "ndobc": eqs. ps_locked_ctrl, error estimation, OB dynamics, ps_shape_ctrl;
    "pd": the baseline of docs/robustness.md (same locked PD and attitude generation,
    tau_S = -K_s S_s without model terms, no observer).
    Returns tau (nq, the generalized force the vehicle applies), zdot and logged signals.
    rotor_command: the rotors are the plant's (runtime.plant.options): the rotor-speed command
    is clipped to [0, max_rotor_speed] whatever opts.saturation says (the joints only with
    it), and the observer is fed the commanded, clipped locked force.
    joint_torque: one torque limit per joint (formats Model.joint_torque_limits); None:
    actuators.max_joint_torque on every joint.
    """
    F = S.functions
    nr = 1 + S.n_joints
    zeta, zeta_dot = q[3:], qd[3:]
    phi, phid = q[3:6], qd[3:6]
    x1 = F["system_com"](q, p)
    x2 = F["system_com_jacobian"](q, p) @ qd
    R = [ref[3 * k:3 * k + 3] for k in range(ORDERS)]
    sd = [ref[COM_COLUMNS + nr * k:COM_COLUMNS + nr * (k + 1)] for k in range(3)]   # yaw, joints: orders 0..2

    L = _locked_pieces(S, x1, x2, z, phi, R, p, opts)
    gains_in = [gain_vector(opts.gains)] if opts.gains.symbolic else []
    u_ct, u1, u2 = _uct_derivatives(S, opts)(x1, x2, z, phi, phid, ref[0:COM_COLUMNS], p, *gains_in)
    N = F["locked_map"](zeta, p)
    floor = MIN_VERTICAL_FRACTION * S.mass(p) * S.gravity(p)

    yaw, yaw1 = (q[YAW], qd[YAW]) if opts.yaw == "measured" else (sd[0][0], sd[1][0])
    hfun = _roll_pitch_derivatives()
    rp, rp1, _ = hfun(ca.vertcat(u_ct, yaw), ca.vertcat(u1, yaw1), ca.SX.zeros(4), floor)
    if opts.attitude_derivatives == "none":
        rp1 = ca.SX.zeros(2)
    y1d = ca.vertcat(rp, sd[0])
    y1d_dot = ca.vertcat(rp1, sd[1])
    e_y1 = zeta - y1d
    e_y1dot = zeta_dot - y1d_dot
    lam_s = _diag(opts.gains.lambda_s)
    K_s = _diag(opts.gains.K_s)
    S_s = e_y1dot + lam_s @ e_y1
    if opts.law == "pd":
        y1d_ddot = ca.vertcat(ca.SX.zeros(2), sd[2])
        tau_S = -K_s @ S_s
    else:
        tau_S, y1d_ddot = _shape_law(S, zeta, zeta_dot, e_y1, e_y1dot, S_s, y1d_dot, N, L, p, opts,
                                     lambda yaw2: hfun(ca.vertcat(u_ct, yaw), ca.vertcat(u1, yaw1),
                                                       ca.vertcat(u2, yaw2), floor)[2], sd)
    V = _vehicle(S, L, tau_S, N, phi, p, opts, actuators, rotor_command, joint_torque)
    limits = ca.vertcat(V.pop("rotors_saturated"), V.pop("joints_saturated"), u_ct[2] < floor)
    return dict(V, u_ct=u_ct, tau_hat=L["tau_hat"], tau_S=tau_S,
                zeta_ref=y1d, zeta_ref_dot=y1d_dot, zeta_ref_ddot=y1d_ddot,
                NT_tau_hat=N.T @ L["tau_hat"], eta_qm=x1, eta_qm_dot=x2, S_l=L["S_l"], S_s=S_s,
                limits=limits)


def _shape_law(S: System, zeta, zeta_dot, e_y1, e_y1dot, S_s, y1d_dot, N, L, p, opts, rp2_of_yaw2, sd):
    """tau_S = C_S(-lambda_s e_y1 + y1d') - N^T tau_hat + M_S y1d'' - M_S lambda_s e_y1'
    - K_s S_s (eq. ps_shape_ctrl) and y1d''."""
    M_S = S.functions["shape_mass_matrix"](zeta, p)
    C_S = coriolis_products(S, zeta, zeta_dot, p, N)
    lam_s = _diag(opts.gains.lambda_s)
    K_s = _diag(opts.gains.K_s)
    # tau_S without its M_S y1d'' feed-forward (that term is added below).
    tau_S0 = C_S(-lam_s @ e_y1 + y1d_dot) - N.T @ L["tau_hat"] - M_S @ (lam_s @ e_y1dot) - K_s @ S_s
    if opts.attitude_derivatives == "none":
        rp2 = ca.SX.zeros(2)
    else:
        yaw2 = (_yaw_acceleration(M_S, C_S, N, tau_S0, zeta_dot, L["tau_hat"], sd[2][0])
                if opts.yaw == "measured" else sd[2][0])
        rp2 = rp2_of_yaw2(yaw2)
    y1d_ddot = ca.vertcat(rp2, sd[2])
    return tau_S0 + M_S @ y1d_ddot, y1d_ddot


def _vehicle(S: System, L, tau_S, N, phi, p, opts, actuators, rotor_command: bool = False,
             joint_torque=None) -> dict:
    """Commanded thrust along R0 e3 and shape inputs -> what the vehicle applies (tau_bar,
    §II-D; Remark 2's mixer).  With opts.saturation the rotor speeds are clipped to
    [0, max_rotor_speed] and each joint torque to +- its limit (joint_torque, else
    max_joint_torque); the applied thrust and body torque are recomputed from the
    clipped rotor speeds, and the observer is fed the applied locked force.  The limit
    counters are computed either way.
    rotor_command: the rotor speeds are clipped (rotor dynamics in the plant), the joint
    torques only with opts.saturation."""
    u_t, r3 = L["u_t"], L["r3"]
    u_shape = tau_S - N.T @ L["tau_L"]             # [u_Phi; u_Theta] commanded
    T = euler_rate_map(S, phi)
    tau_b = ca.solve(T.T, u_shape[0:3])            # u_Phi = T(Phi)^T tau_b
    u_theta = u_shape[3:]
    if actuators is None:
        if opts.saturation or rotor_command:
            what = "saturation = true" if opts.saturation else "rotor dynamics ([rotors])"
            raise ControllerConfigError(f"{what}: needs the model file's [actuators] limits")
        tau = ca.vertcat(L["tau_L"], u_shape)
        return dict(tau=tau, zdot=L["zdot"], u_t=u_t, tau_b=tau_b,
                    rotors_saturated=0, joints_saturated=0)
    A = mixer_matrix(actuators.thrust_coefficient, actuators.drag_coefficient, actuators.rotor_arm)
    w2 = ca.DM(np.linalg.inv(A)) @ ca.vertcat(u_t, tau_b)
    w2max = actuators.max_rotor_speed ** 2
    per_joint = joint_torque_limits(actuators, joint_torque)
    tmax = actuators.max_joint_torque if per_joint is None else ca.DM(per_joint)
    rotors = ca.sum1((w2 > w2max) + (w2 < 0))
    joints = ca.sum1(ca.fabs(u_theta) > tmax)
    if not (opts.saturation or rotor_command):
        return dict(tau=ca.vertcat(L["tau_L"], u_shape), zdot=L["zdot"], u_t=u_t, tau_b=tau_b,
                    rotor_speed_sq=w2, rotors_saturated=rotors, joints_saturated=joints)
    w2 = ca.fmin(ca.fmax(w2, 0), w2max)
    ub = ca.DM(A) @ w2
    u_t, tau_b = ub[0], ub[1:4]
    tau_L = u_t * r3
    if opts.saturation:
        u_theta = ca.fmin(ca.fmax(u_theta, -tmax), tmax)
    tau = ca.vertcat(tau_L, T.T @ tau_b, u_theta)
    zdot = observer_rate(S, tau_L, L["tau_hat"], L["e2"], L["x1dd"], p, opts)
    return dict(tau=tau, zdot=zdot, u_t=u_t, tau_b=tau_b, rotor_speed_sq=w2,
                rotors_saturated=rotors, joints_saturated=joints)



def coriolis_products(S: System, zeta, a, p, N):
    """v -> C_S(zeta, a) v for the shape law's two products (a = zeta'), in the cheaper of
    two exact forms for this model (``_coriolis_form``):

      * "matrix": the generated Christoffel matrix C_S(zeta, a) (eq. bar_C) times v;
      * "polarization": C_S(zeta, a) v is symmetric bilinear in (a, v) (Christoffel
        symbols), so C_S(a) v = [Q(a + v) - Q(a - v)] / 4 with Q(v) = C_S(v) v, and
        Q(v) = [B^T h(q, B nu)]_shape for nu = (0, v) (lemma B^T(M B' + C B) =
        blockdiag(0, C_S); the M B' term's shape rows cancel since M12 = -m N, and B^T G
        has no shape rows): the generated bias at q' = [N v; v].  Three bias evaluations
        instead of the 9 x 9 Christoffel matrix: 3.9k against 13.1k SX instructions on
        the 6-joint arm (equal to 5e-15 relative, tests/test_controller.py).
    The product with a itself (the yaw-acceleration prediction's C_S zeta') is Q(a)."""
    return _products(S, _coriolis_form(S), zeta, a, p, N)


def _products(S: System, form: str, zeta, a, p, N):
    F = S.functions
    if form == "matrix":
        C = F["shape_coriolis_matrix"](zeta, a, p)
        return lambda v: C @ v
    q = ca.vertcat(ca.SX.zeros(3), zeta)

    def Q(v):
        h = F["bias"](q, ca.vertcat(N @ v, v), p)
        return N.T @ h[0:3] + h[3:]
    Qa = Q(a)
    return lambda v: Qa if v is a else 0.25 * (Q(a + v) - Q(a - v))


@cache
def _coriolis_form(S: System) -> str:
    """"matrix" or "polarization", whichever takes fewer SX instructions for the shape
    law's two products on this model (paper's arm: 1109 against 1154; 3-joint arm 2544
    against 2046; 6-joint 13054 against 3879)."""
    n = S.ns
    zeta, a, b = ca.SX.sym("zeta", n), ca.SX.sym("a", n), ca.SX.sym("b", n)
    p = ca.SX.sym("p", S.n_params)
    N = S.functions["locked_map"](zeta, p)
    cost = {}
    for form in ("matrix", "polarization"):
        prod = _products(S, form, zeta, a, p, N)
        outs = ca.vertcat(prod(b), prod(a), ca.vec(N))
        cost[form] = ca.Function("c", [zeta, a, b, p], [ca.cse(outs)]).n_instructions()
    return min(cost, key=cost.get)


def _yaw_acceleration(M_S, C_S, N, tau_S0, zeta_dot, tau_hat, yaw_d_ddot):
    """The measured yaw's acceleration, predicted by the controller's shape model.

    With tau_S = tau_S0 + M_S y1d'' the shape dynamics M_S zeta'' + C_S zeta' =
    tau_S + N^T tau_dL give zeta'' = M_S^-1 (tau_S0 + N^T tau_dL - C_S zeta') + y1d''.
    y1d'' enters zeta'' only through itself, so the yaw row of y1d'' is the reference
    yaw's psi_d'' and no loop through the roll/pitch rows arises; tau_dL -> tau_hat."""
    w = ca.solve(M_S, tau_S0 + N.T @ tau_hat - C_S(zeta_dot))
    return w[2] + yaw_d_ddot
