"""The light dome of an RTI capture: where the light UAV holds for each frame, and in what order.

Reflectance Transformation Imaging lights a fixed camera's subject from many directions on a
hemisphere (a "dome") over the OoI, one frame per direction. Here the dome is flown: the light
UAV visits each position in turn and holds while the camera, which never moves, takes the frame.

Directions are in the OoI's surface frame (``e_u`` horizontal in the surface, ``e_v`` up it,
``e_w`` its normal; :func:`surface_frame`): elevation above the surface, azimuth from ``e_u``
towards ``e_v``: on a wall seen square on, 0° puts the light on the camera's right, 90° above,
180° on its left, 270° below. Pure NumPy; world frame ENU, metres, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RAKING_ROLES = ("side", "key")
"""The follower that flies a multi-azimuth rake: the first of these roles flown."""


def scheduled_index(technique: str, roles: tuple[str, ...] | list[str]) -> int | None:
    """Which follower (index into ``roles``) flies a segment's light schedule: an RTI dome's
    one light, a rake's first side (else key) light; None when none can."""
    roles = tuple(roles)
    if technique == "rti":
        return 0 if roles else None
    for role in RAKING_ROLES:
        if role in roles:
            return roles.index(role)
    return None


@dataclass(frozen=True, eq=False)
class DomePlace:
    """One dome position: ``position_m`` (3,) world, its ``elevation_rad`` / ``azimuth_rad`` in
    the surface frame, and the time window the light holds there, s."""

    position_m: np.ndarray
    elevation_rad: float
    azimuth_rad: float
    t_arrive_s: float
    t_leave_s: float
    frame: bool = True
    """False for a lead-in (the light enters the dome's plane along its first leg: no frame)."""


def surface_frame(normal: np.ndarray) -> np.ndarray:
    """Rows ``e_u`` (horizontal, in the surface), ``e_v`` (up the surface), ``e_w`` (normal)."""
    w = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    u = np.cross([0.0, 0.0, 1.0], w)
    if np.linalg.norm(u) < 1e-6:  # a horizontal surface: e_u along +x
        u = np.cross(w, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(w, u), w])


def ring_directions(
    elevations_deg: tuple[float, ...], azimuths_deg: tuple[float, ...], stagger: bool = True
) -> np.ndarray:
    """Local unit directions (K, 3): every azimuth on every elevation ring (``stagger`` turns
    each ring by half an azimuth step from the one below, so the dome is covered evenly)."""
    if not elevations_deg or not azimuths_deg:
        raise ValueError("a dome needs at least one elevation and one azimuth")
    step = 360.0 / len(azimuths_deg)
    out = []
    for ring, elevation in enumerate(elevations_deg):
        if not 0.0 < elevation <= 90.0:
            raise ValueError(f"dome elevation {elevation} deg must be in (0, 90]")
        turn = 0.5 * step * (ring % 2) if stagger else 0.0
        for azimuth in azimuths_deg:
            out.append(_direction(math.radians(elevation), math.radians(azimuth + turn)))
            if elevation == 90.0:
                break  # the zenith once
    return np.array(out)


def spiral_directions(
    count: int, min_elevation_deg: float = 10.0, max_elevation_deg: float = 75.0
) -> np.ndarray:
    """``count`` local unit directions spread evenly over the dome's band (a Fibonacci spiral
    on equal areas between the two elevations), lowest first, (count, 3)."""
    if count < 1 or not 0.0 < min_elevation_deg <= max_elevation_deg <= 90.0:
        raise ValueError("need count >= 1 and 0 < min_elevation_deg <= max_elevation_deg <= 90")
    low, high = math.sin(math.radians(min_elevation_deg)), math.sin(math.radians(max_elevation_deg))
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for k in range(count):
        z = low + (high - low) * (k + 0.5) / count
        out.append(_direction(math.asin(z), (k * golden) % (2 * math.pi)))
    return np.array(out)


def _direction(elevation_rad: float, azimuth_rad: float) -> np.ndarray:
    c = math.cos(elevation_rad)
    return np.array([c * math.cos(azimuth_rad), c * math.sin(azimuth_rad), math.sin(elevation_rad)])


def dome_positions(
    target_m: np.ndarray, normal: np.ndarray, local_directions: np.ndarray, radius_m: float
) -> np.ndarray:
    """World positions (K, 3) at ``radius_m`` from the target along each local direction."""
    if radius_m <= 0:
        raise ValueError("the dome radius must be > 0")
    frame = surface_frame(normal)
    return np.asarray(target_m, dtype=float) + radius_m * (local_directions @ frame)


