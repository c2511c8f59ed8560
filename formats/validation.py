"""One-line validation errors for the TOML inputs (model files, missions, sweep specs).

Every helper takes the exception class to raise, so that each input keeps its own
error type (ModelFileError, MissionError, SweepError) while the rules and the
message format ``<src>: <field> = <value>: <rule>`` are written once.
Stdlib only (formats/ is the bottom package that derive/ and runtime/ both import).
"""

from __future__ import annotations

import math
import numbers
import re
import tomllib
from collections.abc import Callable, Collection, Iterable
from pathlib import Path
from typing import Any, NoReturn, Protocol, TypeVar

_MAX_REPR = 160  # longer values are elided so that a message stays readable
# An input file larger than this, or with a longer line, is refused before parsing (the
# largest bundled one is ~5 kB); a document nested deeper than MAX_DEPTH after parsing too.
# (tomllib recurses per nesting level and is quadratic in a dotted key's length: 50,000
# nested arrays were a 3,000-line RecursionError, a 400 kB dotted key a minute's parse.)
MAX_INPUT_BYTES = 4 << 20
MAX_LINE_CHARS = 16384
MAX_DEPTH = 32
# A name that becomes a file name (a mission's, a sweep spec's or scenario's): one path
# component, never ".", ".." or hidden, no separator, no NUL, no space, printable ASCII.
FILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
FILE_NAME_RULE = (
    "must be a file name: a letter or digit, then up to 99 letters, digits, '.', '_' or '-' (no '/', no leading '.')"
)


class _Missing:
    def __repr__(self) -> str:
        return "<missing>"


MISSING = _Missing()

# The exception each input raises (ModelFileError, MissionError, SweepError): built from
# the one-line message.
ErrorClass = type[Exception]


class _Named(Protocol):
    @property
    def name(self) -> str: ...


_Item = TypeVar("_Item", bound=_Named)


