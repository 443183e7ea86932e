"""Typed, frozen objects of a loaded mission (docs/missions.md) and the format's vocabulary.

World frame: right-handed ENU, z up, metres; times in seconds from the mission start.
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lightcrew import photometry
from lightcrew.controllers.crew_status import LEADER as LEADER  # camera UAV; followers: roles
from lightcrew.controllers.formation import ROLES as ROLES  # re-exported vocabulary
from lightcrew.controllers.formation import TECHNIQUES as TECHNIQUES
from lightcrew.controllers.formation import FormationGeometry
from lightcrew.controllers.params import MPCParams
from lightcrew.mission.fault_schema import FAULT_KINDS as FAULT_KIND_TABLE

MAX_SEED = 2**63 - 1
"""The largest seed a mission or run may give (numpy seeds are unsigned 64-bit; kept signed)."""

FAULT_KINDS = tuple(FAULT_KIND_TABLE)
"""Kinds of ``[[fault]]`` (lightcrew.mission.fault_schema has their parameters)."""

MAX_FOLLOWERS = 7
"""MuJoCo's classic renderer draws at most 8 lights; the scene keeps one slot (ambient)."""

# MPCParams fields that belong in [limits]; every other MPCParams field goes in [mpc].
LIMIT_FIELDS = (
    "r_a_m",
    "r_s_m",
    "d_a_m",
    "d_s_m",
    "v_min_m_s",
    "v_max_m_s",
    "w_max_m_s",
    "curvature_max_1_m",
    "gimbal_rate_max_rad_s",
    "view_margin_deg",
)
TIME_TOLERANCE_S = 1e-6
"""Segment boundaries closer than this are treated as equal, s."""

DEFAULT_KEY_FILL_RATIO = {"three_point": 2.0, "side_light": 1.0, "rti": 1.0}
DEFAULT_LIGHT_DISTANCE_MIN_M = 1.5
DEFAULT_LIGHT_DISTANCE_MAX_M = 8.0


DEFAULT_SETTLE_S = 10.0
"""Settle time of a segment without its own ``settle_s``: after the segment's start, s."""


@dataclass(frozen=True)
class Segment:
    """One labelled part of the expert path, ``t_start_s <= t < t_end_s``.

    ooi: OoI id in the scene (body ``ooi_<id>``).
    technique: ``"three_point"`` (key/fill at ∓χ, back behind) or ``"side_light"`` (raking).
    target_lux: illuminance the key (or side) light should give on the OoI target, lux.
    key_fill_ratio: key illuminance / fill illuminance, unitless (>= 1).
    light_distance_min_m, light_distance_max_m: bounds on each light's distance to the target, m.
    dose_limit_lux_h: conservation limit on the light dose of this OoI over the mission, lux·h,
        or None (no limit: stone, metal, mosaic).
    settle_s: time after the segment's start before its filming window opens, s (the crew flies
        to the new places first; at most half the segment counts), or None (the gate's 10 s).
    rti_elevations_deg, rti_azimuths_deg, rti_count: an ``"rti"`` segment's dome (rings, or a
        count), deg in the OoI's surface frame (lightcrew.mission.light_schedule).
    light_azimuths_deg: a ``"side_light"`` segment's rake azimuths about the OoI's normal, deg
        (0 the camera's right, 90 above); empty: one rake from the formation's place.
    light_hold_s: hold at each scheduled place, s, or None (3 s).
    light_places: the schedule placed and timed at load (``DomePlace``: world m, s), in flight
        order; empty for a segment without one.
    """

    t_start_s: float
    t_end_s: float
    ooi: str
    technique: str
    target_lux: float
    key_fill_ratio: float
    light_distance_min_m: float
    light_distance_max_m: float
    dose_limit_lux_h: float | None = None
    settle_s: float | None = None
    rti_elevations_deg: tuple[float, ...] = ()
    rti_azimuths_deg: tuple[float, ...] = ()
    rti_count: int | None = None
    light_azimuths_deg: tuple[float, ...] = ()
    light_hold_s: float | None = None
    light_places: tuple[Any, ...] = ()

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s