def inside_box(
    positions_m: np.ndarray, box_min_m: np.ndarray, box_max_m: np.ndarray, margin_m: float
) -> np.ndarray:
    """Whether each position (K, 3) lies ``margin_m`` inside the box, (K,) bool."""
    p = np.asarray(positions_m, dtype=float)
    low, high = np.asarray(box_min_m) + margin_m, np.asarray(box_max_m) - margin_m
    return np.all((p >= low) & (p <= high), axis=1)


def flight_order(local_directions: np.ndarray) -> np.ndarray:
    """An order to fly the dome (K,): ring by ring from the lowest elevation, each ring flown
    as one arc round the normal, never across its widest gap (where the room left places out),
    starting at the arc's end nearest (in azimuth) to where the ring below ended, so that no
    leg crosses the dome and each leg runs on from the last."""
    elevation = np.round(np.degrees(np.arcsin(np.clip(local_directions[:, 2], -1, 1))), 1)
    azimuth = np.arctan2(local_directions[:, 1], local_directions[:, 0]) % (2 * math.pi)
    order: list[int] = []
    previous: float | None = None
    for value in np.unique(elevation):
        members = np.flatnonzero(elevation == value)
        members = members[np.argsort(azimuth[members])]
        az = azimuth[members]
        gaps = (np.roll(az, -1) - az) % (2 * math.pi)
        if len(members) == 1:
            gaps[:] = 2 * math.pi
        widest = np.flatnonzero(gaps >= gaps.max() - 1e-6)
        arcs = []  # (start azimuth, member order) for each way round past a widest gap
        for i in widest:
            ccw = np.roll(members, -(i + 1))  # from the member after the gap, increasing
            arcs += [ccw, ccw[::-1]]
        chosen = arcs[0]
        if previous is not None:
            turns = [abs(azimuth[arc[0]] - previous) % (2 * math.pi) for arc in arcs]
            turns = [min(t, 2 * math.pi - t) for t in turns]
            chosen = arcs[int(np.argmin(turns))]
        order += [int(k) for k in chosen]
        previous = float(azimuth[chosen[-1]])
    return np.array(order, dtype=int)


def place_sequence(
    positions_m: np.ndarray,
    local_directions: np.ndarray,
    t_start_s: float,
    start_m: np.ndarray,
    speed_m_s: float,
    hold_s: float,
) -> tuple[DomePlace, ...]:
    """The dome in flight order (:func:`flight_order`) with arrival and departure times: each
    leg flown straight at ``speed_m_s`` (a planning speed: below the mission's v_max), then a
    hold of ``hold_s`` for the frame."""
    if speed_m_s <= 0 or hold_s < 0:
        raise ValueError("need speed_m_s > 0 and hold_s >= 0")
    t = float(t_start_s)
    here = np.asarray(start_m, dtype=float)
    places = []
    for k in flight_order(local_directions):
        position = np.asarray(positions_m[k], dtype=float)
        t += float(np.linalg.norm(position - here)) / speed_m_s
        d = local_directions[k]
        places.append(
            DomePlace(
                position,
                math.asin(float(np.clip(d[2], -1, 1))),
                math.atan2(float(d[1]), float(d[0])) % (2 * math.pi),
                t,
                t + hold_s,
            )
        )
        t += hold_s
        here = position
    return tuple(places)


def place_at(places: tuple[DomePlace, ...], t_s: float) -> np.ndarray:
    """Where the light should be at ``t_s``: the place it holds at or flies to next (the last
    one after the sequence), (3,) world."""
    for place in places:
        if t_s < place.t_leave_s:
            return place.position_m
    return places[-1].position_m


def scheduled_positions(places: tuple[DomePlace, ...], times_s: np.ndarray) -> np.ndarray:
    """Where the light should be at each of ``times_s`` (N,), (N, 3) world, m: the first place
    before its arrival, each place through its hold, and on each leg the straight line from the
    place left to the next, flown at constant speed (the leg's length over its time); the last
    place after the sequence. The MPC tracks this as its formation reference."""
    t = np.asarray(times_s, dtype=float)
    if not places:
        raise ValueError("a light schedule needs at least one place")
    knots_t, knots_p = [], []
    for place in places:
        knots_t += [place.t_arrive_s, place.t_leave_s]
        knots_p += [place.position_m, place.position_m]
    knots_t_a = np.array(knots_t)
    knots_p_a = np.array(knots_p)
    return np.stack([np.interp(t, knots_t_a, knots_p_a[:, i]) for i in range(3)], axis=-1)


def capture_times_s(places: tuple[DomePlace, ...], before_leave_s: float = 0.1) -> np.ndarray:
    """The instant each place's frame is taken: ``before_leave_s`` before the light leaves it
    (the end of its hold: the light has had the hold to settle), (K,) s."""
    return np.array([max(p.t_arrive_s, p.t_leave_s - before_leave_s) for p in places if p.frame])


