"""The global route graph (controllers/route_graph.py): exact clearance in gates and thin
grilles, routes round piers, unreachable goals, passage widths, caching and determinism."""

from __future__ import annotations

import itertools
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lightcrew.controllers import route_graph as rg
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.sim.scene import read_scene

GATE_HALF_WIDTH_M = 0.8  # a 1.6 m gate
GRILLE_HALF_THICKNESS_M = 0.025  # a 0.05 m grille
GATE_HEIGHT_M = 2.4


def _grille_scene(gate_centre_x: float = 0.0, gate: bool = True) -> str:
    """A 8 m x 6 m chapel cut across by a 0.05 m grille up to the vault, with a 1.6 m x 2.4 m
    gate (or none), as a scene MJCF (docs/scene_convention.md)."""
    t = GRILLE_HALF_THICKNESS_M
    west_end = gate_centre_x - GATE_HALF_WIDTH_M
    east_end = gate_centre_x + GATE_HALF_WIDTH_M
    if gate:
        grille = f"""
      <geom name="grille_west" class="collision" type="box" size="{(west_end + 4.5) / 2} {t} 2.1"
            pos="{(west_end - 4.5) / 2} 0 2.1"/>
      <geom name="grille_east" class="collision" type="box" size="{(4.5 - east_end) / 2} {t} 2.1"
            pos="{(4.5 + east_end) / 2} 0 2.1"/>
      <geom name="grille_lintel" class="collision" type="box"
            size="{GATE_HALF_WIDTH_M} {t} {(4.2 - GATE_HEIGHT_M) / 2}"
            pos="{gate_centre_x} 0 {(4.2 + GATE_HEIGHT_M) / 2}"/>"""
    else:
        grille = f"""
      <geom name="grille_full" class="collision" type="box" size="4.5 {t} 2.1" pos="0 0 2.1"/>"""
    return f"""
<mujoco model="grille_chapel">
  <visual><headlight active="0"/></visual>
  <custom><numeric name="lightcrew_interior" data="-4 -3 0.3 4 3 3.8"/></custom>
  <default><default class="collision"><geom group="3"/></default></default>
  <worldbody>
    <light name="ambient" directional="true" diffuse="0 0 0" ambient="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="5 4 0.1"/>
    <body name="wall_north">
      <geom class="collision" type="box" size="5 0.25 2.1" pos="0 3.5 2.1"/>
    </body>
    <body name="wall_south">
      <geom class="collision" type="box" size="5 0.25 2.1" pos="0 -3.5 2.1"/>
    </body>
    <body name="wall_east">
      <geom class="collision" type="box" size="0.25 4 2.1" pos="4.5 0 2.1"/>
    </body>
    <body name="wall_west">
      <geom class="collision" type="box" size="0.25 4 2.1" pos="-4.5 0 2.1"/>
    </body>
    <body name="obstacle_grille">{grille}
    </body>
  </worldbody>
</mujoco>
"""


def _route_box(scene) -> tuple[np.ndarray, np.ndarray]:
    """The scene's interior, 0.3 m inside its floor and vault (as scene_route_graph)."""
    inset = np.array([0.0, 0.0, rg.HEIGHT_MARGIN_M])
    return scene.interior_min_m + inset, scene.interior_max_m - inset


def _scene(xml: str):
    model = mujoco.MjModel.from_xml_string(xml)
    return read_scene(model, Path("grille_chapel.xml")), ObstacleMap.from_model(model)


@pytest.fixture(scope="module")
def grille():
    scene, obstacle_map = _scene(_grille_scene())
    field = rg.DistanceField(obstacle_map, *_route_box(scene))
    return scene, obstacle_map, field


SOUTH = np.array([2.5, -1.5, 1.2])
NORTH = np.array([2.2, 1.8, 1.6])


def _min_distance_along(obstacle_map: ObstacleMap, points: np.ndarray, step_m=0.002) -> float:
    """Independent check: the smallest exact distance at samples every 2 mm along a polyline
    (an upper bound of the true minimum, so a route that passes must pass this too)."""
    samples = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        samples.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return float(obstacle_map.signed_distance(np.vstack(samples)).min())


def _gate_crossing(points: np.ndarray) -> np.ndarray:
    """Where a south-to-north polyline crosses the grille's plane y = 0."""
    for a, b in itertools.pairwise(points):
        if a[1] <= 0.0 <= b[1] and b[1] != a[1]:
            return a + (0.0 - a[1]) / (b[1] - a[1]) * (b - a)
    raise AssertionError("the route does not cross the grille")


