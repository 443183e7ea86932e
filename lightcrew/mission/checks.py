"""Checks of a parsed mission against its scene: hard errors and feasibility warnings.

Errors (MissionError): an OoI the scene lacks, a waypoint outside the interior box, a start
inside an obstacle, too many lights, a planned light dose above its conservation limit.
Warnings (returned as strings): waypoints inside or within ``r_a_m`` of an obstacle, path legs
through obstacles, openings on the path narrower than 2·(``r_a_m`` + 0.1 m) (a gate the crew
cannot pass at its margin), jumps faster than the speed limits, light distances clipped to the
segment's bounds or raised by the height offset so far that the planned light gives more than
half a stop above or below the requested illuminance (:func:`planned_light_illuminance`, the
formation's own geometry), planned light positions inside obstacles or outside the interior.
The MPC is meant to cope with every warning (the paper's expert path was infeasible on purpose).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np

from lightcrew.controllers.formation import (
    desired_light_position,
    distance_clear_of_view_m,
    gimbal_angles_to_target,
    light_direction,
    role_angle_rad,
    role_illuminance_lux,
    role_light_distance_m,
)
from lightcrew.controllers.light_dome import scheduled_index
from lightcrew.controllers.mpc_setup import view_clearance
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.start_poses import (
    NoStartPositionError,
    StartCamera,
    plan_start_positions,
)
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.errors import MissionError
from lightcrew.mission.light_schedule import scheduled_dose_lux_h
from lightcrew.mission.schema import TableReader, suggestion
from lightcrew.mission.types import DEFAULT_SETTLE_S, ExpertPath, Formation, Segment
from lightcrew.photometry import illuminance_lux
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.scene import ObjectOfInterest, SceneInfo

MAX_DRAWN_LIGHTS = 8
"""MuJoCo's classic renderer draws at most this many lights."""

ILLUMINANCE_TOLERANCE_STOPS = 0.5
"""A planned light within half a stop (a factor sqrt(2)) of its requested illuminance counts as
on target; beyond that the validator warns that the OoI will be brighter or dimmer."""

LEG_SAMPLE_SPACING_M = 0.1
"""Spacing of the samples that test a path leg against the obstacles, m."""


def check_against_scene(
    root: TableReader,
    path: ExpertPath,
    formation: Formation,
    mpc: MPCParams,
    scene: SceneInfo,
    model: mujoco.MjModel,
    hold_s: float = 0.0,
) -> list[str]:
    """Raise MissionError for an impossible mission; return feasibility warnings.

    ``hold_s``: hover after the path, during which the last segment's OoI stays lit, s.
    """
    # Extreme but finite inputs (1e308 cd, 1e-300 lux) may overflow to inf in the warnings'
    # arithmetic: that only makes a warning read "inf", it must not print numpy's noise.
    with np.errstate(all="ignore"):
        return _check_against_scene(root, path, formation, mpc, scene, model, hold_s)


def _check_against_scene(
    root: TableReader,
    path: ExpertPath,
    formation: Formation,
    mpc: MPCParams,
    scene: SceneInfo,
    model: mujoco.MjModel,
    hold_s: float,
) -> list[str]:
    obstacle_map = ObstacleMap.from_model(model)
    _check_oois(root, path.segments, scene)
    _check_light_count(root, formation, model)
    _check_inside_interior(root, path, scene)
    warnings = _check_margins(root, mpc)
    warnings += _check_waypoint_clearance(root, path, mpc, obstacle_map)
    follower_starts(root.file, path, formation, mpc, scene, obstacle_map)  # refuses if none
    warnings += _check_legs(path, obstacle_map)
    warnings += _check_openings(path, mpc, scene, obstacle_map)
    warnings += _check_speeds(path, mpc)
    warnings += _check_lights(path, formation, scene, obstacle_map, mpc)
    warnings += _check_settle(path, formation, scene, mpc)
    _check_dose(root, path, formation, hold_s, scene)
    return warnings


