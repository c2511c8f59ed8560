"""The closed loop's integrators: a step of size h made of ``substeps`` substeps of
classical RK4 (rk4) or of Krogstad's exponential RK4 (etd4, the stiff shape rates
integrated exactly), as CasADi functions of (x, dref rows, dist rows, h, pp, pc).
Each substep reads the signal rows at its start, middle and end (runtime.simulation.loop)."""

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.options import ControllerOptions
from qrm_toolchain.runtime.control.references import ORDERS
from qrm_toolchain.runtime.control.stability import sampled_shape_mass
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.plant import options as physics


def _step_symbols(f: ca.Function, substeps: int):
    """The step's inputs, sized by the vector field f(x, dref, dist, pp, pc), and its
    2 substeps + 1 reference and disturbance rows."""
    rows = 2 * substeps + 1
    nx, nd, ndist, npp, npc = (f.size1_in(i) for i in range(5))
    # MX: the step calls the (SX) vector field as a function, emitted once, instead of
    # inlining it in every stage -- a quarter of the C source: the 6-joint loop compiles
    # in ~15 s instead of ~100 s, and the paper's loop runs ~10 % faster (i-cache).
    X = ca.MX
    x = X.sym("x", nx)
    ref = X.sym("dref", nd * rows)
    dist = X.sym("dist", ndist * rows)
    h = X.sym("h")
    pp, pc = X.sym("pp", npp), X.sym("pc", npc)
    r = [ref[nd * j : nd * (j + 1)] for j in range(rows)]
    d = [dist[ndist * j : ndist * (j + 1)] for j in range(rows)]
    return x, ref, dist, h, pp, pc, r, d


def rk4_step_function(f: ca.Function, substeps: int, name: str) -> ca.Function:
    """One step of size h made of `substeps` classical RK4 substeps; logs at the start."""
    x, ref, dist, h, pp, pc, r, d = _step_symbols(f, substeps)
    hs = h / substeps
    xs, log = x, None
    for j in range(substeps):
        a, mid, b = 2 * j, 2 * j + 1, 2 * j + 2
        k1, lg = f(xs, r[a], d[a], pp, pc)
        log = lg if log is None else log
        k2, _ = f(xs + hs / 2 * k1, r[mid], d[mid], pp, pc)
        k3, _ = f(xs + hs / 2 * k2, r[mid], d[mid], pp, pc)
        k4, _ = f(xs + hs * k3, r[b], d[b], pp, pc)
        xs = xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return _step(name, [x, ref, dist, h, pp, pc], xs, log)


def _step(name, inputs, x_next, log):
    outs = ca.cse([x_next, log])
    return ca.Function(name, inputs, outs, ["x", "dref", "dist", "h", "pp", "pc"], ["x_next", "log"])


# ---- exponential RK4 (Krogstad): the stiff shape rates are integrated exactly
# A shape coordinate is stiff when its closed-loop rate K_s / (inertia on that axis)
# times the step exceeds this (classical RK4's real-axis limit is 2.785); for the paper's
# arm only theta1 is (rate ~3150 1/s, 6.3 at 2 ms; every other rate is <= 160 1/s).
STIFF_H_RATE = 1.0


def state_velocity_index(model: QRMModel, shape_index: int) -> int:
    """x index of a shape coordinate's rate (both plants: velocities at nq..2 nq, the
    shape coordinates after the three positions)."""
    return model.nq + 3 + shape_index


def axis_inertia(model: QRMModel, plant: str, x, pp, i: int):
    """The plant's inertia on shape axis i: the mass-matrix diagonal entry."""
    F = model.functions
    if plant == "coupled":
        return F["mass_matrix"](x[0 : model.nq], pp)[3 + i, 3 + i]
    return F["shape_mass_matrix"](x[3 : model.nq], pp)[i, i]


def stiff_rate(model: QRMModel, plant: str, x, pp, opts: ControllerOptions, i: int):
    """a such that zeta_i'' ~ -a zeta_i' + (non-stiff): K_s[i] over the plant's inertia on
    that axis.  For the paper's theta1, -a is the closed loop's fast eigenvalue (~ -3150
    of the exact -3182 1/s; docs/controller.md)."""
    return float(opts.gains.K_s[i]) / axis_inertia(model, plant, x, pp, i)


TAYLOR_TERMS = 16


def phi_scalars(z, order: int = ORDERS - 1) -> list:
    """phi_0..phi_order at a scalar z <= 0 (phi_0 = e^z, phi_{j+1} = (phi_j - 1/j!)/z).
    The recurrence cancels for small |z|: a 16-term Taylor series is used below 0.5."""
    fact = [math.factorial(j) for j in range(order + TAYLOR_TERMS)]
    rec = [ca.exp(z)]
    for j in range(order):
        rec.append((rec[-1] - 1.0 / fact[j]) / z)
    small = ca.fabs(z) < 0.5
    zs = ca.if_else(small, z, 0.0)  # keeps the unused branch finite
    out = []
    for j in range(order + 1):
        tay = sum(zs**n / fact[n + j] for n in range(TAYLOR_TERMS))
        out.append(ca.if_else(small, tay, rec[j]))
    return out


def _phi_apply(nx: int, coefs: dict, phis: dict, g):
    """sum_j coefs[j] phi_j(tau L) g for the diagonal L = -sum_s a_s e_s e_s^T (phis[s]
    at -tau a_s, s the stiff state indices)."""
    plain = sum(c / math.factorial(j) for j, c in coefs.items())
    out = plain * g
    for s, ph in phis.items():
        stiff = sum(c * ph[j] for j, c in coefs.items())
        e = ca.DM.zeros(nx)
        e[s] = 1.0
        out = out + (stiff - plain) * g[s] * e
    return out


