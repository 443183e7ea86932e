"""``repair_mission``: an expert's mission made flyable (``lightcrew plan --from``, issue 18).

An expert's timed path is often infeasible on purpose or by accident (the paper's was). The
repair fixes what the validator (:mod:`lightcrew.mission.checks`) would warn of, and only that,
so an already-good mission comes back unchanged (an empty diff):

1. **waypoints** outside the interior box (within ``height_margin_m`` of its floor and vault),
   inside an obstacle or closer than ``r_a_m`` to one move to the nearest free point: the
   nearest point of :data:`SEARCH_RADII_M` x :data:`SEARCH_DIRECTIONS` inside that box and
   r_a + :data:`~lightcrew.plan.planner.ROUTE_SLACK_M` clear (where the crew's route graph
   passes), of those within :data:`TIE_M` of it the one the path detours least for;
2. **legs** that cut through an obstacle or pass an opening narrower than the crew can pass
   (the validator's two tests) are re-routed on the scene's route graph (r_s where the free
   space allows, else the planner's narrow clearance); the route's vertices become waypoints,
   the leg's time spread over them by their cruise times, and a vertex where the formation's
   lights would be unsound for the segment then filmed dropped or moved as the planner does
   (:func:`~.tour.repair_route` with :func:`~.asks.formation_ok`);
3. **times** are stretched where the crew cannot keep up: a leg that asks more than v_max_m_s
   (w_max_m_s vertically) of the leader takes its cruise time (:func:`~.tour.leg_times_s`), a
   re-routed leg at least its cruise time; a segment whose filming window opens before every
   follower can fly its route (on the route graph, at the validator's
   :data:`~lightcrew.mission.checks.SETTLE_SPEED_M_S`) and turn its gimbal to its next place
   gets ``settle_s`` = that time + :data:`~.defaults.SETTLE_MARGIN_S`, and where that exceeds
   half the segment (the gate's cap) the crew waits at the segment's start long enough.

Every later time (waypoints, segment bounds, faults) moves with a stretch, so segments keep
tiling the path (:class:`~.expert_path.EditablePath`). :mod:`.repair_text` writes the
repaired file (the expert's own text, the repaired values edited in with comments saying why)
and the readable diff. Deterministic.
World frame ENU, metres, seconds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lightcrew.controllers.formation import gimbal_angles_to_target
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.passages import narrow_openings
from lightcrew.controllers.route_graph import RouteGraph, scene_route_graph
from lightcrew.errors import InputError
from lightcrew.mission.checks import (
    PASSAGE_SLACK_M,
    SETTLE_SPEED_M_S,
    leg_obstacle,
    planned_light_illuminance,
)
from lightcrew.mission.types import DEFAULT_SETTLE_S, Segment
from lightcrew.plan import defaults
from lightcrew.plan.asks import formation_ok
from lightcrew.plan.expert_path import EditablePath, ExpertMission, read_expert, round_up
from lightcrew.plan.planner import ROUTE_SLACK_M
from lightcrew.plan.tour import leg_times_s, repair_route, route_polyline
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.scene import SceneInfo

SEARCH_RADII_M = tuple(np.round(np.arange(0.05, 6.0001, 0.05), 2))
"""Distances a waypoint may move, tried nearest first, m."""


def _directions(count: int) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci lattice), (count, 3),
    with the six axis directions first."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    lattice = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    axes = np.vstack([np.eye(3), -np.eye(3)])
    return np.vstack([axes, lattice])


SEARCH_DIRECTIONS = _directions(120)
"""Directions a waypoint may move along (the axes first), (126, 3)."""

TIE_M = 0.3
"""Candidates this much farther than the nearest free one still compete on the detour, m."""

MIN_ROUTE_LEG_S = 0.1
"""Least time of a leg between two route vertices, s (waypoint times increase strictly)."""

SETTLE_ROUNDING_S = 1.0
"""A repaired settle_s is rounded up to whole seconds, s."""


@dataclass(frozen=True)
class Change:
    """One line of the diff: the field (``path[3]``, ``segment[1]``, ``fault[0]``; ``new``
    for an inserted waypoint), its old and new values as text, and why it changed."""

    field: str
    old: str
    new: str
    why: str


@dataclass(frozen=True, eq=False)
class RepairedPath:
    """The repaired mission's numbers.

    times_s: (M,) s and positions_m: (M, 3) m, the new waypoints; origin: for each, its index
    in the expert's path, or None for an inserted route vertex or wait. segments: the new
    segments (one per expert segment, same order). fault_times_s: each fault's new time, s.
    changes: the diff, waypoints first, then segments and faults (empty: nothing to repair).
    expert: the mission as read.
    """

    expert: ExpertMission
    times_s: np.ndarray
    positions_m: np.ndarray
    origin: tuple[int | None, ...]
    segments: tuple[Segment, ...]
    fault_times_s: tuple[float, ...]
    changes: tuple[Change, ...]

    @property
    def source(self) -> Path:
        return self.expert.file

    @property
    def scene(self) -> SceneInfo:
        return self.expert.scene


def _fmt_point(p: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.2f}" for v in p) + "]"


def repair_mission(file: str | Path) -> RepairedPath:
    """Repair the mission file's path and times (module doc); MissionError for a file the
    loader refuses for other reasons (a malformed field, an unknown OoI)."""
    expert = read_expert(file)
    scene, mpc = expert.scene, expert.mpc
    obstacle_map = ObstacleMap.from_model(expert.model)
    margin = {"height_margin_m": mpc.height_margin_m}
    narrow = min(mpc.r_a_m + ROUTE_SLACK_M, 0.5 * (mpc.r_a_m + mpc.r_s_m))
    graphs = (
        scene_route_graph(scene, obstacle_map, mpc.r_s_m, **margin),
        scene_route_graph(scene, obstacle_map, narrow, **margin),
    )
    lift = np.array([0.0, 0.0, mpc.height_margin_m])
    box = (np.asarray(scene.interior_min_m, float) + lift,
           np.asarray(scene.interior_max_m, float) - lift)  # fmt: skip
    work = EditablePath(expert)
    _move_waypoints(work, obstacle_map, graphs[-1], box, mpc)
    _reroute_legs(work, expert, obstacle_map, graphs, box)
    _stretch_fast_legs(work, mpc)
    _settle_followers(work, expert, graphs)
    return _result(expert, work)


def _move_waypoints(
    work: EditablePath, obstacle_map: ObstacleMap, graph: RouteGraph, box, mpc
) -> None:
    low, high = box
    for k, p in enumerate(work.points):
        reasons = []
        outside = [f"{'xyz'[a]} {p[a]:.2f} < {low[a]:.2f} m" for a in range(3) if p[a] < low[a]]
        outside += [f"{'xyz'[a]} {p[a]:.2f} > {high[a]:.2f} m" for a in range(3) if p[a] > high[a]]
        if outside:
            reasons.append(
                "outside the interior box less height_margin_m (" + ", ".join(outside) + ")"
            )
        d = float(obstacle_map.signed_distance(p[None])[0])
        body = _nearest_body(obstacle_map, p)
        if d < 0:
            reasons.append(f"inside {body} ({-d:.2f} m deep)")
        elif d < mpc.r_a_m:
            reasons.append(f"{d:.2f} m from {body}, within r_a_m = {mpc.r_a_m:g} m")
        if not reasons:
            continue
        neighbours = [work.points[j] for j in (k - 1, k + 1) if 0 <= j < len(work.points)]
        clearance = mpc.r_a_m + ROUTE_SLACK_M
        moved = _nearest_free(p, obstacle_map, graph, box, clearance, neighbours)
        if moved is None:
            work.why[k].append("; ".join(reasons) + ": no free point within 6 m, left as it was")
            continue
        work.points[k] = moved
        work.why[k].append(
            "; ".join(reasons) + f": moved {np.linalg.norm(moved - p):.2f} m to the nearest "
            f"point {mpc.r_a_m + ROUTE_SLACK_M:g} m clear"
        )


def _nearest_body(obstacle_map: ObstacleMap, p: np.ndarray) -> str:
    distances = obstacle_map.distances(p[None])[0]
    return obstacle_map.obstacles[int(np.argmin(distances))].body


def _nearest_free(p, obstacle_map, graph, box, clearance_m, neighbours) -> np.ndarray | None:
    """The nearest candidate (module doc) inside ``box`` and ``clearance_m`` clear, or None;
    of those within :data:`TIE_M` of the nearest, the one the path detours least for (the
    sum of its distances to the ``neighbours``, the waypoints before and after)."""
    low, high = box
    found: list[np.ndarray] = []
    nearest = None
    for radius in SEARCH_RADII_M:
        if nearest is not None and radius > nearest + TIE_M + 1e-9:
            break
        candidates = p + radius * SEARCH_DIRECTIONS
        inside = np.all((candidates >= low) & (candidates <= high), axis=1)
        if not inside.any():
            continue
        candidates = candidates[inside]
        ok = (obstacle_map.signed_distance(candidates) >= clearance_m) & graph.is_free(
            candidates, clearance_m
        )
        if ok.any():
            nearest = radius if nearest is None else nearest
            found.extend(candidates[ok])
    if not found:
        return None
    if not neighbours:
        return found[0]
    detour = [sum(float(np.linalg.norm(c - n)) for n in neighbours) for c in found]
    return found[int(np.argmin(detour))]


def _blocked_legs(points: np.ndarray, obstacle_map: ObstacleMap, box, mpc) -> dict[int, str]:
    """Legs the validator would warn of: through an obstacle, or through a narrow opening."""
    blocked = {}
    for i in range(len(points) - 1):
        body = leg_obstacle(points[i], points[i + 1], obstacle_map)
        if body is not None:
            blocked[i] = f"passed through {body}"
    threshold = mpc.r_a_m + PASSAGE_SLACK_M
    for o in narrow_openings(
        points, obstacle_map, threshold_m=threshold, free_m=hull_reach_m(), box_m=box
    ):
        if o.best_clearance_m + 1e-6 < threshold and o.leg not in blocked:
            between = f" between {' and '.join(o.bounded_by)}" if o.bounded_by else ""
            blocked[o.leg] = f"passed an opening {o.width_m:.2f} m wide{between}"
    return blocked


def _reroute_legs(work: EditablePath, expert: ExpertMission, obstacle_map, graphs, box) -> None:
    mpc = expert.mpc
    blocked = _blocked_legs(np.array(work.points), obstacle_map, box, mpc)
    for i in sorted(blocked, reverse=True):  # from the end: earlier indices stay valid
        a, b = work.points[i], work.points[i + 1]
        what = f"path[{_label(work, i)}] -> path[{_label(work, i + 1)}]"
        middle = 0.5 * (work.times[i] + work.times[i + 1])
        index = int(np.clip(np.searchsorted([s[0] for s in work.bounds], middle, "right") - 1,
                            0, len(work.bounds) - 1))  # fmt: skip
        segment = work.segment(index, expert.segments)
        lights_ok = functools.partial(
            formation_ok, expert.scene.ooi(segment.ooi), segment, expert.formation,
            expert.scene, obstacle_map, mpc,
        )  # fmt: skip
        try:
            route = route_polyline(graphs, a, b, what, expert.file)
            if segment.technique != "rti":  # a dome's light: the validator does not test it
                route = repair_route(route, lights_ok, graphs[-1])
        except InputError:
            work.why[i + 1].append(
                f"the leg {what} {blocked[i]}; no route round it on the route graph, left as it was"
            )
            continue
        inner = route[1:-1]
        legs = np.maximum(leg_times_s(np.vstack([a, inner, b]), mpc), MIN_ROUTE_LEG_S)
        dt = work.times[i + 1] - work.times[i]
        total = max(dt, round_up(float(legs.sum())))
        if total > dt + 1e-9:
            work.stretch_leg(i, total)
        cumulative = np.cumsum(legs)[:-1] / max(float(legs.sum()), 1e-9) * total
        note = f"route vertex: the leg {what} {blocked[i]}, re-routed on the route graph"
        for j, p in reversed(list(enumerate(inner))):
            work.times.insert(i + 1, work.times[i] + float(cumulative[j]))
            work.points.insert(i + 1, np.array(p, dtype=float))
            work.origin.insert(i + 1, None)
            work.why.insert(i + 1, [note])
        if total > dt + 1e-9:
            work.why[i + 1 + len(inner)].append(
                f"the route round it takes {total:.1f} s at the cruise speed (was {dt:.1f} s)"
            )


def _label(work: EditablePath, k: int) -> str:
    return str(work.origin[k]) if work.origin[k] is not None else f"new {k}"


def _stretch_fast_legs(work: EditablePath, mpc: MPCParams) -> None:
    k = 0
    while k < len(work.times) - 1:
        a, b = work.points[k], work.points[k + 1]
        dt = work.times[k + 1] - work.times[k]
        step = b - a
        horizontal = float(np.linalg.norm(step[:2])) / dt
        vertical = abs(float(step[2])) / dt
        if horizontal > mpc.v_max_m_s + 1e-9 or vertical > mpc.w_max_m_s + 1e-9:
            new_dt = round_up(float(leg_times_s(np.vstack([a, b]), mpc)[0]))
            work.stretch_leg(k, new_dt)
            work.why[k + 1].append(
                f"the leg from path[{_label(work, k)}] asked {horizontal:.2f} m/s horizontally "
                f"and {vertical:.2f} m/s vertically (limits {mpc.v_max_m_s:g} and "
                f"{mpc.w_max_m_s:g} m/s): {dt:.1f} s stretched to {new_dt:.1f} s "
                f"({defaults.CRUISE_SHARE:g} of the limits)"
            )
        k += 1


def _follower_need_s(work, expert, graphs, i) -> tuple[float, str]:
    """Time the slowest follower needs to reach its place for segment i from its place for
    segment i - 1 (route on the route graph at SETTLE_SPEED_M_S, gimbal turn), s; and who."""
    before, segment = work.segment(i - 1, expert.segments), work.segment(i, expert.segments)
    settle = DEFAULT_SETTLE_S if segment.settle_s is None else segment.settle_s
    opens = segment.t_start_s + min(settle, 0.5 * segment.duration_s)
    camera_old, camera_new = work.position_at(segment.t_start_s), work.position_at(opens)
    old_ooi, new_ooi = expert.scene.ooi(before.ooi), expert.scene.ooi(segment.ooi)
    worst = (0.0, "")
    for role in expert.formation.followers:
        old = planned_light_illuminance(
            camera_old[None], old_ooi, role, before, expert.formation, expert.mpc
        )[0][0]
        new = planned_light_illuminance(
            camera_new[None], new_ooi, role, segment, expert.formation, expert.mpc
        )[0][0]
        try:
            route = route_polyline(graphs, old, new, f"the {role} light's places", expert.file)
            length = float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
            how = "on the route graph"
        except InputError:
            length = float(np.linalg.norm(new - old))
            how = "straight (no route found)"
        aims = [gimbal_angles_to_target(old, old_ooi.target_m)[0],
                gimbal_angles_to_target(new, new_ooi.target_m)[0]]  # fmt: skip
        turn_s = abs(math.remainder(float(aims[1] - aims[0]), math.tau))
        need = max(length / SETTLE_SPEED_M_S, turn_s / expert.mpc.gimbal_rate_max_rad_s)
        if need > worst[0]:
            worst = (
                need,
                f"the {role} light needs {need:.1f} s ({length:.1f} m {how} at "
                f"{SETTLE_SPEED_M_S:g} m/s, gimbal turn included)",
            )
    return worst[0], worst[1]


def _settle_followers(work: EditablePath, expert: ExpertMission, graphs) -> None:
    for i in range(1, len(expert.segments)):
        for _ in range(3):  # the places at the window's opening move with the camera
            segment = work.segment(i, expert.segments)
            settle = DEFAULT_SETTLE_S if segment.settle_s is None else segment.settle_s
            window = min(settle, 0.5 * segment.duration_s)
            need, who = _follower_need_s(work, expert, graphs, i)
            if need <= window + 1e-6:
                break
            new_settle = math.ceil(need / SETTLE_ROUNDING_S) * SETTLE_ROUNDING_S
            new_settle += defaults.SETTLE_MARGIN_S
            note = (
                f"its filming window opened {window:.1f} s after the switch, but {who}: "
                f"settle_s {settle:g} -> {new_settle:g} s (+ {defaults.SETTLE_MARGIN_S:g} s "
                "to settle)"
            )
            work.settle[i] = new_settle
            if new_settle > 0.5 * segment.duration_s:
                wait = round_up(2.0 * new_settle - segment.duration_s)
                work.wait(segment.t_start_s, wait, f"wait for the lights of segment[{i}]")
                note += (
                    f"; the crew waits {wait:.1f} s at the segment's start (the window "
                    "is at most half the segment)"
                )
            work.segment_why[i].append(note)


def _result(expert: ExpertMission, work: EditablePath) -> RepairedPath:
    times = np.array(work.times)
    changes: list[Change] = []
    for k, origin in enumerate(work.origin):
        t, p = work.times[k], work.points[k]
        if origin is None:
            changes.append(Change(f"new path[{k}]", "-", f"t {t:.1f} s, {_fmt_point(p)}",
                                  "; ".join(work.why[k])))  # fmt: skip
            continue
        t0, p0 = float(expert.times_s[origin]), expert.positions_m[origin]
        moved = bool(np.linalg.norm(p - p0) > 1e-9)
        shifted = abs(t - t0) > 1e-9
        if not (moved or shifted):
            continue
        old = f"t {t0:g} s, {_fmt_point(p0)}" if moved else f"t {t0:g} s"
        new = f"t {t:.1f} s, {_fmt_point(p)}" if moved else f"t {t:.1f} s"
        why = "; ".join(work.why[k]) or f"later by {t - t0:.1f} s: earlier legs stretched"
        changes.append(Change(f"path[{origin}] -> path[{k}]", old, new, why))
    segments = []
    for i, original in enumerate(expert.segments):
        s = work.segment(i, expert.segments)
        segments.append(s)
        parts_old, parts_new = [], []
        for name in ("t_start_s", "t_end_s", "settle_s"):
            a, b = getattr(original, name), getattr(s, name)
            if a != b and not (a is not None and b is not None and abs(a - b) < 1e-9):
                parts_old.append(f"{name} {'unset' if a is None else f'{a:g}'}")
                parts_new.append(f"{name} {b:.1f}")
        if parts_new:
            reasons = list(work.segment_why[i])
            if any(part.startswith("t_") for part in parts_new):
                reasons.append("its times moved with the path's")
            why = "; ".join(reasons)
            changes.append(Change(f"segment[{i}] ({s.ooi})", ", ".join(parts_old),
                                  ", ".join(parts_new), why))  # fmt: skip
    for j, (t0, t) in enumerate(zip(expert.fault_times_s, work.faults, strict=True)):
        if abs(t - t0) > 1e-9:
            changes.append(Change(f"fault[{j}]", f"t_s {t0:g}", f"t_s {t:.1f}",
                                  "moved with the path's times"))  # fmt: skip
    return RepairedPath(
        expert, times, np.array(work.points), tuple(work.origin),
        tuple(segments), tuple(work.faults), tuple(changes),
    )  # fmt: skip