def timed_places(
    positions_m: np.ndarray,
    first_arrival_s: float,
    speed_m_s: float,
    hold_s: float,
) -> tuple[DomePlace, ...]:
    """``positions_m`` (K, 3) in the given order with arrival and departure times: the first
    reached at ``first_arrival_s``, each then held ``hold_s``, each leg flown straight at
    ``speed_m_s``. Elevation and azimuth are left at 0 (set by the caller's frame)."""
    if speed_m_s <= 0 or hold_s < 0:
        raise ValueError("need speed_m_s > 0 and hold_s >= 0")
    t = float(first_arrival_s)
    places = []
    previous = None
    for position in np.asarray(positions_m, dtype=float):
        if previous is not None:
            t += float(np.linalg.norm(position - previous)) / speed_m_s
        places.append(DomePlace(position.copy(), 0.0, 0.0, t, t + hold_s))
        t += hold_s
        previous = position
    return tuple(places)


def local_angles(
    position_m: np.ndarray, target_m: np.ndarray, normal: np.ndarray
) -> tuple[float, float]:
    """(elevation, azimuth) of a light at ``position_m`` seen from the target in the surface
    frame (module doc), rad."""
    offset = surface_frame(normal) @ (np.asarray(position_m, float) - np.asarray(target_m, float))
    offset /= np.linalg.norm(offset)
    return (
        math.asin(float(np.clip(offset[2], -1, 1))),
        math.atan2(float(offset[1]), float(offset[0])) % (2 * math.pi),
    )


def rake_positions(
    light_m: np.ndarray,
    target_m: np.ndarray,
    normal: np.ndarray,
    azimuths_deg: tuple[float, ...],
    box_min_m: np.ndarray,
    box_max_m: np.ndarray,
) -> np.ndarray:
    """Multi-azimuth raking from one planned raking place ``light_m``: the place turned about
    the target's normal to each azimuth (surface frame, module doc: 0° the camera's right, 90°
    above), keeping its in-plane distance and its offset from the surface, then moved into the
    box where the room ends (the box grown to hold ``light_m`` itself), (K, 3) world, m."""
    frame = surface_frame(normal)
    target = np.asarray(target_m, dtype=float)
    local = frame @ (np.asarray(light_m, dtype=float) - target)
    radius = math.hypot(local[0], local[1])
    light = np.asarray(light_m, dtype=float)
    low = np.minimum(np.asarray(box_min_m, dtype=float), light)
    high = np.maximum(np.asarray(box_max_m, dtype=float), light)
    out = []
    for azimuth in np.radians(np.asarray(azimuths_deg, dtype=float)):
        turned = np.array([radius * math.cos(azimuth), radius * math.sin(azimuth), local[2]])
        out.append(np.clip(target + turned @ frame, low, high))
    return np.array(out).reshape(-1, 3)


def capture_time_s(places: tuple[DomePlace, ...], t_start_s: float) -> float:
    """Time from the segment start to the last frame's end, s."""
    return places[-1].t_leave_s - t_start_s if places else 0.0


def mirrored_rakes(
    light_m: np.ndarray,
    target_m: np.ndarray,
    normal: np.ndarray,
    box_min_m: np.ndarray,
    box_max_m: np.ndarray,
    margin_m: float = 0.3,
) -> np.ndarray:
    """Multi-azimuth raking from one raking light: the light and its mirror images about the
    target's in-surface axes (``e_u``: across, ``e_v``: up/down), each kept at its offset from
    the surface and moved into the box (``margin_m`` inside; the box grown to hold the light
    itself, whose place the mission chose) where the room ends. Rows: the
    light, mirrored across ``e_u`` (the other side), across ``e_v`` (below/above), across both;
    (4, 3) world, m. The lights then rake along four in-plane directions 90° apart (for a
    diagonal rake: ±45°, ±135°), so that every tilt axis lies across at least two of them."""
    frame = surface_frame(normal)
    target = np.asarray(target_m, dtype=float)
    local = frame @ (np.asarray(light_m, dtype=float) - target)
    light = np.asarray(light_m, dtype=float)
    low = np.minimum(np.asarray(box_min_m, dtype=float) + margin_m, light)
    high = np.maximum(np.asarray(box_max_m, dtype=float) - margin_m, light)
    out = []
    for su, sv in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
        position = target + np.array([su * local[0], sv * local[1], local[2]]) @ frame
        out.append(np.clip(position, low, high))
    return np.array(out)