def etd4_step_function(
    model: QRMModel,
    f: ca.Function,
    plant: str,
    opts: ControllerOptions,
    substeps: int,
    stiff: tuple,
    name: str,
    features: physics.Features = physics.NONE,
) -> ca.Function:
    """Krogstad's exponential RK4 (ETDRK4-B) for x' = L x + N(x, t), L = -sum a_s e_s e_s^T
    over the stiff shape rates (``stiff``: shape indices), frozen at each substep's start,
    N = f - L x.  Exact for the stiff linear modes; reduces to classical RK4 as a -> 0.
    With rotor dynamics (runtime.plant.options) the rotor speeds' lag, a = 1/tau_m, is in L too.
    Same rows as RK4 (start, middle, end); logs at the start."""
    x, ref, dist, h, pp, pc, r, d = _step_symbols(f, substeps)
    nx = physics.state_width(model, features)
    pm = pp[0 : model.n_params] if features.any else pp
    rotor_rate = 1.0 / pp[physics.time_constant_index(model)] if features.rotors else None
    rotor_states = range(nx)[physics.rotor_state_slice(model)] if features.rotors else ()
    hs = h / substeps
    xs, log = x, None
    for j in range(substeps):
        rates = {state_velocity_index(model, i): stiff_rate(model, plant, xs, pm, opts, i) for i in stiff}
        P1 = {s: phi_scalars(-hs * a) for s, a in rates.items()}
        P2 = {s: phi_scalars(-hs * a / 2) for s, a in rates.items()}
        if rotor_states:  # one rate for the four rotors: the phi's computed once
            r1, r2 = phi_scalars(-hs * rotor_rate), phi_scalars(-hs * rotor_rate / 2)
            rates |= {s: rotor_rate for s in rotor_states}
            P1 |= {s: r1 for s in rotor_states}
            P2 |= {s: r2 for s in rotor_states}

        def N(X, k, rates=rates):  # this substep's rates (N is called only within it)
            fx, lg = f(X, r[k], d[k], pp, pc)
            for s, a in rates.items():
                e = ca.DM.zeros(nx)
                e[s] = 1.0
                fx = fx + a * X[s] * e
            return fx, lg

        def A(coefs, P, g):
            return _phi_apply(nx, coefs, P, g)

        a, mid, b = 2 * j, 2 * j + 1, 2 * j + 2
        N1, lg = N(xs, a)
        log = lg if log is None else log
        half = A({0: 1.0}, P2, xs) + hs / 2 * A({1: 1.0}, P2, N1)
        N2, _ = N(half, mid)
        N3, _ = N(half + hs * A({2: 1.0}, P2, N2 - N1), mid)
        full = A({0: 1.0}, P1, xs) + hs * A({1: 1.0}, P1, N1)
        N4, _ = N(full + 2 * hs * A({2: 1.0}, P1, N3 - N1), b)
        xs = A({0: 1.0}, P1, xs) + hs * (
            A({1: 1.0, 2: -3.0, 3: 4.0}, P1, N1) + A({2: 2.0, 3: -4.0}, P1, N2 + N3) + A({2: -1.0, 3: 4.0}, P1, N4)
        )
    return _step(name, [x, ref, dist, h, pp, pc], xs, log)


METHODS = ("rk4", "etd4")


@dataclass(frozen=True)
class Integrator:
    """How the closed loop steps: the method (METHODS), the substeps of each step, and
    (etd4) the shape axes it integrates exactly (stiff_axes)."""

    method: str = "rk4"
    substeps: int = 1
    stiff: tuple = ()


RK4 = Integrator()  # one classical RK4 substep per step


def stiff_axes(model: QRMModel, pp, opts: ControllerOptions, h: float) -> tuple:
    """The shape axes etd4 integrates exactly: the largest rate K_s[i] / M_S[i, i] over
    512 seeded random shapes, times h, exceeds STIFF_H_RATE.  (M_S[i, i] <= M[3+i, 3+i],
    so this also covers the coupled plant; the smallest inertia is what matters, as it
    changes by orders of magnitude along a mission: theta1's with the arm's pitch.)"""
    if opts.law in ("lqr", "nmpc"):  # their rates are not K_s / inertia (docs/lqr.md, docs/nmpc.md)
        return ()
    Ms = sampled_shape_mass(model, tuple(float(v) for v in np.asarray(pp, dtype=float).ravel()))
    diag = Ms[:, np.arange(model.ns), np.arange(model.ns)]
    rate = np.asarray(opts.gains.K_s) / diag.min(axis=0)
    return tuple(int(i) for i in np.flatnonzero(rate * h > STIFF_H_RATE))


def step_function(
    model: QRMModel,
    f: ca.Function,
    plant: str,
    opts: ControllerOptions,
    integrator: Integrator,
    name: str,
    features: physics.Features = physics.NONE,
) -> ca.Function:
    """The step of the vector field f (closed_loop_function) by the integrator's method."""
    if integrator.method == "rk4":
        return rk4_step_function(f, integrator.substeps, name)
    if integrator.method == "etd4":
        return etd4_step_function(model, f, plant, opts, integrator.substeps, integrator.stiff, name, features)
    raise ValueError(f"method = {integrator.method!r}: must be one of {', '.join(METHODS)}")
