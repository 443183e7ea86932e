"""The MPC's obstacle slots: rounded boxes are lower bounds of the exact map distances."""

from __future__ import annotations

import copy
import logging

import casadi as ca
import mujoco
import numpy as np
import pytest

from lightcrew import native
from lightcrew.controllers import mpc_obstacles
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


# --- the compiled clearance kernel -------------------------------------------------------------


def _many_obstacles_xml(count: int, seed: int) -> str:
    """``count`` randomly placed and turned boxes, spheres and capsules."""
    rng = np.random.default_rng(seed)
    bodies = []
    for i in range(count):
        x, y, z = rng.uniform(-20, 20, 3)
        a, b, c = rng.uniform(-90, 90, 3)
        kind = ("box", "sphere", "capsule")[i % 3]
        size = {"box": "0.5 0.2 1.3", "sphere": "0.4", "capsule": "0.3 0.8"}[kind]
        bodies.append(
            f'<body name="obstacle_{i}" pos="{x} {y} {z}" euler="{a} {b} {c}">'
            f'<geom type="{kind}" size="{size}" group="3"/></body>'
        )
    return f"<mujoco><worldbody>{''.join(bodies)}</worldbody></mujoco>"


def _points_near(slots: ObstacleSlots, shape: tuple[int, ...], seed: int) -> np.ndarray:
    """Points (shape + (3,)): half near box centres (many inside), half spread over the map."""
    rng = np.random.default_rng(seed)
    centres = slots.boxes[rng.integers(0, len(slots.boxes), shape), 0:3]
    spread = rng.uniform(-6, 6, (*shape, 3))
    near = centres + rng.normal(0.0, 0.3, (*shape, 3))
    return np.where(rng.random((*shape, 1)) < 0.5, near, spread)


def test_the_compiled_clearance_kernel_is_built_here() -> None:
    # gcc is a dependency (the MPC compiles with it too): a missing kernel fails, not skips.
    assert mpc_obstacles.clearance_kernel() is not None
    assert _slots()._kernel is not None


