"""The controllers' obstacle map: exact signed distances, gradients and the CasADi form."""

from __future__ import annotations

import casadi
import mujoco
import numpy as np
import pytest

from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.sim.scene import load_scene

PROBE_RADIUS_M = 1e-5

ALL_KINDS_XML = """
<mujoco>
  <asset>
    <mesh name="hull" vertex="0 0 0  1 0 0  0 1 0  0 0 1  1 1 0.3  0.2 0.8 1.1  0.5 0.5 -0.3"/>
  </asset>
  <worldbody>
    <body name="obstacle_box" pos="0 0 1" euler="10 20 30">
      <geom name="box" type="box" size="0.5 0.3 0.7" group="3"/>
    </body>
    <body name="obstacle_cylinder" pos="3 0 1" euler="40 -20 10">
      <geom name="cylinder" type="cylinder" size="0.4 0.9" group="3"/>
    </body>
    <body name="obstacle_capsule" pos="0 3 1" euler="-30 20 70">
      <geom name="capsule" type="capsule" size="0.3 0.6" group="3"/>
    </body>
    <body name="obstacle_ellipsoid" pos="3 3 1" euler="15 25 -40">
      <geom name="ellipsoid" type="ellipsoid" size="0.8 0.5 0.3" group="3"/>
    </body>
    <body name="wall_sphere" pos="-3 0 1">
      <geom name="sphere" type="sphere" size="0.6" group="3"/>
    </body>
    <body name="ooi_hull" pos="-3 3 1" euler="5 45 30">
      <geom name="hull" type="mesh" mesh="hull" group="3"/>
      <geom type="box" size="0.1 0.1 0.1" pos="0 0 1.6" group="3"/>
      <geom name="hull_visual" type="sphere" size="2" group="2" contype="0" conaffinity="0"/>
    </body>
    <body name="decor"><geom name="decor" type="box" size="1 1 1" pos="0 -4 0" group="3"/></body>
  </worldbody>
</mujoco>
"""


def _with_probe(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, int]:
    body = spec.worldbody.add_body(name="probe", mocap=True)
    body.add_geom(
        name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[PROBE_RADIUS_M, 0, 0],
        contype=0, conaffinity=0,
    )  # fmt: skip
    model = spec.compile()
    return model, model.geom("probe").id


def _mujoco_distances(model: mujoco.MjModel, probe: int, geom_ids, points) -> np.ndarray:
    """Reference: mj_geomDistance between each geom and a tiny sphere at each point."""
    data = mujoco.MjData(model)
    out = np.empty((len(points), len(geom_ids)))
    for i, point in enumerate(points):
        data.mocap_pos[0] = point
        mujoco.mj_kinematics(model, data)
        for j, geom_id in enumerate(geom_ids):
            out[i, j] = mujoco.mj_geomDistance(model, data, geom_id, probe, 100.0, None)
    return out + PROBE_RADIUS_M


def _scale(obstacle: ConvexObstacle) -> float:
    """A sampling radius about an obstacle's centre reaching inside and just outside it, m."""
    return 0.4 if obstacle.kind == "mesh" else 0.6 * float(np.max(obstacle.size_m))


@pytest.fixture(scope="module")
def all_kinds():
    spec = mujoco.MjSpec.from_string(ALL_KINDS_XML)
    model, probe = _with_probe(spec)
    return ObstacleMap.from_model(model), model, probe


def test_from_model_reads_group3_geoms_of_marked_bodies_only(all_kinds):
    obstacle_map, _, _ = all_kinds
    assert obstacle_map.names == (
        "box", "cylinder", "capsule", "ellipsoid", "sphere", "hull", "ooi_hull#0",
    )  # fmt: skip
    assert [o.kind for o in obstacle_map.obstacles] == [
        "box", "cylinder", "capsule", "ellipsoid", "sphere", "mesh", "box",
    ]  # fmt: skip
    assert obstacle_map.obstacles[5].body == "ooi_hull"
    assert obstacle_map.obstacles[5].hull_halfspaces.shape[1] == 4


def test_distances_match_mj_geom_distance_on_random_points(all_kinds):
    obstacle_map, model, probe = all_kinds
    rng = np.random.default_rng(7)
    points = rng.uniform([-4.5, -1.5, -0.5], [4.5, 4.5, 2.8], size=(600, 3))
    # Add points near and inside every obstacle, where errors would show.
    near = np.concatenate(
        [o.position_m + rng.normal(0, _scale(o), (60, 3)) for o in obstacle_map.obstacles]
    )
    points = np.concatenate([points, near])
    ours = obstacle_map.distances(points)
    reference = _mujoco_distances(model, probe, [o.geom_id for o in obstacle_map.obstacles], points)
    assert (ours < 0).sum(axis=0).min() >= 5, "every obstacle must be tested from inside too"
    np.testing.assert_allclose(ours, reference, atol=1e-3, rtol=0)
    np.testing.assert_allclose(
        obstacle_map.signed_distance(points), reference.min(axis=1), atol=1e-3
    )