def test_route_passes_the_gate_at_a_clearance_it_fits(grille):
    _, obstacle_map, field = grille
    graph = rg.RouteGraph(field, 0.6)
    assert not graph.line_is_clear(SOUTH, NORTH)  # the straight line hits the grille
    route = graph.route(SOUTH, NORTH)
    assert route is not None
    np.testing.assert_array_equal(route.points_m[0], SOUTH)
    np.testing.assert_array_equal(route.points_m[-1], NORTH)
    crossing = _gate_crossing(route.points_m)
    assert abs(crossing[0]) <= GATE_HALF_WIDTH_M - 0.6 + 1e-9
    assert crossing[2] <= GATE_HEIGHT_M - 0.6 + 1e-9
    assert _min_distance_along(obstacle_map, route.points_m) >= 0.6 - 1e-9
    for a, b in zip(route.points_m[:-1], route.points_m[1:], strict=True):
        assert rg.line_is_clear(obstacle_map, a, b, 0.6)
    assert np.all(field.inside(route.points_m))
    assert route.length_m >= np.linalg.norm(NORTH - SOUTH)


def test_no_route_through_a_gate_narrower_than_twice_the_clearance(grille):
    _, _, field = grille
    graph = rg.RouteGraph(field, 0.85)  # 1.7 m > 1.6 m
    assert graph.route(SOUTH, NORTH) is None
    assert not graph.connected(SOUTH, NORTH)
    assert graph.intermediate_reference(SOUTH, NORTH, 2.0) is None


def test_a_thin_grille_is_not_jumped_at_any_clearance():
    scene, obstacle_map = _scene(_grille_scene(gate=False))
    field = rg.DistanceField(obstacle_map, *_route_box(scene))
    # At 0.05 m, nodes 0.1 m either side of the 0.05 m grille are free (0.075 m away): only the
    # exact edge check keeps the graph from stepping through it.
    for clearance in (0.05, 0.3):
        graph = rg.RouteGraph(field, clearance)
        assert graph.route(SOUTH, NORTH) is None
        assert graph.component_count >= 2
        assert graph.edges_checked > 0


def test_line_checks_are_exact_at_the_gate(grille):
    _, obstacle_map, field = grille
    graph = rg.RouteGraph(field, 0.6)
    through_centre = (np.array([0.0, -1.0, 1.2]), np.array([0.0, 1.0, 1.2]))
    assert graph.line_is_clear(*through_centre, clearance_m=0.79)
    assert not graph.line_is_clear(*through_centre, clearance_m=0.81)
    assert rg.line_is_clear(obstacle_map, *through_centre, 0.79)
    assert not rg.line_is_clear(obstacle_map, *through_centre, 0.81)
    # Grazing the west post's end at 0.3 m (the segment's closest point is exactly 0.3 m away).
    graze = (np.array([-0.5, -1.0, 1.0]), np.array([-0.5, 1.0, 1.0]))
    assert graph.line_is_clear(*graze, clearance_m=0.3 - 1e-6)
    assert not graph.line_is_clear(*graze, clearance_m=0.3 + 1e-6)


def test_passage_clearance_measures_the_gate(grille):
    _, _, field = grille
    graph = rg.RouteGraph(field, 0.6)
    passage = graph.passage_clearance(SOUTH, NORTH)
    assert passage is not None and passage.limited_by == "passage"
    spacing = float(np.max(field.spacing_m))
    assert GATE_HALF_WIDTH_M - spacing / 2 - 0.02 <= passage.clearance_m <= GATE_HALF_WIDTH_M
    assert set(passage.obstacles) == {"grille_west", "grille_east"}
    assert passage.opening_m == pytest.approx(2 * GATE_HALF_WIDTH_M, abs=1e-6)
    assert abs(passage.bottleneck_m[1]) < 0.1 and abs(passage.bottleneck_m[0]) < 0.2
    text = passage.describe(hull_reach_m=0.395)
    assert "1.60 m opening" in text and "r_a_m must be ≤" in text


def test_passage_of_an_off_grid_gate_is_a_close_lower_bound():
    scene, obstacle_map = _scene(_grille_scene(gate_centre_x=0.1))  # nodes at x = 0.0, 0.2
    field = rg.DistanceField(obstacle_map, *_route_box(scene))
    graph = rg.RouteGraph(field, 0.6)
    assert graph.route(SOUTH, NORTH) is not None
    passage = graph.passage_clearance(SOUTH, NORTH)
    spacing = float(np.max(field.spacing_m))
    assert GATE_HALF_WIDTH_M - spacing / 2 - 0.02 <= passage.clearance_m <= GATE_HALF_WIDTH_M
    assert passage.opening_m == pytest.approx(1.6, abs=1e-6)