@dataclass(frozen=True, eq=False)
class ExpertPath:
    """The expert's desired leader path: timed waypoints, linear between them.

    times_s: (M,) strictly increasing, s. positions_m: (M, 3) world ENU, m.
    segments: the labelled parts, contiguous and covering ``[times_s[0], times_s[-1]]``.
    Before the first waypoint the path holds its start, after the last one its end.
    """

    times_s: np.ndarray
    positions_m: np.ndarray
    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        for array in (self.times_s, self.positions_m):
            array.setflags(write=False)

    @property
    def start_m(self) -> np.ndarray:
        """Leader start position, (3,), m."""
        return self.positions_m[0]

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    @property
    def length_m(self) -> float:
        """Length of the polyline through the waypoints, m."""
        return float(np.linalg.norm(np.diff(self.positions_m, axis=0), axis=1).sum())

    def position_at(self, t_s: float | np.ndarray) -> np.ndarray:
        """Desired leader position at time(s) ``t_s``: (3,) for a scalar, (K, 3) for (K,), m."""
        t = np.asarray(t_s, dtype=float)
        columns = [np.interp(t, self.times_s, self.positions_m[:, axis]) for axis in range(3)]
        return np.stack(columns, axis=-1)

    def segment_index_at(self, t_s: float) -> int:
        """Index of the segment active at ``t_s`` (a boundary belongs to the later segment)."""
        starts = np.array([segment.t_start_s for segment in self.segments])
        return int(np.clip(np.searchsorted(starts, t_s, side="right") - 1, 0, len(starts) - 1))

    def segment_at(self, t_s: float) -> Segment:
        """Segment active at ``t_s``; the first before the path starts, the last after it ends."""
        return self.segments[self.segment_index_at(t_s)]

    def ooi_at(self, t_s: float) -> str:
        """Id of the OoI filmed at ``t_s``."""
        return self.segment_at(t_s).ooi


@dataclass(frozen=True)
class Formation:
    """The followers and their lights, and the leader's camera.

    followers: one role per light UAV, in fleet order (``key``, ``fill``, ``back``, ``side``).
    intensity_cd: on-axis intensity of each spotlight, cd. cutoff_deg: spot half-angle, deg.
    exponent: spot falloff exponent n of cos^n, unitless.
    fov_horizontal_deg: camera horizontal field of view, deg; aspect_ratio: width / height.
    geometry: role angles and heights (lightcrew.controllers.formation.FormationGeometry).
    dimming: set each light's intensity in flight for its planned lux, intensity_cd its maximum
        (lightcrew.controllers.light_dimmer).
    """

    followers: tuple[str, ...]
    intensity_cd: float = photometry.DEFAULT_INTENSITY_CD
    cutoff_deg: float = photometry.DEFAULT_CUTOFF_DEG
    exponent: float = photometry.DEFAULT_EXPONENT
    fov_horizontal_deg: float = 90.0
    aspect_ratio: float = 4.0 / 3.0
    geometry: FormationGeometry = field(default_factory=FormationGeometry)
    dimming: bool = True

    @property
    def fov_vertical_deg(self) -> float:
        """Vertical field of view implied by the horizontal one and the aspect ratio, deg."""
        half = math.atan(math.tan(math.radians(self.fov_horizontal_deg) / 2) / self.aspect_ratio)
        return math.degrees(2 * half)


@dataclass(frozen=True)
class Fault:
    """A fault to inject: ``kind`` at ``t_s`` on ``uav`` (docs/faults.md).

    uav: ``"leader"``, a follower role, or None for the whole fleet / the world.
    params: the kind's parameters, checked and with defaults filled (numbers in the units of
    their names, strings, or (x, y, z) tuples), see
    :data:`lightcrew.mission.fault_schema.FAULT_KINDS`.
    """

    kind: str
    t_s: float
    uav: str | None = None
    params: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))


@dataclass(frozen=True, eq=False)
class Mission:
    """A loaded, validated mission. Times in s, positions in world ENU metres.

    file: the mission file. scene_path: the scene MJCF it was checked against.
    seed: seed of every random generator of a run. hold_s: hover after the path ends, s.
    warnings: feasibility notes (waypoints inside or near obstacles, jumps, clipped distances).
    """

    name: str
    file: Path
    scene_path: Path
    seed: int
    hold_s: float
    path: ExpertPath
    formation: Formation
    mpc: MPCParams
    faults: tuple[Fault, ...]
    warnings: tuple[str, ...]

    @property
    def segments(self) -> tuple[Segment, ...]:
        return self.path.segments

    @property
    def end_time_s(self) -> float:
        """Time the run ends: the last waypoint plus the hold, s."""
        return float(self.path.times_s[-1]) + self.hold_s

    @property
    def oois(self) -> tuple[str, ...]:
        """OoI ids filmed, in order of first appearance."""
        return tuple(dict.fromkeys(segment.ooi for segment in self.segments))
