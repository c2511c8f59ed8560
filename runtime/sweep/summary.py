"""A sweep's summary: per (scenario, controller) the success rate, the crashes and their
reasons, and percentiles of the metrics -- in memory that does not grow with the runs.

The rows are streamed (the journal reads DIR/runs.csv back), a few passes over them:

1. counts, successes, crash reasons, and per metric its finite values' count and max; a
   group's first ``HELD`` values are kept as they are (its figure's exact CDF and its
   percentiles by np.percentile, as small sweeps always had them);
2. beyond ``HELD``, the percentiles stay exact -- they are np.percentile's (linear
   interpolation between two order statistics) -- by radix selection on the values' order-
   preserving 64-bit keys: pass 1 counts the top 20 bits (sign, exponent, 8 bits of the
   mantissa: a bin is a 1/256 of a binade), then each order statistic's bin is either
   collected (at most ``COLLECT`` values) and sorted, or refined by 16 more bits, at most
   three times; the figure's CDF is counted in ``CDF_BINS`` log-spaced bins on the way.

What is held: per metric and group the occupied 20-bit bins (16 bytes each; a metric
spanning k binades occupies at most 256 k of them), at most HELD values, COLLECT keys per
order statistic and CDF_BINS counts -- nothing per row."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from qrm_toolchain.runtime.sweep.one_run import CRASH_COM_ERROR, CRASH_PITCH_DEG, CRASH_TILT_DEG
from qrm_toolchain.runtime.sweep.spec import Spec

PERCENTILES = (50, 90, 95, 99)
SUMMARY_METRICS = ("final_ee_error", "final_com_error", "rms_ee_error", "max_tilt_deg", "saturation_time")
HELD = 4096  # values of a metric held as they are per group: the exact figure and percentiles
COLLECT = 1 << 16  # keys collected to sort for one order statistic, else its bin is refined
CDF_BINS = 2048  # log-spaced bins of a large group's figure CDF (within 1/2048 of its log range)
CHUNK = 8192  # rows turned into arrays at a time
CDF_FLOOR = 1e-6  # the figure's log axis: smaller values are drawn at this
# a key's bits right-shifted away at each level: the first bins are its top 20 bits, each
# refinement 16 more, the last one the whole key (a bin of one value)
SHIFTS = (44, 28, 12, 0)
_SIGN = np.uint64(1 << 63)


_EMPTY = (np.zeros(0, np.uint64), np.zeros(0, np.int64))  # a histogram: sorted keys, their counts


@dataclass(frozen=True)
class Cdf:
    """A large group's empirical CDF, binned: F[k] the fraction of its values below x[k]
    (drawn as a step after each x)."""

    x: np.ndarray
    F: np.ndarray


@dataclass
class _Metric:
    """One metric of one group, streamed: its finite values' count, min, max, the first HELD
    of them, the 20-bit bins' counts; then the order statistics, the CDF counts."""

    n: int = 0
    lo: float = np.inf
    hi: float = -np.inf
    held: list | None = field(default_factory=list)
    bins: tuple = _EMPTY
    order: dict = field(default_factory=dict)  # rank -> value
    cdf: np.ndarray | None = None

    def add(self, v: np.ndarray) -> None:
        v = v[np.isfinite(v)] + 0.0  # -0.0 -> 0.0: one key per value np.percentile sees as equal
        if not v.size:
            return
        self.n += v.size
        self.lo, self.hi = min(self.lo, float(v.min())), max(self.hi, float(v.max()))
        if self.held is not None:
            self.held.append(v)
            if self.n > HELD:
                self.held = None
        self.bins = _merge(self.bins, np.unique(order_keys(v) >> np.uint64(SHIFTS[0]), return_counts=True))


def _merge(a: tuple, b: tuple) -> tuple:
    """Two (sorted keys, counts) histograms as one."""
    keys = np.concatenate([a[0], b[0]])
    counts = np.concatenate([a[1], b[1]])
    merged, where = np.unique(keys, return_inverse=True)
    return merged, np.bincount(where, weights=counts, minlength=merged.size).astype(np.int64)


def order_keys(v: np.ndarray) -> np.ndarray:
    """uint64 keys that sort as the float64 values do (negative: all bits flipped; else the
    sign bit set)."""
    bits = np.ascontiguousarray(v, dtype=np.float64).view(np.uint64)
    return np.where(bits & _SIGN, ~bits, bits | _SIGN)


def key_values(k: np.ndarray) -> np.ndarray:
    """The float64 values of order_keys."""
    k = np.asarray(k, dtype=np.uint64)
    return np.where(k & _SIGN, k & ~_SIGN, ~k).view(np.float64)


def percentile_ranks(n: int, p: float) -> tuple[int, int, float]:
    """np.percentile's linear method on n sorted values: (below, above, gamma), the two
    order statistics it interpolates and the weight of the upper one."""
    virtual = (n - 1) * np.true_divide(p, 100)
    below = int(np.floor(virtual))
    if virtual >= n - 1:
        return n - 1, n - 1, float(virtual - (n - 1))
    return below, below + 1, float(virtual - below)


