"""The MPC's obstacle slots: rounded boxes are lower bounds of the exact map distances."""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np

from lightcrew.controllers.mpc_obstacles import (
    ObstacleSlots,
    rounded_box_distance_sx,
    rounded_box_distances,
)
from lightcrew.controllers.obstacle_map import ObstacleMap

ALL_KINDS_XML = """
<mujoco>
  <asset>
    <mesh name="hull" vertex="0 0 0  1 0 0  0 1 0  0 0 1  1 1 0.3  0.2 0.8 1.1  0.5 0.5 -0.3"/>
  </asset>
  <worldbody>
    <body name="obstacle_box" pos="0 0 1" euler="10 20 30">
      <geom type="box" size="0.5 0.3 0.7" group="3"/></body>
    <body name="obstacle_cylinder" pos="3 0 1" euler="40 -20 10">
      <geom type="cylinder" size="0.4 0.9" group="3"/></body>
    <body name="obstacle_capsule" pos="0 3 1" euler="-30 20 70">
      <geom type="capsule" size="0.3 0.6" group="3"/></body>
    <body name="obstacle_ellipsoid" pos="3 3 1" euler="15 25 -40">
      <geom type="ellipsoid" size="0.8 0.5 0.3" group="3"/></body>
    <body name="wall_sphere" pos="-3 0 1"><geom type="sphere" size="0.6" group="3"/></body>
    <body name="ooi_hull" pos="-3 3 1" euler="5 45 30">
      <geom type="mesh" mesh="hull" group="3"/></body>
  </worldbody>
</mujoco>
"""


def _slots() -> ObstacleSlots:
    return ObstacleSlots(ObstacleMap.from_model(mujoco.MjModel.from_xml_string(ALL_KINDS_XML)))


def test_rounded_boxes_never_overestimate_the_distance_and_are_exact_for_primitives():
    slots = _slots()
    rng = np.random.default_rng(7)
    points = rng.uniform([-5, -2, -1.5], [5, 5, 3.5], (4000, 3))
    bound = slots.bound_distances(points)
    exact = slots.map.distances(points)
    assert np.all(bound <= exact + 1e-6)
    kinds = [o.kind for o in slots.map.obstacles]
    for column, kind in enumerate(kinds):
        if kind in ("box", "sphere", "capsule"):
            np.testing.assert_allclose(bound[:, column], exact[:, column], atol=1e-5)
    # The bound is useful, not trivially small (cylinder caps, ellipsoid and hull boxes).
    gap = exact - bound
    assert np.median(gap) < 0.05 and gap.max() < 1.0


def test_casadi_and_numpy_forms_agree_and_slots_pick_the_nearest():
    slots = _slots()
    p, slot = ca.SX.sym("p", 3), ca.SX.sym("s", 16)
    function = ca.Function("d", [p, slot], [rounded_box_distance_sx(p, slot)])
    points = np.random.default_rng(8).uniform(-4, 4, (20, 3))
    numpy_values = rounded_box_distances(points, slots.boxes)
    for i, point in enumerate(points):
        for j, box in enumerate(slots.boxes):
            assert (
                float(function(point, box)) == np.float64(numpy_values[i, j]).item()
                or abs(float(function(point, box)) - numpy_values[i, j]) < 1e-12
            )
    chosen, indices = slots.nearest(np.array([[3.0, 0.0, 1.0]]), 2)
    assert indices[0] == [o.body for o in slots.map.obstacles].index("obstacle_cylinder")
    assert chosen.shape == (2, 16)
    padded, _ = slots.nearest(np.zeros((1, 3)), 10)
    assert np.all(padded[6:, 0] > 1e3)  # empty slots far away
    # exact_clearance skips guaranteed obstacles and stops early above the threshold.
    near_cylinder = np.array([[3.0, 0.0, 2.5]])
    full = slots.exact_clearance(near_cylinder)
    assert full == slots.map.signed_distance(near_cylinder).min()
    assert slots.exact_clearance(near_cylinder, skip=indices[:1]) > full


def test_batched_clearances_equal_the_per_point_distances():
    slots = _slots()
    rng = np.random.default_rng(9)
    points = rng.uniform(-4, 4, (3, 9, 3))
    batched = slots.clearances(points)
    assert batched.shape == (3, len(slots.boxes))
    for batch, values in zip(points, batched, strict=True):
        expected = rounded_box_distances(batch, slots.boxes).min(axis=0)
        np.testing.assert_allclose(values, expected, atol=1e-12)
        assert np.array_equal(slots.nearest(batch, 3)[1], np.argsort(expected)[:3])
    many = slots.nearest_many(points, 3)
    for (chosen, indices), batch in zip(many, points, strict=True):
        single_chosen, single_indices = slots.nearest(batch, 3)
        assert np.array_equal(indices, single_indices) and np.array_equal(chosen, single_chosen)
    empty = ObstacleSlots(ObstacleMap.from_obstacles([]))
    assert empty.clearances(points[0]).shape == (0,)
    assert empty.nearest(points[0], 2)[1].size == 0