def test_analytic_values_inside_and_outside():
    identity = np.eye(3)
    shapes = [
        ("box", [0.0, 0, 0], [1.0, 2.0, 3.0]),
        ("cylinder", [10.0, 0, 0], [1.0, 2.0, 0]),
        ("capsule", [20.0, 0, 0], [0.5, 1.0, 0]),
        ("ellipsoid", [30.0, 0, 0], [1.0, 2.0, 3.0]),
    ]
    obstacles = [
        ConvexObstacle(kind, f"obstacle_{kind}", kind, np.array(pos), identity, np.array(size))
        for kind, pos, size in shapes
    ]
    obstacle_map = ObstacleMap.from_obstacles(obstacles)
    d = obstacle_map.distances(
        np.array([[0, 0, 0], [2, 3, 0], [10, 0, 5], [20, 0, 1.25], [30, 0, 0]])
    )
    assert d[0, 0] == pytest.approx(-1.0)  # box centre: minus the smallest half extent
    assert d[1, 0] == pytest.approx(np.sqrt(2.0))  # beyond a vertical edge
    assert d[2, 1] == pytest.approx(3.0)  # above the cylinder cap
    assert d[3, 2] == pytest.approx(-0.25)  # inside the capsule's upper half-sphere
    assert d[4, 3] == pytest.approx(-1.0)  # ellipsoid centre: minus the shortest semi-axis


def test_casadi_form_matches_numpy(all_kinds):
    obstacle_map, _, _ = all_kinds
    p = casadi.SX.sym("p", 3)
    function = casadi.Function("distances", [p], [obstacle_map.casadi_distances(p)])
    rng = np.random.default_rng(3)
    points = np.concatenate(
        [rng.uniform([-4.5, -1.5, -0.5], [4.5, 4.5, 2.8], size=(80, 3))]
        + [o.position_m + rng.normal(0, _scale(o), (10, 3)) for o in obstacle_map.obstacles]
    )
    symbolic = np.array([np.asarray(function(point)).ravel() for point in points])
    np.testing.assert_allclose(symbolic, obstacle_map.distances(points), atol=1e-9)
    jacobian = casadi.Function(
        "jacobian", [p], [casadi.jacobian(obstacle_map.casadi_distances(p), p)]
    )
    assert np.all(np.isfinite(np.asarray(jacobian(points[0]))))


def test_gradient_is_unit_and_matches_finite_differences(all_kinds):
    obstacle_map, _, _ = all_kinds
    rng = np.random.default_rng(5)
    points = np.concatenate(
        [o.position_m + rng.normal(0, _scale(o), (40, 3)) for o in obstacle_map.obstacles]
    )
    distance, gradient = obstacle_map.signed_distance_and_gradient(points)
    np.testing.assert_allclose(distance, obstacle_map.signed_distance(points))
    np.testing.assert_allclose(np.linalg.norm(gradient, axis=1), 1.0, atol=1e-9)
    h = 1e-6
    sdf = obstacle_map.signed_distance
    numeric = np.stack(
        [(sdf(points + h * e) - sdf(points - h * e)) / (2 * h) for e in np.eye(3)], 1
    )
    # Away from medial surfaces (kinks) the two agree; kinks are a measure-zero set.
    agree = np.linalg.norm(numeric - gradient, axis=1) < 1e-4
    assert agree.mean() > 0.97


def test_perturbed_moves_each_body_rigidly_and_is_seeded(all_kinds):
    obstacle_map, _, _ = all_kinds
    a = obstacle_map.perturbed(np.random.default_rng(1), 0.05)
    b = obstacle_map.perturbed(np.random.default_rng(1), 0.05)
    shifts = np.array(
        [
            o.position_m - p.position_m
            for o, p in zip(a.obstacles, obstacle_map.obstacles, strict=True)
        ]
    )
    np.testing.assert_array_equal(
        shifts,
        [
            o.position_m - p.position_m
            for o, p in zip(b.obstacles, obstacle_map.obstacles, strict=True)
        ],
    )
    assert np.all(np.linalg.norm(shifts, axis=1) > 0)
    np.testing.assert_allclose(shifts[5], shifts[6])  # the two geoms of ooi_hull move together
    assert not np.allclose(shifts[0], shifts[1])
    np.testing.assert_array_equal(
        obstacle_map.perturbed(np.random.default_rng(2), 0.0).distances(np.zeros((1, 3))),
        obstacle_map.distances(np.zeros((1, 3))),
    )


def test_non_convex_group3_geom_is_refused():
    xml = """<mujoco><worldbody><body name="obstacle_x">
      <geom type="plane" size="1 1 1" group="3"/></body></worldbody></mujoco>"""
    with pytest.raises(ValueError, match="not convex"):
        ObstacleMap.from_model(mujoco.MjModel.from_xml_string(xml))


def test_saint_nicholas_map_matches_mj_geom_distance():
    info, model = load_scene("saint_nicholas")
    obstacle_map = ObstacleMap.from_model(model)
    bodies = {o.body for o in obstacle_map.obstacles}
    assert bodies == set(info.walls) | set(info.obstacles) | {o.body for o in info.oois}
    spec = mujoco.MjSpec.from_file(str(info.path))
    probed, probe = _with_probe(spec)
    rng = np.random.default_rng(11)
    points = rng.uniform(info.interior_min_m - 1.0, info.interior_max_m + 1.0, size=(150, 3))
    ours = obstacle_map.distances(points)
    reference = _mujoco_distances(
        probed, probe, [o.geom_id for o in obstacle_map.obstacles], points
    )
    np.testing.assert_allclose(ours, reference, atol=1e-3, rtol=0)
