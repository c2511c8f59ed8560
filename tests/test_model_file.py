"""The model-file loader (docs/model-file.md): Table I loads, the record is
immutable, and every malformed variant of paper.toml is rejected with a one-line
ModelFileError naming the file, the field and the offending value."""

from __future__ import annotations

import dataclasses
import hashlib
import tomllib

import numpy as np
import pytest

from qrm_toolchain.derive.algebra import algebra_for
from qrm_toolchain.formats.model_file import (
    DEFAULT_MODEL,
    MAX_JOINTS,
    PARAM_NAMES,
    JointLimits,
    ModelFileError,
    check_model,
    load,
    param_names,
    parse,
    with_parameters,
)

TEXT = DEFAULT_MODEL.read_text()


def base() -> dict:
    return tomllib.loads(TEXT)


def edit(path: str, value):
    """A mutation setting data[path] (dotted keys, integer list indices)."""

    def f(d):
        *head, last = [int(k) if k.isdigit() else k for k in path.split(".")]
        for k in head:
            d = d[k]
        d[last] = value

    return f


def drop(path: str):
    def f(d):
        *head, last = [int(k) if k.isdigit() else k for k in path.split(".")]
        for k in head:
            d = d[k]
        del d[last]

    return f


def text(old: str, new: str):
    """A mutation of the TOML text (for what a dict cannot hold, e.g. nan, inf)."""
    assert old in TEXT, old
    return TEXT.replace(old, new, 1)


Q, L1 = "quadrotor", "arm.joints.1.link"
DIAG = lambda a, b, c: [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]]  # noqa: E731

