"""The formation's per-segment tables (segment × role), so the followers' desired positions
along a leader plan (``../shared/method.md`` §5) are fancy indexing and one vectorised call."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lightcrew.controllers.formation import (
    FormationGeometry,
    ViewClearance,
    desired_light_positions_along,
    role_angle_rad,
    role_illuminance_lux,
)
from lightcrew.controllers.light_dome import scheduled_index, scheduled_positions
from lightcrew.controllers.plans import Plan
from lightcrew.controllers.reference import MissionReference


class FormationTables:
    """Role angle χ, elevation and illuminance per segment and follower, and each segment's
    OoI normal and light distance bounds, for ``roles`` flown along ``reference``; with
    ``view``, each place is moved out along its bearing until it clears the camera's view. A
    segment with a light schedule (an RTI dome, a multi-azimuth rake) gives its scheduled light
    the schedule's place at each time instead (``light_dome.scheduled_positions``)."""

    def __init__(
        self,
        reference: MissionReference,
        roles: Sequence[str],
        geometry: FormationGeometry,
        intensity_cd: float,
        distance_offsets_m: np.ndarray,
        view: ViewClearance | None = None,
    ) -> None:
        self.geometry = geometry
        self.view = view
        self.intensity_cd = intensity_cd
        self.distance_offsets_m = distance_offsets_m
        self.rebuild(reference, roles)

    def rebuild(self, reference: MissionReference, roles: Sequence[str]) -> None:
        """The tables for another reference (a perceived map) or other roles (a takeover)."""
        self.reference = reference
        segments = reference.segments
        self.roles = tuple(roles)
        self._seg_normal = np.array([s.ooi_normal for s in segments], dtype=float)
        self._seg_min = np.array([s.light_distance_min_m for s in segments])
        self._seg_max = np.array([s.light_distance_max_m for s in segments])
        shape = (len(segments), max(len(roles), 1))
        self._chi = np.zeros(shape)
        self._elevation = np.zeros(shape)
        self._lux = np.ones(shape)
        self._schedules: dict[int, tuple[int, tuple]] = {}
        for i, s in enumerate(segments):
            j = scheduled_index(s.technique, self.roles) if s.places else None
            if j is not None:
                self._schedules[i] = (j, s.places)
            for j, role in enumerate(roles):
                self._chi[i, j] = role_angle_rad(role, s.technique, self.geometry)
                if role == "back":
                    self._elevation[i, j] = math.radians(self.geometry.back_elevation_deg)
                self._lux[i, j] = role_illuminance_lux(role, s.target_lux, s.key_fill_ratio)

    def desired_positions_all(
        self, leader_plan: Plan, ooi_targets_m: np.ndarray, now_s: float | None = None
    ) -> np.ndarray:
        """p_j,d(k) of every follower along the leader's plan, whose transition points look at
        ``ooi_targets_m`` (N, 3), vectorised, (F, N, 3) m (``now_s``: the shot filmed then holds
        over the horizon, :meth:`MissionReference.segment_indices`)."""
        count = len(self.roles)
        segment = self.reference.segment_indices(leader_plan.times_s, now_s)
        n = len(segment)
        offsets = np.repeat(self.distance_offsets_m, n)
        positions = desired_light_positions_along(
            np.tile(leader_plan.positions_m, (count, 1)),
            np.tile(ooi_targets_m, (count, 1)),
            np.tile(self._seg_normal[segment], (count, 1)),
            self._chi[segment, :count].T.ravel(),
            self._elevation[segment, :count].T.ravel(),
            self._lux[segment, :count].T.ravel(),
            np.tile(self._seg_min[segment], count) + offsets,
            np.tile(self._seg_max[segment], count) + offsets,
            self.intensity_cd,
            self.geometry.light_height_offset_m,
            self.view,
        )
        positions = positions.reshape(count, n, 3)
        for i, (j, places) in self._schedules.items():  # a dome or rake: its timed places
            at = segment == i
            if j < count and at.any():
                positions[j, at] = scheduled_positions(places, leader_plan.times_s[at])
        return positions
