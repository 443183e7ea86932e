"""Per-UAV trajectory tables of a run: one row per log tick, written as Parquet (or CSV).

Columns (SI, world ENU; docs/outputs.md lists them all): time, pose, velocity, the flight
controller's current setpoints, gimbal angles (joint and world optical axis), flight mode, and
the UAV's current MPC plan (N transition points, flattened ``plan_x_1 .. plan_z_N``) with the
cost of its latest position solve by term (``cost_<term>``) and its status. pandas reads both
formats (``pandas.read_parquet`` / ``read_csv``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

FORMATS = ("parquet", "csv")

TRACKING_TERMS = ("path", "formation")
"""Cost terms that measure tracking: the leader's expert path, the followers' formation."""


class TrajectoryLog:
    """Rows per UAV, kept in memory (a tour at 10 Hz is a few thousand rows) until :meth:`write`."""

    def __init__(self, uav_names: Sequence[str]) -> None:
        self.uav_names = tuple(uav_names)
        self.rows: dict[str, list[dict[str, Any]]] = {name: [] for name in self.uav_names}

    def add(self, uav: str, row: Mapping[str, Any]) -> None:
        self.rows[uav].append(dict(row))

    def frame(self, uav: str) -> pd.DataFrame:
        """The table of ``uav`` (columns in first-seen order)."""
        return pd.DataFrame.from_records(self.rows[uav])

    def write(self, folder: Path, fmt: str = "parquet") -> list[Path]:
        """Write ``<folder>/<uav>.<fmt>`` per UAV (each file atomically); returns the paths."""
        if fmt not in FORMATS:
            raise ValueError(f"trajectory format must be one of {FORMATS}, not {fmt!r}")
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for uav in self.uav_names:
            path = folder / f"{uav}.{fmt}"
            temporary = path.with_suffix(f".{fmt}.tmp")
            table = self.frame(uav)
            if fmt == "parquet":
                table.to_parquet(temporary, index=False)
            else:
                table.to_csv(temporary, index=False)
            os.replace(temporary, path)
            paths.append(path)
        return paths


def plan_columns(positions_m, start_time_s: float) -> dict[str, float]:
    """Flattened plan: ``plan_t0_s`` and ``plan_{x,y,z}_{k}`` for k = 1..N, m."""
    out: dict[str, float] = {"plan_t0_s": float(start_time_s)}
    rows = positions_m.tolist() if hasattr(positions_m, "tolist") else positions_m
    for k, (x, y, z) in enumerate(rows, start=1):
        out[f"plan_x_{k}"] = float(x)
        out[f"plan_y_{k}"] = float(y)
        out[f"plan_z_{k}"] = float(z)
    return out


def cost_columns(cost_by_term: Mapping[str, float], status: str) -> dict[str, Any]:
    """``cost_total``, ``cost_<term>`` and ``solve_status`` of a position solve."""
    out: dict[str, Any] = {"cost_total": float(sum(cost_by_term.values()))}
    out.update({f"cost_{term}": float(value) for term, value in cost_by_term.items()})
    out["solve_status"] = status
    return out


def tracking_cost(row: Mapping[str, Any]) -> float:
    """The tracking-cost column of a row (``cost_path`` or ``cost_formation``), nan if absent."""
    for term in TRACKING_TERMS:
        value = row.get(f"cost_{term}")
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            return float(value)
    return math.nan