# (id, mutation: callable on the dict or replaced TOML text, field named, value named)
CASES = [
    ("zero-mass", edit(f"{Q}.mass", 0.0), "quadrotor.mass", "0.0"),
    ("negative-mass", edit(f"{Q}.mass", -5.0), "quadrotor.mass", "-5.0"),
    ("zero-link-mass", edit(f"{L1}.mass", 0), "arm.joints[1].link.mass", "0"),
    ("string-mass", edit(f"{Q}.mass", "5.0"), "quadrotor.mass", "'5.0'"),
    ("bool-mass", edit(f"{Q}.mass", True), "quadrotor.mass", "True"),
    ("nan-gravity", text("gravity = 9.81", "gravity = nan"), "gravity", "nan"),
    ("inf-length", text("length = 0.5", "length = inf"), "arm.length", "inf"),
    ("negative-inf-mass", text("mass = 1.0", "mass = -inf"), "arm.joints[1].link.mass", "-inf"),
    ("nan-inertia-entry", text("[0.0, 0.0, 0.2]]", "[0.0, 0.0, nan]]"), "quadrotor.inertia[2][2]", "nan"),
    ("string-gravity", edit("gravity", "9.81"), "gravity", "'9.81'"),
    ("negative-gravity", edit("gravity", -9.81), "gravity", "-9.81"),
    ("zero-length", edit("arm.length", 0.0), "arm.length", "0.0"),
    (
        "asymmetric-inertia",
        edit(f"{Q}.inertia", [[0.2, 0.01, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.2]]),
        "quadrotor.inertia",
        "0.01",
    ),
    ("indefinite-inertia", edit(f"{Q}.inertia", DIAG(0.2, 0.2, -0.2)), "quadrotor.inertia", "-0.2"),
    ("zero-inertia", edit(f"{L1}.inertia", DIAG(0.0, 0.0, 0.0)), "arm.joints[1].link.inertia", "0.0"),
    (
        "off-diagonal-not-pd",
        edit(f"{L1}.inertia", [[0.002, 0.003, 0.0], [0.003, 0.002, 0.0], [0.0, 0.0, 0.002]]),
        "arm.joints[1].link.inertia",
        "0.003",
    ),
    ("triangle-inequality", edit(f"{Q}.inertia", DIAG(0.1, 0.1, 0.3)), "quadrotor.inertia", "0.3"),
    ("inertia-2x3", edit(f"{Q}.inertia", [[0.2, 0.0, 0.0], [0.0, 0.2, 0.0]]), "quadrotor.inertia", "[[0.2"),
    ("inertia-flat", edit(f"{Q}.inertia", [0.2, 0, 0, 0, 0.2, 0, 0, 0, 0.2]), "quadrotor.inertia", "[0.2, 0"),
    ("inertia-scalar", edit(f"{L1}.inertia", 0.002), "arm.joints[1].link.inertia", "0.002"),
    (
        "inertia-string-entry",
        edit(f"{Q}.inertia", [[0.2, 0, 0], [0, "0.2", 0], [0, 0, 0.2]]),
        "quadrotor.inertia[1][1]",
        "'0.2'",
    ),
    ("mount-2-vector", edit("arm.mount", [0.0, 0.0]), "arm.mount", "[0.0, 0.0]"),
    ("end-effector-scalar", edit("arm.end_effector", -0.5), "arm.end_effector", "-0.5"),
    ("com-nested", edit(f"{L1}.com", [0.0, 0.0, [-0.25]]), "arm.joints[1].link.com[2]", "[-0.25]"),
    ("com-bool", edit(f"{L1}.com", [False, 0.0, -0.25]), "arm.joints[1].link.com[0]", "False"),
    ("axis-zero", edit("arm.joints.1.axis", [0.0, 0.0, 0.0]), "arm.joints[1].axis", "[0.0, 0.0, 0.0]"),
    ("axis-nan", text("axis = [0.0, 1.0, 0.0]", "axis = [0.0, nan, 0.0]"), "arm.joints[1].axis[1]", "nan"),
    ("axis-string", edit("arm.joints.0.axis", "z"), "arm.joints[0].axis", "'z'"),
    ("unknown-top-key", edit("colour", "red"), "colour", "'red'"),
    ("unknown-quadrotor-key", edit(f"{Q}.mas", 5.0), "quadrotor.mas", "5.0"),
    ("unknown-link-key", edit(f"{L1}.length", 0.5), "arm.joints[1].link.length", "0.5"),
    ("unknown-joint-key", edit("arm.joints.0.limit", 3.14), "arm.joints[0].limit", "3.14"),
    ("unknown-actuator-key", edit("actuators.kv", 920), "actuators.kv", "920"),
    ("missing-mass", drop(f"{Q}.mass"), "quadrotor.mass", "<missing>"),
    ("missing-length", drop("arm.length"), "arm.length", "<missing>"),
    ("missing-actuators", drop("actuators"), "actuators", "<missing>"),
    ("missing-axis", drop("arm.joints.0.axis"), "arm.joints[0].axis", "<missing>"),
    ("missing-link-com", drop(f"{L1}.com"), "arm.joints[1].link.com", "<missing>"),
    ("missing-rotor-arm", drop("actuators.rotor_arm"), "actuators.rotor_arm", "<missing>"),
    ("negative-rotor-speed", edit("actuators.max_rotor_speed", -1.0), "actuators.max_rotor_speed", "-1.0"),
    ("quadrotor-not-table", edit(Q, 5.0), "quadrotor", "5.0"),
    ("joint-not-table", edit("arm.joints.0", "theta1"), "arm.joints[0]", "'theta1'"),
    ("joint-name-not-identifier", edit("arm.joints.0.name", "theta 1"), "arm.joints[0].name", "'theta 1'"),
    ("joint-name-number", edit("arm.joints.1.name", 2), "arm.joints[1].name", "2"),
    ("duplicate-joint-names", edit("arm.joints.1.name", "theta1"), "arm.joints", "'theta1', 'theta1'"),
    ("no-joints", edit("arm.joints", []), "arm.joints", "[]"),
    ("joints-not-array", edit("arm.joints", "theta1"), "arm.joints", "'theta1'"),
    ("empty-name", edit("name", ""), "name", "''"),
    ("no-link", drop(f"{L1}"), "arm.joints", "['theta1', 'theta2']"),
]


# ---- the general serial arm: 1-7 joints, origins, any joint may carry a link ----

THIRD_LINK = {"mass": 0.4, "inertia": DIAG(0.001, 0.001, 0.0005), "com": [0.0, 0.0, -0.1]}


def three_joint_data() -> dict:
    """paper.toml with an origin offset on the second joint and a third joint (an
    origin along the first link, about x) carrying a second link."""
    d = base()
    joints = d["arm"]["joints"]
    joints[1]["origin"] = [0.0, 0.05, 0.0]
    joints.append({"name": "theta3", "axis": [1.0, 0.0, 0.0], "origin": [0.0, 0.0, -0.5], "link": dict(THIRD_LINK)})
    return d


