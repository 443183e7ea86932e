"""An event wherever a flown clearance falls below the hull margin the safety filter keeps.

The filter (controllers/safety_filter.py, docs/flight.md "Guarantee") keeps each UAV's reach
sphere ``min_clearance_m`` from the static scene and two reach spheres ``team_min_clearance_m``
apart, under stated assumptions (an exact estimate among them). The flight metrics measure the
exact collision geoms, which are never closer than the reach sphere, so a measured clearance
below the margin means an assumption broke (localisation error, a filter turned off, a UAV
pushed by a gust). Each such episode is one ``margin_undercut`` event; the watch re-arms when
the clearance is back above the margin. UAVs landing by a fault are left out: they touch down.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np

from lightcrew.run.faults import RunEvent


class MarginWatch:
    """Clearance episodes below ``scene_margin_m`` (per UAV) and ``team_margin_m`` (any pair)."""

    def __init__(self, names: Sequence[str], scene_margin_m: float, team_margin_m: float) -> None:
        self.names = tuple(names)
        self.scene_margin_m = scene_margin_m
        self.team_margin_m = team_margin_m
        self._below: set[str | None] = set()
        self.events: list[RunEvent] = []

    def update(
        self,
        time_s: float,
        clearance_m: np.ndarray,
        separation_m: float,
        landing: Collection[str] = (),
    ) -> None:
        """One metrics tick: ``clearance_m`` per UAV to the scene, ``separation_m`` the closest
        pair of hulls (m); ``landing``: UAVs landing by a fault."""
        for name, clearance in zip(self.names, clearance_m, strict=True):
            if name in landing:
                continue
            self._watch(time_s, name, float(clearance), self.scene_margin_m, "from the scene")
        self._watch(time_s, None, float(separation_m), self.team_margin_m, "between two UAVs")

    def _watch(self, time_s: float, key: str | None, value: float, margin: float, what: str):
        if not np.isfinite(value) or value >= margin:
            self._below.discard(key)
            return
        if key in self._below:
            return
        self._below.add(key)
        self.events.append(
            RunEvent(
                time_s,
                key,
                "margin_undercut",
                f"hull clearance {value:.4f} m {what} (< {margin:g} m, the safety filter's margin)",
            )
        )
