"""The drawing of an animation frame (runtime.export.animation): the vehicle's geometry,
the view, and the Scene whose frames animate() encodes.

Geometry: the quadrotor's body cross and rotor discs placed by Remark 2's mixer and turned
by the logged attitude R0 = Rz(yaw) Ry(pitch) Rx(roll); the arm through the logged
``chain_points``.  The view: a following one (``follow_view``: a cube of one size over the
run, centred on each frame's vehicle, with a top-down inset map of the whole path) or a
fixed one (one cube holding the whole run); equal scale on x, y, z either way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from qrm_toolchain.runtime.control.mixer import mixer_matrix

DPI = 100
ZOOM = 0.95  # the 3-D box nearly fills the frame, its axis labels inside it
# A following view's cube: this many times the half extent of the drawn vehicle and arm (the
# largest over the run), so they fill ~ 1 / FOLLOW_MARGIN of the box whatever the arm's pose.
FOLLOW_MARGIN = 1.35
REFERENCE_POINTS = 1000  # the drawn reference path's points at most (reference_path)
INSET = (0.8, 0.66, 0.18, 0.24)  # the top-down map of a following view: figure fraction (x, y, w, h), top right
ROTOR_RADIUS = 0.45  # rotor disc radius, as a fraction of the rotor arm
MARKER_AREA = 30  # points^2: waypoints and the target
DISC_POINTS = 25  # vertices of a rotor disc's outline (closed)

Progress = Callable[[int, int], None]


# --------------------------------------------------------------------------- geometry
def rotation_zyx(phi: np.ndarray) -> np.ndarray:
    """R0 = Rz(phi_y) Ry(phi_p) Rx(phi_r) for rows phi = [roll, pitch, yaw] -> (n, 3, 3):
    the generated ``attitude`` (runtime.control.frames.rotation_zyx), in numpy for every
    frame at once -- a run file need not have its generated model at hand."""
    cr, cp, cy = (np.cos(phi[:, i]) for i in range(3))
    sr, sp, sy = (np.sin(phi[:, i]) for i in range(3))
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            np.stack([-sp, cp * sr, cp * cr], -1),
        ],
        -2,
    )


def rotor_positions(arm: float) -> np.ndarray:
    """(4, 3) rotor centres in the body frame, read off Remark 2's mixer: rotor i's
    roll torque a y_i and pitch torque -a x_i (runtime.control.mixer.mixer_matrix)."""
    A = mixer_matrix(1.0, 0.0, arm)
    return np.column_stack([-A[2], A[1], np.zeros(A.shape[1])])


def body_outline(arm: float) -> tuple[np.ndarray, np.ndarray]:
    """(cross, discs) in the body frame: the two arms joining opposite rotors, and the
    rotor discs' outlines; each one polyline with NaN rows between its pieces (one artist
    each, so a frame moves two lines whatever the rotor count)."""
    r = rotor_positions(arm)
    gap = np.full((1, 3), np.nan)
    half = len(r) // 2
    cross = np.vstack([np.vstack([r[i], r[i + half], gap]) for i in range(half)])
    a = np.linspace(0, 2 * np.pi, DISC_POINTS)
    ring = ROTOR_RADIUS * arm * np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
    discs = np.vstack([np.vstack([c + ring, gap]) for c in r])
    return cross, discs


def _bounds(a: dict, idx: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """(centre, half side) of a cube holding every drawn point of the run."""
    pts = [a["chain_points"][idx].reshape(-1, 3), a["eta_ee_ref"]]
    if "waypoints_ee" in a:
        pts.append(a["waypoints_ee"])
    P = np.vstack(pts)
    lo, hi = P.min(axis=0), P.max(axis=0)
    return (lo + hi) / 2, (hi - lo).max() / 2 + margin


def vehicle_points(chain: np.ndarray, rotor_arm: float) -> np.ndarray:
    """(frames, n + 6, 3): each frame's chain points and the four extreme points of the
    rotor discs about the base, level with it (any attitude: a bound of the drawn
    vehicle's extent, not its pose)."""
    reach = (1 + ROTOR_RADIUS) * rotor_arm
    ring = reach * np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    return np.concatenate([chain, chain[:, :1] + ring], axis=1)


def reference_path(ref: np.ndarray) -> np.ndarray:
    """The reference path at most REFERENCE_POINTS points apart evenly in steps, its last
    point kept: a following view redraws (and clips) it every frame, and a 20 s run's
    10001 logged steps made that 10x slower for a line that looks the same."""
    step = max(1, -(-len(ref) // REFERENCE_POINTS))
    return ref[::step] if (len(ref) - 1) % step == 0 else np.vstack([ref[::step], ref[-1:]])


def follow_view(chain: np.ndarray, rotor_arm: float) -> tuple[np.ndarray, float]:
    """(centres (frames, 3), half side) of a following view: each frame's cube centred on
    the middle of its vehicle's bounding box; one half side for the whole run,
    FOLLOW_MARGIN x the largest half extent, so the vehicle's drawn size stays steady."""
    P = vehicle_points(chain, rotor_arm)
    lo, hi = P.min(axis=1), P.max(axis=1)
    return (lo + hi) / 2, FOLLOW_MARGIN * float((hi - lo).max()) / 2


# --------------------------------------------------------------------------- scene
class Scene:
    """The figure of an animation: static parts drawn once, moving artists per frame;
    follow: the axes follow the vehicle (module docstring), each frame a full redraw."""

    def __init__(
        self, a: dict, name: str, idx: np.ndarray, size: tuple[int, int], rotor_arm: float, follow: bool = True
    ):
        self.t = a["t"][idx]
        self.chain = a["chain_points"][idx].reshape(len(idx), -1, 3)  # (frames, n + 2, 3)
        self.R = rotation_zyx(a["q"][idx, 3:6])
        self.cross, self.discs = body_outline(rotor_arm)
        self.follow = bool(follow)
        self.fig = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.fig)
        # a following view leaves the top right corner to its inset map
        self.ax = self.fig.add_axes((0.0, 0.05, 0.86 if self.follow else 1.0, 0.88), projection="3d")
        if self.follow:
            self.centres, self.half = follow_view(self.chain, rotor_arm)
        else:
            c, h = _bounds(a, idx, (1 + ROTOR_RADIUS) * rotor_arm)
            self.centres, self.half = np.broadcast_to(c, (len(idx), 3)), h
        self._static(a, name)
        self._moving()
        self._view(0)
        if self.follow:  # the 3-D axes move: the background is the rest (title, legend, inset)
            self.ax.patch.set_visible(False)  # ... which shows through around the 3-D box
            self.ax.set_visible(False)
        self.canvas.draw()  # the background: everything but the moving artists
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.ax.set_visible(True)

    def _view(self, k: int) -> None:
        c, h = self.centres[k], self.half
        self.ax.set_xlim(c[0] - h, c[0] + h)
        self.ax.set_ylim(c[1] - h, c[1] + h)
        self.ax.set_zlim(c[2] - h, c[2] + h)

    def _static(self, a, name):
        ax = self.ax
        clip = dict(axlim_clip=True)  # a following view's cube holds only part of the paths
        ax.plot(*reference_path(a["eta_ee_ref"]).T, "m--", lw=0.9, label="EE reference", **clip)
        if "waypoints_ee" in a:
            ax.scatter(*a["waypoints_ee"].T, color="m", s=MARKER_AREA, depthshade=False, label="waypoints", **clip)
        else:
            ax.scatter(*a["eta_ee_ref"][-1], color="m", s=MARKER_AREA, depthshade=False, label="EE target", **clip)
        ax.set_box_aspect((1, 1, 1), zoom=ZOOM)  # equal limits, an equal box: one scale on x, y, z
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.tick_params(labelsize=7)
        self.fig.text(0.5, 0.965, name, ha="center", va="center", fontsize=10)
        if self.follow:
            self._inset(a)

    def _inset(self, a):
        """A top-down map of the whole run: the reference path, the waypoints, and (moving)
        the vehicle's position -- the context a following view's cube leaves out."""
        m = self.inset = self.fig.add_axes(INSET)
        ref = reference_path(a["eta_ee_ref"])
        m.plot(ref[:, 0], ref[:, 1], "m--", lw=0.8)
        marks = a["waypoints_ee"] if "waypoints_ee" in a else ref[-1:]  # the waypoints, or the target
        m.plot(marks[:, 0], marks[:, 1], "mo", ms=3)
        P = np.vstack([self.chain[:, 0], ref])
        lo, hi = P[:, :2].min(axis=0), P[:, :2].max(axis=0)
        c, h = (lo + hi) / 2, max(float((hi - lo).max()) / 2, self.half / FOLLOW_MARGIN) * 1.15
        m.set_xlim(c[0] - h, c[0] + h)
        m.set_ylim(c[1] - h, c[1] + h)
        m.set_aspect("equal")
        m.set_xticks([])
        m.set_yticks([])
        m.set_title("top view (x, y)", fontsize=7, pad=2)
        m.patch.set_alpha(0.85)

    def _moving(self):
        ax = self.ax
        kw = dict(animated=True)  # animated: left out of the background
        (self.trail,) = ax.plot([], [], [], "g-", lw=1.2, label="end effector", axlim_clip=True, **kw)
        (self.arm,) = ax.plot([], [], [], "-o", color="tab:blue", lw=2, ms=3, label="arm", **kw)
        (self.body,) = ax.plot([], [], [], "k-", lw=2, label="quadrotor", **kw)
        (self.rotors,) = ax.plot([], [], [], "-", color="0.35", lw=1, **kw)
        self.stamp = self.fig.text(0.02, 0.965, "", ha="left", va="center", family="monospace", fontsize=10, **kw)
        # a figure legend: part of the background even when the 3-D axes are redrawn
        self.fig.legend(*ax.get_legend_handles_labels(), loc="upper left", bbox_to_anchor=(0.07, 0.91), fontsize=7)
        self.artists = (self.trail, self.arm, self.body, self.rotors)
        self.inset_artists = ()
        if self.follow:
            (self.here,) = self.inset.plot([], [], "ko", ms=3.5, **kw)
            (self.track,) = self.inset.plot([], [], "g-", lw=0.8, **kw)
            self.inset_artists = (self.track, self.here)

    def __len__(self):
        return len(self.t)

    def update(self, k: int) -> None:
        P = self.chain[k]
        self.trail.set_data_3d(*self.chain[: k + 1, -1].T)
        self.arm.set_data_3d(*P.T)
        for line, local in ((self.body, self.cross), (self.rotors, self.discs)):
            line.set_data_3d(*(P[0] + local @ self.R[k].T).T)
        self.stamp.set_text(f"t = {self.t[k]:7.3f} s")
        if self.follow:
            self._view(k)
            self.here.set_data([P[0, 0]], [P[0, 1]])
            self.track.set_data(self.chain[: k + 1, -1, 0], self.chain[: k + 1, -1, 1])

    def frame(self, k: int) -> np.ndarray:
        """Frame k as an (height, width, 4) uint8 RGBA array (a view: use before the next)."""
        self.update(k)
        self.canvas.restore_region(self.background)
        if self.follow:  # the axes moved: they are redrawn over the background
            self.fig.draw_artist(self.ax)
        for artist in self.artists:
            self.ax.draw_artist(artist)
        for artist in self.inset_artists:
            self.inset.draw_artist(artist)
        self.fig.draw_artist(self.stamp)
        return np.asarray(self.canvas.buffer_rgba())

    def frames(self, progress: Progress | None = None) -> Iterator[np.ndarray]:
        n = len(self)
        for k in range(n):
            yield self.frame(k)
            if progress is not None:
                progress(k + 1, n)
