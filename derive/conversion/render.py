"""The model file's text from the conversion's data (docs/model-file.md): a TOML
serializer (tomlkit), each value naming its source in a comment."""

from __future__ import annotations

import dataclasses

from .tree import Limits, printable


def _f(x) -> float:
    """A double as the model file holds it (tomlkit writes its repr: it round-trips); -0.0 -> 0.0."""
    return float(x) + 0.0


def _v(v) -> list:
    return [_f(x) for x in v]


def _item(value, comment: str):
    """A TOML value with a comment (printable ASCII only: a name from the description can
    never end the comment and start TOML)."""
    import tomlkit

    it = tomlkit.item(value)
    it.comment(printable(comment))
    return it


def _matrix(J, comment):
    import tomlkit

    rows = tomlkit.array()
    for r in J:
        rows.append(_v(r))
    rows.multiline(True)
    rows.comment(printable(comment))
    return rows


def _quote(names):
    return ", ".join(f"'{n}'" for n in names)


def _fixed(names):
    return f" via fixed joint{'s' if len(names) > 1 else ''} {_quote(names)}" if names else ""


def _links(names):
    if len(names) == 1:
        return f"inertial of link '{names[0]}'"
    return f"inertials of links {_quote(names)}, merged (parallel-axis rule)"


LIMIT_UNITS = {"lower": "rad", "upper": "rad", "effort": "N m", "velocity": "rad/s"}


def _limits_table(lim: Limits | None, name: str):
    import tomlkit

    if lim is None or all(v is None for v in dataclasses.astuple(lim)):
        return None
    t = tomlkit.table()
    for k, unit in LIMIT_UNITS.items():
        v = getattr(lim, k)
        if v is not None:
            t.add(k, _item(_f(v), f"{unit}, limit of joint '{name}'"))
    return t


def _link_table(link):
    import tomlkit

    t = tomlkit.table()
    t.add("mass", _item(_f(link["mass"]), f"kg, {_links(link['links'])}"))
    t.add("inertia", _matrix(link["inertia"], "kg m^2, about the link CoM, joint frame"))
    t.add("com", _item(_v(link["com"]), "m, joint frame"))
    return t


def _joint_table(k, j, previous):
    import tomlkit

    t = tomlkit.table()
    t.add("name", _item(j["name"], f"joint '{j['urdf']}' ({j['type']})"))
    t.add("axis", _item(_v(j["axis"]), f"axis of joint '{j['urdf']}'"))
    if k > 0:
        t.add(
            "origin",
            _item(
                _v(j["origin"]),
                f"m, origin of joint '{j['urdf']}'{_fixed(j['via'])}, in the frame of joint '{previous['urdf']}'",
            ),
        )
    limits = _limits_table(j["limits"], j["urdf"])
    if limits is not None:
        t.add("limits", limits)
    if j["link"] is None:
        t.add(tomlkit.comment("massless: no mass moves with this joint's frame alone"))
    else:
        t.add("link", _link_table(j["link"]))
    return t


def render(d: dict, actuators: dict, actuators_note: str, command: str) -> str:
    """The model file's text (docs/model-file.md), written by a TOML serializer (tomlkit),
    each value naming its source in a comment."""
    import tomlkit

    js = d["joints"]
    off = d["end_effector_offset"]
    ee_what = f"point {_v(off)} of link" if any(off) else "origin of link"
    doc = tomlkit.document()
    for line in (
        f"{d['name']}: a quadrotor with a {len(js)}-joint arm, GENERATED from {d['source']}",
        f"(robot '{d['robot']}', sha256 {d['sha256']})",
        f"by `{command}`.",
        "Do not edit: change the description and regenerate.  Format: docs/model-file.md.",
        f"Quadrotor body: root link '{d['root']}' and the links fixed to it; body frame = the",
        "root link frame moved to their CoM.  Joint frames are parallel to it at zero angles: the",
        "description's fixed rotations are pushed down the chain into the axes, origins, CoMs and inertias.",
        *d["notes"],
    ):
        doc.add(tomlkit.comment(printable(line)))
    doc.add(tomlkit.nl())
    doc.add("name", d["name"])
    doc.add("gravity", _item(9.81, "m/s^2 (a robot description has no gravity)"))
    quad = tomlkit.table()
    quad.add("mass", _item(_f(d["mass"]), f"kg, {_links(d['quad_links'])}"))
    quad.add("inertia", _matrix(d["inertia"], "kg m^2, about the quadrotor CoM, body frame"))
    doc.add("quadrotor", quad)
    arm = tomlkit.table()
    arm.add(
        "mount",
        _item(
            _v(d["mount"]), f"m, origin of joint '{js[0]['urdf']}'{_fixed(js[0]['via'])}, in the quadrotor body frame"
        ),
    )
    arm.add("length", _item(_f(d["length"]), "m, mount to end effector at zero angles, 3 digits (a scale only)"))
    arm.add(
        "end_effector",
        _item(
            _v(d["end_effector"]),
            f"m, {ee_what} '{d['end_effector_link']}'"
            f"{_fixed(d['end_effector_via'])}, in the frame of "
            f"joint '{js[-1]['urdf']}'",
        ),
    )
    joints = tomlkit.aot()
    for k, j in enumerate(js):
        joints.append(_joint_table(k, j, js[k - 1] if k else None))
    arm.add("joints", joints)
    doc.add("arm", arm)
    act = tomlkit.table()
    act.add(tomlkit.comment(printable(actuators_note)))
    for k in actuators:
        act.add(k, _f(actuators[k]))
    doc.add("actuators", act)
    return tomlkit.dumps(doc)
