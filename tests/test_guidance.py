"""Guidance above the paper's MPC (controllers/guidance.py): a follower behind a pier gets a
reference that leads round it; a blocked place is repaired on the same geometry; a clear way
leaves the paper's reference untouched."""

from __future__ import annotations

import itertools

import numpy as np

from lightcrew.controllers import route_graph as rg
from lightcrew.controllers.guidance import FormationGuide, GuidanceParams
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap

PIER = ConvexObstacle(
    "pier", "obstacle_pier", "cylinder", np.array([0.0, 0.0, 2.0]), np.eye(3),
    np.array([0.6, 3.0, 0.0]),
)  # fmt: skip
LOW, HIGH = np.array([-5.0, -5.0, 0.5]), np.array([5.0, 5.0, 3.5])


def _guide(place_clearance_m: float = 1.0) -> tuple[FormationGuide, ObstacleMap]:
    world = ObstacleMap.from_obstacles([PIER])
    graph = rg.RouteGraph(rg.DistanceField(world, LOW, HIGH), 0.8)
    params = GuidanceParams(place_clearances_m=(place_clearance_m,))
    return FormationGuide(graph, LOW, HIGH, 0.5, params), world


def _clearance_along(world: ObstacleMap, points: np.ndarray) -> float:
    dense = np.concatenate([np.linspace(a, b, 200) for a, b in itertools.pairwise(points)])
    return float(world.signed_distance(dense).min())


def test_a_follower_behind_a_pier_is_led_round_it_to_its_place() -> None:
    guide, world = _guide()
    position = np.array([-3.0, 0.1, 2.0])
    place = np.array([3.0, -0.1, 2.0])
    desired = np.repeat(place[None], 8, axis=0)
    target = np.array([4.5, -0.1, 2.0])
    reference = guide.follower_reference("key", position, desired, target, 0.0)
    assert not np.allclose(reference, desired)  # replaced by the route
    assert _clearance_along(world, np.vstack([position, reference])) >= 0.8 - 1e-6
    assert abs(reference[:, 1]).max() > 0.5  # off the blocked straight line
    assert [e[2] for e in guide.events] == ["rerouted"]
    # Flown along its reference, the follower reaches the place and the route ends.
    for _ in range(40):
        reference = guide.follower_reference("key", reference[1], desired, target, 1.0)
        if np.allclose(reference, desired):
            break
    assert np.allclose(reference, desired)
    assert [e[2] for e in guide.events] == ["rerouted", "route_done"]


def test_a_place_against_the_pier_is_repaired_on_the_same_geometry() -> None:
    guide, world = _guide(place_clearance_m=0.5)
    target = np.array([3.0, 0.0, 2.0])
    place = np.array([0.7, 0.0, 2.0])  # 0.1 m from the pier: too close to hold
    assert not guide.place_ok(place[None], target)[0]
    repaired = guide.repair_place(place, target)
    assert repaired is not None and world.signed_distance(repaired[None])[0] >= 0.5
    a, b = (place - target)[:2], (repaired - target)[:2]
    turn = np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], float(np.dot(a, b))))
    assert abs(turn) <= 12.0 + 1e-9  # inside the lighting gate's 15° tolerance


def test_a_clear_way_leaves_the_reference_untouched() -> None:
    guide, _ = _guide()
    position = np.array([-3.0, 3.0, 2.0])
    desired = np.linspace([-2.5, 3.0, 2.0], [1.0, 3.0, 2.0], 8)
    reference = guide.follower_reference("fill", position, desired, np.array([1, 4.5, 2.0]), 0.0)
    assert reference is desired or np.array_equal(reference, desired)
    assert guide.events == []


def test_routes_keep_the_wider_clearance_where_the_room_allows() -> None:
    world = ObstacleMap.from_obstacles([PIER])
    field = rg.DistanceField(world, LOW, HIGH)
    narrow, wide = rg.RouteGraph(field, 0.8), rg.RouteGraph(field, 1.4)
    params = GuidanceParams(place_clearances_m=(1.0,))
    plain = FormationGuide(narrow, LOW, HIGH, 0.5, params)
    widened = FormationGuide(narrow, LOW, HIGH, 0.5, params, wide_graph=wide)
    position, place = np.array([-3.0, 0.1, 2.0]), np.array([3.0, -0.1, 2.0])
    desired = np.repeat(place[None], 8, axis=0)
    target = np.array([4.5, -0.1, 2.0])
    hugging = plain.follower_reference("key", position, desired, target, 0.0)
    roomy = widened.follower_reference("key", position, desired, target, 0.0)
    assert _clearance_along(world, np.vstack([position, hugging])) < 1.4 - 0.1
    assert _clearance_along(world, np.vstack([position, roomy])) >= 1.4 - 1e-6
    # Where the wide graph has no way round (in a box 5 m wide, 2.6 m clear of the pier is
    # outside it), the narrow graph's route is taken.
    low, high = np.array([-5.0, -2.5, 0.5]), np.array([5.0, 2.5, 3.5])
    tight = rg.DistanceField(world, low, high)
    narrow_only = FormationGuide(rg.RouteGraph(tight, 0.8), low, high, 0.5, params)
    blocked = FormationGuide(
        rg.RouteGraph(tight, 0.8), low, high, 0.5, params, wide_graph=rg.RouteGraph(tight, 2.6)
    )
    fallback = blocked.follower_reference("key", position, desired, target, 0.0)
    assert not np.allclose(fallback, desired)
    np.testing.assert_allclose(
        fallback, narrow_only.follower_reference("key", position, desired, target, 0.0)
    )
