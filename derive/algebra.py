"""The number systems the derivation runs in, behind one interface (and the structured
forms' third, ``ExpressionAlgebra``: sympy expressions in the same generators).

``Algebra`` (exact, the canonical trig form).  Every model quantity is a
polynomial over QQ in
  * s_k, c_k   -- sin and cos of each angle of zeta (never sin/cos objects),
  * the physical parameters (masses, inertia entries, l, g) and w = 1/m,
    m = m0 + m1 + ... + mK,
  * positions, velocities and auxiliary symbols.
On the real points of the ideal  I = < s_k^2 + c_k^2 - 1,  m w - 1 >  these
polynomials are the model.  The generators of I have pairwise coprime leading
monomials (s_k^2 and m0*w in the ring's lex order), so they form a Groebner
basis and ``canonical`` (division by them) is a normal form: p vanishes on the
model iff canonical(p) == 0.  No simplify/trigsimp.

``FieldAlgebra`` (randomised, for chains whose expanded polynomials are too
large).  The same quantities evaluated exactly in GF(p), p a 61-bit prime with
p = 3 mod 4, at one random point: every angle at a point of the circle through
the rational parametrisation s = 2t/(1+t^2), c = (1-t^2)/(1+t^2) (1+t^2 != 0 in
GF(p) since -1 is no square), parameters, velocities and auxiliaries uniform in
GF(p), w = 1/m.  Each value is an order-2 Taylor jet in q (so d/dq works, twice)
and carries a bound on the degree of the polynomial it evaluates, per angle and
for the other variables together; ``schwartz_zippel`` turns it into the failure
probability of a zero test (docs/verification.md).

Both expose: S, C, QD, NU, XYZ, W, GEN, ONE, ZERO, const, canonical, canon, d_q,
time_derivative, zeros, eye, matrix, vector, is_zero and the layout (angles, nq, params).
Angle derivatives follow the chain rule d s/d phi = c, d c/d phi = -s.

``ExpressionAlgebra`` (the structured forms, derive/codegen).  The same generators as
sympy symbols (s_k, c_k, the parameters, w, velocities), nothing expanded or reduced:
the arrays are sympy matrices, so the kinematics' helpers (``hat``, ``axis_rotation``,
``scaled``, ``inertia``) build the code generator's expressions too.
"""

from __future__ import annotations

import math
import random
from functools import cache

import numpy as np
import sympy as sp
from sympy import QQ
from sympy.polys.rings import ring

from qrm_toolchain.formats.exact import rational
from qrm_toolchain.formats.model_file import EULER_NAMES, INERTIA_KEYS, POSITION_NAMES, mass_names, param_names

# --------------------------------------------------------------------------
# The part both algebras share.


class _Common:
    """Layout and the array helpers, written once for both number systems."""

    def _layout(self, joint_names, n_links):
        self.angles = (*EULER_NAMES, *joint_names)  # zeta, paper order
        self.n_joints = len(joint_names)
        self.n_links = n_links
        self.nq = 3 + len(self.angles)
        self.params = param_names(n_links)  # C parameter vector order
        self.masses = mass_names(n_links)

    def canon(self, A):
        """canonical() applied elementwise to an object array."""
        A = np.asarray(A, dtype=object)
        return np.vectorize(self.canonical, otypes=[object])(A) if A.ndim else self.canonical(A.item())

    def d_q_array(self, A, i: int):
        return np.vectorize(lambda p: self.d_q(p, i), otypes=[object])(np.asarray(A, dtype=object))

    def time_derivative(self, A, velocity=None):
        """d/dt of a configuration-dependent array along q_dot = velocity (default QD)."""
        velocity = self.QD if velocity is None else velocity
        A = np.asarray(A, dtype=object)
        out = np.full(A.shape, self.ZERO, dtype=object)
        for i in range(self.nq):
            if not self.is_zero_scalar(velocity[i]):
                out = out + self.d_q_array(A, i) * velocity[i]
        return out

    def zeros(self, *shape):
        return np.full(shape, self.ZERO, dtype=object)

    def matrix(self, rows):
        """An array of this algebra's values from nested lists (rows)."""
        return np.array(rows, dtype=object)

    def vector(self, items):
        return np.array(items, dtype=object)

    def eye(self, n):
        A = self.zeros(n, n)
        for i in range(n):
            A[i, i] = self.ONE
        return A

    def is_zero(self, A) -> bool:
        return all(self.is_zero_scalar(p) for p in np.asarray(A, dtype=object).ravel())

    def total_mass(self):
        return sum((self.GEN[n] for n in self.masses), self.ZERO)

    def inertia(self, k: int):
        """The symmetric inertia tensor of body k (0: the quadrotor) in parameters."""
        xx, yy, zz, xy, xz, yz = (self.GEN[f"I{k}{key}"] for key in INERTIA_KEYS)
        return self.matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def unit_velocity(self, i):
        """q_dot = e_i, for Jacobian columns."""
        return [self.ONE if j == i else self.ZERO for j in range(self.nq)]


