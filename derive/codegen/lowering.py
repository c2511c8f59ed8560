"""Lowering a kernel (kernels.py) for the printers: one joint CSE over its output entries (and
the leaves it needs), the temporaries scheduled, the arguments each ring symbol reads bound;
memoised, and on a machine with several cores done in forked worker processes."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from .derivatives import needed_leaves

if TYPE_CHECKING:
    from .kernels import Kernel

_LOWERED = {}
# Lowering (the joint CSE) is most of a long chain's generation, and each kernel's is
# independent: on a machine with several cores the kernels are lowered in forked worker
# processes (they inherit the kernels; the results come back pickled: the same
# expressions, so the generated files are byte-identical; tests/test_generated_fresh.py).
# QRM_DERIVE_JOBS=1 lowers in this process.
MAX_JOBS = 4
_TODO: list = []


def jobs() -> int:
    raw = os.environ.get("QRM_DERIVE_JOBS", "")
    if raw.strip():
        try:
            return max(1, int(raw))
        except ValueError:
            raise ValueError(f"QRM_DERIVE_JOBS = {raw!r}: must be a whole number >= 1") from None
    return max(
        1, min(MAX_JOBS, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    )


def _lower_in_worker(i):
    return dataclasses.replace(_lower(_TODO[i]), kernel=None)


def lower_many(kernels) -> None:
    """Lower every kernel not lowered yet (lower()'s memo), in jobs() processes."""
    global _TODO
    todo = [k for k in {id(k): k for k in kernels}.values() if _memo(k) is None]
    n = min(jobs(), len(todo))
    if n < 2 or "fork" not in multiprocessing.get_all_start_methods():
        for k in todo:
            lower(k)
        return
    # The leaf-sharing kernels are the long ones: first, so the workers finish together.
    order = sorted(range(len(todo)), key=lambda i: not todo[i].cse_leaves)
    _TODO = todo
    try:
        with multiprocessing.get_context("fork").Pool(n) as pool:
            for i, low in zip(order, pool.imap(_lower_in_worker, order, chunksize=1)):
                _remember(todo[i], dataclasses.replace(low, kernel=todo[i]))
    finally:
        _TODO = []


def _memo(k):
    hit = _LOWERED.get(id(k))
    return hit[1] if hit is not None and hit[0] is k else None


def _remember(k, low):
    if len(_LOWERED) > 256:
        _LOWERED.clear()
    _LOWERED[id(k)] = (k, low)


@dataclass(frozen=True)
class Lowered:
    """A kernel ready to print: bindings, CSE temporaries, output assignments."""

    kernel: Kernel
    bindings: tuple  # (symbol, kind, arg name, index); kind elem/sin/cos/inv_mass
    unused_args: tuple  # argument names no expression reads
    temps: tuple  # (symbol, sympy expr)
    assigns: tuple  # (output name, flat indices, sympy expr)
    ops: int

    @property
    def statements(self):
        """The temporaries and output assignments in one order for the C printer: each
        assignment just after the last temporary it reads (("temp", symbol, expr) and
        ("out", name, indices, expr)), so that no temporary stays live to the end only for
        its output (fewer spills in the kernels with many outputs: M)."""
        pos = {s: i for i, (s, _) in enumerate(self.temps)}
        after = {}
        for name, idx, e in self.assigns:
            last = max((pos[x] for x in e.free_symbols if x in pos), default=-1)
            after.setdefault(last, []).append(("out", name, idx, e))
        out = list(after.get(-1, ()))
        for i, (s, e) in enumerate(self.temps):
            out.append(("temp", s, e))
            out.extend(after.get(i, ()))
        return tuple(out)

    @property
    def angles(self):
        """(arg name, index) of every angle whose sine or cosine is read, in binding order."""
        out = []
        for _, kind, arg, i in self.bindings:
            if kind in ("sin", "cos") and (arg, i) not in out:
                out.append((arg, i))
        return tuple(out)


def _schedule(defs, roots):
    """(symbol, expr) definitions in an order where each follows those it reads: depth
    first from each root in turn, dependencies by their position in ``defs``
    (deterministic), so that a temporary comes just before its first reader."""
    pos = {s: i for i, (s, _) in enumerate(defs)}
    expr = dict(defs)
    deps = {s: sorted((d for d in e.free_symbols if d in pos), key=pos.get) for s, e in defs}
    order, done = [], set()
    for root in roots:
        stack = [(root, 0)]
        while stack:
            s, i = stack.pop()
            if s in done:
                continue
            if i < len(deps[s]):
                stack.append((s, i + 1))
                if deps[s][i] not in done:
                    stack.append((deps[s][i], 0))
                continue
            done.add(s)
            order.append((s, expr[s]))
    return order


def lower(k: Kernel) -> Lowered:
    """One joint CSE over every output entry of the kernel (deterministic t0, t1, ...);
    with ``cse_leaves`` over the leaves it needs as well.  Memoised for the kernels that
    ``_cheaper`` has lowered (by identity: kept while the kernel lives)."""
    out = _memo(k)
    if out is None:
        out = _lower(k)
        _remember(k, out)
    return out


def _lower(k: Kernel) -> Lowered:
    flat, where = [], []
    for out in k.outputs:
        for entry in out.entries:
            flat.append(sp.sympify(entry[1]))
            where.append((out.name, entry[0]))
    if k.cse_leaves:
        needed = list(needed_leaves(k.leaves, flat))
        temps, results = sp.cse([e for _, e in needed] + flat, symbols=sp.numbered_symbols("t"), optimizations=None)
        defs = list(temps) + [(s, e) for (s, _), e in zip(needed, results)]
        roots = [s for s, _ in needed] + [s for s, _ in temps]
        temps, results = _schedule(defs, roots), results[len(needed) :]
    else:
        temps, results = sp.cse(flat, symbols=sp.numbered_symbols("t"), optimizations=None)
        temps = list(needed_leaves(k.leaves, [e for _, e in temps] + list(results))) + list(temps)
    used = set()
    for e in [e for _, e in temps] + list(results):
        used |= {s.name for s in e.free_symbols}
    if "w" in used:
        used |= {n for a in k.args for n, _, _ in a.reads if n[0] == "m" and n[1:].isdigit()}
    bindings, args_used = [], set()
    for arg in k.args:
        for sym, kind, i in arg.reads:
            if sym in used:
                bindings.append((sym, kind, arg.name, i))
                args_used.add(arg.name)
    if "w" in used:
        total = " + ".join(n for a in k.args for n, _, _ in a.reads if n[0] == "m" and n[1:].isdigit())
        bindings.append(("w", "inv_mass", total, -1))
    ops = int(sp.count_ops([e for _, e in temps]) + sp.count_ops(results))
    return Lowered(
        kernel=k,
        bindings=tuple(bindings),
        unused_args=tuple(a.name for a in k.args if a.name not in args_used),
        temps=tuple(temps),
        assigns=tuple((n, ix, e) for (n, ix), e in zip(where, results)),
        ops=ops,
    )