def on_three(*mutations):
    """A mutation of three_joint_data() (replaces the paper dict it is given)."""

    def f(d):
        d.clear()
        d.update(three_joint_data())
        for m in mutations:
            m(d)

    return f


def extra_joints(n):
    """n more joints after the paper's two, the link moved to the last (a massless last
    joint is refused)."""

    def f(d):
        d["arm"]["joints"] += [{"name": f"extra{k}", "axis": [1.0, 0.0, 0.0]} for k in range(n)]
        if n:
            d["arm"]["joints"][-1]["link"] = d["arm"]["joints"][1].pop("link")

    return f


def drop_links(d):
    for j in d["arm"]["joints"]:
        j.pop("link", None)


J0, J0L = "arm.joints.0", "arm.joints[0].limits"


def limits_text(body: str) -> str:
    """paper.toml's text with a [arm.joints.limits] table on the first joint (for nan, inf)."""
    return text('[[arm.joints]]\nname = "theta2"', f'[arm.joints.limits]\n{body}\n\n[[arm.joints]]\nname = "theta2"')


# (id, mutation, field named, value named, the rule's words)
FORMAT_CASES = [
    ("eight-joints", extra_joints(6), "arm.joints", "'8 joints'", "1 to 7 joints"),
    (
        "origin-on-first-joint",
        edit("arm.joints.0.origin", [0.0, 0.0, 0.1]),
        "arm.joints[0].origin",
        "[0.0, 0.0, 0.1]",
        "first joint's origin is [arm] mount",
    ),
    (
        "origin-on-first-joint-of-three",
        on_three(edit("arm.joints.0.origin", [0.0, 0.0, 0.0])),
        "arm.joints[0].origin",
        "[0.0, 0.0, 0.0]",
        "remove origin",
    ),
    (
        "origin-not-vector",
        on_three(edit("arm.joints.2.origin", "down")),
        "arm.joints[2].origin",
        "'down'",
        "list of 3 numbers",
    ),
    (
        "origin-2-vector",
        on_three(edit("arm.joints.1.origin", [0.0, 0.05])),
        "arm.joints[1].origin",
        "[0.0, 0.05]",
        "list of 3 numbers",
    ),
    (
        "origin-string-entry",
        on_three(edit("arm.joints.2.origin", [0.0, 0.0, "-0.5"])),
        "arm.joints[2].origin[2]",
        "'-0.5'",
        "number",
    ),
    ("joint-name-quote", edit("arm.joints.0.name", 'a"b'), "arm.joints[0].name", "'a\"b'", "must match"),
    ("joint-name-comment-close", edit("arm.joints.1.name", "a*/b"), "arm.joints[1].name", "'a*/b'", "must match"),
    ("joint-name-reserved-x", edit("arm.joints.0.name", "x"), "arm.joints[0].name", "'x'", "reserved"),
    (
        "joint-name-reserved-euler",
        on_three(edit("arm.joints.2.name", "phi_y")),
        "arm.joints[2].name",
        "'phi_y'",
        "reserved",
    ),
    ("joint-name-leading-digit", edit("arm.joints.0.name", "1abc"), "arm.joints[0].name", "'1abc'", "must match"),
    ("joint-name-leading-underscore", edit("arm.joints.0.name", "_a"), "arm.joints[0].name", "'_a'", "must match"),
    (
        "joint-name-too-long",
        edit("arm.joints.0.name", "a" * 33),
        "arm.joints[0].name",
        "'" + "a" * 33 + "'",
        "must match",
    ),
    ("model-name-quote", edit("name", 'pa"per'), "name", "'pa\"per'", "must match"),
    ("model-name-single-quote", edit("name", "paper'"), "name", '"paper\'"', "must match"),
    ("model-name-comment-close", edit("name", "paper*/"), "name", "'paper*/'", "must match"),
    ("model-name-comment-open", edit("name", "/*paper"), "name", "'/*paper'", "must match"),
    ("model-name-not-string", edit("name", 5), "name", "5", "must match"),
    (
        "axis-zero-third-joint",
        on_three(edit("arm.joints.2.axis", [0.0, -0.0, 0.0])),
        "arm.joints[2].axis",
        "[0.0, -0.0, 0.0]",
        "nonzero direction",
    ),
    (
        "no-link-anywhere",
        on_three(drop_links),
        "arm.joints",
        "['theta1', 'theta2', 'theta3']",
        "at least one joint must carry a link",
    ),
    (
        "duplicate-names-three",
        on_three(edit("arm.joints.2.name", "theta1")),
        "arm.joints",
        "['theta1', 'theta2', 'theta1']",
        "distinct",
    ),
    (
        "unknown-joint-key-three",
        on_three(edit("arm.joints.2.offset", [0.0, 0.0, 0.1])),
        "arm.joints[2].offset",
        "[0.0, 0.0, 0.1]",
        "allowed: axis, limits, link, name, origin",
    ),
    ("zero-mass-second-link", on_three(edit("arm.joints.2.link.mass", 0.0)), "arm.joints[2].link.mass", "0.0", "> 0"),
    # [arm.joints.limits]
    (
        "limits-lower-equals-upper",
        edit(f"{J0}.limits", {"lower": 1.0, "upper": 1.0}),
        f"{J0L}.lower",
        "1.0",
        "must be < upper = 1.0",
    ),
    (
        "limits-lower-above-upper",
        edit(f"{J0}.limits", {"lower": 2.0, "upper": -2.0, "effort": 5.0}),
        f"{J0L}.lower",
        "2.0",
        "must be < upper = -2.0",
    ),
    (
        "limits-reversed-third-joint",
        on_three(edit("arm.joints.2.limits", {"lower": 0.5, "upper": -0.5})),
        "arm.joints[2].limits.lower",
        "0.5",
        "must be < upper",
    ),
    ("limits-lower-only", edit(f"{J0}.limits", {"lower": -1.0}), f"{J0L}.upper", "<missing>", "required with lower"),
    (
        "limits-upper-only",
        edit(f"{J0}.limits", {"upper": 1.0, "effort": 5.0}),
        f"{J0L}.lower",
        "<missing>",
        "required with upper",
    ),
    ("limits-zero-effort", edit(f"{J0}.limits", {"effort": 0}), f"{J0L}.effort", "0.0", "must be > 0"),
    ("limits-negative-velocity", edit(f"{J0}.limits", {"velocity": -3.15}), f"{J0L}.velocity", "-3.15", "must be > 0"),
    ("limits-huge-effort", edit(f"{J0}.limits", {"effort": 1e12}), f"{J0L}.effort", "1000000000000.0", "1e+09"),
    ("limits-nan-lower", limits_text("lower = nan\nupper = 1.0"), f"{J0L}.lower", "nan", "must be finite"),
    ("limits-inf-upper", limits_text("lower = -1.0\nupper = inf"), f"{J0L}.upper", "inf", "must be finite"),
    ("limits-nan-effort", limits_text("effort = nan"), f"{J0L}.effort", "nan", "must be finite"),
    ("limits-string-effort", edit(f"{J0}.limits", {"effort": "150"}), f"{J0L}.effort", "'150'", "must be a number"),
    (
        "limits-bool-lower",
        edit(f"{J0}.limits", {"lower": True, "upper": 2.0}),
        f"{J0L}.lower",
        "True",
        "must be a number",
    ),
    (
        "limits-unknown-key",
        edit(f"{J0}.limits", {"lower": -1.0, "upper": 1.0, "damping": 0.1}),
        f"{J0L}.damping",
        "0.1",
        "unknown key (allowed: lower, upper, effort, velocity)",
    ),
    ("limits-empty", edit(f"{J0}.limits", {}), J0L, "{}", "at least one of lower, upper, effort, velocity"),
    ("limits-not-table", edit(f"{J0}.limits", 150.0), J0L, "150.0", "must be a table"),
]


