"""The order of the viewpoints and the timed, collision-free path between them.

* **Order**: as given, or the shortest open tour over the leader's route lengths (exact over
  every permutation up to :data:`EXACT_TOUR_MAX` viewpoints, ties to the lexicographically
  first; beyond, nearest neighbour from each start improved by 2-opt).
* **Routes**: consecutive viewpoints (and each follower's consecutive light places) are joined
  on the scene's route graph (:mod:`lightcrew.controllers.route_graph`, the crew's own): at r_s
  where the free space allows, else at r_a; every returned segment is certified clear.
* **Timing**: a transit takes as long as the slowest UAV needs: each polyline leg at
  :data:`~.defaults.CRUISE_SHARE` of v_max_m_s horizontally and of w_max_m_s vertically; the
  leader's waypoints are then spread over that time in proportion to their own leg times, so
  no leg asks for more than the cruise speeds and every follower can reach its next place.

World frame ENU, metres, seconds. Deterministic.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.route_graph import RouteGraph
from lightcrew.errors import InputError
from lightcrew.plan.defaults import CRUISE_SHARE, MIN_LEG_S

EXACT_TOUR_MAX = 8
"""Up to this many viewpoints the shortest tour is found by trying every order."""


@dataclass(frozen=True, eq=False)
class Transit:
    """One flight from a viewpoint to the next: the leader's polyline (K, 3), m, the time its
    own legs need at the cruise speeds, s, each follower's (slowest first in ``slowest``), and
    the transit's duration, s (the slowest UAV's); ``refused``: inner leader vertices where
    the formation cannot light (0 for a clean route)."""

    leader_m: np.ndarray
    leader_s: float
    follower_s: tuple[float, ...]
    duration_s: float
    slowest: str
    refused: int = 0


def leg_times_s(points_m: np.ndarray, mpc: MPCParams) -> np.ndarray:
    """Time of each leg of a polyline (K, 3) at the cruise speeds, (K − 1,), s."""
    steps = np.diff(np.asarray(points_m, dtype=float), axis=0)
    horizontal = np.linalg.norm(steps[:, :2], axis=1) / (CRUISE_SHARE * mpc.v_max_m_s)
    vertical = np.abs(steps[:, 2]) / (CRUISE_SHARE * mpc.w_max_m_s)
    return np.maximum(horizontal, vertical)


def route_polyline(
    graphs: Sequence[RouteGraph], start_m: np.ndarray, goal_m: np.ndarray, what: str, file
) -> np.ndarray:
    """The route from start to goal on the first graph that joins them (graphs from the
    largest clearance down; ends inside a graph's margin accepted), (K, 3), m."""
    start = np.asarray(start_m, dtype=float)
    goal = np.asarray(goal_m, dtype=float)
    if np.linalg.norm(goal - start) < 1e-9:
        return np.vstack([start, goal])
    for graph in graphs:
        try:
            route = graph.route(start, goal, relax_ends=True)
        except ValueError:
            continue
        if route is not None:
            return np.asarray(route.points_m, dtype=float)
    raise InputError(
        file,
        "route",
        f"no collision-free route joins {what} "
        f"({np.round(start, 2).tolist()} -> {np.round(goal, 2).tolist()} m)",
        "lower limits.r_a_m (--r-a-m), or leave one of the two objects out (--oois)",
    )


def transit(
    graphs: Sequence[RouteGraph],
    leader_from_m: np.ndarray,
    leader_to_m: np.ndarray,
    lights_from_m: np.ndarray,
    lights_to_m: np.ndarray,
    roles: Sequence[str],
    mpc: MPCParams,
    what: str,
    file,
    vertex_ok: Callable[[np.ndarray], bool] | None = None,
    target_m: np.ndarray | None = None,
) -> Transit:
    """The leader's route and the slowest UAV's time between two viewpoints: with
    ``vertex_ok``, the route whose inner vertices it accepts (:func:`leader_route`)."""
    leader = route_polyline(graphs, leader_from_m, leader_to_m, f"the viewpoints of {what}", file)
    refused = 0
    if vertex_ok is not None and target_m is not None:
        leader = leader_route(graphs, leader, vertex_ok, target_m, what, file)
        refused = sum(not vertex_ok(p) for p in leader[1:-1])
    leader_s = float(leg_times_s(leader, mpc).sum())
    follower_s = []
    for role, a, b in zip(roles, lights_from_m, lights_to_m, strict=True):
        path = route_polyline(graphs, a, b, f"the {role} light's places of {what}", file)
        follower_s.append(float(leg_times_s(path, mpc).sum()))
    times = [leader_s, *follower_s]
    k = int(np.argmax(times))
    duration = max(max(times), MIN_LEG_S)
    slowest = (["leader", *roles])[k]
    return Transit(leader, leader_s, tuple(follower_s), duration, slowest, refused)


APPROACH_EXTRA_M = (1.5, 3.0, 4.5, 6.0, 8.0)
APPROACH_BEARINGS_DEG = (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0, 40.0, -40.0)
APPROACH_RISES_M = (0.0, 1.0, -1.0, 2.0)
"""Approach points tried when the direct route passes where the formation cannot light: this
much farther from the target than the viewpoint (m), at these bearings from the viewpoint's
(deg), this much higher (m); nearest the viewpoint first."""


def _approach_points(goal_m: np.ndarray, target_m: np.ndarray) -> list[np.ndarray]:
    offset = np.array([goal_m[0] - target_m[0], goal_m[1] - target_m[1]])
    radius = float(np.linalg.norm(offset))
    base = math.atan2(offset[1], offset[0])
    points = []
    for extra in APPROACH_EXTRA_M:
        for bearing in APPROACH_BEARINGS_DEG:
            angle = base + math.radians(bearing)
            for rise in APPROACH_RISES_M:
                point = np.array(
                    [
                        target_m[0] + (radius + extra) * math.cos(angle),
                        target_m[1] + (radius + extra) * math.sin(angle),
                        goal_m[2] + rise,
                    ]
                )
                points.append(point)
    points.sort(key=lambda p: float(np.linalg.norm(p - goal_m)))
    return points


def leader_route(
    graphs: Sequence[RouteGraph],
    direct_m: np.ndarray,
    vertex_ok: Callable[[np.ndarray], bool],
    target_m: np.ndarray,
    what: str,
    file,
) -> np.ndarray:
    """The leader's route to a viewpoint whose inner vertices ``vertex_ok`` accepts: the direct
    route repaired (:func:`repair_route`), else a route to an approach point on the camera's
    axis behind the viewpoint and straight in from there (the camera arrives facing its OoI,
    where its lights have room); the one with the fewest refused vertices when none is clean."""
    crew = graphs[-1]
    start, goal = direct_m[0], direct_m[-1]
    best = repair_route(direct_m, vertex_ok, crew)
    refused = sum(not vertex_ok(p) for p in best[1:-1])
    if refused == 0:
        return best
    for point in _approach_points(goal, target_m):
        if not (crew.is_free(point[None])[0] and vertex_ok(point)):
            continue
        if not crew.line_is_clear(point, goal):
            continue
        try:
            head = route_polyline(graphs, start, point, f"the approach of {what}", file)
        except InputError:
            continue
        route = repair_route(np.vstack([head, goal[None]]), vertex_ok, crew)
        count = sum(not vertex_ok(p) for p in route[1:-1])
        if count < refused:
            best, refused = route, count
        if refused == 0:
            return best
    return best


def timed_waypoints(move: Transit, t0_s: float, mpc: MPCParams) -> list[tuple[float, np.ndarray]]:
    """The transit's leader vertices after its start, spread over its duration in proportion to
    their own cruise times, each leg at least MIN_LEG_S, times rounded up to 0.1 s,
    [(t_s, (3,) m)]."""
    legs = np.maximum(leg_times_s(move.leader_m, mpc), 1e-9)
    scaled = np.maximum(legs * (move.duration_s / legs.sum()), MIN_LEG_S)
    times = t0_s + np.cumsum(np.ceil(scaled * 10.0) / 10.0)
    return [(float(t), p) for t, p in zip(times, move.leader_m[1:], strict=True)]


def shortest_order(cost: np.ndarray) -> list[int]:
    """The open tour through every index with the least total ``cost[i, j]`` (from i to j; it
    need not be symmetric), module doc."""
    n = len(cost)
    if n <= 2:
        return list(range(n))
    if n <= EXACT_TOUR_MAX:
        best, best_order = np.inf, list(range(n))
        for order in itertools.permutations(range(n)):
            total = sum(cost[a, b] for a, b in itertools.pairwise(order))
            if total < best - 1e-9:
                best, best_order = total, list(order)
        return best_order
    best, best_order = np.inf, list(range(n))
    for first in range(n):
        order, left = [first], set(range(n)) - {first}
        while left:
            here = order[-1]
            order.append(min(sorted(left), key=lambda j: cost[here, j]))
            left.discard(order[-1])
        improved = True
        while improved:
            improved = False
            for i in range(1, n - 1):
                for j in range(i + 1, n):
                    candidate = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
                    old = sum(cost[a, b] for a, b in itertools.pairwise(order))
                    new = sum(cost[a, b] for a, b in itertools.pairwise(candidate))
                    if new < old - 1e-9:
                        order, improved = candidate, True
        total = sum(cost[a, b] for a, b in itertools.pairwise(order))
        if total < best - 1e-9:
            best, best_order = total, order
    return best_order


NUDGE_OFFSETS_M = tuple(
    np.array([dx, dy, dz])
    for radius in (0.5, 1.0, 1.5, 2.5, 4.0)
    for dz in (0.0, 0.5, -0.5, 1.0)
    for dx, dy in (
        (radius, 0.0), (-radius, 0.0), (0.0, radius), (0.0, -radius),
        (radius, radius), (-radius, radius), (radius, -radius), (-radius, -radius),
    )
)  # fmt: skip
"""Offsets tried, nearest first, when a route vertex must move, m."""


def repair_route(
    points_m: np.ndarray, vertex_ok: Callable[[np.ndarray], bool], graph: RouteGraph
) -> np.ndarray:
    """The route with every inner vertex that fails ``vertex_ok`` dropped (where its neighbours
    see each other at the graph's clearance) or moved to the nearest offset that passes and
    keeps both legs clear; a vertex nothing fixes stays (the validator will name it)."""
    points = [np.asarray(p, dtype=float) for p in points_m]
    i = 1
    while i < len(points) - 1:
        if vertex_ok(points[i]):
            i += 1
            continue
        before, after = points[i - 1], points[i + 1]
        if graph.line_is_clear(before, after):
            del points[i]
            continue
        for offset in NUDGE_OFFSETS_M:
            moved = points[i] + offset
            if (
                graph.is_free(moved[None])[0]
                and vertex_ok(moved)
                and graph.line_is_clear(before, moved)
                and graph.line_is_clear(moved, after)
            ):
                points[i] = moved
                break
        i += 1
    return np.array(points)