def show(value: object) -> str:
    """repr(value) on one line, elided past _MAX_REPR characters."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= _MAX_REPR else text[: _MAX_REPR - 3] + "..."


def fail(error_cls: ErrorClass, src: str, path: str, value: object, rule: str) -> NoReturn:
    raise error_cls(f"{src}: {path} = {show(value)}: {rule}")


def check_keys(
    error_cls: ErrorClass,
    src: str,
    path: str,
    table: object,
    required: Collection[str],
    optional: Collection[str] = (),
    *,
    listed: Iterable[str] | None = None,
    missing: object = MISSING,
    top: str = "<top>",
) -> None:
    """A table with every required key and no key outside required + optional.
    listed: the allowed keys in the order the message names them (default sorted);
    missing: the value shown for an absent key; top: the field shown for path ''."""
    if not isinstance(table, dict):
        fail(error_cls, src, path or top, table, "must be a table")
    allowed = (*required, *optional)
    for k in table:
        if k not in allowed:
            names = ", ".join(sorted(allowed) if listed is None else listed)
            fail(error_cls, src, f"{path}.{k}" if path else k, table[k], f"unknown key (allowed: {names})")
    for k in required:
        if k not in table:
            fail(error_cls, src, f"{path}.{k}" if path else k, missing, "missing required key")


def number(
    error_cls: ErrorClass,
    src: str,
    path: str,
    v: Any,
    *,
    positive: bool = False,
    nonneg: bool = False,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    terse: bool = False,
) -> float:
    """v (a real number: a TOML integer or float, or from Python any numbers.Real such as
    numpy's np.float32 and np.int64; never a bool or np.bool_; finite) as a float, within
    the bounds asked for: > 0, >= 0 and/or [lo, hi] ((lo, hi] with lo_open).
    terse: a non-number and a non-finite value break the one rule "must be a finite
    number" and the bounds see v as given (missions, sweep specs); otherwise the type
    is named and v is checked as a float (model files).  An integer too large for a
    float (10**400) is not finite."""
    _real(error_cls, src, path, v, terse)
    x = _as_float(v)
    if not terse:
        v = x
        if not math.isfinite(v):
            fail(error_cls, src, path, v, "must be finite")
    if positive and not v > 0:
        fail(error_cls, src, path, v, "must be > 0")
    if nonneg and v < 0:
        fail(error_cls, src, path, v, "must be >= 0")
    if lo is not None or hi is not None:
        lo, hi = -math.inf if lo is None else lo, math.inf if hi is None else hi
        if v < lo or (lo_open and v == lo) or v > hi:
            fail(error_cls, src, path, v, f"must be in {'(' if lo_open else '['}{lo}, {hi}]")
    return x


def is_real(v: object) -> bool:
    """A real number as an input (numbers.Real: int, float, numpy's floating and integer
    scalars, Fraction), not a bool (an int subclass, but `true` is no number)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _as_float(v: Any) -> float:
    try:
        return float(v)
    except OverflowError:  # an int beyond the double range
        return math.inf if v > 0 else -math.inf


def _real(error_cls: ErrorClass, src: str, path: str, v: object, terse: bool) -> None:
    if not is_real(v):
        fail(
            error_cls, src, path, v, "must be a finite number" if terse else f"must be a number, not {type(v).__name__}"
        )
    if terse and not math.isfinite(_as_float(v)):
        fail(error_cls, src, path, v, "must be a finite number")


def vector(error_cls: ErrorClass, src: str, path: str, v: object, n: int, *, terse: bool = False) -> tuple[float, ...]:
    """A list of n numbers (element i named path[i]) as a tuple of floats."""
    if not isinstance(v, list) or len(v) != n:
        fail(error_cls, src, path, v, f"must be a list of {n} numbers")
    return tuple(number(error_cls, src, f"{path}[{i}]", x, terse=terse) for i, x in enumerate(v))


def file_name(error_cls: ErrorClass, src: str, path: str, v: object) -> str:
    """A name that is used as (part of) an output file name: FILE_NAME, nothing else."""
    if not isinstance(v, str) or not FILE_NAME.fullmatch(v):
        fail(error_cls, src, path, v, FILE_NAME_RULE)
    return v


def named_tables(
    error_cls: ErrorClass,
    src: str,
    path: str,
    v: object,
    parse_one: Callable[[str, str, Any], _Item],
    noun: str,
    hint: str = "",
) -> tuple[tuple[_Item, ...], list[str]]:
    """(items, names): a non-empty array of tables, each parsed by
    parse_one(src, f"{path}[{i}]", table) into an object with a distinct .name."""
    if not isinstance(v, list) or not v:
        fail(error_cls, src, path, v, f"must be a non-empty array of tables{hint}")
    items = tuple(parse_one(src, f"{path}[{i}]", t) for i, t in enumerate(v))
    names = [x.name for x in items]
    if len(set(names)) != len(names):
        fail(error_cls, src, path, names, f"{noun} names must be distinct")
    return items, names


def load_toml(
    error_cls: ErrorClass, path: Path, kind: str, unreadable: Callable[[OSError], str] | None = None
) -> tuple[bytes, dict[str, Any]]:
    """(raw bytes, decoded document) of a TOML file; an unreadable file, one larger than
    MAX_INPUT_BYTES, bad UTF-8, bad TOML or TOML nested too deeply for the parser is one
    error_cls line.  unreadable(OSError) -> message replaces the default
    "<path>: cannot read <kind> (<reason>)"."""
    from .files import open_regular  # a FIFO or a device given as an input never blocks

    try:
        with open_regular(path, what=kind) as f:
            raw = f.read(MAX_INPUT_BYTES + 1)
    except OSError as e:
        msg = unreadable(e) if unreadable else f"{path}: cannot read {kind} ({e.strerror})"
        raise error_cls(msg) from None
    if len(raw) > MAX_INPUT_BYTES:
        raise error_cls(f"{path}: {kind} larger than {MAX_INPUT_BYTES} bytes (more than an input file holds)")
    longest = max(map(len, raw.split(b"\n")), default=0)
    if longest > MAX_LINE_CHARS:
        raise error_cls(f"{path}: not valid TOML (a line of {longest} bytes; at most {MAX_LINE_CHARS})")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        reason = " ".join(str(e).split())
        raise error_cls(f"{path}: not valid TOML ({reason})") from None
    except RecursionError:
        raise error_cls(f"{path}: not valid TOML (arrays or tables nested too deeply for the parser)") from None
    if (d := _depth(data)) > MAX_DEPTH:
        raise error_cls(f"{path}: not valid TOML (nested too deeply: {d} levels, at most {MAX_DEPTH})")
    return raw, data


def _depth(doc: object) -> int:
    """The nesting depth of a decoded document (iterative: no recursion limit)."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_DEPTH:
            return d
        if isinstance(node, dict):
            stack.extend((v, d + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, d + 1) for v in node)
    return deepest