def reject(mutation, tmp_path) -> tuple[str, str]:
    """Apply a mutation and return (source name, error message)."""
    if isinstance(mutation, str):
        path = tmp_path / "variant.toml"
        path.write_text(mutation)
        with pytest.raises(ModelFileError) as e:
            load(path)
        return str(path), str(e.value)
    data = base()
    mutation(data)
    with pytest.raises(ModelFileError) as e:
        parse(data, src="variant.toml")
    return "variant.toml", str(e.value)


def test_enough_variants():
    assert len(CASES) >= 30 and len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("mutation, field, value", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_variant_is_rejected(mutation, field, value, tmp_path):
    src, msg = reject(mutation, tmp_path)
    assert "\n" not in msg and "\r" not in msg
    assert msg.startswith(f"{src}: {field} = "), msg
    assert value in msg.split(" = ", 1)[1], msg


@pytest.mark.parametrize(
    "mutation, field, value, rule", [c[1:] for c in FORMAT_CASES], ids=[c[0] for c in FORMAT_CASES]
)
def test_malformed_arm_is_rejected(mutation, field, value, rule, tmp_path):
    src, msg = reject(mutation, tmp_path)
    assert "\n" not in msg and "\r" not in msg
    assert msg.startswith(f"{src}: {field} = {value}: "), msg
    assert rule in msg.split(f" = {value}: ", 1)[1], msg


def test_enough_format_variants():
    assert len({c[0] for c in FORMAT_CASES} | {c[0] for c in CASES}) == len(FORMAT_CASES) + len(CASES)


def test_invalid_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TEXT.replace("mass = 5.0", "mass = = 5.0"))
    with pytest.raises(ModelFileError, match=r"bad\.toml: not valid TOML .*line") as e:
        load(bad)
    assert "\n" not in str(e.value)
    dup = tmp_path / "dup.toml"
    dup.write_text(TEXT.replace("mass = 5.0", "mass = 5.0\nmass = 6.0"))
    with pytest.raises(ModelFileError, match=r"dup\.toml: not valid TOML"):
        load(dup)
    with pytest.raises(ModelFileError, match=r"nowhere\.toml: cannot read model file"):
        load(tmp_path / "nowhere.toml")


