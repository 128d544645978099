"""Matplotlib figure of the V-NBV field (the paper's Fig. 3): field, occluders, trajectories, stagnation.

Each row shows one field (a single occluder, then all High occluders) twice: in 3D on the hemisphere,
and as a map of the hemisphere seen from above (radius = 90° − elevation, azimuth 0 = world +x to the
right, the robot's side at the left). The map's background is the mean β, the paper's occlusion
measure (1: looking at the target across the occluders, 0: the occluders lie behind the target).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from mpl_toolkits.mplot3d.axes3d import Axes3D  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from visograsp_bt.core.types import OrientedBox  # noqa: E402
from visograsp_bt.planning.velocity_field import Hemisphere, VelocityField, up_meridian  # noqa: E402
from visograsp_bt.planning.view_motion import ViewPath, follow_field  # noqa: E402

START_VIEWS_DEG: tuple[tuple[float, float], ...] = (
    (45.0, 180.0),
    (45.0, 135.0),
    (45.0, 225.0),
    (60.0, 100.0),
    (60.0, 260.0),
    (75.0, 160.0),
    (50.0, 60.0),
    (50.0, 300.0),
)
"""(elevation, azimuth) of the trajectory starts; the first is the paper's initial view."""

ARROW_FULL_DEG = 25.0
"""Map arrow length (map degrees) of a field of normalised magnitude ``|v|/M = 1``."""

_BOX_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


@dataclass(frozen=True)
class FieldPanel:
    """One row of the figure: a field and its title."""

    title: str
    field: VelocityField
    occluders: tuple[OrientedBox, ...]


def _map_xy(sphere: Hemisphere, X: NDArray[np.float64]) -> NDArray[np.float64]:
    d = np.atleast_2d(X) - sphere.center_world
    el = np.degrees(np.arcsin(np.clip(d[:, 2] / np.linalg.norm(d, axis=1), -1.0, 1.0)))
    az = np.arctan2(d[:, 1], d[:, 0])
    rho = 90.0 - el
    return np.column_stack([rho * np.cos(az), rho * np.sin(az)])


def _grid(sphere: Hemisphere, n_el: int, n_az: int) -> NDArray[np.float64]:
    """Arrow positions: ``n_el`` rings, each with azimuth steps thinned by cos(elevation)."""
    pts = []
    for el in np.linspace(5.0, 85.0, n_el):
        k = max(3, int(round(n_az * np.cos(np.radians(el)))))
        pts += [sphere.point(np.radians(el), np.radians(az)) for az in np.arange(k) * 360.0 / k]
    return np.array(pts)


def _draw_box(ax: Axes3D, box: OrientedBox, color: str) -> None:
    c = box.corners()
    for a, b in _BOX_EDGES:
        ax.plot(*zip(c[a], c[b], strict=True), color=color, lw=1.2)


def _draw_3d(
    ax: Axes3D, panel: FieldPanel, target_box: OrientedBox | None, paths: Sequence[ViewPath]
) -> None:
    sphere = panel.field.sphere
    s, R = sphere.center_world, sphere.radius_m
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 37), np.linspace(0, np.pi / 2, 10))
    ax.plot_wireframe(
        s[0] + R * np.cos(u) * np.cos(v),
        s[1] + R * np.sin(u) * np.cos(v),
        s[2] + R * np.sin(v),
        color="0.85",
        lw=0.5,
    )
    X = _grid(sphere, 5, 16)
    V = panel.field.velocity_batch(X)
    n = np.linalg.norm(V, axis=1, keepdims=True)
    Vn = np.where(n > 1e-9, V / np.maximum(n, 1e-9), 0.0)
    ax.quiver(
        X[:, 0], X[:, 1], X[:, 2], Vn[:, 0], Vn[:, 1], Vn[:, 2], length=0.04 * R / 0.3, color="red", lw=0.8
    )
    for box in panel.occluders:
        _draw_box(ax, box, "tab:blue")
    if target_box is not None:
        _draw_box(ax, target_box, "green")
    t = panel.field.target_world
    ax.scatter(t[0], t[1], t[2], color="green", s=40, depthshade=False)
    for p in paths:
        P = p.positions_world
        ax.plot(P[:, 0], P[:, 1], P[:, 2], color="navy", lw=1.5)
        ax.scatter(P[0, 0], P[0, 1], P[0, 2], color="red", s=18, depthshade=False)
        end = P[-1]
        ax.scatter(end[0], end[1], end[2], color="gold", edgecolor="k", marker="*", s=120, depthshade=False)
    ax.set_box_aspect((1, 1, 0.5))
    ax.set_xlim(s[0] - R, s[0] + R)
    ax.set_ylim(s[1] - R, s[1] + R)
    ax.set_zlim(s[2], s[2] + R)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.view_init(elev=28, azim=-125)
    ax.set_title(panel.title + "\n3D: field direction (red), boxes, camera paths", fontsize=9)


