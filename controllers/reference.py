"""What the experts give the MPC (``../shared/method.md`` §1): the timed path and its lighting.

:class:`MissionReference` is built from a mission's waypoints and segments (the missions
loader owns the file format); it answers vectorised queries over the horizon's times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.formation import TECHNIQUES


@dataclass(frozen=True)
class LightingSegment:
    """Part of the path filming one OoI with one technique. Times s, points world m, lux."""

    t_start_s: float
    t_end_s: float
    ooi_target_m: np.ndarray  # (3,) point the camera and lights aim at
    ooi_normal: np.ndarray  # (3,) outward unit surface normal at the target
    technique: str = "three_point"  # "three_point" | "side_light" | "rti"
    target_lux: float = 300.0
    key_fill_ratio: float = 2.0
    light_distance_min_m: float = 1.5
    light_distance_max_m: float = 4.0
    places: tuple = ()  # light_dome.DomePlace: a light schedule's timed places, if any

    def __post_init__(self) -> None:
        if self.technique not in TECHNIQUES:
            raise ValueError(f"technique must be one of {TECHNIQUES}, not {self.technique!r}")
        if not self.t_start_s < self.t_end_s:
            raise ValueError("t_start_s must be smaller than t_end_s")


@dataclass(frozen=True)
class MissionReference:
    """Expert path (timed waypoints, linear in between, held after the last) and its segments.

    ``waypoint_times_s`` (W,) strictly increasing; ``waypoint_positions_m`` (W, 3). Segments
    are sorted by time; a time before the first or after the last uses the nearest segment.
    """

    waypoint_times_s: np.ndarray
    waypoint_positions_m: np.ndarray
    segments: tuple[LightingSegment, ...]

    def __post_init__(self) -> None:
        times = np.asarray(self.waypoint_times_s, dtype=float)
        if times.ndim != 1 or times.size < 1 or np.any(np.diff(times) <= 0):
            raise ValueError("waypoint_times_s must be a non-empty, strictly increasing 1-D array")
        if np.shape(self.waypoint_positions_m) != (times.size, 3):
            raise ValueError("waypoint_positions_m must be (W, 3)")
        if not self.segments:
            raise ValueError("need at least one lighting segment")
        starts = np.array([s.t_start_s for s in self.segments])
        object.__setattr__(self, "waypoint_times_s", times)
        object.__setattr__(self, "_later_starts", starts[1:])
        object.__setattr__(self, "_targets", np.array([s.ooi_target_m for s in self.segments]))

    def expert_positions(self, times_s: np.ndarray) -> np.ndarray:
        """Expert leader positions p_ex at ``times_s`` (M,), (M, 3), m."""
        t = np.asarray(times_s, dtype=float)
        return np.stack(
            [
                np.interp(t, self.waypoint_times_s, self.waypoint_positions_m[:, i])
                for i in range(3)
            ],
            axis=-1,
        )

    def segment_indices(self, times_s: np.ndarray, now_s: float | None = None) -> np.ndarray:
        """Index of the segment active at each time, (M,) int.

        ``now_s`` given: no later than the segment active at ``now_s`` (the shot holds until its
        cut: a plan point past the segment's end still frames the segment filmed now)."""
        # Counting the later starts passed gives the index, clipped to [0, S − 1] for free.
        index = np.searchsorted(self._later_starts, np.asarray(times_s, dtype=float), side="right")
        if now_s is None:
            return index
        return np.minimum(index, np.searchsorted(self._later_starts, now_s, side="right"))

    def ooi_targets(self, times_s: np.ndarray, now_s: float | None = None) -> np.ndarray:
        """OoI target filmed at each time, (M, 3), m (``now_s``: as :meth:`segment_indices`)."""
        return self._targets[self.segment_indices(times_s, now_s)]

    @property
    def end_time_s(self) -> float:
        return float(self.waypoint_times_s[-1])


def reference_from_mission(path, scene) -> MissionReference:
    """Build the reference from a loaded mission's ``ExpertPath`` and its ``SceneInfo``.

    Duck-typed on ``path.times_s``, ``path.positions_m``, ``path.segments`` (each with
    ``t_start_s, t_end_s, ooi, technique, target_lux, key_fill_ratio, light_distance_min_m,
    light_distance_max_m``, optionally ``light_places``) and ``scene.ooi(name)`` (with
    ``target_m`` and ``normal``).
    """
    segments = []
    for s in path.segments:
        ooi = scene.ooi(s.ooi)
        segments.append(
            LightingSegment(
                float(s.t_start_s),
                float(s.t_end_s),
                np.asarray(ooi.target_m, float),
                np.asarray(ooi.normal, float),
                s.technique,
                float(s.target_lux),
                float(s.key_fill_ratio),
                float(s.light_distance_min_m),
                float(s.light_distance_max_m),
                tuple(getattr(s, "light_places", ())),
            )
        )
    return MissionReference(
        np.asarray(path.times_s, float), np.asarray(path.positions_m, float), tuple(segments)
    )
