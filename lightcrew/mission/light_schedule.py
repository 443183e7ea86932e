"""Light schedules of a segment: an RTI dome (``technique = "rti"``) or multi-azimuth raking
(``light_azimuths_deg`` on a ``side_light`` segment), read from the file, placed in the scene,
timed, and their light dose.

One light UAV (the scheduled light, :func:`~lightcrew.controllers.light_dome.scheduled_index`)
visits the places in turn while the camera holds: the first reached when the segment has
settled (``settle_s``, else the scorer's 10 s, at most 0.4 of the segment), each held
``light_hold_s``, each leg flown straight at :data:`SCHEDULE_SPEED_SHARE` of ``v_max_m_s``.
One frame is taken at the end of each hold. The places (:class:`~lightcrew.controllers.
light_dome.DomePlace`, world ENU m, s) are computed once here, at load, and carried by the
segment (``Segment.light_places``): the MPC, the lighting gate and the scorer read the same ones.

* **Raking**: the formation's raking place (side angle, height offset, distance) turned about
  the OoI's normal to each azimuth (surface frame: 0° the camera's right, 90° above, 180° left,
  270° below), moved into the interior where the room ends and each pushed out of the obstacles
  to ``r_a_m``.
* **RTI**: the dome's directions (rings of ``rti_elevations_deg`` × ``rti_azimuths_deg``, or
  ``rti_count`` spread over rings at 15-55°), each at the smallest radius in
  ``[light_distance_min_m, light_distance_max_m]`` that is inside the interior, ``r_a_m`` +
  5 cm off every obstacle and ``d_a_m`` + the hull reach out of the camera's view. Directions
  with no such radius are left out (a warning); fewer than :data:`MIN_RTI_FRAMES` is an error.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import numpy as np

from lightcrew.controllers import light_dome
from lightcrew.controllers.formation import desired_light_position, role_light_distance_m
from lightcrew.controllers.mpc_setup import view_half_angles_rad
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.view_pyramid import signed_distance
from lightcrew.errors import MissionError
from lightcrew.mission.schema import TableReader
from lightcrew.mission.types import DEFAULT_SETTLE_S, ExpertPath, Formation, Segment
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.scene import SceneInfo

SCHEDULE_KEYS = (
    "rti_elevations_deg",
    "rti_azimuths_deg",
    "rti_count",
    "light_azimuths_deg",
    "light_hold_s",
)
DEFAULT_LIGHT_HOLD_S = 3.0
"""Hold at each place for its frame, s."""
LIGHT_HOLD_RANGE_S = (0.5, 60.0)
MIN_RTI_FRAMES = 8
"""Fewest dome places an RTI capture flies (Lambert's 3 coefficients, with room to leave
shadowed frames out of each pixel's fit)."""
MAX_RTI_FRAMES = 64
MAX_RAKE_AZIMUTHS = 8
SCHEDULE_SPEED_SHARE = 0.6
"""Legs are planned at this share of ``v_max_m_s`` (the MPC tracks a moving reference)."""
AUTO_ELEVATIONS_DEG = (15.0, 55.0)
"""``rti_count`` spreads its places over rings between these elevations."""
OBSTACLE_MARGIN_M = 0.05
"""A dome place keeps ``r_a_m`` plus this off every obstacle, m."""
LEAD_IN_M = 0.8
"""A schedule's light enters its first place from this far back along its first leg, m."""
CAMERA_HOLD_TOLERANCE_M = 0.05
"""The camera path may move this much during a capture before the validator warns, m."""


def _number_list(
    block: TableReader, key: str, low: float, high: float, unit: str, count: tuple[int, int]
) -> tuple[float, ...]:
    value = block.table[key]
    if not isinstance(value, list) or not count[0] <= len(value) <= count[1]:
        raise block.error(
            key,
            f"expected an array of {count[0]} to {count[1]} numbers, got "
            f"{len(value) if isinstance(value, list) else type(value).__name__}",
            f"write e.g. {key} = [{low + 0.25 * (high - low):g}, {low + 0.5 * (high - low):g}]",
        )
    out = []
    for item in value:
        number = block.check_number(key, item, unit=unit)
        if not (low < number <= high if high == 90.0 else low <= number < high):
            bounds = f"(0, 90] {unit}" if high == 90.0 else f"[{low:g}, {high:g}) {unit}"
            raise block.error(
                key, f"{number:g} {unit} is outside {bounds}", f"use values in {bounds}"
            )
        out.append(number)
    if len(set(out)) != len(out):
        raise block.error(key, f"repeats a value in {out}", "give each value once")
    return tuple(out)


def read_schedule_fields(
    block: TableReader, technique: str, formation: Formation
) -> dict[str, Any]:
    """The schedule fields of one ``[[segment]]`` block (docs/missions.md), checked against its
    technique and the formation; keyword arguments for :class:`Segment`."""
    given = [key for key in SCHEDULE_KEYS if block.has(key)]
    out: dict[str, Any] = {}
    rti_keys = [key for key in given if key.startswith("rti_")]
    if technique != "rti" and rti_keys:
        raise block.error(
            rti_keys[0],
            f"belongs to an RTI segment, this one is {technique!r}",
            'set technique = "rti" or remove the rti_* fields',
        )
    if technique != "side_light" and block.has("light_azimuths_deg"):
        raise block.error(
            "light_azimuths_deg",
            f"is for multi-azimuth raking (side_light), this segment is {technique!r}",
            'remove it, or set technique = "side_light"',
        )
    if technique == "rti":
        if len(formation.followers) != 1:
            raise block.error(
                "technique",
                f"an RTI capture flies one light through the dome; formation.followers has "
                f"{len(formation.followers)} ({', '.join(formation.followers)})",
                'give formation.followers one light, e.g. followers = ["side"]',
            )
        rings = block.has("rti_elevations_deg") or block.has("rti_azimuths_deg")
        if rings and block.has("rti_count"):
            raise block.error(
                "rti_count",
                "given together with rti_elevations_deg / rti_azimuths_deg",
                "give either the rings (both lists) or a count, not both",
            )
        if rings:
            for key in ("rti_elevations_deg", "rti_azimuths_deg"):
                if not block.has(key):
                    raise block.error(
                        key, "missing", "give both rti_elevations_deg and rti_azimuths_deg"
                    )
            out["rti_elevations_deg"] = _number_list(
                block, "rti_elevations_deg", 0.0, 90.0, "deg", (1, 8)
            )
            out["rti_azimuths_deg"] = _number_list(
                block, "rti_azimuths_deg", 0.0, 360.0, "deg", (1, 32)
            )
        elif block.has("rti_count"):
            count = block.integer("rti_count", minimum=MIN_RTI_FRAMES)
            if count > MAX_RTI_FRAMES:
                raise block.error(
                    "rti_count",
                    f"must be <= {MAX_RTI_FRAMES}, got {count}",
                    f"use {MIN_RTI_FRAMES}-{MAX_RTI_FRAMES} places",
                )
            out["rti_count"] = count
        else:
            raise block.error(
                "technique",
                "an RTI segment needs its dome",
                "add rti_elevations_deg and rti_azimuths_deg, or rti_count (docs/missions.md)",
            )
    if block.has("light_azimuths_deg"):
        if light_dome.scheduled_index("side_light", formation.followers) is None:
            raise block.error(
                "light_azimuths_deg",
                "the formation has no raking light (side or key) to turn",
                'add "side" to formation.followers',
            )
        out["light_azimuths_deg"] = _number_list(
            block, "light_azimuths_deg", 0.0, 360.0, "deg", (1, MAX_RAKE_AZIMUTHS)
        )
    if block.has("light_hold_s"):
        if technique != "rti" and "light_azimuths_deg" not in out:
            raise block.error(
                "light_hold_s",
                "is the hold of a light schedule; this segment has none",
                'remove it, or add light_azimuths_deg (side_light) / use technique = "rti"',
            )
        hold = block.number("light_hold_s", unit="s")
        if not LIGHT_HOLD_RANGE_S[0] <= hold <= LIGHT_HOLD_RANGE_S[1]:
            low, high = LIGHT_HOLD_RANGE_S
            raise block.error(
                "light_hold_s", f"{hold:g} s is outside [{low:g}, {high:g}] s", "use 1-5 s"
            )
        out["light_hold_s"] = hold
    return out


def has_schedule(segment: Segment) -> bool:
    """Whether the segment flies a light schedule (RTI, or raking at several azimuths)."""
    return segment.technique == "rti" or bool(segment.light_azimuths_deg)


def settle_s(segment: Segment) -> float:
    """Time from the segment's start to its first place, s (the scorer's settle rule)."""
    own = DEFAULT_SETTLE_S if segment.settle_s is None else segment.settle_s
    return min(own, 0.4 * segment.duration_s)


def auto_dome(count: int) -> np.ndarray:
    """``count`` local directions on 2 (up to 16) or 3 rings between
    :data:`AUTO_ELEVATIONS_DEG`, the lowest ring holding the remainder, staggered, (count, 3)."""
    rings = 2 if count <= 16 else 3
    elevations = np.linspace(*AUTO_ELEVATIONS_DEG, rings)
    per_ring = [count // rings + (1 if k < count % rings else 0) for k in range(rings)]
    out = []
    for k, (elevation, n) in enumerate(zip(elevations, per_ring, strict=True)):
        azimuths = tuple(np.arange(n) * 360.0 / n + (180.0 / n if k % 2 else 0.0))
        out.append(light_dome.ring_directions((float(elevation),), azimuths, stagger=False))
    return np.concatenate(out)


class _Room:
    """Where a scheduled light may hold: inside the interior (height margins), ``r_a`` + 5 cm
    off the obstacles, out of the camera's view by ``d_a`` + the hull reach."""

    def __init__(
        self,
        scene: SceneInfo,
        mpc: MPCParams,
        formation: Formation,
        obstacle_map: ObstacleMap,
        camera_m: np.ndarray,
        target_m: np.ndarray,
    ) -> None:
        lift = np.array([0.0, 0.0, mpc.height_margin_m])
        self.low = np.asarray(scene.interior_min_m, float) + lift
        self.high = np.asarray(scene.interior_max_m, float) - lift
        self.map = obstacle_map
        self.clearance_m = mpc.r_a_m + OBSTACLE_MARGIN_M
        self.camera_m = np.asarray(camera_m, float)
        look = np.asarray(target_m, float) - self.camera_m
        self.yaw = math.atan2(look[1], look[0])
        self.pitch = math.atan2(look[2], math.hypot(look[0], look[1]))
        self.half = view_half_angles_rad(mpc, formation.fov_horizontal_deg, formation.aspect_ratio)
        self.view_clearance_m = mpc.d_a_m + hull_reach_m()

    def allowed(self, points_m: np.ndarray, strict: bool = True) -> np.ndarray:
        """Which points (M, 3) a light may hold at (``strict``), or pass through (not
        ``strict``: ``r_a`` off the obstacles, outside the view), (M,) bool."""
        points = np.asarray(points_m, float).reshape(-1, 3)
        inside = np.all((points >= self.low - 1e-9) & (points <= self.high + 1e-9), axis=1)
        clearance = self.clearance_m if strict else self.clearance_m - OBSTACLE_MARGIN_M
        clear = self.map.signed_distance(points) >= clearance - 1e-9 if len(self.map) else True
        view = signed_distance(points, self.camera_m, self.yaw, self.pitch, *self.half)
        return inside & clear & (view >= (self.view_clearance_m if strict else 0.0))


def _pushed_out(points_m: np.ndarray, obstacle_map: ObstacleMap, r_a_m: float) -> np.ndarray:
    points = np.asarray(points_m, float).copy()
    if not len(obstacle_map):
        return points
    for _ in range(3):  # a corner between two obstacles needs a second step
        distance, normal = obstacle_map.signed_distance_and_gradient(points)
        inside = distance < r_a_m - 1e-9
        points[inside] += (r_a_m - distance[inside])[:, None] * normal[inside]
    return points


def _place_segment(
    root: TableReader,
    index: int,
    segment: Segment,
    path: ExpertPath,
    formation: Formation,
    mpc: MPCParams,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
) -> tuple[tuple[light_dome.DomePlace, ...], list[str]]:
    where = f"segment[{index}]"
    warnings: list[str] = []
    ooi = scene.ooi(segment.ooi)
    target, normal = np.asarray(ooi.target_m, float), np.asarray(ooi.normal, float)
    first_s = segment.t_start_s + settle_s(segment)
    camera_m = path.position_at(first_s)
    room = _Room(scene, mpc, formation, obstacle_map, camera_m, target)
    if segment.technique == "side_light":
        role = formation.followers[light_dome.scheduled_index("side_light", formation.followers)]
        distance = role_light_distance_m(
            camera_m, target, normal, role, "side_light", formation.intensity_cd,
            segment.target_lux, segment.light_distance_min_m, segment.light_distance_max_m,
            segment.key_fill_ratio, formation.geometry,
        )  # fmt: skip
        nominal = desired_light_position(
            camera_m, target, role, "side_light", distance, formation.geometry
        )
        # Turned as asked, then each pushed out of the obstacles: a wall that shortens one rake
        # (the room's end) does not shorten the others.
        rake_positions = light_dome.rake_positions(
            nominal, target, normal, segment.light_azimuths_deg, room.low, room.high
        )
        positions = _pushed_out(rake_positions, obstacle_map, mpc.r_a_m)
        field = "light_azimuths_deg"
    else:
        if segment.rti_count is not None:
            local = auto_dome(segment.rti_count)
            field = "rti_count"
        else:
            local = light_dome.ring_directions(segment.rti_elevations_deg, segment.rti_azimuths_deg)
            field = "rti_elevations_deg"
        radii_range = (segment.light_distance_min_m, segment.light_distance_max_m)
        reached, ok, _ = light_dome.planar_dome(target, normal, local, radii_range, room.allowed)
        if ok.sum() < MIN_RTI_FRAMES:
            raise MissionError(
                root.file,
                f"{where}.{field}",
                f"only {int(ok.sum())} of the dome's {len(local)} places can be flown in "
                f"{scene.name!r} (inside the interior, {room.clearance_m:.2f} m off obstacles, "
                f"{room.view_clearance_m:.2f} m out of the camera's view, "
                f"{radii_range[0]:g}-{radii_range[1]:g} m from the target); an RTI fit needs "
                f"{MIN_RTI_FRAMES}",
                "raise light_distance_max_m, use higher or more elevations/azimuths, lower "
                "limits.r_a_m / d_a_m, or move the camera back",
            )
        if not ok.all():
            dropped = [
                f"{math.degrees(e):.0f}°/{math.degrees(a):.0f}°"
                for e, a in (
                    (math.asin(d[2]), math.atan2(d[1], d[0]) % (2 * math.pi)) for d in local[~ok]
                )
            ]
            warnings.append(
                f"{where} ({segment.ooi}): {len(dropped)} of the dome's {len(local)} places "
                f"(elevation/azimuth {', '.join(dropped)}) have no room within "
                f"{radii_range[0]:g}-{radii_range[1]:g} m of the target: flying the other "
                f"{int(ok.sum())}"
            )
        local, positions = local[ok], reached[ok]
        positions = positions[light_dome.flight_order(local)]
    hold = DEFAULT_LIGHT_HOLD_S if segment.light_hold_s is None else segment.light_hold_s
    speed = SCHEDULE_SPEED_SHARE * mpc.v_max_m_s
    timed = light_dome.timed_places(positions, first_s, speed, hold)
    if len(positions) > 1:  # enter the places' plane along the first leg (no frame)
        start = light_dome.lead_in(positions[0], positions[1], normal, LEAD_IN_M)
        start = np.clip(start, room.low, room.high)
        clear_way = float(np.linalg.norm(positions[0] - start)) > 0.1  # not cut off by the room
        if clear_way and room.allowed(start[None], strict=False)[0]:
            t = first_s - float(np.linalg.norm(positions[0] - start)) / speed
            timed = (light_dome.DomePlace(start, 0.0, 0.0, t, t, frame=False), *timed)
    places = tuple(
        dataclasses.replace(p, **dict(zip(("elevation_rad", "azimuth_rad"),
                                          light_dome.local_angles(p.position_m, target, normal),
                                          strict=True)))
        for p in timed
    )  # fmt: skip
    end_s = places[-1].t_leave_s
    if end_s > segment.t_end_s + 1e-9:
        needed = end_s - segment.t_start_s
        raise MissionError(
            root.file,
            f"{where}.t_end_s",
            f"the light schedule ({sum(p.frame for p in places)} places, {hold:g} s each, legs at "
            f"{SCHEDULE_SPEED_SHARE * mpc.v_max_m_s:.2f} m/s) ends at {end_s:.1f} s, after the "
            f"segment ends ({segment.t_end_s:g} s)",
            f"lengthen the segment to at least {math.ceil(needed)} s, lower light_hold_s, "
            f"fly fewer places, or raise limits.v_max_m_s",
        )
    times = np.linspace(first_s, end_s, 50)
    drift = float(np.max(np.linalg.norm(path.position_at(times) - camera_m, axis=1)))
    if drift > CAMERA_HOLD_TOLERANCE_M:
        warnings.append(
            f"{where} ({segment.ooi}): the camera's path moves {drift:.2f} m during the light "
            f"schedule ({first_s:.1f}-{end_s:.1f} s): hold the camera still (equal waypoints) "
            "so that every frame sees the OoI from the same place"
        )
    legs = np.concatenate(
        [np.linspace(a.position_m, b.position_m, 12) for a, b in itertools.pairwise(places)]
        or [positions]
    )
    blocked = ~room.allowed(legs, strict=False)
    if blocked.any():
        warnings.append(
            f"{where} ({segment.ooi}): {int(blocked.sum())} of {len(legs)} points on the "
            "schedule's straight legs come within r_a_m of an obstacle, enter the camera's "
            "view or leave the interior: the MPC will bend the legs (reorder "
            f"{field} so that neighbours follow each other)"
        )
    return places, warnings


def place_segments(
    root: TableReader,
    path: ExpertPath,
    formation: Formation,
    mpc: MPCParams,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
) -> tuple[ExpertPath, list[str]]:
    """The path with each scheduled segment's ``light_places`` filled (module doc), and the
    schedules' warnings; MissionError where a schedule cannot be flown. Needs the OoIs checked
    (:func:`lightcrew.mission.checks.check_against_scene` does that first)."""
    segments, warnings = [], []
    for i, segment in enumerate(path.segments):
        if has_schedule(segment) and segment.ooi in {o.name for o in scene.oois}:
            places, notes = _place_segment(
                root, i, segment, path, formation, mpc, scene, obstacle_map
            )
            segment = dataclasses.replace(segment, light_places=places)
            warnings += notes
        segments.append(segment)
    placed = ExpertPath(
        times_s=np.array(path.times_s), positions_m=np.array(path.positions_m),
        segments=tuple(segments),
    )  # fmt: skip
    return placed, warnings


def scheduled_lux(
    segment: Segment, formation: Formation, target_m: np.ndarray, normal: np.ndarray
) -> np.ndarray:
    """Illuminance at the OoI target from each place, lux (K,): the photometric model (on the
    spot's axis, ``I cos θ / d²`` at ``formation.intensity_cd``), the dimmer's
    ``target_lux`` where it would give more (dimming on)."""
    target = np.asarray(target_m, float)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    out = []
    for place in segment.light_places:
        offset = place.position_m - target
        d = float(np.linalg.norm(offset))
        lux = formation.intensity_cd * max(float(offset @ n) / d, 0.0) / d**2
        out.append(min(lux, segment.target_lux) if formation.dimming else lux)
    return np.array(out)


def scheduled_dose_lux_h(
    segment: Segment,
    formation: Formation,
    target_m: np.ndarray,
    normal: np.ndarray,
    lit_s: float,
) -> float:
    """Dose on the OoI from the scheduled light over ``lit_s`` (s), lux·h: each place's
    illuminance (:func:`scheduled_lux`) times its hold, plus the rest of ``lit_s`` (the way
    in, the legs, the time after) at the brightest place's."""
    lux = scheduled_lux(segment, formation, target_m, normal)
    holds = np.array([p.t_leave_s - p.t_arrive_s for p in segment.light_places])
    rest = max(lit_s - float(holds.sum()), 0.0)
    return float((lux @ holds + rest * lux.max()) / 3600.0)
