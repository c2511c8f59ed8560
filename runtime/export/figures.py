"""The paper's figures (§IV captions), re-plotted from a logged run (DIR/<mission>.npz).

plot_run(npz, out_dir) writes out_dir/<mission>-<figure>.png for: path3d, positions,
attitude, joints, locked-control, shape-control, disturbance-locked,
disturbance-shape (and rotor-speeds).  matplotlib's Agg backend: no display needed.
Any arm: the joint names come from the run's layout (one panel per joint), and the
3-D path draws the arm's chain (logged ``chain_points``) at a few instants.
The run's arrays are loaded and checked by runtime.export.run_file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

# Agg (no display needed) unless pyplot is already in use: Result.plot() in a notebook
# or a GUI session must not switch its backend (which closes its open figures).
if "matplotlib.pyplot" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from qrm_toolchain.formats import outputs as _fs  # noqa: E402
from qrm_toolchain.runtime.export.run_file import joint_names, load_run  # noqa: E402

AXES = ("x", "y", "z")
DEG = 180.0 / np.pi


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    try:
        with _fs.atomic_file(path) as f:
            fig.savefig(f, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def _tex(name: str) -> str:
    """A joint name as a math-mode label: theta1 -> \\theta_1, others as text."""
    if name.startswith("theta") and name[5:].isdigit():
        return f"\\theta_{{{name[5:]}}}"
    return "\\mathrm{" + name.replace("_", "\\_") + "}"


SNAPSHOTS = 6  # arm drawings along the 3-D path
BOX_COLOUR = "orange"  # the pick and drop boxes of the 3-D path


def _draw_arm(ax, a):
    """The chain (quadrotor CoM, joint origins, end effector) at SNAPSHOTS instants."""
    if "chain_points" not in a:
        return
    pts = a["chain_points"]  # (steps, 3 (n + 2)): points, x y z each
    idx = np.linspace(0, len(pts) - 1, SNAPSHOTS).astype(int)
    for k, i in enumerate(idx):
        P = pts[i].reshape(-1, 3)
        ax.plot(*P.T, "-o", color="tab:blue", lw=1.2, ms=2.5, alpha=0.8, label="arm (chain points)" if k == 0 else None)


def path3d(a, name, out):
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    e0, ee = a["eta0"], a["eta_ee"]
    ax.plot(*e0.T, "k-", lw=1.5, label="quadrotor $\\eta_0$")
    ax.plot(*ee.T, "g-", lw=1.5, label="end effector $\\eta_{ee}$")
    ax.plot(*a["eta_ee_ref"].T, "m--", lw=0.8, label="EE reference")
    ax.scatter(*e0[0], color="r", s=50, label="start")
    _draw_arm(ax, a)
    extra = []
    if "waypoints_ee" in a:
        wp = a["waypoints_ee"]
        ax.scatter(*wp.T, color="m", s=60, depthshade=False, label="waypoints")
        if len(wp) >= 5:  # the paper's pick-and-place: p1 the pick, p4 the drop (§IV-B)
            for box in (wp[1], wp[4]):
                ax.bar3d(box[0] - 0.15, box[1] - 0.15, box[2] - 0.3, 0.3, 0.3, 0.3, color=BOX_COLOUR, alpha=0.5)
            # bar3d gives no legend entry: a proxy patch names the boxes
            extra.append(Patch(facecolor=BOX_COLOUR, alpha=0.5, label="pick / drop boxes"))
    else:
        ax.scatter(*a["eta_ee_ref"][-1], color="m", s=60, label="EE target")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{name}: 3-D paths")
    handles = ax.get_legend_handles_labels()[0] + extra
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    return _save(fig, out / f"{name}-path3d.png")


# --------------------------------------------------------------------------- panels
# One definition of each panel: the paper's figures below and Result.plot's overview
# (figure_overview) draw them on their own axes.
ATTITUDE_LABELS = ("roll $\\phi_r$", "pitch $\\phi_p$", "yaw $\\phi_y$")


def position_panel(ax, a, i):
    """Axis i (x, y, z) of the CoM and the end effector against their references."""
    t = a["t"]
    ax.plot(t, a["eta_qm"][:, i], "b-", label="$\\eta_{qm}$")
    ax.plot(t, a["eta_qm_ref"][:, i], "b--", label="$\\eta_{qm}^d$ (Algorithm 1)")
    ax.plot(t, a["eta_ee"][:, i], "g-", label="$\\eta_{ee}$")
    ax.plot(t, a["eta_ee_ref"][:, i], "g--", label="$\\eta_{ee}^d$")
    ax.set_ylabel(f"{AXES[i]} [m]")
    ax.grid(alpha=0.3)


def error_panel(ax, a):
    """|CoM error| and |EE error| (log scale)."""
    t = a["t"]
    ax.semilogy(t, np.linalg.norm(a["eta_qm"] - a["eta_qm_ref"], axis=1), "b", label="|CoM error|")
    ax.semilogy(t, np.linalg.norm(a["eta_ee"] - a["eta_ee_ref"], axis=1), "g", label="|EE error|")
    ax.set_ylabel("error [m]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def attitude_panel(ax, a, i):
    """Euler angle i (roll, pitch, yaw) against the desired one, in degrees."""
    ax.plot(a["t"], a["q"][:, 3 + i] * DEG, "b-", label="actual")
    ax.plot(a["t"], a["zeta_ref"][:, i] * DEG, "r--", label="desired")
    ax.set_ylabel(f"{ATTITUDE_LABELS[i]} [deg]")
    ax.grid(alpha=0.3)


def joint_panel(ax, a, i, name):
    """Joint i (named name) against its reference, in radians."""
    ax.plot(a["t"], a["q"][:, 6 + i], "b-", label="actual")
    ax.plot(a["t"], a["zeta_ref"][:, 3 + i], "r--", label="desired")
    ax.set_ylabel(f"${_tex(name)}$ [rad]")
    ax.grid(alpha=0.3)


def thrust_panel(ax, a):
    ax.plot(a["t"], a["thrust"], "k", label="thrust $u_t$")
    ax.set_ylabel("$u_t$ [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def joint_torque_panel(ax, a):
    """The joint torques (the joint rows of the applied generalized force tau)."""
    for i, jn in enumerate(joint_names(a)):
        ax.plot(a["t"], a["tau"][:, 6 + i], label=f"$\\tau_{{{_tex(jn)}}}$")
    ax.set_ylabel("joint torque [N m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)


# --------------------------------------------------------------------------- figures
def positions(a, name, out):
    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for i, ax in enumerate(axs[:3]):
        position_panel(ax, a, i)
    axs[0].legend(fontsize=8, ncol=2)
    error_panel(axs[3], a)
    axs[3].set_xlabel("t [s]")
    axs[0].set_title(f"{name}: CoM and end-effector positions")
    return _save(fig, out / f"{name}-positions.png")


def attitude(a, name, out):
    t = a["t"]
    fig, axs = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i in range(3):
        attitude_panel(axs[i], a, i)
    axs[0].legend(fontsize=8)
    err = np.abs(a["q"][:, 3:6] - a["zeta_ref"][:, 0:3])
    for i, c in enumerate("bgr"):
        axs[3].semilogy(t, np.maximum(err[:, i], 1e-12), c, label=("roll", "pitch", "yaw")[i])
    axs[3].axhline(0.02, color="k", ls=":", label="0.02 rad band")
    axs[3].set_ylabel("|error| [rad]")
    axs[3].set_xlabel("t [s]")
    axs[3].legend(fontsize=8, ncol=4)
    axs[3].grid(alpha=0.3)
    axs[0].set_title(f"{name}: quadrotor attitude")
    return _save(fig, out / f"{name}-attitude.png")


def joints(a, name, out):
    t = a["t"]
    names = joint_names(a)
    n = len(names)
    fig, axs = plt.subplots(n + 1, 1, figsize=(8, 2.2 * (n + 1) + 0.4), sharex=True)
    for i, jn in enumerate(names):
        joint_panel(axs[i], a, i, jn)
    axs[0].legend(fontsize=8)
    err = np.abs(a["q"][:, 6:] - a["zeta_ref"][:, 3:])
    for i, jn in enumerate(names):
        axs[n].semilogy(t, np.maximum(err[:, i], 1e-12), label=f"${_tex(jn)}$")
    axs[n].axhline(0.02, color="k", ls=":", label="0.02 rad band")
    axs[n].set_ylabel("|error| [rad]")
    axs[n].set_xlabel("t [s]")
    axs[n].legend(fontsize=8, ncol=min(4, n + 1))
    axs[n].grid(alpha=0.3)
    axs[0].set_title(f"{name}: manipulator joint angles")
    return _save(fig, out / f"{name}-joints.png")


def _xyz_pair_figure(a, key, label, ref, ref_label, ref_style, ylabel, fontsize):
    """(t, fig, axs): two stacked panels, the upper one with a[key] and the thin a[ref]
    per axis in the axis' colour.  The labels are templates with {0} for x, y, z."""
    t = a["t"]
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, c in enumerate("bgr"):
        axs[0].plot(t, a[key][:, i], c, label=label.format(AXES[i]))
        axs[0].plot(t, a[ref][:, i], c + ref_style, lw=0.8, label=ref_label.format(AXES[i]))
    axs[0].set_ylabel(ylabel)
    axs[0].legend(fontsize=fontsize, ncol=3)
    axs[0].grid(alpha=0.3)
    return t, fig, axs


