"""Pre-flight views of a mission: top (x-y) and side (x-z) plots, axes in metres.

Drawn: the interior box, walls, obstacles and OoIs (collision outlines), each OoI's target and
filming normal, the expert path with waypoint times, camera heading arrows towards the OoI
filmed, the planned light positions, and infeasible spots: waypoints inside an obstacle (red
cross) or within ``r_a_m`` of one (orange ring) and path stretches through obstacles (red).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon, Rectangle

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation.preflight_geometry import (
    outline,
    planned_frame,
    waypoint_clearance_m,
)
from lightcrew.mission.loader import Mission
from lightcrew.sim.scene import SceneInfo

VIEWS = {"top": (0, 1), "side": (0, 2)}
"""View name -> world axes drawn (0=x east, 1=y north, 2=z up)."""

ROLE_COLOURS = {"key": "#e6a100", "fill": "#3a86ff", "back": "#9b5de5", "side": "#f15bb5"}
HEADING_ARROW_M = 0.8
PATH_SAMPLE_SPACING_M = 0.1
FIGURE_WIDTH_IN = 11.0
FIGURE_DPI = 110

_AXIS_LABEL = ("x (east), m", "y (north), m", "z (up), m")


def _heading_times(mission: Mission, count: int = 24) -> np.ndarray:
    """Waypoint times plus evenly spaced times along the path, s."""
    times = mission.path.times_s
    extra = np.linspace(times[0], times[-1], count)
    return np.unique(np.concatenate([times, extra]))


def draw_view(
    ax: plt.Axes,
    view: str,
    mission: Mission,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
) -> None:
    """Draw one view of the mission on ``ax``."""
    i, j = VIEWS[view]
    low, high = scene.interior_min_m, scene.interior_max_m
    ax.add_patch(
        Rectangle(
            (low[i], low[j]),
            high[i] - low[i],
            high[j] - low[j],
            fill=False,
            linestyle="--",
            edgecolor="0.5",
            label="flyable interior",
        )
    )
    walls, ooi_bodies = set(scene.walls), {ooi.body for ooi in scene.oois}
    labelled: set[str] = set()
    for obstacle in obstacle_map.obstacles:
        if obstacle.body in walls:
            # Seen from the side, the long walls would cover everything: draw them hollow.
            fill = "0.55" if view == "top" else "none"
            style, kind = {"facecolor": fill, "edgecolor": "0.3", "alpha": 0.6}, "wall"
        elif obstacle.body in ooi_bodies:
            style, kind = {"facecolor": "#2a9d8f", "edgecolor": "#1d6f65", "alpha": 0.7}, "OoI"
        else:
            style, kind = {"facecolor": "#e76f51", "edgecolor": "#9c3d26", "alpha": 0.5}, "obstacle"
        polygon = outline(obstacle, (i, j))
        if len(polygon) >= 3:
            label = kind if kind not in labelled else None
            labelled.add(kind)
            ax.add_patch(Polygon(polygon, closed=True, label=label, **style))
    for ooi in scene.oois:
        target, normal = ooi.target_m, ooi.normal
        ax.plot(target[i], target[j], marker="*", color="#1d6f65", markersize=10)
        ax.annotate(
            "",
            xy=(target[i] + normal[i], target[j] + normal[j]),
            xytext=(target[i], target[j]),
            arrowprops={"arrowstyle": "->", "color": "#1d6f65"},
        )
        ax.annotate(
            ooi.name,
            (target[i], target[j]),
            textcoords="offset points",
            xytext=(4, 6),
            fontsize=7,
            color="#1d6f65",
            weight="bold",
        )

    path = mission.path
    ax.plot(
        path.positions_m[:, i], path.positions_m[:, j], "-", color="k", lw=1.2, label="expert path"
    )
    ax.plot(path.positions_m[:, i], path.positions_m[:, j], "o", color="k", markersize=3)
    for t, p in zip(path.times_s, path.positions_m, strict=True):
        ax.annotate(f"{t:g}s", (p[i], p[j]), textcoords="offset points", xytext=(3, -9), fontsize=6)

    length = path.length_m
    samples = path.position_at(
        np.linspace(path.times_s[0], path.times_s[-1], max(int(length / PATH_SAMPLE_SPACING_M), 2))
    )
    blocked = obstacle_map.signed_distance(samples) < 0
    if np.any(blocked):
        ax.plot(
            samples[blocked, i],
            samples[blocked, j],
            ".",
            color="red",
            markersize=3,
            label="path through obstacle",
        )

    clearance = waypoint_clearance_m(mission, obstacle_map)
    inside = clearance < 0
    near = (clearance >= 0) & (clearance < mission.mpc.r_a_m)
    if np.any(inside):
        ax.plot(
            path.positions_m[inside, i],
            path.positions_m[inside, j],
            "x",
            color="red",
            markersize=9,
            mew=2,
            label="waypoint inside obstacle",
        )
    if np.any(near):
        ax.plot(
            path.positions_m[near, i],
            path.positions_m[near, j],
            "o",
            mfc="none",
            color="#f77f00",
            markersize=10,
            mew=1.5,
            label=f"waypoint within r_a={mission.mpc.r_a_m:g} m",
        )

    frames = [planned_frame(mission, scene, t) for t in _heading_times(mission)]
    cameras = np.array([f.camera_m for f in frames])
    # Top view: the horizontal heading (the yaw gimbal); side view: with the pitch to the target.
    tilt = np.array([0.0 if view == "top" else f.pitch_rad for f in frames])
    yaw = np.array([f.yaw_rad for f in frames])
    heading = np.column_stack(
        [np.cos(yaw) * np.cos(tilt), np.sin(yaw) * np.cos(tilt), np.sin(tilt)]
    )
    ax.quiver(
        cameras[:, i],
        cameras[:, j],
        heading[:, i] * HEADING_ARROW_M,
        heading[:, j] * HEADING_ARROW_M,
        angles="xy",
        scale_units="xy",
        scale=1,
        color="#6a4c93",
        width=0.003,
        label="camera heading",
    )
    for k, role in enumerate(mission.formation.followers):
        lights = np.array([f.lights_m[k] for f in frames])
        ax.plot(
            lights[:, i],
            lights[:, j],
            ".",
            color=ROLE_COLOURS[role],
            markersize=3,
            label=f"planned {role} light",
        )

    ax.set_xlabel(_AXIS_LABEL[i])
    ax.set_ylabel(_AXIS_LABEL[j])
    margin = 1.0
    ax.set_xlim(low[i] - margin, high[i] + margin)
    ax.set_ylim(low[j] - margin, high[j] + margin)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3, alpha=0.5)


def figure_size_in(scene: SceneInfo, view: str) -> tuple[float, float]:
    """Figure size of a view, inches (x FIGURE_DPI = pixels): fixed width, height by extent."""
    i, j = VIEWS[view]
    extent = scene.interior_max_m - scene.interior_min_m
    aspect = (extent[j] + 2) / (extent[i] + 2)
    return FIGURE_WIDTH_IN, max(3.5, FIGURE_WIDTH_IN * aspect) + 1.2


def write_views(
    mission: Mission, scene: SceneInfo, obstacle_map: ObstacleMap, out_dir: Path
) -> dict[str, Path]:
    """Write ``top_view.png`` and ``side_view.png`` into ``out_dir``; returns view -> path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for view in VIEWS:
        fig, ax = plt.subplots(figsize=figure_size_in(scene, view), dpi=FIGURE_DPI)
        draw_view(ax, view, mission, scene, obstacle_map)
        ax.set_title(
            f"{mission.name}: {view} view ({scene.name}, {mission.path.duration_s:g} s, "
            f"{mission.path.length_m:.1f} m)",
            fontsize=10,
        )
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
        fig.tight_layout()
        path = out_dir / f"{view}_view.png"
        fig.savefig(path)
        plt.close(fig)
        written[view] = path
    return written