def test_default_file_is_table_1():
    """Paper Table I: m0 = 5, m1 = 1, I0 = diag(0.2), I1 = diag(0.002), l = 0.5, g = 9.81;
    eq. (2) and Algorithm 1: R1b = Rz(theta1) Ry(theta2), link CoM -l/2 e3, r_ee = -l e3."""
    m = load()
    assert m.parameters == {
        "m0": 5.0,
        "m1": 1.0,
        "I0xx": 0.2,
        "I0yy": 0.2,
        "I0zz": 0.2,
        "I0xy": 0.0,
        "I0xz": 0.0,
        "I0yz": 0.0,
        "I1xx": 0.002,
        "I1yy": 0.002,
        "I1zz": 0.002,
        "I1xy": 0.0,
        "I1xz": 0.0,
        "I1yz": 0.0,
        "l": 0.5,
        "g": 9.81,
    }
    assert [j.name for j in m.joints] == ["theta1", "theta2"]
    assert [j.axis for j in m.joints] == [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0)]
    assert m.joints[0].link is None and len(m.links) == 1
    assert m.mount == (0.0, 0.0, 0.0)
    assert m.links[0].com == (0.0, 0.0, -m.length / 2)
    assert m.end_effector == (0.0, 0.0, -m.length)
    assert m.digest == hashlib.sha256(DEFAULT_MODEL.read_bytes()).hexdigest()
    assert m.source == str(DEFAULT_MODEL)


def test_parameter_order_matches_the_derivation():
    """model_file names the parameters without sympy (Model.parameters is built entry
    by entry); the derivation's algebra orders its parameter symbols by param_names:
    for the paper's chain and a 3-joint one, all three orders must agree."""
    assert PARAM_NAMES == param_names(1) == load().param_names
    for m in (load(), parse(three_joint_data(), src="three.toml")):
        assert tuple(m.parameters) == m.param_names == algebra_for(m).params
        assert tuple(m.parameters.values()) == m.parameter_vector


def test_model_is_immutable():
    m = load()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.mass = 6.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.links[0].mass = 2.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.joints[0].axis = (1.0, 0.0, 0.0)
    with pytest.raises(TypeError):
        m.inertia[0][0] = 1.0  # tuples all the way down
    with pytest.raises(TypeError):
        m.joints[1].link.com[2] = 0.0
    assert hash(m) == hash(load()) and m == load()


@pytest.mark.parametrize(
    "params, field, value",
    [
        ({"m1": 0.0}, "params['m1']", "0.0"),
        ({"l": -0.5}, "params['l']", "-0.5"),
        ({"I0xy": 0.3}, "params[I0xx..I0yz]", "0.3"),
        ({"I1zz": 0.005}, "params[I1xx..I1yz]", "0.005"),
        ({"g": float("nan")}, "params['g']", "nan"),
        ({"mass": 5.0}, "params['mass']", "5.0"),
        ({"m0": "5"}, "params['m0']", "'5'"),
        ([5.0, 1.0], "params", "[5.0, 1.0]"),
    ],
)
def test_bad_parameter_override(params, field, value):
    with pytest.raises(ModelFileError) as e:
        with_parameters(load(), params)
    msg = str(e.value)
    assert "\n" not in msg and f": {field} = " in msg and value in msg, msg


