"""The commands that read a model or the missions and report or write them, running
nothing: ``qrm missions``, ``qrm models``, ``qrm sweeps`` (the shipped names, one line
each), ``qrm model`` (its summary), ``qrm export-mjcf`` and ``qrm
export-controller`` (the controller as freestanding C99)."""

from __future__ import annotations

import math
from pathlib import Path

from .errors import _as_options, _error, _input_errors


def _missions(a) -> int:
    from qrm_toolchain.runtime.simulation import mission as missions

    try:
        rows = [missions.load(name) for name in missions.names()]  # each checked as `simulate` would
    except _input_errors() as e:
        _error(e)
        return 2
    width = max(len(m.name) for m in rows)
    for m in rows:
        model = Path(m.model).stem if m.model else "paper"
        print(f"{m.name:<{width}}  {model:<12} {m.duration:6.1f} s  {m.description}")
    return 0


def _models(a) -> int:
    """`qrm models`: the shipped models, one line each (as `qrm missions`): the name `qrm
    model NAME`, `--model NAME` and a mission's `model =` take, the joints, the total mass."""
    from qrm_toolchain.formats import model_file as MF
    from qrm_toolchain.formats.resources import shipped, shipped_names

    try:
        rows = [(name, MF.load(shipped("model", name))) for name in shipped_names("model")]  # each checked
    except _input_errors() as e:
        _error(e)
        return 2
    width = max(len(name) for name, _ in rows)
    for name, mdl in rows:
        total = mdl.mass + sum(j.link.mass for j in mdl.joints if j.link is not None)
        joints = f"{len(mdl.joints)} joint{'s' if len(mdl.joints) != 1 else ''}"
        print(f"{name:<{width}}  {joints:<9} {total:6.2f} kg  {', '.join(mdl.joint_names)}")
    return 0


def _sweeps(a) -> int:
    """`qrm sweeps`: the shipped sweep specs, one line each (as `qrm missions`): the name
    `qrm sweep NAME` takes, its mission, its run count (runs x scenarios x controllers) and
    its description.  Read, not drawn: checking a spec's runs builds its model."""
    from qrm_toolchain.formats import validation as V
    from qrm_toolchain.formats.resources import shipped, shipped_names
    from qrm_toolchain.runtime.sweep.spec import SweepError

    rows = []
    try:
        for name in shipped_names("sweep"):
            _, data = V.load_toml(SweepError, shipped("sweep", name), "sweep spec")
            count = data.get("runs", 0) * len(data.get("scenario", [])) * len(data.get("controllers", []))
            rows.append((name, str(data.get("mission", "")), count, str(data.get("description", ""))))
    except (*_input_errors(), TypeError) as e:
        _error(e)
        return 2
    width, mission_width = max(len(r[0]) for r in rows), max(len(r[1]) for r in rows)
    for name, mission, count, description in rows:
        print(f"{name:<{width}}  {mission:<{mission_width}} {count:6d} runs  {description}".rstrip())
    return 0


def _model(a) -> int:
    from qrm_toolchain.formats import model_file as MF

    try:
        from qrm_toolchain.runtime.export.mjcf import model_file  # the one model-argument -> file rule

        mdl = MF.load(model_file(a.model))
    except _input_errors() as e:
        _error(e)
        return 2
    for line in model_summary(mdl):
        print(line)
    try:
        from qrm_toolchain.runtime.simulation.linearization import hover_report

        for line in hover_report(model_file(a.model)):
            print(line)
    except (*_input_errors(), ValueError) as e:  # a trim that does not exist is a finding, not a failure
        print(f"  hover linearization: not available ({e})")
    return 0


def model_summary(mdl) -> list[str]:
    """`qrm model`: the bodies, joints and parameters of a model, its mass and hover thrust."""
    links = [j for j in mdl.joints if j.link is not None]
    total = mdl.mass + sum(j.link.mass for j in links)
    hover = total * mdl.gravity
    act = mdl.actuators
    w_hover = math.sqrt(hover / (4 * act.thrust_coefficient))
    out = [
        f"model {mdl.name} ({mdl.source})",
        f"  coordinates ({mdl.nq}): {', '.join(mdl.coordinate_names)}",
        f"  bodies ({1 + len(links)}): quadrotor {mdl.mass:g} kg"
        + "".join(f", link on {j.name} {j.link.mass:g} kg" for j in links),
    ]
    out.append(f"  joints ({len(mdl.joints)}):")
    for j in mdl.joints:
        carried = f"link {j.link.mass:g} kg, CoM {list(j.link.com)} m" if j.link else "massless frame"
        out.append(f"    {j.name:<12} axis {list(j.axis)}, origin {list(j.origin)} m, {carried}")
        if j.limits is not None:
            out.append(f"    {'':<12} limits: {joint_limits_text(j.limits, act.max_joint_torque)}")
    out += [
        f"  end effector: {list(mdl.end_effector)} m in the last joint's frame",
        f"  parameters ({len(mdl.param_names)}): {', '.join(mdl.param_names)}",
        f"  total mass: {total:g} kg; hover thrust m g = {hover:.4g} N "
        f"({hover / 4:.4g} N per rotor, {w_hover:.4g} rad/s of {act.max_rotor_speed:g} max)",
    ]
    return out


def joint_limits_text(lim, default_torque: float) -> str:
    """A joint's [arm.joints.limits] on one line; without an effort, the torque limit in force."""
    parts = []
    if lim.lower is not None:
        parts.append(f"position [{lim.lower:g}, {lim.upper:g}] rad")
    parts.append(
        f"effort {lim.effort:g} N m"
        if lim.effort is not None
        else f"effort {default_torque:g} N m ([actuators] max_joint_torque)"
    )
    if lim.velocity is not None:
        parts.append(f"velocity {lim.velocity:g} rad/s")
    return ", ".join(parts)


def _export_mjcf(a) -> int:
    from qrm_toolchain.formats.outputs import check_output_file
    from qrm_toolchain.runtime.export.mjcf import write_mjcf

    try:
        check_output_file(a.out)  # a file in the way of its directory: bad input, in the --out wording
        path = write_mjcf(a.model, out=a.out)
    except (*_input_errors(), ValueError) as e:
        _error(_as_options(e, {"out": "--out"}))
        return 2
    print(f"  wrote {path}")
    print(f"  view it: python -m mujoco.viewer --mjcf {path}")
    return 0


def _export_controller(a) -> int:
    from qrm_toolchain.runtime.export.controller_c import ExportError, export

    try:
        from qrm_toolchain.formats.outputs import check_output_dir

        check_output_dir(a.out, create=False)  # the one refusal; made only by the export (formats.outputs)
        paths = export(a.out, mission=a.mission, model=a.model, float32=a.float32)
    except _input_errors() as e:
        _error(_as_options(e, {"mission": "--mission", "model": "--model"}))
        return 2
    except (ExportError, FileNotFoundError) as e:
        _error(e)
        return 1
    for pth in paths:
        print(f"  wrote {pth}")
    return 0