def _map_arrows(sphere: Hemisphere, X: NDArray[np.float64], V: NDArray[np.float64]) -> NDArray[np.float64]:
    """Field vectors at X as map arrows: the map image of their direction, length ∝ ``|v|``."""
    d = X - sphere.center_world
    r = d / np.linalg.norm(d, axis=1, keepdims=True)
    el = np.arcsin(np.clip(r[:, 2], -1.0, 1.0))
    az = np.arctan2(d[:, 1], d[:, 0])
    east = np.column_stack([-np.sin(az), np.cos(az), np.zeros(len(az))])
    el_rate = np.einsum("ki,ki->k", V, up_meridian(r))
    az_rate = np.einsum("ki,ki->k", V, east) / np.maximum(np.cos(el), 1e-6)
    rho = np.pi / 2 - el
    m = -el_rate[:, None] * np.column_stack([np.cos(az), np.sin(az)]) + (rho * az_rate)[:, None] * east[:, :2]
    unit = m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12)
    return unit * np.linalg.norm(V, axis=1, keepdims=True) * ARROW_FULL_DEG


def _draw_map(ax: Axes, panel: FieldPanel, paths: Sequence[ViewPath]) -> None:
    field, sphere = panel.field, panel.field.sphere
    el, az = np.meshgrid(np.linspace(0.5, 89.5, 60), np.linspace(-180.0, 180.0, 121))
    pts = np.array(
        [sphere.point(np.radians(e), np.radians(a)) for e, a in zip(el.ravel(), az.ravel(), strict=True)]
    )
    beta = field.strength(pts).mean(axis=1)
    m = _map_xy(sphere, pts)
    mesh = ax.tripcolor(m[:, 0], m[:, 1], beta, cmap="Greys", vmin=0, vmax=1, shading="gouraud")
    X = _grid(sphere, 8, 28)
    V = field.velocity_batch(X) / max(field.num_points, 1)
    a, d = _map_xy(sphere, X), _map_arrows(sphere, X, V)
    ax.quiver(
        a[:, 0],
        a[:, 1],
        d[:, 0],
        d[:, 1],
        np.linalg.norm(V, axis=1),
        cmap="autumn_r",
        clim=(0.0, 0.5),
        angles="xy",
        scale_units="xy",
        scale=1.0,
        width=0.004,
    )
    t = np.linspace(0, 2 * np.pi, 200)
    for e in (0.0, 30.0, 60.0):
        ax.plot((90 - e) * np.cos(t), (90 - e) * np.sin(t), color="0.6", lw=0.6)
    trunc = 90.0 - np.degrees(sphere.min_elevation_rad)
    ax.plot(trunc * np.cos(t), trunc * np.sin(t), "r--", lw=1.0, label="45° truncation")
    oc = _map_xy(sphere, sphere.project(np.asarray([b.center_world for b in panel.occluders]).reshape(-1, 3)))
    ax.scatter(oc[:, 0], oc[:, 1], marker="s", color="tab:blue", s=40, label="occluder direction")
    for i, p in enumerate(paths):
        m = _map_xy(sphere, p.positions_world)
        ax.plot(m[:, 0], m[:, 1], color="navy", lw=1.5, label="camera path" if i == 0 else None)
        if i == 0:
            ax.scatter(m[0, 0], m[0, 1], color="red", marker="D", s=50, zorder=3, label="initial 45° view")
        ax.scatter(m[0, 0], m[0, 1], color="red", s=18, zorder=3, label="start" if i == 1 else None)
        ax.scatter(
            m[-1, 0],
            m[-1, 1],
            color="gold",
            edgecolor="k",
            marker="*",
            s=140,
            zorder=4,
            label="stagnation (NBV)" if i == 0 else None,
        )
    ax.annotate("robot side (-x)", (-88, -84), fontsize=7, color="0.3")
    ax.set_aspect("equal")
    ax.set_xlim(-92, 92)
    ax.set_ylim(-92, 92)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(panel.title + "\nmap from above: radius = 90° − elevation, arrow length = |v|/M", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.005), ncol=4, fontsize=7, frameon=False)
    plt.colorbar(mesh, ax=ax, fraction=0.04, pad=0.02, label="mean β (1 = target behind occluders)")


def draw_field_figure(
    panels: Sequence[FieldPanel],
    *,
    target_box: OrientedBox | None,
    suptitle: str,
    out_path: str,
) -> list[list[ViewPath]]:
    """Draw one row per panel (3D + map), with trajectories from :data:`START_VIEWS_DEG`, into a PNG.

    Returns:
        The trajectories of every panel, for the caller's summary.
    """
    fig = plt.figure(figsize=(13, 5.6 * len(panels)))
    all_paths = []
    for row, panel in enumerate(panels):
        sphere = panel.field.sphere
        paths = [
            follow_field(panel.field, sphere.point(np.radians(e), np.radians(a))) for e, a in START_VIEWS_DEG
        ]
        all_paths.append(paths)
        _draw_3d(fig.add_subplot(len(panels), 2, 2 * row + 1, projection="3d"), panel, target_box, paths)
        _draw_map(fig.add_subplot(len(panels), 2, 2 * row + 2), panel, paths)
    fig.suptitle(suptitle, fontsize=11)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return all_paths
