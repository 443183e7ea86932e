"""Plots of a run, after the paper's figures (Saska et al. 2017).

- ``plots/trajectories.png`` (Fig. 2): top view of every member's flown path, the desired
  (expert) path, camera-heading arrows along the leader's path and the obstacles' outlines;
  below it the leader's height over time against the desired height.
- ``plots/cost.png`` (Fig. 3): the trajectory-tracking cost of each UAV's position solve over
  time (leader: the path term; followers: the formation term).

Inputs are plain arrays (world ENU, metres, seconds), so the functions test without a run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

COLOURS = {
    "leader": "#d62828",
    "key": "#e6a100",
    "fill": "#3a86ff",
    "back": "#9b5de5",
    "side": "#f15bb5",
}
DPI = 110
ARROW_EVERY_S = 5.0
ARROW_LENGTH_M = 0.8


def plot_trajectories(
    path: Path,
    times_s: np.ndarray,
    positions_m: Mapping[str, np.ndarray],
    expert_m: np.ndarray,
    camera_yaw_rad: np.ndarray,
    outlines_xy: Sequence[np.ndarray] = (),
    title: str = "",
) -> Path:
    """Write the Fig. 2-like figure. ``positions_m``: name → (T, 3) at ``times_s`` (T,);
    ``expert_m`` (T, 3) desired leader positions; ``camera_yaw_rad`` (T,) camera headings;
    ``outlines_xy``: obstacle outlines (H, 2) in the x-y plane."""
    fig, (top, height) = plt.subplots(
        2, 1, figsize=(9, 10), gridspec_kw={"height_ratios": [3, 1]}, constrained_layout=True
    )
    for outline in outlines_xy:
        if len(outline) >= 3:
            top.fill(outline[:, 0], outline[:, 1], color="0.85", edgecolor="0.5", lw=0.6)
    top.plot(expert_m[:, 0], expert_m[:, 1], "k--", lw=1.2, label="desired leader path")
    for name, p in positions_m.items():
        top.plot(p[:, 0], p[:, 1], color=COLOURS.get(name), lw=1.4, label=name)
        top.plot(p[0, 0], p[0, 1], "o", color=COLOURS.get(name), ms=4)
    leader = positions_m.get("leader")
    if leader is not None and len(times_s) > 1:
        period = max(float(np.median(np.diff(times_s))), 1e-9)
        step = max(1, round(ARROW_EVERY_S / period))
        idx = np.arange(0, len(times_s), step)
        top.quiver(
            leader[idx, 0],
            leader[idx, 1],
            np.cos(camera_yaw_rad[idx]) * ARROW_LENGTH_M,
            np.sin(camera_yaw_rad[idx]) * ARROW_LENGTH_M,
            angles="xy",
            scale_units="xy",
            scale=1,
            color=COLOURS["leader"],
            width=0.003,
            label="camera heading",
        )
        height.plot(times_s, leader[:, 2], color=COLOURS["leader"], label="leader height")
        height.plot(times_s, expert_m[:, 2], "k--", lw=1, label="desired height")
    top.set_aspect("equal")
    top.set_xlabel("x (east), m")
    top.set_ylabel("y (north), m")
    top.set_title(title or "trajectories")
    top.legend(loc="best", fontsize=8)
    top.grid(alpha=0.3)
    height.set_xlabel("time, s")
    height.set_ylabel("z, m")
    height.legend(loc="best", fontsize=8)
    height.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def plot_costs(
    path: Path,
    tracking_cost: Mapping[str, Sequence[tuple[float, float]]],
    title: str = "",
    events: Sequence[tuple[float, str]] = (),
) -> Path:
    """Write the Fig. 3-like figure: name → [(time s, tracking cost)] of its position solves;
    ``events`` (time s, label), faults and reactions, are marked as labelled vertical lines."""
    fig, axis = plt.subplots(figsize=(9, 4), constrained_layout=True)
    for name, series in tracking_cost.items():
        if not series:
            continue
        t, cost = np.array(series, dtype=float).T
        axis.plot(t, cost, color=COLOURS.get(name), lw=1.2, label=name)
    axis.set_yscale("symlog", linthresh=1e-3)
    for time_s, label in events:
        axis.axvline(time_s, color="0.4", lw=0.8, ls="--")
        axis.text(time_s, 1.0, label, transform=axis.get_xaxis_transform(), rotation=90,
                  va="top", ha="right", fontsize=6, color="0.3")  # fmt: skip
    axis.set_xlabel("time, s")
    axis.set_ylabel("tracking cost")
    axis.set_title(title or "trajectory-tracking cost of each UAV")
    axis.grid(alpha=0.3)
    axis.legend(loc="best", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
