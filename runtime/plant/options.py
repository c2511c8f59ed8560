"""Options of the plant beyond the paper's model: rotor dynamics, body drag, wind
(issue 12, item 3).  Mission tables ``[rotors]``, ``[drag]``, ``[wind]``; all absent by
default, and then the compiled closed loop is exactly the one without them (same graph,
same library, bit-identical results).  docs/robustness.md ("Rotor dynamics, drag and wind").

Rotors  ``[rotors] time_constant = tau_m`` (s), ``initial = "command" | "hover"``.
        Four rotor-speed states w after the observer's z, w' = (w_cmd - w) / tau_m, with
        w_cmd = sqrt(clip(A^-1 [u_t; tau_b], 0, w_max^2)) (Remark 2's mixer A and w_max from
        the model file's [actuators]).  The vehicle applies [u_t; tau_b] = A w^2 from the
        *lagged* speeds: the generalized force u_t R0 e3 on the locked coordinates and
        T(Phi)^T tau_b on the attitude rows (R0, T at the true attitude); the joints get their
        torques as commanded (clipped with saturation = true).  The observer is fed the
        *commanded* locked force, A w_cmd^2 along R0 e3 (the controller does not measure
        rotor speeds), so it lumps the lag's thrust error into its estimate.  w(0): the
        command at the initial state ("command", default: a vanishing tau_m is the ideal
        rotor from the first instant) or the hover speeds sqrt(m g / (4 a)) ("hover").
        w stays in [0, w_max] (a first-order lag of a command in that range).
Drag    ``[drag] linear = [3]`` (N s/m), ``quadratic = [3]`` (N s^2/m^2), body axes: with the
        air-relative velocity of the quadrotor's CoM in body axes v_b = R0^T (eta0' - v_wind),
        F_b = -(D1 v_b + D2 |v_b| v_b) (per axis), F = R0 F_b.  It acts at eta0 = q[0:3], so its
        generalized force is [F; 0]: it adds to the locked disturbance tau_dL (both plants).
        The arm has no drag.
Wind    ``[wind] velocity = [3]`` (m/s, world), ``gust = sigma`` (m/s per axis),
        ``gust_time_constant = Tc`` (s), ``gust_seed``: v_wind(t) = velocity + the first-order
        Dryden process of runtime.plant.disturbances.DrydenGust, as a velocity (not a force).
        Needs [drag].  Sampled on the loop's signal grid into three columns after the noise
        columns of the disturbance row.

Payload ``[payload] mass = m_p`` (kg), ``intervals = [[t_pick, t_drop], ...]`` (s): a point mass
        rigidly at the end effector while t_pick <= t < t_drop (coupled plant only).  Its
        kinetic energy 1/2 m_p |J_ee q'|^2 and potential m_p g e3 . eta_ee add m_p J_ee^T J_ee
        to M and m_p J_ee^T (J_ee' q' + g e3) to the bias (``payload_terms``: the generated
        end_effector_jacobian, J_ee' q' by CasADi AD along q'), so the plant's parameters
        switch at those instants with no re-derivation; q, q' carry across (the object is
        taken at rest relative to the end effector).  The controller keeps its nominal model:
        the observer absorbs the weight.  m_p(t) is a column of the disturbance row, after
        the wind's; switches on the step grid are exact.

What the compiled graph contains depends only on ``Features`` (rotors on, drag on); the
values (tau_m, the six drag coefficients) are appended to the plant's parameter vector pp
and the wind samples to the disturbance rows, so that a sweep varies them without a
recompile.  Sizes: state model.nx + ROTORS, disturbance row model.ndist + WIND, pp model.n_params +
1 + 6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from qrm_toolchain.formats import validation as V
from qrm_toolchain.runtime.control.frames import euler_rate_map, rotation_zyx
from qrm_toolchain.runtime.control.mixer import mixer_matrix
from qrm_toolchain.runtime.plant import disturbances as dist_mod

if TYPE_CHECKING:
    from qrm_toolchain.runtime.model.qrm_model import QRMModel

ROTORS = 4  # rotor-speed states: Remark 2's quadrotor
WIND = 3  # wind-velocity columns of a disturbance row
PAYLOAD = 1  # the payload-mass column of a disturbance row
MAX_PAYLOAD = 100.0  # kg
AXES = ("x", "y", "z")
ROTOR_PARAMS = ("rotor_time_constant",)
DRAG_PARAMS = (*(f"drag_linear_{a}" for a in AXES), *(f"drag_quadratic_{a}" for a in AXES))
ROTOR_INITIAL = ("command", "hover")
MAX_TIME_CONSTANT = 1.0  # s
MAX_DRAG = 100.0  # N s/m, N s^2/m^2
MAX_WIND = 100.0  # m/s


@dataclass(frozen=True)
class Features:
    """What the compiled closed loop contains (its cache key); values are run-time inputs."""

    rotors: bool = False
    drag: bool = False
    payload: bool = False

    @property
    def any(self) -> bool:
        return self.rotors or self.drag or self.payload


NONE = Features()


@dataclass(frozen=True)
class PlantOptions:
    """Rotor lag, body drag and wind of a mission (all off by default)."""

    rotor_time_constant: float | None = None  # s; None: ideal rotors (the paper's)
    rotor_initial: str = "command"
    drag_linear: tuple | None = None  # N s/m, body axes; None: no drag
    drag_quadratic: tuple = (0.0, 0.0, 0.0)  # N s^2/m^2, body axes
    wind: tuple = (0.0, 0.0, 0.0)  # m/s, world, constant part
    gust: float = 0.0  # m/s, Dryden sigma per axis
    gust_time_constant: float = 1.0  # s
    gust_seed: tuple = (0,)
    payload_mass: float | None = None  # kg, a point mass at the end effector; None: none
    payload_intervals: tuple = ()  # ((t_pick, t_drop), ...), s

    @property
    def features(self) -> Features:
        return Features(
            rotors=self.rotor_time_constant is not None,
            drag=self.drag_linear is not None,
            payload=self.payload_mass is not None,
        )

    def payload_at(self, t) -> np.ndarray:
        """m_p(t): the payload's mass while attached, else 0, (n,) kg."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        on = np.zeros(t.size, dtype=bool)
        for a, b in self.payload_intervals:
            on |= (t >= a) & (t < b)
        return np.where(on, float(self.payload_mass or 0.0), 0.0)

    def parameters(self) -> np.ndarray:
        """The values appended to the plant's parameter vector (plant_param_names order)."""
        f, out = self.features, []
        if f.rotors:
            out.append(self.rotor_time_constant)
        if f.drag:
            out += [*self.drag_linear, *self.drag_quadratic]
        return np.array(out, dtype=float)

    @property
    def wind_constant(self) -> bool:
        return not self.gust

    def wind_at(self, t) -> np.ndarray:
        """v_wind at times t, (n, 3) m/s."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = np.broadcast_to(np.asarray(self.wind, float), (t.size, WIND))
        if self.gust:
            w = w + dist_mod.DrydenGust((self.gust,) * WIND, self.gust_time_constant, self.gust_seed)(t)
        return np.ascontiguousarray(w)


OFF = PlantOptions()


# --------------------------------------------------------------------------- sizes
def state_width(model: QRMModel, features: Features) -> int:
    return model.nx + (ROTORS if features.rotors else 0)


def dist_width(model: QRMModel, features: Features) -> int:
    return model.ndist + (WIND if features.drag else 0) + (PAYLOAD if features.payload else 0)


def payload_column(model: QRMModel, features: Features) -> int:
    """The disturbance-row column of m_p(t) (after the wind's)."""
    return model.ndist + (WIND if features.drag else 0)


def plant_param_names(model: QRMModel, features: Features) -> tuple:
    return (*model.param_names, *(ROTOR_PARAMS if features.rotors else ()), *(DRAG_PARAMS if features.drag else ()))


def rotor_state_slice(model: QRMModel) -> slice:
    return slice(model.nx, model.nx + ROTORS)


def time_constant_index(model: QRMModel) -> int:
    return model.n_params


def drag_param_index(model: QRMModel, features: Features) -> int:
    return model.n_params + (len(ROTOR_PARAMS) if features.rotors else 0)


def extra_log_fields(features: Features) -> tuple:
    """Log fields appended (after the standard ones) when the options are on."""
    out = ()
    if features.rotors:
        out += (("rotor_speed_cmd", ROTORS),)
    if features.drag:
        out += (("drag_force", 3), ("wind", WIND))
    if features.payload:
        out += (("payload_mass", PAYLOAD),)
    return out


# --------------------------------------------------------------------------- the models
def drag_force(R, eta0_dot, wind, linear, quadratic):
    """F = R0 F_b, F_b = -(D1 v_b + D2 |v_b| v_b), v_b = R0^T (eta0' - v_wind) (SX or numbers)."""
    vb = R.T @ (eta0_dot - wind)
    fb = -(linear * vb + quadratic * ca.fabs(vb) * vb)
    return R @ fb


def rotor_plant(model: QRMModel, q, w, w2_cmd, tau_cmd, actuators, tau_m):
    """(applied generalized force, w', applied [u_t; tau_b]) of the rotor-speed state w:
    [u_t; tau_b] = A w^2 along the true attitude (u_t R0 e3; T(Phi)^T tau_b), the joints'
    torques from tau_cmd; w' = (sqrt(w2_cmd) - w) / tau_m (w2_cmd already clipped)."""
    A = ca.DM(mixer_matrix(actuators.thrust_coefficient, actuators.drag_coefficient, actuators.rotor_arm))
    ub = A @ (w * w)
    phi = q[3:6]
    joints = tau_cmd[model.nq - model.n_joints :]
    tau = ca.vertcat(ub[0] * rotation_zyx(model, phi)[:, 2], euler_rate_map(model, phi).T @ ub[1:4], joints)
    return tau, (ca.sqrt(w2_cmd) - w) / tau_m, ub


def hover_rotor_speeds(mass: float, gravity: float, actuators) -> np.ndarray:
    """sqrt(m g / (4 a)) on every rotor."""
    return np.full(ROTORS, math.sqrt(mass * gravity / (ROTORS * actuators.thrust_coefficient)))


# --------------------------------------------------------------------------- parsing
def parse(data: dict, src: str, error_cls) -> PlantOptions:
    """The [rotors], [drag], [wind] tables of a decoded mission file (one-line errors)."""
    fail = partial(V.fail, error_cls, src)
    keys = partial(V.check_keys, error_cls, src, missing=None, top="")
    num = partial(V.number, error_cls, src, terse=True)
    kw = {}
    if "rotors" in data:
        r = data["rotors"]
        keys("rotors", r, ("time_constant",), ("initial",))
        kw["rotor_time_constant"] = num(
            "rotors.time_constant", r["time_constant"], lo=0.0, lo_open=True, hi=MAX_TIME_CONSTANT
        )
        ini = r.get("initial", "command")
        if ini not in ROTOR_INITIAL:
            fail("rotors.initial", ini, f"must be one of {', '.join(ROTOR_INITIAL)}")
        kw["rotor_initial"] = ini
    if "drag" in data:
        d = data["drag"]
        keys("drag", d, (), ("linear", "quadratic"))
        if not d:
            fail("drag", d, "must give linear and/or quadratic (3 body-axis coefficients each)")
        for k, unit in (("linear", "N s/m"), ("quadratic", "N s^2/m^2")):
            v = d.get(k, [0.0, 0.0, 0.0])
            if not isinstance(v, list) or len(v) != 3:
                fail(f"drag.{k}", v, f"must be a list of 3 coefficients ({unit}, body axes x, y, z)")
            kw[f"drag_{k}"] = tuple(num(f"drag.{k}[{i}]", x, lo=0.0, hi=MAX_DRAG) for i, x in enumerate(v))
    if "wind" in data:
        w = data["wind"]
        keys("wind", w, (), ("velocity", "gust", "gust_time_constant", "gust_seed"))
        if "drag" not in data:
            fail("wind", w, "needs a [drag] table (the wind acts through the body drag)")
        if "velocity" in w:
            v = w["velocity"]
            if not isinstance(v, list) or len(v) != 3:
                fail("wind.velocity", v, "must be a list of 3 numbers (m/s, world frame)")
            kw["wind"] = tuple(num(f"wind.velocity[{i}]", x, lo=-MAX_WIND, hi=MAX_WIND) for i, x in enumerate(v))
        if "gust" in w:
            kw["gust"] = num("wind.gust", w["gust"], lo=0.0, hi=MAX_WIND)
        if "gust_time_constant" in w:
            kw["gust_time_constant"] = num(
                "wind.gust_time_constant",
                w["gust_time_constant"],
                lo=dist_mod.GUST_TIME_CONSTANT_MIN,
                hi=dist_mod.GUST_TIME_CONSTANT_MAX,
            )
        if "gust_seed" in w:
            s = w["gust_seed"]
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                fail("wind.gust_seed", s, "must be a non-negative integer")
            kw["gust_seed"] = (s,)
    if "payload" in data:
        kw |= _payload(data["payload"], fail, keys, num)
    return PlantOptions(**kw)


def check_values(po: PlantOptions, error_cls, field_name: str = "plant_options") -> PlantOptions:
    """The values of PlantOptions however they were built (a mission's tables through
    parse, or PlantOptions passed from Python, hence a sweep's draws): parse's ranges,
    one line ``<field_name>.<value> = <v>: <rule>``."""

    def bad(name, v, rule):
        raise error_cls(f"{field_name}.{name} = {V.show(v)}: {rule}")

    def real(v, lo, hi, lo_open=False):
        try:
            return V.is_real(v) and math.isfinite(float(v)) and (lo < v if lo_open else lo <= v) and v <= hi
        except OverflowError:
            return False

    tau = po.rotor_time_constant
    if tau is not None and not real(tau, 0.0, MAX_TIME_CONSTANT, lo_open=True):
        bad("rotor_time_constant", tau, f"must be in (0, {MAX_TIME_CONSTANT:g}] s")
    for name, lo, hi, unit in (
        ("drag_linear", 0.0, MAX_DRAG, ""),
        ("drag_quadratic", 0.0, MAX_DRAG, ""),
        ("wind", -MAX_WIND, MAX_WIND, " m/s"),
    ):
        v = getattr(po, name)
        if v is None and name == "drag_linear":
            continue
        if not isinstance(v, (tuple, list)) or len(v) != 3 or not all(real(x, lo, hi) for x in v):
            bad(name, v, f"must be 3 numbers in [{lo:g}, {hi:g}]{unit}")
    if not real(po.gust, 0.0, MAX_WIND):
        bad("gust", po.gust, f"must be in [0, {MAX_WIND:g}] m/s")
    if not dist_mod.gust_time_constant_ok(po.gust_time_constant):
        bad("gust_time_constant", po.gust_time_constant, dist_mod.GUST_TIME_CONSTANT_RULE)
    if po.payload_mass is not None and not real(po.payload_mass, 0.0, MAX_PAYLOAD, lo_open=True):
        bad("payload_mass", po.payload_mass, f"must be in (0, {MAX_PAYLOAD:g}] kg")
    return po


def _payload(p, fail, keys, num) -> dict:
    keys("payload", p, ("mass", "intervals"))
    mass = num("payload.mass", p["mass"], lo=0.0, lo_open=True, hi=MAX_PAYLOAD)
    iv = p["intervals"]
    if not isinstance(iv, list) or not iv:
        fail("payload.intervals", iv, "must be a non-empty list of [t_pick, t_drop] pairs (s)")
    out, last = [], -math.inf
    for i, pair in enumerate(iv):
        if not isinstance(pair, list) or len(pair) != 2:
            fail(f"payload.intervals[{i}]", pair, "must be [t_pick, t_drop] (s)")
        a, b = (num(f"payload.intervals[{i}][{k}]", x, lo=0.0) for k, x in enumerate(pair))
        if not (last <= a < b):
            fail(f"payload.intervals[{i}]", pair, "must have t_pick < t_drop, after the previous interval's drop")
        out.append((a, b))
        last = b
    return {"payload_mass": mass, "payload_intervals": tuple(out)}


def payload_terms(model: QRMModel, q, qd, mp, p):
    """(M, h) of the model with a point mass mp at the end effector: M + mp J^T J and
    h + mp J^T (J' q' + g e3), J = end_effector_jacobian(q) (generated), J' q' by AD."""
    F = model.functions
    J = F["end_effector_jacobian"](q, p)
    Jdqd = ca.jtimes(J @ qd, q, qd)
    e3 = ca.DM([0.0, 0.0, 1.0])
    M = F["mass_matrix"](q, p) + mp * (J.T @ J)
    h = F["bias"](q, qd, p) + mp * (J.T @ (Jdqd + model.gravity_acceleration(p) * e3))
    return M, h


def payload_rhs(model: QRMModel, x, tau, tau_d, p, mp):
    """The coupled plant x = [q, q'] with the payload mp attached (paper eq. (9) plus its terms)."""
    n = model.nq
    q, qd = x[0:n], x[n : 2 * n]
    M, h = payload_terms(model, q, qd, mp, p)
    qdd = ca.solve(M, tau + ca.vertcat(tau_d, ca.SX.zeros(n - 3)) - h)
    return ca.vertcat(qd, qdd)


def check_step(opts: PlantOptions, method: str, h: float, error_cls, field_name: str = "rotors.time_constant"):
    """Classical RK4 resolves the rotor lag only for steps h <= tau_m; etd4 integrates
    the lag's linear part exactly at any step."""
    tau = opts.rotor_time_constant
    if tau is not None and method == "rk4" and h > tau:
        raise error_cls(
            f"{field_name} = {tau!r}: must be >= the rk4 step dt / substeps = {h:.6g} s "
            '(or use method = "etd4", which integrates the rotor lag exactly)'
        )
