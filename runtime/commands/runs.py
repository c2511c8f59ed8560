"""The commands that run or render a mission: ``qrm simulate``, ``qrm figures`` (re-plot a
logged run), ``qrm sweep`` (a Monte Carlo campaign) and ``qrm animate`` (a video of a run)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .errors import PROG, _as_options, _error, _input_errors


def _simulate(a) -> int:
    from qrm_toolchain.formats.outputs import check_output_dir
    from qrm_toolchain.formats.terminal import activity
    from qrm_toolchain.runtime.simulation.overrides import prepare
    from qrm_toolchain.runtime.simulation.run import simulate

    fields = {
        "duration": "--duration",
        "dt": "--dt",
        "method": "--method",
        "params": "--params",
        "model": "--model",
        "name": "mission name",
    }
    try:
        kw = dict(duration=a.duration, dt=a.dt, params=a.params, method=a.method, model=a.model)
        if a.params is not None and not a.params.is_file():
            from qrm_toolchain.runtime.simulation.mission import MissionError

            raise MissionError(f"--params = {str(a.params)!r}: no such model file")
        with activity("checking the mission (a new model is derived once, then cached)", not a.no_progress):
            P = prepare(a.mission, fields=fields, **kw)  # every check, before DIR is created
        mission = P.mission
        check_output_dir(a.out)  # fail before simulating, not after
        res = simulate(a.mission, progress=not a.no_progress, **kw)
    except _input_errors() as e:
        _error(e)
        return 2
    try:
        paths = res.save(a.out, figures=not a.no_figures)
    except OSError as e:
        _error(
            f"--out = {str(a.out)!r}: cannot write the run's files ({e.strerror or e}); nothing of this run was written"
        )
        return 1
    m = res.metrics
    print(_run_line(res, mission))
    for line in m.get("joint_limit_violations", ()):
        print(f"  joint limits: {line}")
    for pth in paths:
        print(f"  wrote {pth}")
    if m["status"] != "completed":
        where = "the run" if str(m["status"]).startswith("missed") else "the partial run"
        _error(f"{res.mission}: {m['status']} ({where} is in {a.out})")
        return 1
    return 0


def _run_line(res, mission) -> str:
    """`qrm simulate`'s summary: status, the final errors the mission measures, wall time,
    time spent over the limits.  Every mission is judged on its end effector (the final EE
    error against [success] final_ee_error); a setpoint mission (point stabilization) also
    holds the CoM at Algorithm 1's fixed target, so its final CoM error is a result too --
    along waypoints the CoM reference is Algorithm 1's image of the moving EE reference,
    not a target of the mission, and its error is not printed (it is in the .json)."""
    import numpy as np

    m = res.metrics
    lim = res["limits"]
    errors = [("CoM", "final_com_error")] if mission.reference_kind == "setpoint" else []
    errors.append(("EE", "final_ee_error"))
    measured = ", ".join(
        f"{what} error " + ("n/a" if m.get(key) is None else f"{m[key]:.4f} m") for what, key in errors
    )
    return (
        f"{res.mission}: {m['status']}, final {measured}, wall {m['wall_time_s']:.3f} s, "
        f"rotor limits exceeded {np.count_nonzero(lim[:, 0]) * m['dt']:.3f} s, "
        f"joint limits {np.count_nonzero(lim[:, 1]) * m['dt']:.3f} s"
        f"{' (saturated)' if mission.controller.saturation else ' (not applied: saturation = false)'}"
    )


def _figures(a) -> int:
    from qrm_toolchain.formats import outputs as _fs
    from qrm_toolchain.runtime.export.figures import plot_run
    from qrm_toolchain.runtime.export.run_file import RunFileError, load_run

    if not a.dir.is_dir() or not (runs := sorted(Path(a.dir).glob("*.npz"))):
        _error(f"dir = {str(a.dir)!r}: no <mission>.npz runs there (write them with `qrm simulate MISSION --out DIR`)")
        return 2
    try:
        names = []
        for npz in runs:  # every run checked before anything is plotted
            manifest = npz.with_name(npz.stem + _fs.MANIFEST_SUFFIX)
            # the data must be one complete run; its figures are what is re-plotted here.
            # verify_manifest refuses members outside DIR or not regular files, unread.
            if os.path.lexists(manifest) and (
                why := _fs.verify_manifest(manifest, skip=lambda r: r.startswith("figures/"))
            ):
                raise RunFileError(f"{npz}: not a complete run ({why}; rerun the mission)")
            arrays = load_run(npz)
            names.append(str(arrays["mission"]) if "mission" in arrays else npz.stem)
            _fs.output_path(a.dir, names[-1], ".npz", f"{npz}: mission")
        for npz, name in zip(runs, names):
            with _fs.Unit(a.dir, name, field="mission", keep_others=True) as u:
                for p in plot_run(npz, u.stage_dir("figures")):
                    u.add(f"figures/{p.name}")
            for pth in u.paths:
                print(f"  wrote {pth}")
    except _input_errors() as e:
        _error(e)
        return 2
    return 0


def _sweep(a) -> int:
    from qrm_toolchain.runtime.sweep.campaign import SweepInterrupted, main_sweep
    from qrm_toolchain.runtime.sweep.cluster import ClusterError
    from qrm_toolchain.runtime.sweep.executors import check_executor, default_workers

    workers = default_workers() if a.workers is None else a.workers
    try:
        summary, paths, wall = main_sweep(
            a.spec, a.out, a.executor, workers, progress=not a.no_progress, resume=a.resume, scheduler=a.scheduler
        )
        remote = check_executor(a.executor, a.scheduler)
    except SweepInterrupted as e:
        _error(e)
        return 130
    except _input_errors() as e:
        _error(e)
        return 2
    except ClusterError as e:  # the cluster refusing: one line, as a refusing system is
        _error(e)
        return 1
    n = sum(g["runs"] for g in summary["groups"])
    crashes = sum(g["crashes"] for g in summary["groups"])
    pool = f"{workers} worker{'s' if workers != 1 else ''}" if remote is None else f"scheduler {remote[0]}"
    print(f"{summary['spec']}: {n} runs in {wall:.1f} s ({a.executor}, {pool}), {crashes} crashed")
    for g in summary["groups"]:
        f = g["final_ee_error"]
        print(
            f"  {g['scenario']:>16} {g['controller']:>12}: success {100 * g['success_rate']:5.1f} %, "
            f"final EE error p50 {_metres(f['p50'])} m, p95 {_metres(f['p95'])} m, crashes {g['crashes']}"
        )
    for pth in paths:
        print(f"  wrote {pth}")
    return 0


def _animate(a) -> int:
    import importlib.util

    from qrm_toolchain.formats.outputs import check_output_file
    from qrm_toolchain.formats.terminal import bar
    from qrm_toolchain.runtime.export.animation import NO_FFMPEG, animate

    if a.out.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        _error(NO_FFMPEG)  # a missing extra is bad input (2), told before a frame is drawn, as derive's are
        return 2
    try:
        check_output_file(a.out)  # a file in the way of its directory: bad input, in the --out wording
        with bar(0, "animate", "frame", requested=not a.no_progress) as b:

            def tick(done, total):
                b.total = total
                b.update(done - b.n)

            fps = {} if a.fps is None else {"fps": a.fps}
            fps |= {k: v for k, v in (("size", a.size), ("follow", a.follow)) if v is not None}
            path = animate(
                a.run,
                a.out,
                progress=tick,
                model=a.model,
                notice=lambda line: print(f"{PROG}: note: {line}", file=sys.stderr),
                **fps,
            )
    except (*_input_errors(), ValueError) as e:
        _error(_as_options(e, {"out": "--out", "fps": "--fps", "size": "--size", "model": "--model"}))
        return 2
    except ImportError as e:  # the [video] extra missing (found after the check above): bad input too
        if e.name != "imageio_ffmpeg":
            raise
        _error(e)
        return 2
    print(f"  wrote {path}")
    return 0


def _metres(v) -> str:
    return "  n/a" if v is None else f"{v:.3f}"