def test_parameter_override_round_trip_and_length_scaling():
    m = load()
    assert with_parameters(m, m.parameters) == m
    assert with_parameters(m, list(m.parameter_vector)) == m
    big = with_parameters(m, {"l": 1.5})
    assert big.end_effector == (0.0, 0.0, -1.5) and big.links[0].com == (0.0, 0.0, -0.75)


# ---- joint limits: kept by the runtime, not structure -----------------------------

# The shape `qrm derive from-urdf` writes: the limits table between the axis and the link.
LIMITED = TEXT.replace(
    "axis = [0.0, 0.0, 1.0]",
    "axis = [0.0, 0.0, 1.0]\n[arm.joints.limits]\n"
    "lower = -6.283185307179586\nupper = 6.283185307179586\neffort = 150.0\nvelocity = 3.15",
    1,
).replace("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 1.0, 0.0]\n[arm.joints.limits]\nvelocity = 2.5", 1)


def test_joint_limits_parse_and_survive_parameter_overrides(tmp_path):
    path = tmp_path / "limited.toml"
    path.write_text(LIMITED)
    m = load(path)
    assert m.joints[0].limits == JointLimits(
        lower=-6.283185307179586, upper=6.283185307179586, effort=150.0, velocity=3.15
    )
    assert m.joints[1].limits == JointLimits(velocity=2.5)
    assert m.joint_torque_limits == (150.0, 10.0)  # no effort: [actuators] max_joint_torque
    assert m.joint_position_limits == ((-6.283185307179586, 6.283185307179586), None)
    assert m.joint_velocity_limits == (3.15, 2.5)
    assert load().joint_torque_limits == (10.0, 10.0) and load().joint_position_limits == (None, None)
    for over in ({"m1": 2.0, "l": 1.5}, list(m.parameter_vector)):
        assert with_parameters(m, over).joints[0].limits == m.joints[0].limits
        assert with_parameters(m, over).joint_velocity_limits == m.joint_velocity_limits
    # not structure: the derivation's inputs are the paper's, only the file's bytes differ
    paper = load()
    assert m.geometry == paper.geometry and m.parameters == paper.parameters
    assert m.digest == hashlib.sha256(LIMITED.encode()).hexdigest() != paper.digest
    assert m != paper and dataclasses.replace(m, joints=paper.joints) == paper


def test_joint_limits_built_in_memory_are_checked_like_the_file():
    m = load()
    bad = dataclasses.replace(
        m, joints=(dataclasses.replace(m.joints[0], limits=JointLimits(lower=1.0, upper=-1.0)), m.joints[1])
    )
    with pytest.raises(ModelFileError) as e:
        check_model(bad)
    assert str(e.value) == f"{m.source}: arm.joints[0].limits.lower = 1.0: must be < upper = -1.0"
    with pytest.raises(ModelFileError, match=r"arm\.joints\[1\]\.limits = \{\}: must give at least one"):
        check_model(
            dataclasses.replace(m, joints=(m.joints[0], dataclasses.replace(m.joints[1], limits=JointLimits())))
        )


# ---- good general arms -----------------------------------------------------------