# --------------------------------------------------------------------------
# Exact: the canonical trig form.


_BY_RING = {}


def is_zero_element(p) -> bool:
    """Whether a value of either algebra, or of a generic polynomial ring, is zero
    on the model (ring elements of an Algebra through its normal form)."""
    if isinstance(p, Jet):
        return p.v == 0
    alg = _BY_RING.get(p.ring)
    return (alg.canonical(p) if alg is not None else p) == p.ring.zero


class Algebra(_Common):
    """The exact polynomial ring of one model (module docstring)."""

    technique = "exact"

    def __init__(self, joint_names, n_links):
        self._layout(joint_names, n_links)
        inertias = [f"I{k}{key}" for k in range(n_links + 1) for key in INERTIA_KEYS]
        names = (
            [n for a in self.angles for n in (f"s_{a}", f"c_{a}")]
            + list(self.masses)
            + ["w"]
            + inertias
            + ["l", "g"]
            + list(POSITION_NAMES)
            + [f"qd{i}" for i in range(self.nq)]
            + [f"nu{i}" for i in range(self.nq)]
        )
        self.R, *gens = ring(",".join(names), QQ)
        self.GEN = dict(zip(names, gens))
        g = self.GEN
        self.S = [g[f"s_{a}"] for a in self.angles]
        self.C = [g[f"c_{a}"] for a in self.angles]
        self.QD = [g[f"qd{i}"] for i in range(self.nq)]
        self.NU = [g[f"nu{i}"] for i in range(self.nq)]
        self.XYZ = [g[n] for n in POSITION_NAMES]
        self.W = g["w"]
        self.ONE, self.ZERO = self.R.one, self.R.zero
        idx = {gen: i for i, gen in enumerate(self.R.gens)}
        self._s_idx = [idx[s] for s in self.S]
        self._m0, self._w = idx[g["m0"]], idx[g["w"]]
        self._m_rest = sum((g[n] for n in self.masses[1:]), self.ZERO)
        _BY_RING[self.R] = self

    def const(self, x):
        """An exact ring constant from a float/rational (formats/exact.py's rational)."""
        f = rational(x)
        return self.R(QQ(f.numerator, f.denominator))

    @staticmethod
    def _split(p, ia, ib=None):
        """Split p = rest + X*quot, X = x_a^2 (or x_a*x_b); (rest, quot or None)."""
        rest, quot = {}, {}
        for mon, cf in p.items():
            if ib is None and mon[ia] >= 2:
                m = list(mon)
                m[ia] -= 2
                quot[tuple(m)] = cf
            elif ib is not None and mon[ia] >= 1 and mon[ib] >= 1:
                m = list(mon)
                m[ia] -= 1
                m[ib] -= 1
                quot[tuple(m)] = cf
            else:
                rest[mon] = cf
        R = p.ring
        return R.from_dict(rest) if rest else R.zero, R.from_dict(quot) if quot else None

    def canonical(self, p):
        """Normal form of p modulo the ideal I (module docstring)."""
        for i, ci in enumerate(self.C):
            while True:
                rest, quot = self._split(p, self._s_idx[i])
                if quot is None:
                    break
                p = rest + quot * (self.ONE - ci * ci)  # s^2 -> 1 - c^2
        while True:
            rest, quot = self._split(p, self._m0, self._w)
            if quot is None:
                break
            p = rest + quot * (self.ONE - self._m_rest * self.W)  # m0 w -> 1 - (m - m0) w
        return p

    def d_angle(self, p, k: int):
        """d p / d zeta_k by the chain rule on (s_k, c_k)."""
        return self.C[k] * p.diff(self.S[k]) - self.S[k] * p.diff(self.C[k])

    def d_q(self, p, i: int):
        """d p / d q_i, q = [x, y, z, zeta]."""
        return p.diff(self.XYZ[i]) if i < 3 else self.d_angle(p, i - 3)

    def is_zero_scalar(self, p) -> bool:
        return self.canonical(p) == self.ZERO if p.ring is self.R else p == p.ring.zero

    def sympy_symbols(self):
        """The sympy symbols used when leaving the ring: q, qd, params (params order)."""
        import sympy as sp

        q = sp.symbols(list(POSITION_NAMES) + list(self.angles), real=True)
        qd = sp.symbols([f"qd{i}" for i in range(self.nq)], real=True)
        p = sp.symbols(list(self.params), real=True)
        return q, qd, p

    def _leave_ring_subs(self):
        import sympy as sp

        q, qd, p = self.sympy_symbols()
        qa = dict(zip(self.angles, q[3:]))
        sub = {sp.Symbol(f"s_{a}"): sp.sin(qa[a]) for a in self.angles}
        sub |= {sp.Symbol(f"c_{a}"): sp.cos(qa[a]) for a in self.angles}
        sub |= {sp.Symbol(n): s for n, s in zip(POSITION_NAMES, q[:3])}
        sub |= {sp.Symbol(f"qd{i}"): s for i, s in enumerate(qd)}
        sub |= {sp.Symbol(n): s for n, s in zip(self.params, p)}
        pd = dict(zip(self.params, p))
        sub[sp.Symbol("w")] = 1 / sum(pd[n] for n in self.masses)
        return sub

    def to_sympy(self, A, trig: bool = True):
        """Ring array -> sympy Matrix in the symbols of ``sympy_symbols`` (s_k -> sin q_k if trig)."""
        import sympy as sp

        arr = np.asarray(A, dtype=object)
        sub = self._leave_ring_subs()
        if not trig:
            sub = {k: v for k, v in sub.items() if not str(k).startswith(("s_", "c_"))}
        exprs = [p.as_expr().xreplace(sub) for p in arr.ravel()]
        if arr.ndim == 0:
            return exprs[0]
        return sp.Matrix(exprs).reshape(*arr.shape) if arr.ndim == 2 else sp.Matrix(exprs)