def _check_oois(root: TableReader, segments: tuple[Segment, ...], scene: SceneInfo) -> None:
    known = [ooi.name for ooi in scene.oois]
    for i, segment in enumerate(segments):
        if segment.ooi not in known:
            raise MissionError(
                root.file,
                f"segment[{i}].ooi",
                f"scene {scene.name!r} has no object of interest {segment.ooi!r}"
                + suggestion(segment.ooi, known),
                f"use one of: {', '.join(known) or 'none (the scene has no ooi_* bodies)'}",
            )


def _check_light_count(root: TableReader, formation: Formation, model: mujoco.MjModel) -> None:
    total = int(model.nlight) + len(formation.followers)
    if total > MAX_DRAWN_LIGHTS:
        raise MissionError(
            root.file,
            "formation.followers",
            f"{len(formation.followers)} follower lights plus the scene's {model.nlight} make "
            f"{total} lights; MuJoCo draws at most {MAX_DRAWN_LIGHTS}",
            f"use at most {MAX_DRAWN_LIGHTS - int(model.nlight)} followers",
        )


def _check_inside_interior(root: TableReader, path: ExpertPath, scene: SceneInfo) -> None:
    inside = scene.contains(path.positions_m)
    for i in np.flatnonzero(~inside):
        low, high = scene.interior_min_m.tolist(), scene.interior_max_m.tolist()
        raise MissionError(
            root.file,
            f"path[{i}].position_m",
            f"waypoint {path.positions_m[i].tolist()} m is outside the building "
            f"(interior box {low} .. {high} m of scene {scene.name!r})",
            "move the waypoint inside the interior box",
        )


def _nearest_obstacle(obstacle_map: ObstacleMap, point_m: np.ndarray) -> tuple[str, float]:
    distances = obstacle_map.distances(point_m[None, :])[0]
    k = int(np.argmin(distances))
    return obstacle_map.obstacles[k].body, float(distances[k])


def _check_waypoint_clearance(
    root: TableReader, path: ExpertPath, mpc: MPCParams, obstacle_map: ObstacleMap
) -> list[str]:
    warnings = []
    clearance = obstacle_map.signed_distance(path.positions_m)
    for i, d in enumerate(clearance):
        if d >= mpc.r_a_m:
            continue
        body, _ = _nearest_obstacle(obstacle_map, path.positions_m[i])
        where = f"path[{i}] (t = {path.times_s[i]:g} s)"
        if i == 0:
            if d < 0:
                raise MissionError(
                    root.file,
                    "path[0].position_m",
                    f"the leader would start inside {body} ({-d:.2f} m deep)",
                    "move the first waypoint (the leader's start) into free space",
                )
            warnings.append(
                f"{where}: the leader starts {d:.2f} m from {body}, within r_a_m = {mpc.r_a_m} m"
            )
        elif d < 0:
            warnings.append(
                f"{where} is inside {body} ({-d:.2f} m deep): infeasible, the MPC must deviate"
            )
        else:
            warnings.append(f"{where} is {d:.2f} m from {body}, within r_a_m = {mpc.r_a_m} m")
    return warnings


def leg_obstacle(a_m: np.ndarray, b_m: np.ndarray, obstacle_map: ObstacleMap) -> str | None:
    """The body the straight leg from ``a_m`` to ``b_m`` (3,) m cuts through (sampled every
    :data:`LEG_SAMPLE_SPACING_M` between its ends, which may be free), or None."""
    count = max(int(np.linalg.norm(b_m - a_m) / LEG_SAMPLE_SPACING_M), 1)
    samples = a_m + np.linspace(0.0, 1.0, count + 1)[1:-1, None] * (b_m - a_m)
    if len(samples) == 0:
        return None
    clearance = obstacle_map.signed_distance(samples)
    if clearance.min() >= 0:
        return None
    return _nearest_obstacle(obstacle_map, samples[int(np.argmin(clearance))])[0]


