"""A plan's figures: the end-effector path with its waypoints, the rotor speeds against
their limit and the joint angles (matplotlib Agg, through runtime.export.figures's setup)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from qrm_toolchain.runtime.export import figures as run_figures


def plot_plan(plan, out: Path) -> list[str]:
    """out/plan-path.png, plan-rotors.png, plan-joints.png; their names."""
    plt = run_figures.plt
    names = []
    ee = plan.ee
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ee.T, label="end effector (planned)")
    ax.scatter(*plan.waypoints.T, color="r", label="waypoints")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.legend()
    names.append(_save(fig, out, "plan-path.png"))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    tu = plan.t[:-1]
    for i in range(4):
        ax.step(tu, np.sqrt(np.maximum(plan.u[:, i], 0) / plan.limits.max_thrust), label=f"rotor {i + 1}", where="post")
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.set_xlabel("t (s)"), ax.set_ylabel("rotor speed / max (sqrt f / f_max)")
    ax.legend(fontsize=7)
    names.append(_save(fig, out, "plan-rotors.png"))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j, name in enumerate(plan.joint_names):
        ax.plot(plan.t, plan.x[:, 6 + j], label=name)
    ax.set_xlabel("t (s)"), ax.set_ylabel("joint angle (rad)")
    ax.legend()
    names.append(_save(fig, out, "plan-joints.png"))
    return names


def _save(fig, out: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    run_figures.plt.close(fig)
    return name
