"""Model file -> named parameter values (no sympy, no numpy: runtime imports this too)."""
from __future__ import annotations


def param_values(model) -> dict[str, float]:
    """The parameter values of a derive.model_file.Model, keyed by derive.algebra.PARAMS names.

    The geometry (mount, link CoM, end effector) is folded into the derivation
    as multiples of l, so l is the only length parameter."""
    link = model.links[0]
    vals = {"m0": model.mass, "m1": link.mass}
    for prefix, inertia in (("I0", model.inertia), ("I1", link.inertia)):
        for key, (i, j) in zip(("xx", "yy", "zz", "xy", "xz", "yz"),
                               ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            vals[f"{prefix}{key}"] = float(inertia[i][j])
    vals["l"], vals["g"] = model.length, model.gravity
    return vals