def _check_legs(path: ExpertPath, obstacle_map: ObstacleMap) -> list[str]:
    """Legs between waypoints that cut through an obstacle (their ends may be free)."""
    warnings = []
    for i in range(len(path.times_s) - 1):
        body = leg_obstacle(path.positions_m[i], path.positions_m[i + 1], obstacle_map)
        if body is not None:
            warnings.append(f"the leg path[{i}] -> path[{i + 1}] passes through {body}")
    return warnings


PASSAGE_SLACK_M = 0.1
"""Clearance a body origin needs beyond r_a in an opening, m: the route graph's 0.2 m grid
finds a way through when about half of it remains (controllers/route_graph.py)."""


def _check_openings(
    path: ExpertPath, mpc: MPCParams, scene: SceneInfo, obstacle_map: ObstacleMap
) -> list[str]:
    """Gates and openings on the path narrower than the crew can pass at r_a (issue 22): the
    cross-section of each leg's tightest place (controllers/passages.py, ~20 ms each)."""
    from lightcrew.controllers.passages import narrow_openings

    lift = np.array([0.0, 0.0, mpc.height_margin_m])
    box = (np.asarray(scene.interior_min_m) + lift, np.asarray(scene.interior_max_m) - lift)
    reach = hull_reach_m()
    least = reach + HULL_MARGIN_M
    tightest = {}  # one warning per opening (its bounding bodies): the tightest leg's
    for o in narrow_openings(
        path.positions_m,
        obstacle_map,
        threshold_m=mpc.r_a_m + PASSAGE_SLACK_M,
        free_m=reach,
        box_m=box,
    ):
        known = tightest.get(o.bounded_by)
        if o.best_clearance_m + 1e-6 < mpc.r_a_m + PASSAGE_SLACK_M and (
            known is None or o.best_clearance_m < known.best_clearance_m
        ):
            tightest[o.bounded_by] = o
    warnings = []
    for o in sorted(tightest.values(), key=lambda o: (o.leg, o.fraction)):
        i = o.leg
        t = path.times_s[i] + o.fraction * (path.times_s[i + 1] - path.times_s[i])
        where = ", ".join(f"{v:.2f}" for v in o.point_m)
        between = f" between {' and '.join(o.bounded_by)}" if o.bounded_by else ""
        at_most = np.floor((o.best_clearance_m - PASSAGE_SLACK_M + 1e-6) * 100) / 100
        if at_most >= least:
            fix = (
                f"lower limits.r_a_m to at most {at_most:.2f} m "
                f"(at least {least:.2f} m, the hull reach {reach:.3f} m + {HULL_MARGIN_M} m; "
                "r_s_m above it): the UAVs then pass it one at a time; or route the path "
                "through a wider opening"
            )
        else:
            fix = (
                f"no UAV passes it with its hull {HULL_MARGIN_M} m clear (that needs an opening "
                f"of {2 * (least + PASSAGE_SLACK_M):.2f} m): route the path through a wider one"
            )
        warnings.append(
            f"the leg path[{i}] -> path[{i + 1}] (t = {t:.1f} s, at ({where}) m) passes an "
            f"opening about {o.width_m:.2f} m wide{between}: body origins keep limits.r_a_m = "
            f"{mpc.r_a_m:g} m from obstacles and need r_a_m + {PASSAGE_SLACK_M} m there, so the "
            f"crew will stop in front of it. Fix: {fix}"
        )
    return warnings


def _check_speeds(path: ExpertPath, mpc: MPCParams) -> list[str]:
    warnings = []
    steps = np.diff(path.positions_m, axis=0)
    dt = np.diff(path.times_s)
    horizontal = np.linalg.norm(steps[:, :2], axis=1) / dt
    vertical = np.abs(steps[:, 2]) / dt
    for i in np.flatnonzero((horizontal > mpc.v_max_m_s) | (vertical > mpc.w_max_m_s)):
        warnings.append(
            f"the leg path[{i}] -> path[{i + 1}] asks for {horizontal[i]:.2f} m/s horizontally and "
            f"{vertical[i]:.2f} m/s vertically (limits {mpc.v_max_m_s} and {mpc.w_max_m_s} m/s): "
            "a jump the leader will lag behind"
        )
    return warnings