def locked_control(a, name, out):
    _, fig, axs = _xyz_pair_figure(
        a, "tau", "$\\tau_{{L,{0}}} = u_t (R_0 e_3)_{0}$", "u_ct", "$u_{{ct,{0}}}$", ":", "force [N]", 7
    )
    thrust_panel(axs[1], a)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{name}: locked control $\\tau_L$")
    return _save(fig, out / f"{name}-locked-control.png")


def shape_control(a, name, out):
    t = a["t"]
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, lab in enumerate(("$\\tau_{S,\\phi_r}$", "$\\tau_{S,\\phi_p}$", "$\\tau_{S,\\phi_y}$")):
        axs[0].plot(t, a["tau_S"][:, i], label=lab)
    for i, jn in enumerate(joint_names(a)):
        axs[1].plot(t, a["tau_S"][:, 3 + i], label=f"$\\tau_{{S,{_tex(jn)}}}$")
    axs[0].set_ylabel("attitude rows [N m]")
    axs[1].set_ylabel("joint rows [N m]")
    for ax in axs:
        ax.legend(fontsize=8, ncol=3)
        ax.grid(alpha=0.3)
    axs[1].set_xlabel("t [s]")
    axs[0].set_title(f"{name}: shape control $\\tau_S$")
    return _save(fig, out / f"{name}-shape-control.png")