def test_narrowest_passages_per_leg(grille):
    _, _, field = grille
    graph = rg.RouteGraph(field, 0.6)
    legs = graph.narrowest_passages(np.array([SOUTH, SOUTH + np.array([-1.0, -0.5, 0.0]), NORTH]))
    assert len(legs) == 2
    assert legs[0].limited_by == "ends"  # open floor on the south side
    assert "as wide as its ends allow" in legs[0].describe()
    assert legs[1].limited_by == "passage"
    assert legs[1].clearance_m < legs[0].clearance_m


def _pier_room(pier: ConvexObstacle) -> tuple[ObstacleMap, rg.DistanceField]:
    obstacle_map = ObstacleMap.from_obstacles([pier])
    return obstacle_map, rg.DistanceField(obstacle_map, [-5, -5, 0.5], [5, 5, 3.5])


PIERS = {
    "cylinder": ConvexObstacle(
        "pier", "obstacle_pier", "cylinder", np.array([0.0, 0.0, 2.0]), np.eye(3),
        np.array([0.6, 3.0, 0.0]),
    ),
    "rotated_box": ConvexObstacle(
        "pier", "obstacle_pier", "box", np.array([0.0, 0.0, 2.0]),
        Rotation.from_euler("z", 30, degrees=True).as_matrix(), np.array([0.6, 0.6, 3.0]),
    ),
}  # fmt: skip


@pytest.mark.parametrize("kind", sorted(PIERS))
def test_route_goes_round_a_pier(kind):
    obstacle_map, field = _pier_room(PIERS[kind])
    graph = rg.RouteGraph(field, 0.8)
    start, goal = np.array([-3.0, 0.1, 2.0]), np.array([3.0, -0.1, 2.0])
    assert not graph.line_is_clear(start, goal)
    route = graph.route(start, goal)
    assert route is not None and len(route.points_m) >= 3
    assert _min_distance_along(obstacle_map, route.points_m) >= 0.8 - 1e-9
    # Round the pier, not far from the shortest way (2 tangents and an arc of radius ~1.4 m).
    assert np.linalg.norm(goal - start) < route.length_m < 1.25 * np.linalg.norm(goal - start)
    # The MPC's intermediate reference: a clear point 2 m ahead, off the blocked straight line.
    reference = graph.intermediate_reference(start, goal, 2.0)
    assert np.linalg.norm(reference - start) == pytest.approx(2.0, abs=1e-6)
    assert graph.line_is_clear(start, reference)
    assert abs(reference[1]) > 0.2
    np.testing.assert_allclose(route.point_ahead(start, 2.0), reference)
    np.testing.assert_allclose(graph.intermediate_reference(start, goal, 100.0), goal)


def test_an_end_inside_the_margin_is_refused_unless_relaxed():
    obstacle_map, field = _pier_room(PIERS["cylinder"])
    graph = rg.RouteGraph(field, 0.8)
    start, goal = np.array([-1.0, 0.0, 2.0]), np.array([3.0, 0.5, 2.0])  # start 0.4 m from it
    with pytest.raises(rg.PointNotFreeError) as caught:
        graph.route(start, goal)
    assert caught.value.role == "start" and caught.value.nearest == "pier"
    assert caught.value.distance_m == pytest.approx(0.4)
    route = graph.route(start, goal, relax_ends=True)
    assert route is not None
    # The first leg never goes closer than the start already is; the rest keeps 0.8 m.
    assert _min_distance_along(obstacle_map, route.points_m[:2]) >= 0.4 - graph.tolerance_m
    assert _min_distance_along(obstacle_map, route.points_m[1:]) >= 0.8 - 1e-9
    with pytest.raises(rg.PointNotFreeError, match="outside the route box"):
        graph.route(goal, np.array([0.0, 0.0, 4.5]))
    with pytest.raises(rg.PointNotFreeError):  # inside the pier: never relaxed
        graph.route(np.array([0.1, 0.0, 2.0]), goal, relax_ends=True)
    with pytest.raises(rg.RouteError):
        graph.route(np.array([np.nan, 0.0, 2.0]), goal)


