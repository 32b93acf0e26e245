"""Headless PNG pictures of tools (matplotlib's Agg backend: no display, no GPU)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from affordance_core.cloud import ToolCloud
from affordance_core.io import atomic_path
from affordance_core.superquadric import Superquadric

VIEW_TILT_DEG = 20.0
_MAX_DRAWN_POINTS = 40_000
_PART_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
                 "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f"]


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | os.PathLike[str]) -> Path:
    """Write a figure as a PNG atomically and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    pyplot().close(fig)
    return path


def part_colour(index: int) -> str:
    """The colour of the ``index``-th part (in label order) in every picture."""
    return _PART_COLOURS[index % len(_PART_COLOURS)]


def render_tool_png(
    cloud: ToolCloud,
    path: str | os.PathLike[str],
    *,
    part_names: Mapping[int, str] | None = None,
    superquadrics: Sequence[tuple[int, Superquadric]] = (),
    title: str | None = None,
    elevation_deg: float | None = None,
    azimuth_deg: float | None = None,
) -> Path:
    """Draw the cloud coloured by part (one colour if unlabelled) from a fixed viewpoint.

    The default view looks along the cloud's thinnest principal axis, tilted
    by a fixed angle, so a tool lying in any plane shows its outline; give
    ``elevation_deg`` and ``azimuth_deg`` to fix the camera instead.

    superquadrics: (label, superquadric) pairs drawn as wireframes over the
    points in their part's colour. The PNG is written atomically.
    """
    from matplotlib.colors import to_rgb

    plt = pyplot()
    points = cloud.points
    rng = np.random.default_rng(0)
    drawn = np.sort(rng.choice(len(points), _MAX_DRAWN_POINTS, replace=False)) if len(points) > _MAX_DRAWN_POINTS \
        else np.arange(len(points))
    labels = cloud.labels
    # With fits drawn over them the points fade, so the wireframes read.
    point_alpha = 0.12 if superquadrics else 1.0
    fig = plt.figure(figsize=(7, 7), dpi=110)
    ax = fig.add_subplot(projection="3d")
    default_elevation, default_azimuth = default_view(points)
    ax.view_init(elev=default_elevation if elevation_deg is None else elevation_deg,
                 azim=default_azimuth if azimuth_deg is None else azimuth_deg)
    if labels is None:
        p = points[drawn]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=1.5, c=p[:, 2], cmap="viridis", depthshade=True, linewidths=0,
                   alpha=point_alpha)
    else:
        for i, label in enumerate(cloud.part_labels):
            p = points[drawn[labels[drawn] == label]]
            name = (part_names or {}).get(int(label))
            count = int(np.count_nonzero(labels == label))
            legend = f"part {label}" + (f" {name}" if name else "") + f" ({count} pts)"
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=1.5, color=part_colour(i), depthshade=True,
                       linewidths=0, label=legend, alpha=point_alpha)
    label_order = {int(label): i for i, label in enumerate(cloud.part_labels)}
    extent_points = [points]
    for label, sq in superquadrics:
        vertices, _ = sq.mesh(16, 24)
        extent_points.append(vertices)
        ring = vertices[1:-1].reshape(15, 24, 3)
        colour = 0.6 * np.array(to_rgb(part_colour(label_order.get(int(label), int(label)))))  # a darker shade
        for row in ring:
            closed = np.vstack([row, row[:1]])
            ax.plot(closed[:, 0], closed[:, 1], closed[:, 2], color=colour, lw=0.7)
        for col in ring.transpose(1, 0, 2):
            full = np.vstack([vertices[:1], col, vertices[-1:]])
            ax.plot(full[:, 0], full[:, 1], full[:, 2], color=colour, lw=0.7)
    _equal_axes(ax, np.vstack(extent_points))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"{cloud.name}: {len(points)} points, {len(cloud.part_labels) or 'no'} parts")
    if labels is not None:
        legend = ax.legend(loc="upper left", markerscale=6, fontsize=9)
        for handle in legend.legend_handles:
            handle.set_alpha(1.0)
    fig.tight_layout()
    return save_png(fig, path)


def default_view(points: np.ndarray) -> tuple[float, float]:
    """Camera (elevation, azimuth) in degrees: along the thinnest principal axis, tilted.

    The camera sits on the side of +Y/+Z/-X so that upright built-in tools are
    seen from the front; a tool lying flat is seen from above.
    """
    centred = points - points.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    thin, middle = vectors[:, 0], vectors[:, 1]
    if np.dot(thin, [-0.3, -1.0, 1.0]) < 0:
        thin = -thin
    if middle[2] < 0:
        middle = -middle
    tilt = np.radians(VIEW_TILT_DEG)
    # tilt the camera towards the middle axis so depth reads, and off-axis by the same angle
    direction = np.cos(tilt) * thin + np.sin(tilt) * middle + np.sin(tilt) * np.cross(thin, middle)
    direction /= np.linalg.norm(direction)
    elevation = np.degrees(np.arcsin(np.clip(direction[2], -1.0, 1.0)))
    azimuth = np.degrees(np.arctan2(direction[1], direction[0]))
    return float(elevation), float(azimuth)


def _equal_axes(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
