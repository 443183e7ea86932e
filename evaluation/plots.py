"""Plots of a run, after the paper's figures (Saska et al. 2017).

- ``plots/trajectories.png`` (Fig. 2): top view of every member's flown path, the desired
  (expert) path, camera-heading arrows along the leader's path and the obstacles' outlines;
  below it the leader's height over time against the desired height.
- ``plots/cost.png`` (Fig. 3): the whole cost J of each UAV's position problem (J_L,1 for the
  leader, J_j,1 for each follower) at every solve, its terms stacked beneath it, with the
  segment switches and the faults and reactions marked. The terms are the ones the solver
  minimised, evaluated at the kept solution (``cost_<term>`` in the trajectory tables).

Inputs are plain arrays (world ENU, metres, seconds), so the functions test without a run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

COLOURS = {
    "leader": "#d62828",
    "key": "#e6a100",
    "fill": "#3a86ff",
    "back": "#9b5de5",
    "side": "#f15bb5",
}
DPI = 110
CLIP_FACTOR = 4.0
"""cost.png cuts a panel's axis at this many times its J's 95th percentile."""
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


TERM_GROUPS = {
    "path": "path / formation (α, ϑ)",
    "formation": "path / formation (α, ϑ)",
    "smooth_curvature": "smooth inputs (β, ι)",
    "smooth_speed": "smooth inputs (β, ι)",
    "smooth_ascent": "smooth inputs (β, ι)",
    "team": "team avoidance (γ, κ)",
    "obstacles": "obstacles (δ, λ)",
    "ooi_side": "OoI side (ε)",
    "view": "out of the view (μ)",
    "view_ahead": "out of the intended view (μ)",
}
"""Cost terms of the position problems (``cost_<term>`` columns) → the part of Fig. 3 they are
drawn in (the paper's terms; the three smoothness terms are one)."""
TERM_COLOURS = {
    "path / formation (α, ϑ)": "#4c72b0",
    "smooth inputs (β, ι)": "#8c8c8c",
    "team avoidance (γ, κ)": "#c44e52",
    "obstacles (δ, λ)": "#dd8452",
    "OoI side (ε)": "#55a868",
    "out of the view (μ)": "#8172b3",
    "out of the intended view (μ)": "#b8a9e0",
}


@dataclass(frozen=True)
class CostSeries:
    """One UAV's position-problem cost at each of its solves: ``times_s`` (T,) the solve times,
    s; ``terms``: part name (:data:`TERM_GROUPS`) → (T,) cost, summing to the whole J."""

    times_s: np.ndarray
    terms: Mapping[str, np.ndarray]

    @property
    def total(self) -> np.ndarray:
        """The whole J at each solve, (T,)."""
        return np.sum(list(self.terms.values()), axis=0) if self.terms else np.zeros(0)


def cost_series(table: pd.DataFrame) -> CostSeries:
    """The :class:`CostSeries` of one UAV from its trajectory table: one point per plan (the
    first row that shows it, by ``plan_t0_s``), its ``cost_<term>`` columns grouped into the
    paper's terms. Rows before the first solve (no costs) are left out."""
    columns = [c for c in table.columns if c.startswith("cost_") and c != "cost_total"]
    if "plan_t0_s" not in table.columns or not columns:
        return CostSeries(np.zeros(0), {})
    rows = table.dropna(subset=columns, how="all").drop_duplicates("plan_t0_s")
    terms: dict[str, np.ndarray] = {}
    for column in columns:
        term = column.removeprefix("cost_")
        values = rows[column].fillna(0.0).to_numpy(dtype=float)
        group = TERM_GROUPS.get(term, term)
        terms[group] = terms[group] + values if group in terms else values
    return CostSeries(rows["plan_t0_s"].to_numpy(dtype=float), terms)


def plot_costs(
    path: Path,
    costs: Mapping[str, CostSeries],
    title: str = "",
    events: Sequence[tuple[float, str]] = (),
    switches: Sequence[tuple[float, str]] = (),
) -> Path:
    """Write the Fig. 3-like figure: one panel per UAV (name → its :class:`CostSeries`), the
    terms of its position problem stacked (the top edge is the whole J, drawn black).
    ``switches`` (time s, label): segment switches, solid lines; ``events`` (time s, label):
    faults and reactions, dashed lines. The axis is linear; where a barrier spike would flatten
    the rest (J above :data:`CLIP_FACTOR` × its 95th percentile) it is cut off there and the
    panel says so."""
    shown = {name: series for name, series in costs.items() if len(series.times_s)}
    panels = max(1, len(shown))
    fig, axes = plt.subplots(
        panels, 1, figsize=(10, 2.4 * panels + 0.8), sharex=True, constrained_layout=True,
        squeeze=False,
    )  # fmt: skip
    drawn: dict[str, object] = {}
    for axis, (name, series) in zip(axes[:, 0], shown.items(), strict=False):
        order = list(TERM_COLOURS)
        parts = sorted(series.terms, key=lambda t: order.index(t) if t in order else len(order))
        areas = axis.stackplot(
            series.times_s,
            [np.clip(series.terms[t], 0.0, None) for t in parts],
            labels=parts,
            colors=[TERM_COLOURS.get(t, "0.7") for t in parts],
            alpha=0.85,
            step="post",
        )
        drawn.update(zip(parts, areas, strict=True))
        (line,) = axis.step(series.times_s, series.total, where="post", color="k", lw=0.9)
        drawn["whole J"] = line
        total = series.total[np.isfinite(series.total)]
        top = float(total.max()) if len(total) else 1.0
        typical = float(np.percentile(total, 95)) if len(total) else 1.0
        if typical > 0 and top > CLIP_FACTOR * typical:
            top = CLIP_FACTOR * typical
            axis.text(0.99, 0.97, f"cut at {top:.3g} (max {float(total.max()):.3g})",
                      transform=axis.transAxes, ha="right", va="top", fontsize=6)  # fmt: skip
        axis.set_ylim(0.0, 1.08 * top if top > 0 else 1.0)
        axis.set_ylabel(f"{name}: J")
        axis.grid(alpha=0.3)
        for time_s, label in switches:
            axis.axvline(time_s, color="k", lw=1.0)
            axis.text(time_s, 0.98, label, transform=axis.get_xaxis_transform(), rotation=90,
                      va="top", ha="left", fontsize=6)  # fmt: skip
        for time_s, label in events:
            axis.axvline(time_s, color="0.4", lw=0.8, ls="--")
            axis.text(time_s, 0.98, label, transform=axis.get_xaxis_transform(), rotation=90,
                      va="top", ha="right", fontsize=6, color="0.3")  # fmt: skip
    if drawn:
        fig.legend(list(drawn.values()), list(drawn), loc="outside right upper", fontsize=7)
    axes[-1, 0].set_xlabel("time, s")
    axes[0, 0].set_title(title or "cost of each UAV's position problem")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
