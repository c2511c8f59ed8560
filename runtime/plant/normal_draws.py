"""numpy's standard normal draws (Generator.standard_normal on a PCG64 generator), the
same numbers, about three times faster: the sweep's noise and gust signals draw 380,000
of them per 20-s mission (runtime/plant/disturbances.py).

numpy draws each one through a function pointer to its PCG64 and its ziggurat
(``random_standard_normal``).  Here both run inline in one C loop: PCG64's step and
output (XSL-RR), then the ziggurat's fast path -- 256 boxes, the box's bound ``ki`` and
width ``wi``, which accepts 99.3 % of the draws.  A draw the fast path rejects goes to
numpy's own ``random_standard_normal`` (libnpyrandom, which numpy ships for C
extensions), handed the rejected word again, then the rest of the stream: the rejection
test, the tail and any further words are numpy's code.  The two tables are not copied:
they are read from numpy's function when the library loads (``ki`` is the least rabs
it rejects in the box, by bisection; ``wi`` its draw of rabs = 1), so the library
follows the numpy it is built against (its version is in the source, hence the cache key).

When it loads, 100,000 of its draws are compared with numpy's; without a C compiler (or
libnpyrandom), or on a mismatch, the draws are numpy's own call.  tests/test_noise_draws.py
holds both to numpy's numbers, bit for bit, over millions of draws.
"""

from __future__ import annotations

import ctypes
import threading
from pathlib import Path

import numpy as np

_SOURCE = r"""/* numpy NUMPY_VERSION: PCG64 and the ziggurat's fast path inline (runtime/plant/normal_draws.py) */
#include <stdint.h>
#include <string.h>
typedef struct bitgen {
    void *state;
    uint64_t (*next_uint64)(void *st);
    uint32_t (*next_uint32)(void *st);
    double (*next_double)(void *st);
    uint64_t (*next_raw)(void *st);
} bitgen_t;
double random_standard_normal(bitgen_t *bitgen_state); /* libnpyrandom */

typedef unsigned __int128 u128;
#define PCG_MULT (((u128)2549297995355413924ULL << 64) | 4865540595714422341ULL)
typedef struct { u128 state, inc; uint64_t replay; int pending; } pcg_t;

static inline uint64_t pcg_next(pcg_t *g)
{
    uint64_t hi, lo;
    unsigned rot;
    g->state = g->state * PCG_MULT + g->inc;
    hi = (uint64_t)(g->state >> 64);
    lo = (uint64_t)g->state;
    rot = (unsigned)(g->state >> 122);
    return ((hi ^ lo) >> rot) | ((hi ^ lo) << ((64 - rot) & 63));
}
/* numpy's view of the stream: first the word the fast path rejected, then the generator */
static uint64_t replay_u64(void *st)
{
    pcg_t *g = st;
    if (g->pending) { g->pending = 0; return g->replay; }
    return pcg_next(g);
}
static uint32_t replay_u32(void *st) { return (uint32_t)(replay_u64(st) >> 32); }  /* unused by the normal */
static double replay_double(void *st) { return (double)(replay_u64(st) >> 11) * (1.0 / 9007199254740992.0); }

/* the tables, read from numpy's function with a scripted stream: words[0], then 2^63 (a
 * draw of 0.5, then box 0 with rabs 0: accepted) until it returns */
typedef struct { uint64_t first; long calls; } script_t;
static uint64_t script_u64(void *st) { script_t *s = st; return s->calls++ ? (1ULL << 63) : s->first; }
static double script_double(void *st) { return (double)(script_u64(st) >> 11) * (1.0 / 9007199254740992.0); }
static uint32_t script_u32(void *st) { return (uint32_t)(script_u64(st) >> 32); }
static double probe(uint64_t idx, uint64_t rabs, long *calls)
{
    script_t s = {idx | (rabs << 9), 0};
    bitgen_t b = {&s, script_u64, script_u32, script_double, script_u64};
    double x = random_standard_normal(&b);
    *calls = s.calls;
    return x;
}
static uint64_t ki[256];
static double wi[256];
static int ready;

/* 0 when read; -1 when numpy's function does not behave as a ziggurat of 256 boxes */
long long qrm_normal_init(void)
{
    for (uint64_t i = 0; i < 256; ++i) {
        long calls;
        uint64_t lo = 0, hi = 1ULL << 52;  /* rabs < ki[i] is accepted: ki[i] in [0, 2^52] */
        while (lo < hi) {
            uint64_t mid = lo + (hi - lo) / 2;
            probe(i, mid, &calls);
            if (calls == 1) lo = mid + 1; else hi = mid;
        }
        ki[i] = lo;
        /* a box whose fast path takes rabs = 1 (numpy's box 1 takes none): its width; else
         * only rabs = 0 can be accepted, whose draw is 0 whatever the width */
        wi[i] = ki[i] > 1 ? probe(i, 1, &calls) : 0.0;
        if (ki[i] > 1 && (calls != 1 || !(wi[i] > 0))) return -1;
    }
    ready = 1;
    return 0;
}

/* n draws of Generator.standard_normal from the PCG64 state (state, inc) into out */
long long qrm_normal_fill(uint64_t state_hi, uint64_t state_lo, uint64_t inc_hi, uint64_t inc_lo, long long n,
                          double *out)
{
    pcg_t g = {((u128)state_hi << 64) | state_lo, ((u128)inc_hi << 64) | inc_lo, 0, 0};
    bitgen_t numpy_view = {&g, replay_u64, replay_u32, replay_double, replay_u64};
    if (!ready) return -1;
    for (long long k = 0; k < n; ++k) {
        uint64_t r = pcg_next(&g), idx = r & 0xff, rabs = (r >> 9) & 0x000fffffffffffffULL;
        double x = (double)rabs * wi[idx];
        uint64_t bits;
        memcpy(&bits, &x, 8);
        bits ^= ((r >> 8) & 1) << 63;  /* the sign bit */
        memcpy(&x, &bits, 8);
        if (rabs < ki[idx]) {
            out[k] = x;
        } else {
            g.replay = r;
            g.pending = 1;
            out[k] = random_standard_normal(&numpy_view);
        }
    }
    return 0;
}
"""