@cache
def exact(joint_names: tuple, n_links: int) -> Algebra:
    return Algebra(joint_names, n_links)


# --------------------------------------------------------------------------
# Randomised: exact evaluation in GF(p), order-2 jets in q.

PRIME = 2**61 - 1  # a Mersenne prime, = 3 mod 4 (so 1 + t^2 never vanishes)


class Jet:
    """f(q0 + e) = v + sum_i g_i e_i + sum_{i<=j} h_ij e_i e_j  (mod PRIME), valid to
    order ``o`` (2, 1 or 0); ``deg``: degree bounds of the underlying polynomial
    (one per angle, then the other variables together)."""

    __slots__ = ("v", "g", "h", "o", "deg")

    def __init__(self, v, g=None, h=None, o=2, deg=None):
        self.v, self.g, self.h, self.o, self.deg = v % PRIME, g or {}, h or {}, o, deg

    # -- arithmetic ------------------------------------------------------
    def _lift(self, other):
        if isinstance(other, Jet):
            return other
        return Jet(int(other), o=2, deg=tuple(0 for _ in self.deg))

    def __add__(self, other):
        b = self._lift(other)
        g = dict(self.g)
        for i, x in b.g.items():
            g[i] = (g.get(i, 0) + x) % PRIME
        h = dict(self.h)
        for i, x in b.h.items():
            h[i] = (h.get(i, 0) + x) % PRIME
        return Jet(self.v + b.v, g, h, min(self.o, b.o), tuple(map(max, self.deg, b.deg)))

    __radd__ = __add__

    def __neg__(self):
        return Jet(
            -self.v,
            {i: -x % PRIME for i, x in self.g.items()},
            {i: -x % PRIME for i, x in self.h.items()},
            self.o,
            self.deg,
        )

    def __sub__(self, other):
        return self + (-self._lift(other))

    def __rsub__(self, other):
        return self._lift(other) - self

    def __mul__(self, other):
        b = self._lift(other)
        a = self
        o = min(a.o, b.o)
        deg = tuple(x + y for x, y in zip(a.deg, b.deg))
        av, bv = a.v, b.v
        g = {}
        for i, x in a.g.items():
            g[i] = x * bv % PRIME
        for i, x in b.g.items():
            g[i] = (g.get(i, 0) + x * av) % PRIME
        h = {}
        if o >= 2:
            for k, x in a.h.items():
                h[k] = x * bv % PRIME
            for k, x in b.h.items():
                h[k] = (h.get(k, 0) + x * av) % PRIME
            for i, x in a.g.items():
                for j, y in b.g.items():
                    k = (i, j) if i <= j else (j, i)
                    h[k] = (h.get(k, 0) + x * y) % PRIME
        return Jet(av * bv, g, h, o, deg)

    __rmul__ = __mul__

    def __pow__(self, n: int):
        out = Jet(1, o=self.o, deg=tuple(0 for _ in self.deg))
        for _ in range(n):
            out = out * self
        return out

    def d(self, i: int) -> Jet:
        """d/dq_i (the jet loses one order)."""
        if self.o == 0:
            raise ValueError("a third derivative of a configuration quantity: raise Jet order")
        g = {}
        for (a, b), x in self.h.items():
            if a == i and b == i:
                g[i] = (g.get(i, 0) + 2 * x) % PRIME
            elif a == i:
                g[b] = (g.get(b, 0) + x) % PRIME
            elif b == i:
                g[a] = (g.get(a, 0) + x) % PRIME
        return Jet(self.g.get(i, 0), g, None, self.o - 1, self.deg)

    def __eq__(self, other):
        return isinstance(other, Jet) and self.v == other.v

    __hash__ = None


