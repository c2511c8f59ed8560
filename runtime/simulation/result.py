"""runtime.simulation.result: a logged run (Result: its arrays, metrics and
parameters; save, to_dataframe, plot)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qrm_toolchain.formats import outputs as _fs

if TYPE_CHECKING:
    import matplotlib.figure
    import pandas


@dataclass
class Result:
    """A logged run: ``res["q"]`` (steps x nq) and every other logged array by name, the
    metrics, the plant's and the controller's parameters, and the model's layout."""

    mission: str
    arrays: dict[str, np.ndarray]
    metrics: dict[str, Any]
    params: dict[str, float]
    controller_params: dict[str, float] = field(default_factory=dict)
    layout: dict[str, Any] = field(default_factory=dict)  # the model's generated layout

    def __getitem__(self, k: str) -> np.ndarray:
        return self.arrays[k]

    # The metrics a run's headline shows when it has them, with their units.
    _HEADLINE = (
        ("mission_met", "mission met", ""),
        ("final_com_error", "final CoM error", " m"),
        ("final_ee_error", "final EE error", " m"),
        ("settling_time_attitude", "attitude settled", " s"),
        ("wall_time_s", "wall", " s"),
    )

    def __repr__(self) -> str:
        """The run's headline on a few lines (the arrays are ``arrays``, the metrics
        ``metrics``): mission, model, duration, steps, status and the main metrics."""
        m = self.metrics
        t = self.arrays.get("t")
        steps = m.get("steps", None if t is None else np.asarray(t).size)
        duration = m.get("duration", None if t is None or not np.size(t) else float(np.asarray(t)[-1]))
        model = self.layout.get("name") or m.get("model")
        status = m.get("status")
        head = f"<Result {self.mission!r} (model {model!r}): {_number(duration)} s, {steps} steps, status {status!r}"
        shown = [f"{label} {_number(m[k])}{unit}" for k, label, unit in self._HEADLINE if k in m]
        arrays = (
            f"arrays: {', '.join(list(self.arrays)[:6])}{', ...' if len(self.arrays) > 6 else ''} ({len(self.arrays)})"
        )
        return "\n ".join([head, *(["; ".join(shown)] if shown else []), arrays]) + ">"

    def save(self, out_dir: str | Path, figures: bool = False) -> list[Path]:
        """DIR/<mission>.npz (every logged array + params JSON), DIR/<mission>.json
        (metrics; strict JSON, a non-finite metric is null) and with figures=True
        DIR/figures/<mission>-*.png, written as one unit (formats.outputs.Unit): staged,
        fsync'ed, moved into place under DIR's lock, DIR/<mission>.manifest.json last.
        The mission name must be a plain file name (it is checked, and the files are
        resolved under DIR).  On any error nothing of this run is left in DIR."""
        out = Path(out_dir)
        npz = _fs.output_path(out, self.mission, ".npz", "mission")
        js = _fs.output_path(out, self.mission, ".json", "mission")
        with _fs.Unit(out, self.mission, field="mission") as u:
            with _fs.atomic_file(u.stage(npz.name)) as f:
                payload: dict[str, Any] = {
                    **self.arrays,
                    "params": np.array(_fs.dumps_json(self.params)),
                    "controller_params": np.array(_fs.dumps_json(self.controller_params)),
                    "mission": np.array(self.mission),
                    "layout": np.array(_fs.dumps_json(self.layout)),
                }
                np.savez_compressed(f, **payload)
            _fs.write_json(u.stage(js.name), self.metrics)
            if figures:
                from qrm_toolchain.runtime.export.figures import plot_run

                for p in plot_run(u.dir / npz.name, u.stage_dir("figures")):
                    u.add(f"figures/{p.name}")
        paths: list[Path] = u.paths
        return paths

    # Components of the logged arrays, by array name (a width is not enough: a 1-joint
    # arm's shape has as many components as there are rotors).
    _COORDINATES = ("q", "qd", "tau")
    _SHAPE = ("zeta_ref", "zeta_ref_dot", "zeta_ref_ddot", "tau_S", "NT_tau_hat", "NT_tau_d", "S_s")
    _AXES = ("x", "y", "z")

    def _components(self, key: str, width: int) -> tuple[str, ...]:
        from qrm_toolchain.runtime.control.laws import LIMIT_FIELDS

        coords = tuple(
            self.layout.get("coordinate_names")
            or (
                "x",
                "y",
                "z",
                "phi_r",
                "phi_p",
                "phi_y",
                *(f"theta{i + 1}" for i in range(self.arrays["q"].shape[1] - 6)),
            )
        )
        if key in self._COORDINATES:
            return coords
        if key in self._SHAPE:
            return coords[3:]
        if key == "limits":
            return LIMIT_FIELDS
        if key == "chain_points":  # the base (quadrotor CoM), each joint's origin, the EE
            return tuple(f"{p}.{x}" for p in ("base", *coords[6:], "ee") for x in self._AXES)
        if width == len(self._AXES):
            return self._AXES
        return tuple(str(i + 1) for i in range(width))  # rotors 1..4, other signals

    def to_dataframe(self) -> pandas.DataFrame:
        """The logged run as a pandas DataFrame, one row per logged time.

        Columns: ``t`` [s], then every per-step array in log order; a scalar signal keeps
        its name (``thrust``), a vector one is ``<array>.<component>``:
          q, qd, tau                     .<coordinate>: q.x, q.phi_r, q.<joint name>, qd.x ...
          zeta_ref(_dot, _ddot), tau_S, NT_tau_hat, NT_tau_d, S_s
                                         .<shape coordinate>: zeta_ref.phi_y, tau_S.<joint> ...
          3-vectors (eta_ee, eta_qm, eta0, u_ct, tau_hat, tau_d, tau_b, z, S_l ...)  .x .y .z
          rotor_speed, rotor_speed_sq    .1 .. .4 (Remark 2's rotor numbering)
          limits                         .rotors_saturated, .joints_saturated, .vertical_floor
          chain_points                   .base.x, .<joint name>.x (that joint's origin), .ee.x ...
        The coordinate and joint names are the model's (its layout).  Arrays that are not
        one row per step (observer_gamma, waypoints_ee, waypoint_times) stay in ``arrays``;
        ``df.attrs`` holds the mission and model names.  Needs the [dataframe] extra."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_dataframe needs pandas: pip install 'qrm-toolchain[dataframe]'") from None
        t = np.asarray(self.arrays["t"])
        cols = {"t": t}
        for key, v in self.arrays.items():
            v = np.asarray(v)
            if key == "t" or v.ndim == 0 or v.shape[0] != t.size:
                continue
            if v.ndim == 1:
                cols[key] = v
                continue
            names = self._components(key, v.shape[1])
            cols.update((f"{key}.{c}", v[:, i]) for i, c in enumerate(names))
        df = pd.DataFrame(cols)
        df.attrs.update(mission=self.mission, model=self.layout.get("name"))
        return df

    def plot(self) -> matplotlib.figure.Figure:
        """A matplotlib Figure of the run (runtime.export.figures.overview: positions against
        their references, attitude, one panel per joint, CoM/EE errors, thrust and joint
        torques).  Nothing is written or shown; it draws headless (Agg):
        ``result.plot().savefig("run.png")``."""
        from qrm_toolchain.runtime.export import figures, run_file

        # figures is not annotated yet (mypy's strict list): its Figure is taken as declared here
        fig: matplotlib.figure.Figure = figures.overview(*run_file.run_arrays(self))  # type: ignore[no-untyped-call]
        return fig


def _number(v: Any) -> str:
    """A metric as a headline shows it: 4 significant digits, anything else as it is."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
        return str(v)
    return f"{float(v):.4g}"