def interpolate(a: float, b: float, gamma: float) -> float:
    """np.percentile's interpolation between two order statistics (numpy's _lerp, so that a
    streamed percentile is the in-memory one to the bit)."""
    a, b, gamma = np.float64(a), np.float64(b), np.float64(gamma)
    d = b - a
    return float(b - d * (1 - gamma) if gamma >= 0.5 else a + d * gamma)


# --------------------------------------------------------------------------- the passes
def collect(spec: Spec, rows: Callable[[], Iterable[dict]]) -> dict:
    """Per (scenario, controller): counts, crash reasons, and per metric its statistics
    (``stats``: p50, p90, p95, p99, max, exact) and its figure's CDF (the values themselves
    up to HELD of them, else a binned Cdf).  rows() gives a fresh iterable of the rows each
    time it is called (a journal's rows, read back from the file): a few passes, none
    holding the rows."""
    groups = {
        (sc.name, c): {
            "runs": 0,
            "success": 0,
            "crashes": 0,
            "reasons": set(),
            "m": {k: _Metric() for k in SUMMARY_METRICS},
        }
        for sc in spec.scenarios
        for c in spec.controllers
    }
    for chunk in _chunks(rows()):
        _count(groups, chunk)
        del chunk  # not held while the next one is read
    _select(groups, rows)
    return {key: _finish(g) for key, g in groups.items()}


def _count(groups: dict, chunk: list[dict]) -> None:
    """The first pass over one chunk of rows: counts, crash reasons, each metric's values."""
    for key, block in _by_group(chunk).items():
        group = groups[key]
        group["runs"] += len(block)
        group["success"] += sum(bool(r["success"]) for r in block)
        for r in block:
            if r["crashed"]:
                group["crashes"] += 1
                group["reasons"].add(r["crash_reason"].split(" at t")[0])
        for k, m in group["m"].items():
            m.add(np.fromiter((float(r[k]) for r in block), dtype=float, count=len(block)))


def _chunks(rows: Iterable[dict]) -> Iterator[list[dict]]:
    chunk = []
    for row in rows:
        chunk.append(row)
        if len(chunk) == CHUNK:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _by_group(chunk: list[dict]) -> dict:
    out: dict = {}
    for r in chunk:
        out.setdefault((r["scenario"], r["controller"]), []).append(r)
    return out


def _targets(m: _Metric) -> list[int]:
    ranks = set()
    for p in PERCENTILES:
        below, above, _ = percentile_ranks(m.n, p)
        ranks |= {below, above}
    return sorted(ranks)


def _select(groups: dict, rows: Callable[[], Iterable[dict]]) -> None:
    """The order statistics of every metric held in bins only (n > HELD), exact, and its
    binned CDF: passes over rows() until every rank is resolved (at most four)."""
    # a request (group, metric, level, prefix, collect): the keys k with k >> SHIFTS[level]
    # == prefix, collected to be sorted or counted at the next level; -> [(rank, rank among them)]
    requests: dict = {}
    for gk, g in groups.items():
        for k, m in g["m"].items():
            if m.held is None:
                m.cdf = np.zeros(CDF_BINS, np.int64)
                _place(requests, (gk, k), m, m.bins, 0, [(r, r) for r in _targets(m)])
    binning = bool(requests)
    while requests:
        by_stream: dict = {}
        for rq in requests:
            by_stream.setdefault(rq[:2], []).append(rq)
        seen = {rq: _EMPTY[0] if rq[4] else _EMPTY for rq in requests}
        for chunk in _chunks(rows()):
            _look(groups, chunk, by_stream, seen, binning)
            del chunk  # not held while the next one is read
        binning = False
        nxt: dict = {}
        for rq, want in requests.items():
            m = groups[rq[0]]["m"][rq[1]]
            if rq[4]:
                ordered = np.sort(seen[rq])
                for rank, within in want:
                    m.order[rank] = float(key_values(ordered[within : within + 1])[0])
            else:
                _place(nxt, rq[:2], m, seen[rq], rq[2] + 1, want)
        requests = nxt


def _look(groups: dict, chunk: list[dict], by_stream: dict, seen: dict, binning: bool) -> None:
    """A selection pass over one chunk: each request's keys collected or counted finer
    (into seen), and with ``binning`` the large groups' CDF counts."""
    for gk, block in _by_group(chunk).items():
        for k in SUMMARY_METRICS:
            mine, m = by_stream.get((gk, k), ()), groups[gk]["m"][k]
            if not mine and not (binning and m.cdf is not None):
                continue
            v = np.fromiter((float(r[k]) for r in block), dtype=float, count=len(block))
            v = v[np.isfinite(v)] + 0.0
            if binning and m.cdf is not None:
                m.cdf += np.histogram(np.maximum(v, CDF_FLOOR), bins=_edges(m))[0]
            keys = order_keys(v)
            for rq in mine:
                inside = keys[(keys >> np.uint64(SHIFTS[rq[2]])) == np.uint64(rq[3])]
                if rq[4]:
                    if inside.size:  # one array of at most COLLECT keys (not one per chunk)
                        seen[rq] = np.concatenate([seen[rq], inside])
                else:
                    seen[rq] = _merge(seen[rq], np.unique(inside >> np.uint64(SHIFTS[rq[2] + 1]), return_counts=True))