def reachable_dome(
    target_m: np.ndarray,
    normal: np.ndarray,
    local_directions: np.ndarray,
    radius_range_m: tuple[float, float],
    box_min_m: np.ndarray,
    box_max_m: np.ndarray,
    clearance_m: float,
    step_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Where a flown light can take each dome direction: the smallest radius in
    ``radius_range_m`` that puts it ``clearance_m`` off the surface's plane (a UAV's wall
    bound) and inside the box. Returns positions (K, 3) and radii (K,), NaN where the room
    allows none (a low ring needs ``clearance / sin(elevation)`` of radius)."""
    low, high = radius_range_m
    if not 0 < low <= high or step_m <= 0:
        raise ValueError("need 0 < min radius <= max radius and step_m > 0")
    frame = surface_frame(normal)
    target = np.asarray(target_m, dtype=float)
    positions = np.full((len(local_directions), 3), np.nan)
    radii = np.full(len(local_directions), np.nan)
    for k, direction in enumerate(np.asarray(local_directions, dtype=float)):
        if direction[2] <= 0:
            continue
        start = max(low, clearance_m / direction[2])
        for radius in np.arange(start, high + 1e-9, step_m):
            position = target + radius * (direction @ frame)
            if inside_box(position[None], box_min_m, box_max_m, 0.0)[0]:
                positions[k], radii[k] = position, radius
                break
    return positions, radii


def planar_dome(
    target_m: np.ndarray,
    normal: np.ndarray,
    local_directions: np.ndarray,
    radius_range_m: tuple[float, float],
    allowed,
    step_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The dome's directions (K, 3) taken on one plane parallel to the surface, at the offset
    from it that lets ``allowed`` (as :func:`reachable_along`) take the most of them with their
    distance in ``radius_range_m`` (the nearest such plane on a tie): a light that flies
    forward along its heading (an arc model cannot step sideways) then only moves in that plane
    and up or down. Returns positions (K, 3), the mask of those allowed (K,) and the offset, m."""
    low, high = radius_range_m
    if not 0 < low <= high or step_m <= 0:
        raise ValueError("need 0 < min radius <= max radius and step_m > 0")
    frame = surface_frame(normal)
    target = np.asarray(target_m, dtype=float)
    directions = np.asarray(local_directions, dtype=float)
    sin_el = np.maximum(directions[:, 2], 1e-9)
    best = (np.full((len(directions), 3), np.nan), np.zeros(len(directions), bool), float("nan"))
    for offset in np.arange(step_m, high + 1e-9, step_m):
        radius = offset / sin_el
        positions = target + (radius[:, None] * directions) @ frame
        ok = (radius >= low) & (radius <= high) & np.asarray(allowed(positions), dtype=bool)
        ok &= directions[:, 2] > 0
        if ok.sum() > best[1].sum():
            best = (positions, ok, float(offset))
    return best


def lead_in(
    first_m: np.ndarray, second_m: np.ndarray, normal: np.ndarray, distance_m: float
) -> np.ndarray:
    """A point ``distance_m`` before ``first_m`` on the line from ``second_m`` through it, in
    the plane parallel to the surface (3,): flown from there, the light reaches its first place
    heading along its first leg."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    leg = np.asarray(second_m, dtype=float) - np.asarray(first_m, dtype=float)
    leg -= (leg @ n) * n
    length = float(np.linalg.norm(leg))
    if length < 1e-9:
        return np.asarray(first_m, dtype=float).copy()
    return np.asarray(first_m, dtype=float) - distance_m * leg / length


def reachable_along(
    target_m: np.ndarray,
    normal: np.ndarray,
    local_directions: np.ndarray,
    radius_range_m: tuple[float, float],
    allowed,
    step_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """For each dome direction (K, 3) the smallest radius in ``radius_range_m`` whose point
    ``allowed`` accepts (``allowed(points (M, 3)) -> (M,) bool``: the room, the obstacles'
    clearance, the camera's view, whatever the caller asks). Returns positions (K, 3) and radii
    (K,), NaN where no radius is allowed."""
    low, high = radius_range_m
    if not 0 < low <= high or step_m <= 0:
        raise ValueError("need 0 < min radius <= max radius and step_m > 0")
    frame = surface_frame(normal)
    target = np.asarray(target_m, dtype=float)
    radii_try = np.arange(low, high + 1e-9, step_m)
    positions = np.full((len(local_directions), 3), np.nan)
    radii = np.full(len(local_directions), np.nan)
    for k, direction in enumerate(np.asarray(local_directions, dtype=float)):
        if direction[2] <= 0:
            continue
        points = target + radii_try[:, None] * (direction @ frame)[None]
        ok = np.flatnonzero(np.asarray(allowed(points), dtype=bool))
        if ok.size:
            positions[k], radii[k] = points[ok[0]], radii_try[ok[0]]
    return positions, radii