def test_an_enclosed_goal_is_reported_unreachable_at_once():
    walls = [
        ((2.0, -1.0, 0.0), (2.1, 1.0, 4.0)),
        ((3.9, -1.0, 0.0), (4.0, 1.0, 4.0)),
        ((2.0, -1.1, 0.0), (4.0, -1.0, 4.0)),
        ((2.0, 1.0, 0.0), (4.0, 1.1, 4.0)),
    ]  # a closed 2 m x 2 m cell, floor to above the route box
    obstacles = [
        ConvexObstacle(
            f"cell_{k}", "obstacle_cell", "box", (np.array(lo) + hi) / 2, np.eye(3),
            (np.array(hi) - lo) / 2,
        )
        for k, (lo, hi) in enumerate(walls)
    ]  # fmt: skip
    field = rg.DistanceField(ObstacleMap.from_obstacles(obstacles), [-5, -5, 0.5], [5, 5, 3.5])
    graph = rg.RouteGraph(field, 0.4)
    start, inside = np.array([-3.0, 0.0, 2.0]), np.array([3.0, 0.0, 2.0])
    route = graph.route(start, inside)
    assert route is None
    assert not graph.connected(start, inside)
    assert graph.passage_clearance(start, inside) is None


def test_segment_distances_match_dense_sampling():
    rng = np.random.default_rng(7)
    rotation = Rotation.from_euler("xyz", [20, 30, 40], degrees=True).as_matrix()
    centre = np.array([0.3, 0.0, 1.0])
    shapes = {
        "box": (np.array([0.3, 0.6, 0.2]), True),
        "sphere": (np.array([0.5, 0.0, 0.0]), True),
        "capsule": (np.array([0.3, 0.6, 0.0]), True),
        "cylinder": (np.array([0.3, 0.6, 0.0]), False),
        "ellipsoid": (np.array([0.3, 0.6, 0.4]), False),
    }
    t = np.linspace(0.0, 1.0, 1001)
    for kind, (size, exact) in shapes.items():
        obstacle = ConvexObstacle(kind, f"obstacle_{kind}", kind, centre, rotation, size)
        single = ObstacleMap([obstacle])
        obstacles = rg._Obstacles(single)
        a = centre + rng.uniform(-2, 2, (200, 3))
        b = centre + rng.uniform(-2, 2, (200, 3))
        b[:20] = a[:20]  # points
        dense = (
            single.distances((a[:, None] + t[None, :, None] * (b - a)[:, None]).reshape(-1, 3))
            .reshape(len(a), -1)
            .min(axis=1)
        )
        found, is_exact = obstacles.segment_distances(0, a, b)
        assert is_exact == exact
        assert np.all(found <= dense + 1e-9), kind  # never above the true minimum
        if exact:
            hit = np.isfinite(found)
            assert np.all(dense[~hit] <= 1e-3), kind  # -inf only where the segment touches
            np.testing.assert_allclose(found[hit], dense[hit], atol=2e-3)
        for clearance in (0.2, 0.5):
            clear = obstacles.segments_clear(a, b, clearance)
            assert not np.any(clear & (dense < clearance - 1e-9)), kind
            assert not np.any(~clear & (dense > clearance + rg.CHECK_TOLERANCE_M)), kind


def test_field_is_the_capped_exact_distance():
    rotation = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    hull = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0.3]], dtype=float)
    spec = mujoco.MjSpec()
    mesh = spec.add_mesh(name="hull")
    mesh.uservert = hull.ravel().tolist()
    body = spec.worldbody.add_body(name="obstacle_font", pos=[1.0, 1.0, 1.0])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="hull", group=3)
    model = spec.compile()
    obstacles = [
        *ObstacleMap.from_model(model).obstacles,
        ConvexObstacle("ell", "obstacle_ell", "ellipsoid", np.array([-1.0, 0, 1]), rotation,
                       np.array([0.5, 0.3, 0.2])),
        ConvexObstacle("cap", "obstacle_cap", "capsule", np.array([0, -1.5, 1]), rotation,
                       np.array([0.2, 0.4, 0])),
        ConvexObstacle("box", "obstacle_box", "box", np.array([-1.5, 1.5, 1]), rotation,
                       np.array([0.3, 0.2, 0.4])),
        ConvexObstacle("wall", "wall_w", "box", np.array([0, 3.2, 1]), np.eye(3),
                       np.array([3.0, 0.2, 2.0])),
    ]  # fmt: skip
    obstacle_map = ObstacleMap.from_obstacles(obstacles)
    field = rg.DistanceField(obstacle_map, [-3, -3, 0.2], [3, 3, 2.5], cap_m=1.5)
    ix, iy, iz = np.meshgrid(*(np.arange(n) for n in field.shape), indexing="ij")
    flat = np.ravel_multi_index((ix.ravel(), iy.ravel(), iz.ravel()), field.shape)
    reference = np.minimum(obstacle_map.signed_distance(field.node_points(flat)), 1.5)
    np.testing.assert_allclose(field.values.ravel(), reference, atol=1e-12)