def test_the_kernel_equals_the_numpy_form_single_batched_and_on_a_large_map():
    small = _slots()
    large_model = mujoco.MjModel.from_xml_string(_many_obstacles_xml(300, seed=3))
    large = ObstacleSlots(ObstacleMap.from_model(large_model))  # the kernel does not chunk
    assert len(large.boxes) == 300
    for slots in (small, large):
        for seed, shape in enumerate([(8,), (1,), (7, 9), (2, 3, 5)]):
            points = _points_near(slots, shape, seed)
            kernel, reference = slots.clearances(points), slots.clearances_numpy(points)
            assert kernel.shape == (*shape[:-1], len(slots.boxes))
            np.testing.assert_allclose(kernel, reference, rtol=0, atol=1e-12)
            # Some points lie inside a box: the kernel's inside branch is exercised.
            if slots is large and shape == (7, 9):
                assert np.any(reference < 0.0)
    # Non-contiguous, read-only and integer inputs give the same values as their copies.
    points = _points_near(small, (6, 4), seed=11)
    transposed = np.ascontiguousarray(points.transpose(1, 0, 2)).transpose(1, 0, 2)
    assert not transposed.flags.c_contiguous
    frozen = points.copy()
    frozen.flags.writeable = False
    expected = small.clearances_numpy(points)
    np.testing.assert_allclose(small.clearances(transposed), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(small.clearances(frozen), expected, rtol=0, atol=1e-12)
    whole = np.rint(points).astype(int)
    np.testing.assert_allclose(
        small.clearances(whole), small.clearances_numpy(whole), rtol=0, atol=1e-12
    )
    # The result is a fresh array each call (exact_clearance writes into it).
    first = small.clearances(points)
    first[:] = 0.0
    np.testing.assert_allclose(small.clearances(points), expected, rtol=0, atol=1e-12)


def test_the_kernel_propagates_nan_like_numpy():
    slots = _slots()
    points = _points_near(slots, (3, 4), seed=5)
    points[1, 2, 0] = np.nan
    kernel, reference = slots.clearances(points), slots.clearances_numpy(points)
    assert np.array_equal(np.isnan(kernel), np.isnan(reference))
    assert np.all(np.isnan(kernel[1])) and not np.any(np.isnan(kernel[[0, 2]]))


def test_the_numpy_fallback_gives_the_same_values(monkeypatch):
    compiled = _slots()
    points = _points_near(compiled, (7, 9), seed=2)
    monkeypatch.setenv("LIGHTCREW_GEOMETRY_KERNEL", "python")
    assert mpc_obstacles.clearance_kernel() is None
    fallback = _slots()
    assert fallback._kernel is None
    np.testing.assert_allclose(
        fallback.clearances(points), compiled.clearances(points), rtol=0, atol=1e-12
    )
    monkeypatch.delenv("LIGHTCREW_GEOMETRY_KERNEL")
    monkeypatch.setattr(mpc_obstacles, "clearance_kernel", lambda: None)
    getter_off = _slots()
    assert getter_off._kernel is None
    np.testing.assert_allclose(
        getter_off.clearances(points[0]), compiled.clearances(points[0]), rtol=0, atol=1e-12
    )


def _unloaded_kernel(monkeypatch) -> None:
    """This test's own copy of the kernel loader, not yet built or loaded (restored after)."""
    kernel = copy.copy(mpc_obstacles._CLEARANCES)
    kernel.forget()
    monkeypatch.setattr(mpc_obstacles, "_CLEARANCES", kernel)


def test_without_a_compiler_one_warning_then_numpy(monkeypatch, tmp_path, caplog):
    _unloaded_kernel(monkeypatch)
    monkeypatch.setattr(native, "COMPILER", "no-such-compiler-lightcrew")
    monkeypatch.setenv("LIGHTCREW_CACHE_DIR", str(tmp_path))
    with caplog.at_level(logging.WARNING, logger=mpc_obstacles.__name__):
        assert mpc_obstacles.clearance_kernel() is None
        assert mpc_obstacles.clearance_kernel() is None
    warnings = [r for r in caplog.records if "NumPy" in r.getMessage()]
    assert len(warnings) == 1 and "no-such-compiler-lightcrew" in warnings[0].getMessage()
    slots = _slots()
    points = _points_near(slots, (8,), seed=4)
    np.testing.assert_array_equal(slots.clearances(points), slots.clearances_numpy(points))


def test_native_builds_into_the_cache_and_reports_gcc_errors(monkeypatch, tmp_path):
    monkeypatch.setenv("LIGHTCREW_CACHE_DIR", str(tmp_path))
    _unloaded_kernel(monkeypatch)
    assert mpc_obstacles.clearance_kernel() is not None  # a cold build in an empty cache
    built = list(tmp_path.glob("clearances_*.so"))
    assert len(built) == 1
    assert (
        native.build_library(
            "clearances", mpc_obstacles.KERNEL_SOURCE, mpc_obstacles.KERNEL_FLAGS, "geometry"
        )
        == built[0]
    )
    with pytest.raises(RuntimeError, match="error"):
        native.build_library("broken", "int f(void) { return }", ("-shared", "-fPIC"), "x")
    assert not list(tmp_path.glob("broken_*.so"))


def test_the_kernel_on_an_empty_map():
    empty = ObstacleSlots(ObstacleMap.from_obstacles([]))
    assert empty.clearances(np.zeros((8, 3))).shape == (0,)
    assert empty.clearances(np.zeros((7, 9, 3))).shape == (7, 0)
    assert empty.nearest_many(np.zeros((2, 9, 3)), 3)[1][1].size == 0
    assert empty.exact_clearance(np.zeros((8, 3))) == np.inf