def planned_light_illuminance(
    cameras_m: np.ndarray,
    ooi: ObjectOfInterest,
    role: str,
    segment: Segment,
    formation: Formation,
    mpc: MPCParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Where the formation puts ``role``'s light for each camera position (N, 3) and the
    illuminance it then gives at the OoI target at full power, ((N, 3) m, (N,) lux).

    The positions are the formation's own (:func:`role_light_distance_m` and
    :func:`desired_light_position`, height offset included, as the MPC's
    ``desired_light_positions_along``; with ``mpc``, each moved out along its bearing until it
    clears the camera's view barrier, as the guided MPC does); the light is aimed at the
    target, so the illuminance is ``I · cos(incidence) / r²`` from the light-to-target vector.
    """
    lights = np.array(
        [
            desired_light_position(
                camera,
                ooi.target_m,
                role,
                segment.technique,
                role_light_distance_m(
                    camera,
                    ooi.target_m,
                    ooi.normal,
                    role,
                    segment.technique,
                    formation.intensity_cd,
                    segment.target_lux,
                    segment.light_distance_min_m,
                    segment.light_distance_max_m,
                    segment.key_fill_ratio,
                    formation.geometry,
                ),
                formation.geometry,
            )
            for camera in np.atleast_2d(cameras_m)
        ]
    ).reshape(-1, 3)
    if mpc is not None:
        cameras = np.atleast_2d(cameras_m)
        lights = _clear_of_view(cameras, ooi, role, segment, formation, lights, mpc)
    to_light = lights - ooi.target_m
    r = np.linalg.norm(to_light, axis=-1)
    normal = np.asarray(ooi.normal, float) / np.linalg.norm(ooi.normal)
    return lights, illuminance_lux(formation.intensity_cd, r, to_light @ normal / r)


def _dimmer_fix(formation: Formation, lux: float, lux_at_target: np.ndarray) -> str:
    """How to make a light that falls short bright enough: the intensity that would do."""
    needed_cd = formation.intensity_cd * lux / max(float(np.min(lux_at_target)), 1e-9)
    return (
        " (its place keeps its role angle and stays clear of the camera's view, which may "
        "take it farther than the lux alone would). Fix: raise formation.intensity_cd to about "
        f"{needed_cd:.0f} cd (the dimmer still gives {lux:g} lux), lower target_lux, or bring "
        "the camera closer to the object"
    )


def _clear_of_view(
    cameras_m: np.ndarray,
    ooi: ObjectOfInterest,
    role: str,
    segment: Segment,
    formation: Formation,
    lights_m: np.ndarray,
    mpc: MPCParams,
) -> np.ndarray:
    """``lights_m`` moved out along their bearings until clear of the view barrier (the
    MPC's rule, ``formation.distance_clear_of_view_m``), (N, 3) m."""
    view = view_clearance(mpc, formation.fov_horizontal_deg, formation.aspect_ratio, hull_reach_m())
    target = np.broadcast_to(np.asarray(ooi.target_m, float), lights_m.shape)
    offset = np.zeros_like(lights_m)
    if role != "back":
        offset[:, 2] = formation.geometry.light_height_offset_m
    to_light = lights_m - offset - target
    distance = np.linalg.norm(to_light, axis=-1)
    direction = to_light / np.maximum(distance, 1e-12)[:, None]
    pushed = distance_clear_of_view_m(
        cameras_m, target, direction, distance, view, segment.light_distance_max_m, offset
    )
    return target + pushed[:, None] * direction + offset


def _check_lights(
    path: ExpertPath,
    formation: Formation,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
    mpc: MPCParams,
) -> list[str]:
    """Planned light distances and positions where the camera films each segment's OoI.

    Checked where the lighting gate judges the shot: at the camera positions of the segment's
    filming window (its opening, the waypoints inside it and the segment's end; transit
    waypoints before the window opens are the crew's way there, not the shot) that see the OoI
    from its front (on the side the surface normal points to); a segment with no such position
    films the back of its OoI.
    """
    warnings = []
    for i, segment in enumerate(path.segments):
        if segment.technique == "rti":
            continue  # its light flies the dome (lightcrew.mission.light_schedule checks it)
        ooi = scene.ooi(segment.ooi)
        opens = _window_opens_s(segment)
        inner = path.times_s[(path.times_s > opens) & (path.times_s < segment.t_end_s)]
        camera_times = np.concatenate([[opens], inner, [segment.t_end_s]])
        cameras = path.position_at(camera_times)
        in_front = (cameras - ooi.target_m) @ ooi.normal > 0
        cameras, camera_times = cameras[in_front], camera_times[in_front]
        if len(cameras) == 0:
            warnings.append(
                f"segment[{i}]: no waypoint of this segment is in front of {segment.ooi!r} "
                "(the side its surface normal points to): the camera films its back"
            )
            continue
        for role in formation.followers:
            lux = role_illuminance_lux(role, segment.target_lux, segment.key_fill_ratio)
            directions = light_direction(
                cameras, ooi.target_m, role, segment.technique, formation.geometry
            )
            incidence = directions @ ooi.normal
            if np.any(incidence <= 0):
                warnings.append(
                    f"segment[{i}]: the planned {role} light is behind the surface of "
                    f"{segment.ooi!r} and cannot light it"
                )
                continue
            low, high = segment.light_distance_min_m, segment.light_distance_max_m
            lights, lux_at_target = planned_light_illuminance(
                cameras, ooi, role, segment, formation, mpc
            )
            stops = np.log2(lux_at_target / lux)
            for too, off in (
                ("brighter", stops > ILLUMINANCE_TOLERANCE_STOPS),
                ("dimmer", stops < -ILLUMINANCE_TOLERANCE_STOPS),
            ):
                if np.any(off):
                    fix = _dimmer_fix(formation, lux, lux_at_target[off])
                    extreme = np.max if too == "brighter" else np.min
                    warnings.append(
                        f"segment[{i}]: the planned {role} light gives "
                        f"{'up to' if too == 'brighter' else 'as little as'} "
                        f"{extreme(lux_at_target[off]):.0f} lux at the {segment.ooi!r} target "
                        f"for {lux:g} lux asked ({formation.intensity_cd:g} cd, light distance "
                        f"{low}-{high} m) at {int(np.sum(off))} of {len(cameras)} filming "
                        f"waypoints (t = {', '.join(f'{t:g}' for t in camera_times[off])} s): "
                        f"it will be {too}" + (fix if too == "dimmer" else "")
                    )
            clearance = obstacle_map.signed_distance(lights)
            outside = ~scene.contains(lights)
            if np.any(outside):
                warnings.append(
                    f"segment[{i}]: the planned {role} light position is outside the interior "
                    f"at {int(np.sum(outside))} of {len(lights)} filming waypoints"
                )
            elif np.any(clearance < mpc.r_a_m):
                worst = float(clearance.min())
                body, _ = _nearest_obstacle(obstacle_map, lights[int(np.argmin(clearance))])
                where = (
                    f"inside {body} ({-worst:.2f} m deep)"
                    if worst < 0
                    else f"{worst:.2f} m from {body}, within r_a_m = {mpc.r_a_m} m"
                )
                warnings.append(
                    f"segment[{i}]: the planned {role} light position is {where} at "
                    f"{int(np.sum(clearance < mpc.r_a_m))} of {len(lights)} filming waypoints"
                )
    return warnings


def _window_opens_s(segment: Segment) -> float:
    """When the segment's filming window opens, s: after its settle time, at most half-way
    (the lighting gate's rule, docs/outputs.md \"lighting_held\")."""
    settle = DEFAULT_SETTLE_S if segment.settle_s is None else segment.settle_s
    return segment.t_start_s + min(settle, 0.5 * segment.duration_s)


SETTLE_SPEED_M_S = 1.2
"""Speed at which a light is taken to cross to its next place in :func:`_check_settle`, m/s
(the guidance's route speed, controllers/guidance.py)."""


def _check_settle(
    path: ExpertPath, formation: Formation, scene: SceneInfo, mpc: MPCParams
) -> list[str]:
    """Segments whose filming window opens before the lights can be at their new places.

    Each light crosses from its place at the previous segment's end to its place at this
    window's start (straight, at :data:`SETTLE_SPEED_M_S`: a lower bound, obstacles make it
    longer) and turns its gimbal between the two aims at ``gimbal_rate_max_rad_s``.
    """
    warnings = []
    for i in range(1, len(path.segments)):
        before, segment = path.segments[i - 1], path.segments[i]
        opens = _window_opens_s(segment)
        cameras = path.position_at(np.array([segment.t_start_s, opens]))
        old_ooi, new_ooi = scene.ooi(before.ooi), scene.ooi(segment.ooi)
        worst = None
        for role in formation.followers:
            old = planned_light_illuminance(cameras[:1], old_ooi, role, before, formation, mpc)[0]
            new = planned_light_illuminance(cameras[1:], new_ooi, role, segment, formation, mpc)[0]
            travel = float(np.linalg.norm(new[0] - old[0])) / SETTLE_SPEED_M_S
            aims = [gimbal_angles_to_target(p[0], o.target_m)[0]
                    for p, o in ((old, old_ooi), (new, new_ooi))]  # fmt: skip
            turn = abs(math.remainder(float(aims[1] - aims[0]), math.tau))
            needed = max(travel, turn / mpc.gimbal_rate_max_rad_s)
            if worst is None or needed > worst[1]:
                worst = (role, needed, float(np.linalg.norm(new[0] - old[0])))
        role, needed, distance = worst
        if needed > opens - segment.t_start_s + 1e-6:
            half = 0.5 * segment.duration_s
            fix = (
                f"set segment[{i}].settle_s = {np.ceil(needed):.0f}"
                if needed <= half
                else f"lengthen segment[{i}] to at least {2 * np.ceil(needed):.0f} s (the "
                "filming window is at least half a segment) or set the camera so the lights "
                "move less"
            )
            warnings.append(
                f"segment[{i}] ({segment.ooi}): its filming window opens "
                f"{opens - segment.t_start_s:.1f} s after the switch, but the {role} light needs "
                f"at least {needed:.1f} s to get from its place for {before.ooi!r} to its new "
                f"one ({distance:.1f} m at {SETTLE_SPEED_M_S} m/s, gimbal turn included): the "
                f"shot will count it off its place. Fix: {fix}"
            )
    return warnings


def _check_dose(
    root: TableReader, path: ExpertPath, formation: Formation, hold_s: float, scene: SceneInfo
) -> None:
    """Planned dose per OoI (nominal illuminance x time, all lights, hold included) vs its limit."""
    dose_lux_h: dict[str, float] = defaultdict(float)
    for k, segment in enumerate(path.segments):
        lit_s = segment.duration_s + (hold_s if k == len(path.segments) - 1 else 0.0)
        roles = list(formation.followers)
        if segment.light_places:  # the scheduled light: its places' photometry and holds
            ooi = scene.ooi(segment.ooi)
            index = scheduled_index(segment.technique, roles)
            roles.pop(index)
            dose_lux_h[segment.ooi] += scheduled_dose_lux_h(
                segment, formation, ooi.target_m, ooi.normal, lit_s
            )
        lux = sum(
            role_illuminance_lux(role, segment.target_lux, segment.key_fill_ratio) for role in roles
        )
        dose_lux_h[segment.ooi] += lux * lit_s / 3600.0
    for i, segment in enumerate(path.segments):
        limit = segment.dose_limit_lux_h
        if limit is not None and dose_lux_h[segment.ooi] > limit:
            raise MissionError(
                root.file,
                f"segment[{i}].dose_limit_lux_h",
                f"the planned light dose on {segment.ooi!r} is "
                f"{dose_lux_h[segment.ooi]:.3g} lux·h, above its limit {limit:g} lux·h",
                "lower target_lux, shorten the segments filming it (an RTI dome or rake: "
                "fewer places or a shorter light_hold_s), or raise the limit",
            )


def follower_starts(
    file: Path,
    path: ExpertPath,
    formation: Formation,
    mpc: MPCParams,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
) -> np.ndarray:
    """The followers' planned start positions (F, 3), m (controllers/start_poses.py): inside
    the interior (within its height margins), r_s from obstacles and teammates, outside the
    camera's view, on each role's side where possible. ``validate`` and ``run`` both call this,
    so a mission whose followers have nowhere to start is refused before flying, naming the
    follower, the first waypoint and a fix."""
    camera_m = np.asarray(path.positions_m[0], dtype=float)
    segment = path.segments[path.segment_index_at(float(path.times_s[0]))]
    yaw, pitch = gimbal_angles_to_target(camera_m, scene.ooi(segment.ooi).target_m)
    half_h, half_v = half_angles_rad(formation.fov_horizontal_deg, formation.aspect_ratio)
    camera = StartCamera(camera_m, float(yaw), float(pitch), half_h, half_v)
    sides = []
    for index, role in enumerate(formation.followers):
        angle = role_angle_rad(role, segment.technique, formation.geometry)
        sides.append(float(-np.sign(angle)) or (1.0 if index % 2 else -1.0))
    lift = np.array([0.0, 0.0, mpc.height_margin_m])
    # r_s where the room allows; in a small chapel closer, never nearer than r_a + 0.1 m.
    levels = dict.fromkeys((mpc.r_s_m, 0.5 * (mpc.r_a_m + mpc.r_s_m), mpc.r_a_m + 0.1))
    for clearance in levels:
        try:
            return plan_start_positions(
                camera,
                formation.followers,
                sides,
                clearance,
                obstacle_map.signed_distance,
                np.asarray(scene.interior_min_m, dtype=float) + lift,
                np.asarray(scene.interior_max_m, dtype=float) - lift,
            )
        except NoStartPositionError as failed:
            error = failed
    raise MissionError(
        file,
        "path[0].position_m",
        f"the {error.follower} light has nowhere to start near the leader's start "
        f"({camera_m[0]:.2f}, {camera_m[1]:.2f}, {camera_m[2]:.2f}): {error.reason}",
        "move the first waypoint into open space (about r_s_m + 3 m clear behind and "
        "beside the camera), or lower limits.r_s_m",
    )


HULL_MARGIN_M = 0.05
"""Least hull clearance a margin must leave, m."""


def _check_margins(root: TableReader, mpc: MPCParams) -> list[str]:
    """r_a bounds body origins: it must exceed the airframe's hull reach (else the hull may
    touch a wall with the hard constraint met), and below twice the reach two UAVs' rotor
    guards may touch while keeping r_a apart."""
    reach = hull_reach_m()
    limits = root.subtable("limits")
    if mpc.r_a_m < reach + HULL_MARGIN_M:
        raise limits.error(
            "r_a_m",
            f"{mpc.r_a_m:g} m is within the UAV's hull reach ({reach:.3f} m from the body origin "
            "to the rotor guards): the hull could touch an obstacle with r_a held",
            f"use r_a_m >= {reach + HULL_MARGIN_M:.2f} m",
        )
    pair_minimum = 2.0 * reach + HULL_MARGIN_M
    if mpc.r_a_m < pair_minimum:
        return [
            f"limits.r_a_m = {mpc.r_a_m:g} m lets two UAVs' rotor guards touch (each reaches "
            f"{reach:.3f} m from its body origin; teammates need r_a_m >= {pair_minimum:.2f} m "
            "to keep their hulls apart): raise it where the room allows"
        ]
    return []