def disturbance_locked(a, name, out):
    t, fig, axs = _xyz_pair_figure(
        a, "tau_hat", "$\\hat\\tau_{{dL,{0}}}$", "tau_d", "$\\tau_{{dL,{0}}}$", "--", "[N]", 8
    )
    err = np.linalg.norm(a["tau_hat"] - a["tau_d"], axis=1)
    axs[1].semilogy(t, np.maximum(err, 1e-14), "k", label="$|\\hat\\tau_{dL} - \\tau_{dL}|$")
    gamma = float(a["observer_gamma"]) if "observer_gamma" in a else 0.0
    if gamma > 0:
        axs[1].semilogy(t, err[0] * np.exp(-gamma * t), "r:", label=f"$e^{{-{gamma:g} t}}$")
        # the bound e^{-gamma t} falls far below rounding (1e-70 at 40 s): the axis spans the error
        axs[1].set_ylim(max(float(np.min(np.maximum(err, 1e-14))) / 10, 1e-16), 10 * float(np.max(err)))
    axs[1].set_ylabel("[N]")
    axs[1].set_xlabel("t [s]")
    axs[1].legend(fontsize=8)
    axs[1].grid(alpha=0.3)
    axs[0].set_title(f"{name}: estimated disturbance on the locked system")
    return _save(fig, out / f"{name}-disturbance-locked.png")


