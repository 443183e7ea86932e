"""How a run ends: its exit status, and the checks that abort a run early.

``completed``: the expert path and the hold were flown and the leader ended within
``goal_tolerance_m`` of the path's last waypoint; ``goal_missed``: flown to the end, but the
leader is farther than that (the formation got stuck); ``cut_short``: ``--duration`` ended the
flight before the mission's end (flown as asked, not completed). Otherwise the first abort
wins:

- ``collision``: a UAV geom touched anything (scene or another UAV);
- ``nan``: the simulation state is not finite, or MuJoCo flagged an unstable acceleration;
- ``fly_away``: a UAV left the scene's interior box by more than ``fly_away_margin_m``, or is
  farther than ``fly_away_error_m`` from its position setpoint (the MRS failsafe threshold);
- ``timeout``: the wall-clock budget ran out;
- ``interrupted``: Ctrl-C (the partial results are still written, marked so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

EXIT_STATUSES = (
    "completed",
    "goal_missed",
    "cut_short",
    "collision",
    "nan",
    "fly_away",
    "timeout",
    "interrupted",
)


@dataclass(frozen=True)
class AbortLimits:
    """Thresholds of the abort checks: margin outside the interior box, m; setpoint error, m;
    the leader's largest final distance to the path's end for ``completed``, m."""

    fly_away_margin_m: float = 1.0
    fly_away_error_m: float = 2.5
    emergency_error_m: float = 1.5
    """MRS's emergency landing threshold: a UAV this far from its setpoint lands, m."""
    stop_on_collision: bool = True
    goal_tolerance_m: float = 2.0


class RunAbortError(Exception):
    """Raised inside the loop to end a run with ``status`` (one of :data:`EXIT_STATUSES`)."""

    def __init__(self, status: str, reason: str) -> None:
        if status not in EXIT_STATUSES:
            raise ValueError(f"unknown exit status {status!r}")
        super().__init__(f"{status}: {reason}")
        self.status = status
        self.reason = reason


def check_finite(data: mujoco.MjData) -> None:
    """RunAbortError("nan") if the state is not finite or MuJoCo reported a bad acceleration."""
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        raise RunAbortError("nan", f"non-finite state at t = {data.time:.3f} s")
    if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
        raise RunAbortError(
            "nan", f"MuJoCo: unstable acceleration (bad qacc) by t = {data.time:.3f} s"
        )


def check_fly_away(
    names: tuple[str, ...],
    positions_m: np.ndarray,
    setpoint_errors_m: np.ndarray,
    interior_min_m: np.ndarray,
    interior_max_m: np.ndarray,
    limits: AbortLimits,
    time_s: float,
) -> None:
    """RunAbortError("fly_away") when a UAV left the interior or lost its setpoint."""
    low = interior_min_m - limits.fly_away_margin_m
    high = interior_max_m + limits.fly_away_margin_m
    for name, p, error in zip(names, positions_m, setpoint_errors_m, strict=True):
        if np.any(p < low) or np.any(p > high):
            raise RunAbortError(
                "fly_away", f"{name} left the interior at t = {time_s:.2f} s (at {np.round(p, 2)})"
            )
        if math.isfinite(error) and error > limits.fly_away_error_m:
            raise RunAbortError(
                "fly_away",
                f"{name} is {error:.2f} m from its setpoint at t = {time_s:.2f} s "
                f"(limit {limits.fly_away_error_m} m)",
            )
