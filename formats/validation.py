"""One-line validation errors for the TOML inputs (model files, missions, sweep specs).

Every helper takes the exception class to raise, so that each input keeps its own
error type (ModelFileError, MissionError, SweepError) while the rules and the
message format ``<src>: <field> = <value>: <rule>`` are written once.
Stdlib only (formats/ is the bottom package that derive/ and runtime/ both import).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

_MAX_REPR = 160      # longer values are elided so that a message stays readable


class _Missing:
    def __repr__(self):
        return "<missing>"


MISSING = _Missing()


def show(value) -> str:
    """repr(value) on one line, elided past _MAX_REPR characters."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= _MAX_REPR else text[:_MAX_REPR - 3] + "..."


def fail(error_cls, src: str, path: str, value, rule: str):
    raise error_cls(f"{src}: {path} = {show(value)}: {rule}")


def check_keys(error_cls, src, path, table, required, optional=(), *, listed=None,
               missing=MISSING, top="<top>"):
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


def number(error_cls, src, path, v, *, positive=False, nonneg=False, lo=None, hi=None,
           lo_open=False, terse=False) -> float:
    """v (a TOML integer or float, not a bool, finite) as a float, within the bounds
    asked for: > 0, >= 0 and/or [lo, hi] ((lo, hi] with lo_open).
    terse: a non-number and a non-finite value break the one rule "must be a finite
    number" and the bounds see v as given (missions, sweep specs); otherwise the type
    is named and v is checked as a float (model files)."""
    _real(error_cls, src, path, v, terse)
    if not terse:
        v = float(v)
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
    return float(v)


def _real(error_cls, src, path, v, terse):
    # bool is an int subclass, but `true` is no number in an input file.
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        fail(error_cls, src, path, v, "must be a finite number" if terse else f"must be a number, not {type(v).__name__}")
    if terse and not math.isfinite(v):
        fail(error_cls, src, path, v, "must be a finite number")


def vector(error_cls, src, path, v, n, *, terse=False) -> tuple[float, ...]:
    """A list of n numbers (element i named path[i]) as a tuple of floats."""
    if not isinstance(v, list) or len(v) != n:
        fail(error_cls, src, path, v, f"must be a list of {n} numbers")
    return tuple(number(error_cls, src, f"{path}[{i}]", x, terse=terse) for i, x in enumerate(v))


def named_tables(error_cls, src, path, v, parse_one, noun, hint=""):
    """(items, names): a non-empty array of tables, each parsed by
    parse_one(src, f"{path}[{i}]", table) into an object with a distinct .name."""
    if not isinstance(v, list) or not v:
        fail(error_cls, src, path, v, f"must be a non-empty array of tables{hint}")
    items = tuple(parse_one(src, f"{path}[{i}]", t) for i, t in enumerate(v))
    names = [x.name for x in items]
    if len(set(names)) != len(names):
        fail(error_cls, src, path, names, f"{noun} names must be distinct")
    return items, names


def load_toml(error_cls, path: Path, kind: str, unreadable=None) -> tuple[bytes, dict]:
    """(raw bytes, decoded document) of a TOML file; an unreadable file, bad UTF-8 or
    bad TOML is one error_cls line.  unreadable(OSError) -> message replaces the
    default "<path>: cannot read <kind> (<reason>)"."""
    try:
        raw = path.read_bytes()
    except OSError as e:
        msg = unreadable(e) if unreadable else f"{path}: cannot read {kind} ({e.strerror})"
        raise error_cls(msg) from None
    try:
        return raw, tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise error_cls(f"{path}: not valid TOML ({e})") from None