def test_three_joint_model_with_origins_parses():
    m = parse(three_joint_data(), src="three.toml")
    assert m.joint_names == ("theta1", "theta2", "theta3")
    assert m.coordinate_names == ("x", "y", "z", "phi_r", "phi_p", "phi_y", "theta1", "theta2", "theta3")
    assert m.nq == 9 and len(m.links) == 2 and m.joints[0].link is None
    assert m.param_names == (
        "m0",
        "m1",
        "m2",
        "I0xx",
        "I0yy",
        "I0zz",
        "I0xy",
        "I0xz",
        "I0yz",
        "I1xx",
        "I1yy",
        "I1zz",
        "I1xy",
        "I1xz",
        "I1yz",
        "I2xx",
        "I2yy",
        "I2zz",
        "I2xy",
        "I2xz",
        "I2yz",
        "l",
        "g",
    )
    assert m.param_names == param_names(2)
    p = m.parameters
    assert (p["m0"], p["m1"], p["m2"], p["I1xx"], p["I2xx"], p["I2zz"], p["l"], p["g"]) == (
        5.0,
        1.0,
        0.4,
        0.002,
        0.001,
        0.0005,
        0.5,
        9.81,
    )
    # the first joint's origin is the mount; the others are as written
    assert [j.origin for j in m.joints] == [m.mount, (0.0, 0.05, 0.0), (0.0, 0.0, -0.5)]
    assert m.joints[2].axis == (1.0, 0.0, 0.0) and m.links[1].com == (0.0, 0.0, -0.1)
    g = m.geometry  # in units of l = 0.5
    assert g["origins"] == ((0.0, 0.1, 0.0), (0.0, 0.0, -1.0))
    assert g["coms"] == ((0.0, 0.0, -0.5), (0.0, 0.0, -0.2))
    assert g["links_on"] == (1, 2) and g["axes"][2] == (1.0, 0.0, 0.0)
    # and as a file
    assert parse(three_joint_data(), src="three.toml") == m


def test_with_parameters_scales_origins_with_l():
    m = parse(three_joint_data(), src="three.toml")
    assert with_parameters(m, m.parameters) == m
    assert with_parameters(m, list(m.parameter_vector)) == m
    big = with_parameters(m, {"l": 1.5})  # x3
    assert big.length == 1.5
    assert big.joints[0].origin == big.mount == (0.0, 0.0, 0.0)
    assert big.joints[1].origin == pytest.approx((0.0, 0.15, 0.0))
    assert big.joints[2].origin == pytest.approx((0.0, 0.0, -1.5))
    assert big.links[0].com == pytest.approx((0.0, 0.0, -0.75))
    assert big.links[1].com == pytest.approx((0.0, 0.0, -0.3))
    assert big.end_effector == pytest.approx((0.0, 0.0, -1.5))
    for k in ("origins", "coms", "end_effector"):  # the geometry in units of l is unchanged
        assert np.allclose(np.array(big.geometry[k]), np.array(m.geometry[k]), rtol=0, atol=1e-15), k
    assert big.geometry["links_on"] == m.geometry["links_on"] and big.geometry["axes"] == m.geometry["axes"]
    # the second link's parameters are parameters too, validated by the file's rules
    heavy = with_parameters(m, {"m2": 0.6, "I2zz": 0.0008})
    assert heavy.links[1].mass == 0.6 and heavy.links[1].inertia[2][2] == 0.0008
    assert heavy.links[0] == m.links[0] and heavy.joints[2].origin == m.joints[2].origin
    for params, field, value in (
        ({"m2": 0.0}, "params['m2']", "0.0"),
        ({"I2xy": 0.01}, "params[I2xx..I2yz]", "0.01"),
        ({"m3": 1.0}, "params['m3']", "1.0"),
        (list(m.parameter_vector)[:-1], "params", "[5.0"),
    ):
        with pytest.raises(ModelFileError) as e:
            with_parameters(m, params)
        msg = str(e.value)
        assert "\n" not in msg and f": {field} = " in msg and value in msg, msg
    with pytest.raises(ModelFileError, match=r"params\['m3'\] = 1.0: unknown parameter \(allowed: .*m2, I0xx"):
        with_parameters(m, {"m3": 1.0})


def test_one_to_seven_joints_and_a_link_on_any_joint():
    assert MAX_JOINTS == 7
    d = base()
    d["arm"]["joints"][0]["link"] = d["arm"]["joints"][1].pop("link")  # link on the first joint only
    with pytest.raises(ModelFileError, match=r"arm\.joints\[1\] = 'theta2': the last joint must carry a link"):
        parse(d)
    d["arm"]["joints"][1]["link"] = dict(THIRD_LINK)  # links on both
    m = parse(d)
    assert m.geometry["links_on"] == (0, 1) and m.param_names == param_names(2)
    one = base()
    del one["arm"]["joints"][0]
    m = parse(one)
    assert m.joint_names == ("theta2",) and m.nq == 7
    six = base()
    extra_joints(4)(six)
    m = parse(six)
    assert len(m.joints) == 6 and m.nq == 12 and len(m.coordinate_names) == 12
    assert m.param_names == PARAM_NAMES