_LOCK = threading.Lock()
_FILL: list = []  # [the C function or None], once per process


def _npyrandom() -> Path | None:
    path = Path(np.random.__file__).parent / "lib" / "libnpyrandom.a"
    return path if path.is_file() else None


def _load():
    """The compiled filler (built into the compile cache once), or None."""
    from qrm_toolchain.runtime.model import cache as _cache

    archive = _npyrandom()
    if archive is None:
        return None
    source = _SOURCE.replace("NUMPY_VERSION", np.__version__)
    ldflags = ("-shared", "-Wl,-u,random_standard_normal", str(archive))
    try:
        lib = ctypes.CDLL(str(_cache.build_library("normal_draws", source, ("-O2", "-fPIC"), ldflags)))
    except (_cache.CompilerNotFound, OSError):
        return None
    if lib.qrm_normal_init() != 0:
        return None
    fill = lib.qrm_normal_fill
    fill.restype = ctypes.c_longlong
    fill.argtypes = [ctypes.c_uint64] * 4 + [ctypes.c_longlong, ctypes.POINTER(ctypes.c_double)]
    return fill if _agrees(fill) else None


def _agrees(fill) -> bool:
    """The filler gives numpy's numbers (100,000 draws, some 600 rejected, a few in the
    tail): a numpy whose normal is not this ziggurat keeps its own draws."""
    rng = np.random.default_rng(20240501)
    out = np.empty(100_000)
    return _fill(fill, rng, out) and out.tobytes() == rng.standard_normal(out.size).tobytes()


def _fill(fill, rng: np.random.Generator, out: np.ndarray) -> bool:
    """out (C-contiguous) filled with rng's next draws, rng not advanced; False on failure."""
    st = rng.bit_generator.state["state"]
    s, inc, mask = int(st["state"]), int(st["inc"]), (1 << 64) - 1
    where = out.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    return not fill(s >> 64, s & mask, inc >> 64, inc & mask, out.size, where)


def _filler():
    with _LOCK:
        if not _FILL:
            try:
                _FILL.append(_load())
            except Exception:  # noqa: BLE001 -- any failure to build or load: numpy's own draws
                _FILL.append(None)
        return _FILL[0]


def standard_normal(rng: np.random.Generator, shape: tuple) -> np.ndarray:
    """rng.standard_normal(shape): the same numbers (C order), from rng's current state.
    rng is not advanced: for a generator made for this one call (the disturbances' are)."""
    fill = _filler() if type(rng.bit_generator) is np.random.PCG64 else None
    out = np.empty(shape)
    if fill is None or not _fill(fill, rng, out):
        return rng.standard_normal(shape)
    return out