def _place(requests: dict, stream: tuple, m: _Metric, bins: tuple, level: int, want: list) -> None:
    """Each wanted (rank, rank among the bins' keys) into the bin of ``bins`` (keys >>
    SHIFTS[level], counts) that holds it: resolved at once when a bin is one value (the
    last level), else a request to collect its keys (COLLECT at most) or to count them finer."""
    keys, counts = bins
    ends = np.cumsum(counts)
    for rank, within in want:
        b = int(np.searchsorted(ends, within, side="right"))
        before = int(ends[b - 1]) if b else 0
        if SHIFTS[level] == 0:
            m.order[rank] = float(key_values(keys[b : b + 1])[0])
            continue
        rq = (*stream, level, int(keys[b]), bool(counts[b] <= COLLECT))
        requests.setdefault(rq, []).append((rank, within - before))


def _edges(m: _Metric) -> np.ndarray:
    lo = max(m.lo, CDF_FLOOR)
    hi = max(m.hi, lo * (1 + 1e-12))
    return np.geomspace(lo, hi, CDF_BINS + 1)


def _finish(g: dict) -> dict:
    """A group's counts, its metrics' statistics (``stats``) and figure CDFs (one per metric)."""
    out = {k: g[k] for k in ("runs", "success", "crashes", "reasons")}
    out["stats"] = {}
    for k, m in g["m"].items():
        if m.held is not None:  # a small group: its values, as they always were
            values = np.concatenate(m.held) if m.held else np.zeros(0)
            out["stats"][k] = _stats(values)
            out[k] = values
            continue
        stats = {}
        for p in PERCENTILES:
            below, above, gamma = percentile_ranks(m.n, p)
            stats[f"p{p}"] = interpolate(m.order[below], m.order[above], gamma)
        out["stats"][k] = stats | {"max": m.hi}
        edges = _edges(m)
        out[k] = Cdf(x=edges, F=np.r_[0, np.cumsum(m.cdf)] / m.n)
    return out


def _stats(v: np.ndarray) -> dict:
    """Percentiles and max of the finite values (null when there are none)."""
    v = v[np.isfinite(v)]
    if not v.size:
        return {f"p{p}": None for p in PERCENTILES} | {"max": None}
    return {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES} | {"max": float(v.max())}


def summarize(spec: Spec, groups: dict) -> dict:
    """Per (scenario, controller) of ``groups`` (collect): success rate, crash count and
    reasons, percentiles and max of each metric.  A group without runs (an interrupted sweep) has success_rate null."""
    out = {
        "spec": spec.name,
        "mission": spec.mission,
        "runs_per_scenario": spec.runs,
        "seed": spec.seed,
        "success_definition": (
            f"not crashed, final EE error <= {spec.success.final_ee_error} m, "
            f"max tilt <= {spec.success.max_tilt_deg} deg"
        ),
        "crash_definition": (
            f"non-finite state, |pitch| > {CRASH_PITCH_DEG} deg, tilt > {CRASH_TILT_DEG} deg "
            f"or CoM error > {CRASH_COM_ERROR} m"
        ),
        "groups": [],
    }
    for sc in spec.scenarios:
        for c in spec.controllers:
            g = groups[(sc.name, c)]
            entry = dict(
                scenario=sc.name,
                controller=c,
                runs=g["runs"],
                success_rate=g["success"] / g["runs"] if g["runs"] else None,
                crashes=g["crashes"],
                crash_reasons=sorted(g["reasons"]),
            )
            for k in SUMMARY_METRICS:
                entry[k] = g["stats"][k]
            out["groups"].append(entry)
    return out


def markdown_table(summary: dict) -> str:
    def f3(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3f}"

    def f1(v: float | None, fmt: str = ".1f") -> str:
        return "n/a" if v is None else format(v, fmt)

    lines = [
        "| scenario | controller | success | crashes | final EE p50 / p95 [m] | RMS EE p50 / p95 [m] "
        "| max tilt p95 [deg] | saturated p95 [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for g in summary["groups"]:
        final, rms = g["final_ee_error"], g["rms_ee_error"]
        rate = "n/a" if g["success_rate"] is None else f"{100 * g['success_rate']:.1f} %"
        lines.append(
            f"| {g['scenario']} | {g['controller']} | {rate} | {g['crashes']} "
            f"| {f3(final['p50'])} / {f3(final['p95'])} | {f3(rms['p50'])} / {f3(rms['p95'])} "
            f"| {f1(g['max_tilt_deg']['p95'])} | {f1(g['saturation_time']['p95'], '.2f')} |"
        )
    return "\n".join(lines) + "\n"