# ---- values inside the physical range (issue 10): accepted values never crash later ----
RANGE_CASES = [
    (
        "tiny-link-inertia",
        edit(f"{L1}.inertia", DIAG(1e-308, 1e-308, 1e-308)),
        "arm.joints[1].link.inertia",
        "1e-308",
        "principal moments",
    ),
    (
        "huge-quadrotor-inertia",
        edit(f"{Q}.inertia", DIAG(1e12, 1e12, 1e12)),
        "quadrotor.inertia[0][0]",
        "1000000000000.0",
        "1e+09",
    ),
    (
        "huge-principal-moment",
        edit(f"{Q}.inertia", [[9e8, 3e8, 0.0], [3e8, 9e8, 0.0], [0.0, 0.0, 1e9]]),
        "quadrotor.inertia",
        "900000000.0",
        "principal moments",
    ),
    ("huge-rotor-speed", edit("actuators.max_rotor_speed", 1e308), "actuators.max_rotor_speed", "1e+308", "1e+09"),
    (
        "tiny-thrust-coefficient",
        edit("actuators.thrust_coefficient", 1e-300),
        "actuators.thrust_coefficient",
        "1e-300",
        "1e-09",
    ),
    ("huge-mass", edit(f"{Q}.mass", 1e300), "quadrotor.mass", "1e+300", "1e+09"),
    ("tiny-link-mass", edit(f"{L1}.mass", 1e-300), "arm.joints[1].link.mass", "1e-300", "1e-09"),
    ("tiny-length", edit("arm.length", 1e-300), "arm.length", "1e-300", "1e-09"),
    ("huge-gravity", edit("gravity", 1e12), "gravity", "1000000000000.0", "or 0"),
    ("huge-mount", edit("arm.mount", [0.0, 0.0, 1e300]), "arm.mount[2]", "1e+300", "1e+09"),
    ("huge-com", edit(f"{L1}.com", [0.0, -1e30, 0.0]), "arm.joints[1].link.com[1]", "-1e+30", "1e+09"),
    (
        "huge-inertia-product",
        edit(f"{Q}.inertia", [[0.2, 1e300, 0.0], [1e300, 0.2, 0.0], [0.0, 0.0, 0.2]]),
        "quadrotor.inertia[0][1]",
        "1e+300",
        "1e+09",
    ),
]


@pytest.mark.parametrize("mutation, field, value, rule", [c[1:] for c in RANGE_CASES], ids=[c[0] for c in RANGE_CASES])
def test_value_outside_the_physical_range_is_rejected(mutation, field, value, rule, tmp_path):
    src, msg = reject(mutation, tmp_path)
    assert "\n" not in msg and "\r" not in msg
    assert msg.startswith(f"{src}: {field} = "), msg
    assert value in msg and rule in msg, msg


@pytest.mark.parametrize(
    "params, field",
    [
        ({"I1xx": 1e-308, "I1yy": 1e-308, "I1zz": 1e-308}, "params[I1xx..I1yz]"),
        ({"m0": 1e300}, "params['m0']"),
        ({"g": 1e300}, "params['g']"),
        ({"I0xy": 1e300}, "params['I0xy']"),
    ],
)
def test_parameter_override_outside_the_physical_range(params, field):
    with pytest.raises(ModelFileError) as e:
        with_parameters(load(), params)
    assert "\n" not in str(e.value) and f": {field} = " in str(e.value), str(e.value)


@pytest.mark.parametrize(
    "text",
    [
        "a = " + "[" * 50_000,
        "a = " + "{b = " * 30_000,
        "[" + "a." * 200_000 + "b]",
        "[" + "a." * 100 + "b]\nc = 1\n",
        "a = " + "[\n" * 40 + "]\n" * 40,
    ],
    ids=["nested-arrays", "nested-inline-tables", "long-dotted-key", "deep-dotted-key", "nested-multiline-arrays"],
)
def test_deeply_nested_toml_is_one_line(text, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(ModelFileError) as e:
        load(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: ") and len(msg) < 400, msg[:500]


def test_oversized_file_is_refused_before_parsing(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text(TEXT + "# " + "x" * (5 << 20) + "\n")
    with pytest.raises(ModelFileError, match=r"big\.toml: model file larger than \d+ bytes"):
        load(path)
