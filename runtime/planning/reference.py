"""``[reference] kind = "planned"``: a mission tracks a plan (``plan = "DIR"``, a ``qrm plan`` output).

The plan's end-effector path and its yaw and joint angles at the knots enter the closed loop
as the reference rows every law reads (runtime.control.references: value and derivatives
1..4): a quintic interpolating spline through the knots (C^4, what the locked law
differentiates), at rest at both ends (the plan starts and ends with qd = 0); after the
plan's horizon the last knot is held.  The plan must be for the mission's model: its
model_sha256 (the generated set's model file) is checked against the mission's model file.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import make_lsq_spline

from qrm_toolchain.formats import model_file as MF
from qrm_toolchain.runtime.control.references import ORDERS

SPLINE_DEGREE = 5
KNOT_SPACING = 0.25  # s, between the fitted spline's knots (the plan's are its samples)
END_HOLD = 1.0  # s of the plan's last knot held, fitted with the plan: the spline comes to rest smoothly


@dataclass(frozen=True)
class Planned:
    """What a planned mission keeps of its plan: the directory, the knot times and the
    end-effector (k, 3) and shape (k, 1 + n: yaw, joints) values at the knots."""

    directory: str
    t: np.ndarray
    ee: np.ndarray
    shape: np.ndarray
    waypoints: np.ndarray
    waypoint_times: np.ndarray


class Spline:
    """Signals through knots, sampled like references.Waypoints/Polynomials: (n, 5, d), the
    value and derivatives 1..4 (held constant, derivatives 0, outside the knots)."""

    def __init__(self, t: np.ndarray, values: np.ndarray):
        h = float(t[1] - t[0])
        pad = np.arange(1, int(round(END_HOLD / h)) + 1) * h + t[-1]  # the hold after the plan, fitted too
        t, values = np.r_[t, pad], np.vstack([values, np.tile(values[-1], (pad.size, 1))])
        self.t0, self.t1 = float(t[0]), float(t[-1])
        self.first, self.last = values[0], values[-1]
        s = _fit(t, values)
        self._orders = [s] + [s.derivative(k) for k in range(1, ORDERS)]
        # What the reference's readers and the row caches (runtime.simulation.signals) key
        # on, as for Waypoints and Polynomials: the knots, and one entry per signal.
        self.points, self.times = values, t
        self.coefficients = tuple(tuple(v.tolist()) for v in values.T)

    def sample(self, t: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        t = np.asarray(t, dtype=float).ravel()
        out = np.empty((t.size, ORDERS, len(self.coefficients))) if out is None else out
        inside = (t >= self.t0) & (t <= self.t1)
        tc = np.clip(t, self.t0, self.t1)
        for k, s in enumerate(self._orders):
            out[:, k] = np.where(inside[:, None], s(tc), 0.0) if k else s(tc)
        out[t < self.t0, 0] = self.first
        out[t > self.t1, 0] = self.last
        return out


def _model_sha256(model: Path) -> str | None:
    """The sha256 of a model file, or a generated directory's (layout.json's model_sha256)."""
    if model.is_dir():
        import json

        return json.loads((model / "layout.json").read_text(encoding="utf-8")).get("model_sha256")
    return hashlib.sha256(model.read_bytes()).hexdigest() if model.is_file() else None


def _fit(t: np.ndarray, values: np.ndarray):
    """The least-squares quintic spline through the plan's knots with knots KNOT_SPACING apart:
    the plan's inputs are held over each interval, so its accelerations jump at every knot
    and an interpolating spline's 3rd and 4th derivatives ring (10^4-10^5 at 0.05 s knots);
    the locked law differentiates the reference four times."""
    k = SPLINE_DEGREE
    n_inner = max(int(round((t[-1] - t[0]) / KNOT_SPACING)) - 1, 0)
    inner = np.linspace(t[0], t[-1], n_inner + 2)[1:-1]
    knots = np.r_[[t[0]] * (k + 1), inner, [t[-1]] * (k + 1)]
    s = make_lsq_spline(t, values, knots, k=k)
    # A clamped B-spline's derivatives 1..r vanish at an end where its r + 1 end coefficients
    # are equal: at rest at the start (the run starts with qd = 0) and, at the end of the
    # hold, with every derivative the locked law reads zero (no kick when the hold begins).
    s.c[:2] = values[0]
    s.c[-ORDERS:] = values[-1]
    return s


def planned_reference(planned: Planned):
    """The Reference (runtime.control.references) of a planned mission."""
    from qrm_toolchain.runtime.control.references import Reference

    return Reference(Spline(planned.t, planned.ee), Spline(planned.t, planned.shape))


def parse_planned(src: str, value, model, error) -> Planned:
    """[reference] plan = "DIR" (relative to the mission file) read and checked for the
    mission's model (a model file path, None: the paper's).  error: the mission's error class."""
    from qrm_toolchain.runtime.planning.output import read_plan

    if not isinstance(value, str) or not value or "\0" in value:
        raise error(f"{src}: reference.plan = {value!r}: must be the path of a plan directory (qrm plan --out DIR)")
    path = Path(value)
    if not path.is_absolute() and src != "<memory>":
        path = Path(src).parent / path
    arrays, report = read_plan(path, field=f"{src}: reference.plan", error=error)
    model_file = MF.DEFAULT_MODEL if model is None else Path(model)
    want = _model_sha256(model_file)
    if want is not None and report.get("model_sha256") != want:
        raise error(
            f"{src}: reference.plan = {value!r}: planned for another model (model_sha256 "
            f"{str(report.get('model_sha256'))[:12]}..., the mission's model {model_file.name} is {want[:12]}...)"
        )
    x, t = np.asarray(arrays["x"], dtype=float), np.asarray(arrays["t"], dtype=float)
    nq = x.shape[1] // 2
    if "ee" not in arrays or arrays["ee"].shape != (t.size, 3) or t.size < SPLINE_DEGREE + 1:
        raise error(f"{src}: reference.plan = {value!r}: plan.npz has no end-effector path of {t.size} knots")
    return Planned(
        directory=str(path),
        t=t,
        ee=np.asarray(arrays["ee"], dtype=float),
        shape=x[:, 5:nq],
        waypoints=np.asarray(arrays.get("waypoints", np.zeros((0, 3))), dtype=float),
        waypoint_times=np.asarray(arrays.get("waypoint_times", np.zeros(0)), dtype=float),
    )