def _inv(x: int) -> int:
    if x % PRIME == 0:
        raise ZeroDivisionError("a denominator vanishes mod p")
    return pow(x, PRIME - 2, PRIME)


def schwartz_zippel(deg: tuple, points: int) -> tuple[int, float]:
    """(D, log2 of the failure bound) for a residual with degree bounds ``deg``
    tested at ``points`` independent points.  After s, c = (2t, 1-t^2)/(1+t^2) and
    w = 1/m, the residual times prod (1+t_k^2)^{d_k} m^{d_w} is a polynomial of total
    degree <= D = 2 sum_k d_k + 2 d_other; a nonzero one vanishes at a uniform point
    with probability <= D / p (Schwartz-Zippel), so at ``points`` points <= (D/p)^points."""
    D = 2 * sum(deg[:-1]) + 2 * deg[-1]
    return D, (points * (math.log2(D) - math.log2(PRIME)) if D else -math.inf)


class FieldAlgebra(_Common):
    """One random point of GF(p) (module docstring); seed makes it reproducible."""

    technique = "randomised"

    def __init__(self, joint_names, n_links, seed: int):
        self._layout(joint_names, n_links)
        rng = random.Random(seed)
        na = len(self.angles)
        zero_deg = (0,) * (na + 1)
        other = (0,) * na + (1,)

        def uniform():
            return rng.randrange(PRIME)

        def variable(i=None):
            v = uniform()
            return Jet(v, {i: 1} if i is not None else None, None, 2, other)

        self.ONE, self.ZERO = Jet(1, deg=zero_deg), Jet(0, deg=zero_deg)
        self._zero_deg = zero_deg
        self.S, self.C = [], []
        for k in range(na):
            t = uniform()
            den = _inv(1 + t * t)
            s, c = 2 * t * den % PRIME, (1 - t * t) * den % PRIME
            dk = tuple(1 if j == k else 0 for j in range(na + 1))
            half = _inv(2)
            self.S.append(Jet(s, {3 + k: c}, {(3 + k, 3 + k): -s * half}, 2, dk))
            self.C.append(Jet(c, {3 + k: -s}, {(3 + k, 3 + k): -c * half}, 2, dk))
        self.XYZ = [variable(i) for i in range(3)]
        self.QD = [variable() for _ in range(self.nq)]
        self.NU = [variable() for _ in range(self.nq)]
        self.GEN = {n: variable() for n in self.params}
        while (m := sum(self.GEN[n].v for n in self.masses) % PRIME) == 0:
            self.GEN["m0"] = variable()
        self.W = Jet(_inv(m), None, None, 2, other)
        self.GEN["w"] = self.W
        self.seed = seed

    def const(self, x):
        f = rational(x)
        return Jet(f.numerator * _inv(f.denominator), deg=self._zero_deg)

    def canonical(self, p):
        return p

    def canon(self, A):
        return np.asarray(A, dtype=object) if np.ndim(A) else A

    def d_q(self, p, i: int):
        return p.d(i)

    def is_zero_scalar(self, p) -> bool:
        return p.v == 0