def disturbance_shape(a, name, out):
    t = a["t"]
    fig, ax = plt.subplots(1, 1, figsize=(8, 4.5))
    labs = ("\\phi_r", "\\phi_p", "\\phi_y", *(_tex(j) for j in joint_names(a)))
    for i in range(len(labs)):
        (line,) = ax.plot(t, a["NT_tau_hat"][:, i], label=f"$(N^T\\hat\\tau_{{dL}})_{{{labs[i]}}}$")
        ax.plot(t, a["NT_tau_d"][:, i], "--", color=line.get_color(), lw=0.8)
    ax.set_ylabel("[N m]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    # outside, below: the transient it would cover is the part worth reading
    ax.legend(
        fontsize=8,
        ncol=min(len(labs), 5),
        title="dashed: $N^T \\tau_{dL}$",
        title_fontsize=8,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
    )
    ax.set_title(f"{name}: estimated disturbance $N^T\\hat\\tau_{{dL}}$ on the shape system")
    return _save(fig, out / f"{name}-disturbance-shape.png")


def rotor_speeds(a, name, out):
    t = a["t"]
    fig, ax = plt.subplots(1, 1, figsize=(8, 4))
    for i in range(4):
        ax.plot(t, a["rotor_speed"][:, i], label=f"$\\omega_{i + 1}$")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    ax.set_title(f"{name}: rotor speeds (Remark 2 mixer)")
    return _save(fig, out / f"{name}-rotor-speeds.png")


def payload(a, name, out):
    """A run with a payload (runtime.plant.options): the attached mass, the end-effector error,
    and the observer's estimate against the payload's weight on the locked system."""
    t, mp = a["t"], a["payload_mass"]
    g = float(json.loads(str(a["params"]))["g"]) if "params" in a else 9.81
    fig, axs = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    axs[0].plot(t, mp, "k")
    axs[0].set_ylabel("payload [kg]")
    axs[1].plot(t, np.linalg.norm(a["eta_ee"] - a["eta_ee_ref"], axis=1), "g", label="|EE error|")
    axs[1].set_ylabel("[m]")
    axs[2].plot(t, a["tau_hat"][:, 2] - a["tau_d"][:, 2], "b", label="$\\hat\\tau_{dL,z} - \\tau_{dL,z}$")
    axs[2].plot(t, -mp * g, "r--", label="$-m_p g$ (the payload's weight)")
    axs[2].set_ylabel("[N]")
    axs[2].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
        for edge in np.flatnonzero(np.diff(mp) != 0):
            ax.axvline(t[edge + 1], color="0.6", ls=":")
    axs[1].legend(fontsize=8)
    axs[2].legend(fontsize=8)
    axs[0].set_title(f"{name}: payload, end-effector error and the observer's response")
    return _save(fig, out / f"{name}-payload.png")


OVERVIEW_LEFT = 6  # x, y, z, errors, thrust, joint torques


def overview(a, name):
    """One Figure of a run (Result.plot): left column the positions against their
    references, the CoM/EE errors and the inputs (thrust, joint torques); right column
    the attitude and one panel per joint.  A bare matplotlib Figure (no pyplot): nothing
    is shown or kept open, any backend (Agg) draws it.  Axes are labelled
    ("position:x", "attitude:roll", "joint:<name>", "error", "thrust", "joint-torque")."""
    from matplotlib.figure import Figure

    names = joint_names(a)
    rows = max(OVERVIEW_LEFT, 3 + len(names))
    fig = Figure(figsize=(12, 1.7 * rows + 0.6), layout="constrained")
    axs = fig.subplots(rows, 2, sharex=True, squeeze=False)
    left, right = list(axs[:, 0]), list(axs[:, 1])
    for i in range(3):
        position_panel(left[i], a, i)
        left[i].set_label(f"position:{AXES[i]}")
        attitude_panel(right[i], a, i)
        right[i].set_label(f"attitude:{('roll', 'pitch', 'yaw')[i]}")
    left[0].legend(fontsize=7, ncol=2)
    right[0].legend(fontsize=7)
    for ax, draw, label in zip(
        left[3:], (error_panel, thrust_panel, joint_torque_panel), ("error", "thrust", "joint-torque")
    ):
        draw(ax, a)
        ax.set_label(label)
    for i, jn in enumerate(names):
        joint_panel(right[3 + i], a, i, jn)
        right[3 + i].set_label(f"joint:{jn}")
    for ax in left[OVERVIEW_LEFT:] + right[3 + len(names) :]:
        ax.set_visible(False)  # the shorter column's spare rows
    for col in (left, right):
        last = [ax for ax in col if ax.get_visible()][-1]
        last.set_xlabel("t [s]")
        last.tick_params(labelbottom=True)  # sharex hid it
    fig.suptitle(f"{name}: overview")
    return fig


FIGURES = (
    path3d,
    positions,
    attitude,
    joints,
    locked_control,
    shape_control,
    disturbance_locked,
    disturbance_shape,
    rotor_speeds,
)
OPTIONAL = {"payload_mass": payload}  # figures of a logged signal only some runs have


def plot_run(npz, out_dir) -> list[Path]:
    """out_dir/<mission>-<figure>.png for every figure of a logged run (load_run checks it)."""
    a = load_run(npz)
    name = str(a["mission"]) if "mission" in a else Path(npz).stem
    out = Path(out_dir)
    _fs.output_path(out, name, "-path3d.png", "mission")  # a plain file name under out
    out.mkdir(parents=True, exist_ok=True)
    return [f(a, name, out) for f in FIGURES] + [f(a, name, out) for k, f in OPTIONAL.items() if k in a]