def test_determinism_and_the_python_search(grille, monkeypatch):
    _, obstacle_map, field = grille
    first = rg.RouteGraph(field, 0.6)
    again = rg.RouteGraph(rg.DistanceField(obstacle_map, field.low_m, field.high_m), 0.6)
    np.testing.assert_array_equal(first.bits, again.bits)
    np.testing.assert_array_equal(first.labels, again.labels)
    np.testing.assert_array_equal(first.route(SOUTH, NORTH).points_m,
                                  again.route(SOUTH, NORTH).points_m)  # fmt: skip
    compiled = first._grid_path(SOUTH[None], NORTH[None])
    monkeypatch.setenv("LIGHTCREW_ROUTE_KERNEL", "python")
    python = rg.RouteGraph(field, 0.6)
    np.testing.assert_array_equal(python.labels, first.labels)
    fallback = python._grid_path(SOUTH[None], NORTH[None])
    np.testing.assert_array_equal(fallback[0], compiled[0])
    assert fallback[1] == compiled[1]  # the same nodes expanded


def test_cache_in_memory_and_on_disk(grille, tmp_path, monkeypatch):
    scene, obstacle_map, _ = grille
    monkeypatch.setenv("LIGHTCREW_CACHE_DIR", str(tmp_path))
    rg.clear_caches()
    graph = rg.scene_route_graph(scene, obstacle_map, 0.6)
    assert rg.scene_route_graph(scene, obstacle_map, 0.6) is graph
    assert rg.scene_route_graph(scene, obstacle_map, 0.7) is not graph
    names = sorted(p.name for p in tmp_path.glob("route_*.npz"))
    assert len(names) == 3 and names[0].startswith("route_field_")
    rg.clear_caches()
    reloaded = rg.scene_route_graph(scene, obstacle_map, 0.6)
    assert reloaded is not graph
    np.testing.assert_array_equal(reloaded.bits, graph.bits)
    np.testing.assert_array_equal(reloaded.field.values, graph.field.values)
    # A copy of the map with one obstacle moved is another scene.
    moved = ObstacleMap.from_obstacles([
        *obstacle_map.obstacles[:-1],
        ConvexObstacle(**{**vars(obstacle_map.obstacles[-1]),
                          "position_m": obstacle_map.obstacles[-1].position_m + 0.1}),
    ])  # fmt: skip
    assert rg.scene_route_graph(scene, moved, 0.6).field.digest != graph.field.digest
    rg.clear_caches()


def test_bad_arguments_are_refused(grille):
    _, _, field = grille
    with pytest.raises(rg.RouteError, match="cap"):
        rg.RouteGraph(field, 2.9)
    with pytest.raises(rg.RouteError):
        rg.RouteGraph(field, -0.1)
    with pytest.raises(rg.RouteError):
        rg.DistanceField(ObstacleMap.from_obstacles([]), [0, 0, 0], [0, 1, 1])


def test_saint_nicholas_route_round_the_north_west_pier(tmp_path, monkeypatch):
    """The bundled church: a light behind the north-west pier (issue 14) is reached round it."""
    from lightcrew.sim.scene import load_scene

    monkeypatch.setenv("LIGHTCREW_CACHE_DIR", str(tmp_path))
    scene, model = load_scene("saint_nicholas")
    obstacle_map = ObstacleMap.from_model(model)
    graph = rg.scene_route_graph(scene, obstacle_map, 1.0, disk_cache=False)
    start, place = np.array([-6.0, 1.5, 3.0]), np.array([-6.0, 8.0, 3.0])  # pier at (-6, 5)
    assert not graph.line_is_clear(start, place)
    route = graph.route(start, place)
    assert route is not None
    assert _min_distance_along(obstacle_map, route.points_m) >= 1.0 - 1e-9
    assert route.length_m < 1.3 * np.linalg.norm(place - start)
    rg.clear_caches()