# Either number system of the derivation (derive/pipeline.py's ``alg``).
DerivationAlgebra = Algebra | FieldAlgebra


# --------------------------------------------------------------------------
# Expressions: the structured forms' sympy symbols (module docstring).


class _Symbols(dict):
    """Every generator by name, made on first use: sp.Symbol(name)."""

    def __missing__(self, name: str) -> sp.Symbol:
        return self.setdefault(name, sp.Symbol(name))


class ExpressionAlgebra(_Common):
    """The generators of ``Algebra`` as sympy symbols, arrays as sympy matrices; no normal
    form (the code generator shares subexpressions by CSE instead of expanding)."""

    technique = "expressions"

    def __init__(self, joint_names, n_links):
        self._layout(joint_names, n_links)
        self.GEN = _Symbols()
        self.S = [self.GEN[f"s_{a}"] for a in self.angles]
        self.C = [self.GEN[f"c_{a}"] for a in self.angles]
        self.QD = [self.GEN[f"qd{i}"] for i in range(self.nq)]
        self.XYZ = [self.GEN[n] for n in POSITION_NAMES]
        self.W = self.GEN["w"]
        self.ONE, self.ZERO = sp.S.One, sp.S.Zero

    def const(self, x) -> sp.Rational:
        """An exact rational from a float/rational (formats/exact.py's rational)."""
        f = rational(x)
        return sp.Rational(f.numerator, f.denominator)

    def zeros(self, *shape) -> sp.Matrix:
        return sp.zeros(*shape)

    def eye(self, n: int) -> sp.Matrix:
        return sp.eye(n)

    def matrix(self, rows) -> sp.Matrix:
        return sp.Matrix(rows)

    def vector(self, items) -> sp.Matrix:
        """A column."""
        return sp.Matrix(list(items))


@cache
def expressions(joint_names: tuple, n_links: int) -> ExpressionAlgebra:
    return ExpressionAlgebra(joint_names, n_links)


# Any of the three: what the kinematics' helpers (hat, axis_rotation, scaled) accept.
AnyAlgebra = Algebra | FieldAlgebra | ExpressionAlgebra


def algebra_for(model, technique: str = "exact", seed: int = 0):
    """The algebra a model's derivation runs in."""
    names, n_links = tuple(model.joint_names), len(model.links)
    if technique == "exact":
        return exact(names, n_links)
    if technique == "randomised":
        return FieldAlgebra(names, n_links, seed)
    raise ValueError(f"technique = {technique!r}: must be exact or randomised")
