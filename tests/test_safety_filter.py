"""The safety filter below the MPC: limits, exactness of its distances, and a closed loop.

No flights: the closed loop is a pure-NumPy double integrator tracking the filtered setpoint the
way PX4's position and velocity loops do (P on the position error plus feed-forward, then an
acceleration-limited velocity loop), at the setpoint rate of 100 Hz.
"""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from scipy.optimize import minimize

from lightcrew.controllers import safety_filter as sf
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.controllers.safety_filter import (
    InterventionLog,
    SafetyFilter,
    SafetyFilterParams,
)
from lightcrew.controllers.safety_geometry import KERNEL, ObstacleDistances
from lightcrew.sim.setpoints import TrajectorySetpoint

REACH_M = 0.3956  # the bundled x500's rotor-guard bounding sphere (lightcrew.run.assembly)
PARAMS = SafetyFilterParams()
D_MIN = PARAMS.min_clearance_m
GRILLE_X_M = 3.0  # centre plane of the grille, which spans y in [-3, 3], z in [0, 3]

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


def _grille(x_m: float = GRILLE_X_M, thickness_m: float = 0.05) -> ConvexObstacle:
    """A wrought-iron grille as one thin box: 0.05 m thick, 6 m wide, 3 m high."""
    return ConvexObstacle(
        "grille", "obstacle_grille", "box", np.array([x_m, 0.0, 1.5]), np.eye(3),
        np.array([thickness_m / 2.0, 3.0, 1.5]),
    )  # fmt: skip


def _filter(*obstacles: ConvexObstacle, **kwargs) -> SafetyFilter:
    return SafetyFilter(
        ObstacleMap.from_obstacles(list(obstacles or [_grille()])), hull_reach_m=REACH_M, **kwargs
    )


def _x_at_clearance(clearance_m: float) -> float:
    """Body-origin x in front of the grille whose reach sphere is ``clearance_m`` from it."""
    return GRILLE_X_M - 0.025 - REACH_M - clearance_m


def _grille_clearance(p: np.ndarray) -> float:
    """Reach sphere to the grille, computed here (axis-aligned box), not by the filter's kernel."""
    q = np.abs(np.asarray(p) - [GRILLE_X_M, 0.0, 1.5]) - [0.025, 3.0, 1.5]
    outside = np.linalg.norm(np.maximum(q, 0.0))
    return float(outside + min(q.max(), 0.0)) - REACH_M


def _closing_speed(f: SafetyFilter, setpoint: TrajectorySetpoint, position) -> float:
    """+x component of the velocity setpoint the flight controller derives (towards the grille)."""
    return f.commanded_velocity_m_s(setpoint, position)[0]


# --- distances -----------------------------------------------------------------------------------


def test_the_compiled_distance_kernel_is_built_here_and_equals_the_obstacle_map():
    assert KERNEL() is not None  # gcc is a dependency: a missing kernel fails, not skips
    obstacle_map = ObstacleMap.from_model(mujoco.MjModel.from_xml_string(ALL_KINDS_XML))
    distances = ObstacleDistances(obstacle_map)
    assert distances.compiled
    rng = np.random.default_rng(3)
    centres = np.array([o.position_m for o in obstacle_map.obstacles])
    near = centres[rng.integers(0, len(centres), 300)] + rng.normal(0.0, 0.5, (300, 3))
    points = np.vstack([near, rng.uniform([-5, -2, -1.5], [5, 5, 3.5], (200, 3))])
    compared = inside = 0
    for x, y, z in points:
        compiled = distances.near(x, y, z, 1.0)
        reference = distances.near_numpy(x, y, z, 1.0)
        assert [h[0] for h in compiled] == [h[0] for h in reference]
        for a, b in zip(compiled, reference, strict=True):
            np.testing.assert_allclose(a[1:], b[1:], atol=1e-9)
            compared += 1
            inside += a[1] < 0.0
    assert compared > 250 and inside > 40  # every kind, from outside and from inside


# --- the limit -----------------------------------------------------------------------------------


def test_speed_towards_a_thin_grille_falls_to_zero_at_the_margin():
    f = _filter()
    towards = TrajectorySetpoint(velocity_m_s=(1.5, 0.0, 0.0))
    clearances = [3.0, 1.5, 1.0, 0.6, 0.3, 0.2, 0.12, 0.101, D_MIN, 0.09]
    speeds = []
    for clearance in clearances:
        position = (_x_at_clearance(clearance), 0.0, 1.5)
        assert f.clearance_m(position) == pytest.approx(clearance, abs=1e-12)
        result = f.filter(0.0, "uav", position, (0.0, 0.0, 0.0), towards)
        speed = _closing_speed(f, result.setpoint, position)
        expected = min(1.5, PARAMS.allowed_closing_speed_m_s(clearance - D_MIN))
        assert speed == pytest.approx(expected, abs=1e-12)
        speeds.append(speed)
    assert speeds[0] == 1.5 and abs(speeds[-2]) < 1e-12 and speeds[-3] > 0.0  # 0 at d_min
    assert all(a >= b for a, b in itertools.pairwise(speeds))  # monotone
    assert -PARAMS.escape_speed_m_s <= speeds[-1] < 0.0  # inside the margin: moving out
    # Flying at 1.5 m/s already, PX4's delay term asks for more (CP_DELAY): never less braking.
    position = (_x_at_clearance(0.6), 0.0, 1.5)
    moving = f.filter(0.0, "uav", position, (1.5, 0.0, 0.0), towards)
    at_rest = f.filter(0.0, "uav", position, (0.0, 0.0, 0.0), towards)
    assert _closing_speed(f, moving.setpoint, position) < _closing_speed(
        f, at_rest.setpoint, position
    )
    record = moving.intervention
    assert record.near == ("grille",) and record.limits[0].kind == "obstacle"
    assert record.limits[0].clearance_m == pytest.approx(0.6)
    assert record.speed_removed_m_s == pytest.approx(
        1.5 - _closing_speed(f, moving.setpoint, position)
    )


def test_sliding_along_the_grille_keeps_the_tangential_velocity():
    f = _filter()
    position = (_x_at_clearance(0.3), 0.5, 1.5)
    setpoint = TrajectorySetpoint(velocity_m_s=(1.0, 0.8, 0.3), yaw_rad=0.4, yaw_rate_rad_s=0.1)
    result = f.filter(2.0, "uav", position, (1.0, 0.8, 0.3), setpoint)
    vx, vy, vz = result.setpoint.velocity_m_s
    assert (vy, vz) == (0.8, 0.3)  # exactly: only the component towards the grille goes
    assert 0.0 <= vx < 1.0
    assert (result.setpoint.yaw_rad, result.setpoint.yaw_rate_rad_s) == (0.4, 0.1)
    # Beyond the flight controller's 2 m/s: the result is scaled into it as a whole (which also
    # takes it below the limit), and the record still names the limit the command broke.
    fast = TrajectorySetpoint(velocity_m_s=(1.8, 3.0, 0.0))
    result = f.filter(2.0, "uav", position, (0.0, 0.0, 0.0), fast)
    flown = f.commanded_velocity_m_s(result.setpoint, position)
    assert math.hypot(flown[0], flown[1]) == pytest.approx(PARAMS.xy_speed_max_m_s)
    assert flown[0] < PARAMS.allowed_closing_speed_m_s(0.3 - D_MIN)
    assert result.intervention.near == ("grille",)


def test_a_position_setpoint_beyond_the_grille_is_moved_back_along_its_normal():
    f = _filter()
    position = (_x_at_clearance(0.4), 0.2, 1.5)
    # The plan runs through the grille: its point is 1.2 m beyond the UAV, 0.3 m to the side.
    setpoint = TrajectorySetpoint(
        position_m=(position[0] + 1.2, 0.5, 1.6), velocity_m_s=(0.5, 0.3, 0.0),
        acceleration_m_s2=(0.8, 0.0, 0.0),
    )  # fmt: skip
    before = _closing_speed(f, setpoint, position)
    allowed = PARAMS.allowed_closing_speed_m_s(0.4 - D_MIN, 0.5)
    result = f.filter(0.0, "uav", position, (0.5, 0.0, 0.0), setpoint)
    filtered = result.setpoint
    assert before > allowed
    assert _closing_speed(f, filtered, position) == pytest.approx(allowed, abs=1e-12)
    # Only x changed (the grille's normal); the feed-forward's sideways part is the plan's.
    assert filtered.position_m[1:] == setpoint.position_m[1:]
    assert filtered.position_m[0] < setpoint.position_m[0]
    assert filtered.velocity_m_s[1:] == setpoint.velocity_m_s[1:]
    # The P-term gave up its lead first: the feed-forward towards the grille stays the plan's.
    assert filtered.velocity_m_s[0] == pytest.approx(0.5)
    assert result.intervention.position_shift_m == pytest.approx(
        setpoint.position_m[0] - filtered.position_m[0]
    )
    # The acceleration towards the grille became a braking one (the limit's own rate).
    assert filtered.acceleration_m_s2[0] < 0.0
    assert result.intervention.acceleration_removed_m_s2 > 0.8


def test_a_uav_faster_than_its_limit_gets_a_braking_feed_forward_only():
    f = _filter()
    position = (_x_at_clearance(0.15), 0.0, 1.5)
    hold = TrajectorySetpoint(position_m=(position[0] - 0.02, 0.0, 1.5), yaw_rad=0.0)
    assert _closing_speed(f, hold, position) < 0.0  # the hold itself pulls away
    drifting = f.filter(0.0, "uav", position, (0.3, 0.0, 0.0), hold)  # but the UAV still closes
    bound = PARAMS.allowed_closing_speed_m_s(0.05, 0.3)
    assert bound < 0.3
    assert (
        drifting.setpoint.position_m == hold.position_m and drifting.setpoint.velocity_m_s is None
    )
    ax, ay, az = drifting.setpoint.acceleration_m_s2
    slope = 1.0 / math.sqrt(PARAMS.delay_s**2 + 2 * 0.05 / PARAMS.brake_accel_m_s2)
    assert ax == pytest.approx(-slope * 0.3 - (0.3 - bound) / PARAMS.delay_s)
    assert (ay, az) == (0.0, 0.0)
    assert drifting.intervention.speed_removed_m_s == 0.0
    assert drifting.intervention.near == ("grille",)
    # Slow enough: nothing.
    slow = f.filter(0.0, "uav", position, (0.5 * bound, 0.0, 0.0), hold)
    assert slow.setpoint is hold and slow.intervention is None


def test_far_from_everything_the_setpoint_is_returned_unchanged():
    f = _filter()
    setpoint = TrajectorySetpoint(
        position_m=(-3.0, 0.0, 1.5), velocity_m_s=(1.5, 0.0, 0.0), acceleration_m_s2=(0.1, 0, 0)
    )
    far = f.filter(0.0, "uav", (-3.0, 0.0, 1.5), (1.5, 0.0, 0.0), setpoint)
    assert far.setpoint is setpoint and far.intervention is None
    # Near the grille but flying away from it (or slowly towards it): nothing to change either.
    near = (_x_at_clearance(0.3), 0.0, 1.5)
    away = TrajectorySetpoint(velocity_m_s=(-1.0, 0.5, 0.0))
    slow = TrajectorySetpoint(velocity_m_s=(0.1, 0.0, 0.0))
    for s in (away, slow):
        result = f.filter(0.0, "uav", near, (0.0, 0.0, 0.0), s)
        assert result.setpoint is s and result.intervention is None


def test_non_finite_input_raises_a_clear_value_error():
    f = _filter()
    setpoint = TrajectorySetpoint(velocity_m_s=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"uav.*position_m must be finite"):
        f.filter(0.0, "uav", (math.nan, 0.0, 1.5), (0.0, 0.0, 0.0), setpoint)
    with pytest.raises(ValueError, match=r"velocity_m_s must be finite"):
        f.filter(0.0, "uav", (0.0, 0.0, 1.5), (0.0, math.inf, 0.0), setpoint)
    with pytest.raises(ValueError, match=r"teammate key.*position_m must be finite"):
        f.filter(
            0.0, "uav", (0.0, 0.0, 1.5), (0, 0, 0), setpoint, [("key", (math.nan, 0, 0), (0, 0, 0))]
        )
    with pytest.raises(ValueError, match="three numbers"):
        f.filter(0.0, "uav", (0.0, 0.0), (0.0, 0.0, 0.0), setpoint)


def test_two_uavs_closing_head_on_are_both_slowed():
    f = SafetyFilter(None, hull_reach_m=REACH_M)
    states = {
        "key": ((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)),
        "fill": ((1.6, 0.0, 2.0), (-1.0, 0.0, 0.0)),
    }
    setpoints = {
        "key": TrajectorySetpoint(velocity_m_s=(1.0, 0.2, 0.0)),
        "fill": TrajectorySetpoint(velocity_m_s=(-1.0, 0.0, 0.0)),
    }
    results = f.filter_fleet(1.0, states, setpoints)
    clearance = 1.6 - 2 * REACH_M
    excess = clearance - PARAMS.team_min_clearance_m
    share = 0.5 * PARAMS.allowed_closing_speed_m_s(excess, 2.0, pair=True)
    assert 0.0 < share < 1.0
    assert results["key"].setpoint.velocity_m_s == pytest.approx((share, 0.2, 0.0))
    assert results["fill"].setpoint.velocity_m_s == pytest.approx((-share, 0.0, 0.0))
    assert results["key"].intervention.near == ("uav:fill",)
    assert results["fill"].intervention.limits[0].kind == "teammate"
    assert results["fill"].intervention.limits[0].clearance_m == pytest.approx(clearance)
    # Side by side, flying in parallel: no change.
    parallel = {"key": ((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)), "fill": ((0.0, 1.2, 2.0), (1.0, 0, 0))}
    same = {n: TrajectorySetpoint(velocity_m_s=(1.0, 0.0, 0.0)) for n in parallel}
    for name, result in f.filter_fleet(1.0, parallel, same).items():
        assert result.setpoint is same[name]


def test_a_corner_and_a_gate_limit_each_normal_and_keep_the_rest():
    east = ConvexObstacle("east", "wall_east", "box", np.array([3.0, 0, 1.5]), np.eye(3),
                          np.array([0.5, 5.0, 3.0]))  # fmt: skip
    north = ConvexObstacle("north", "wall_north", "box", np.array([0.0, 3.0, 1.5]), np.eye(3),
                           np.array([5.0, 0.5, 3.0]))  # fmt: skip
    f = _filter(east, north)
    p = (2.5 - REACH_M - 0.2, 2.5 - REACH_M - 0.3, 1.5)
    result = f.filter(0.0, "uav", p, (0.0, 0.0, 0.0), TrajectorySetpoint(velocity_m_s=(1, 1, 0.4)))
    vx, vy, vz = result.setpoint.velocity_m_s
    assert vx == pytest.approx(PARAMS.allowed_closing_speed_m_s(0.2 - D_MIN))
    assert vy == pytest.approx(PARAMS.allowed_closing_speed_m_s(0.3 - D_MIN))
    assert vz == 0.4 and set(result.intervention.near) == {"east", "north"}
    # A 1.6 m gate between two posts: flying through its middle is left alone, drifting
    # towards one post is limited on that side only.
    posts = [
        ConvexObstacle(f"post_{s}", "obstacle_gate", "box", np.array([3.0, s * 0.825, 1.5]),
                       np.eye(3), np.array([0.025, 0.025, 1.5]))
        for s in (-1, 1)
    ]  # fmt: skip
    gate = _filter(*posts)
    through = TrajectorySetpoint(velocity_m_s=(1.0, 0.0, 0.0))
    assert gate.filter(0.0, "uav", (3.0, 0.0, 1.5), (1.0, 0, 0), through).setpoint is through
    drift = TrajectorySetpoint(velocity_m_s=(1.0, 0.6, 0.0))
    result = gate.filter(0.0, "uav", (3.0, 0.25, 1.5), (1.0, 0.6, 0.0), drift)
    assert result.intervention.near == ("post_1",)
    assert result.setpoint.velocity_m_s[0] == 1.0 and result.setpoint.velocity_m_s[1] < 0.6


def test_acceleration_only_setpoints_pass_and_contradicting_margins_do_not_raise():
    f = _filter()
    near = (_x_at_clearance(0.2), 0.0, 1.5)
    push = TrajectorySetpoint(acceleration_m_s2=(1.0, 0.0, 0.0))
    assert f.filter(0.0, "uav", near, (1.0, 0.0, 0.0), push).setpoint is push  # documented
    # A 0.9 m slot between two walls, narrower than both margins (2 × (0.3956 + 0.1) m).
    walls = [
        ConvexObstacle(name, "wall_" + name, "box", np.array([0.0, y, 1.5]), np.eye(3),
                       np.array([5.0, 0.5, 3.0]))
        for name, y in (("south", -0.95), ("north", 0.95))
    ]  # fmt: skip
    slot = _filter(*walls)
    result = slot.filter(0.0, "uav", (0.0, 0.1, 1.5), (0, 0, 0), TrajectorySetpoint((0, 0.1, 1.5)))
    assert not result.intervention.feasible
    assert set(result.intervention.near) == {"south", "north"}
    assert "contradict" in result.intervention.detail()
    assert all(math.isfinite(v) for v in result.setpoint.position_m)


def test_the_interior_box_bounds_body_origins():
    f = SafetyFilter(None, hull_reach_m=REACH_M, interior_m=((-5, -5, 0.5), (5, 5, 4.0)))
    down = TrajectorySetpoint(velocity_m_s=(0.5, 0.0, -1.0))
    result = f.filter(0.0, "uav", (0.0, 0.0, 0.7), (0.0, 0.0, -1.0), down)
    assert result.intervention.near == ("interior:z_min",)
    vz = result.setpoint.velocity_m_s[2]
    assert vz == pytest.approx(-PARAMS.allowed_closing_speed_m_s(0.2, 1.0))
    assert result.setpoint.velocity_m_s[0] == 0.5
    with pytest.raises(ValueError, match="min < max"):
        SafetyFilter(None, hull_reach_m=REACH_M, interior_m=((0, 0, 3), (1, 1, 2)))


def test_the_projection_is_the_closest_point_of_the_halfspaces():
    rng = np.random.default_rng(11)
    for _ in range(60):
        m = int(rng.integers(1, 6))
        rows = rng.normal(size=(m, 3))
        rows /= np.linalg.norm(rows, axis=1, keepdims=True)
        bounds = rng.uniform(0.0, 1.0, m)  # every set holds 0, as the filter's do outside margins
        x = rng.normal(0.0, 2.0, 3)
        y, feasible = sf._project(tuple(x), [tuple(r) for r in rows], list(bounds))
        reference = minimize(
            lambda v, x=x: np.sum((v - x) ** 2),
            np.zeros(3),
            jac=lambda v, x=x: 2 * (v - x),
            constraints=[
                {"type": "ineq", "fun": lambda v, b=bounds, r=rows: b - r @ v,
                 "jac": lambda v, r=rows: -r}
            ],
            method="SLSQP",
            options={"ftol": 1e-14},
        ).x  # fmt: skip
        assert feasible and np.all(rows @ np.array(y) <= bounds + 1e-9)
        np.testing.assert_allclose(y, reference, atol=1e-6)


def test_the_filtered_velocity_is_the_closest_safe_one_among_many_obstacles():
    """Random boxes, states and setpoints: the flight controller's velocity setpoint after the
    filter keeps every limit (recomputed here from the map) and is the closest such velocity."""
    rng = np.random.default_rng(5)
    boxes = []
    for k in range(8):
        rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        rotation *= np.sign(np.linalg.det(rotation))
        boxes.append(
            ConvexObstacle(f"box_{k}", f"obstacle_{k}", "box", rng.uniform(-2.5, 2.5, 3),
                           rotation, rng.uniform(0.05, 0.6, 3))
        )  # fmt: skip
    f = _filter(*boxes)
    singles = [ObstacleMap.from_obstacles([b]) for b in boxes]
    checked = changed = 0
    while checked < 40:
        p = rng.uniform(-2.5, 2.5, 3)
        clearances = [float(m.signed_distance(p)[0]) - REACH_M for m in singles]
        if min(clearances) < D_MIN + 0.02 or min(clearances) > 1.0:
            continue
        v = rng.normal(0.0, 0.7, 3)
        target = p + rng.normal(0.0, 0.4, 3)
        setpoint = TrajectorySetpoint(
            position_m=tuple(target), velocity_m_s=tuple(rng.normal(0.0, 0.5, 3) * [1, 1, 0.3])
        )
        command = np.array(f.commanded_velocity_m_s(setpoint, p))
        raw = np.array(setpoint.velocity_m_s) + [0.95, 0.95, 1.0] * (target - p)
        if not np.allclose(command, raw):  # keep to commands inside the FC's speed limits
            continue
        rows, bounds = [], []
        for m, clearance in zip(singles, clearances, strict=True):
            if clearance <= PARAMS.look_ahead_m:
                normal = m.signed_distance_and_gradient(p)[1][0]
                closing = -float(normal @ v)
                rows.append(-normal)
                bounds.append(PARAMS.allowed_closing_speed_m_s(clearance - D_MIN, closing))
        rows, bounds = np.array(rows), np.array(bounds)
        result = f.filter(0.0, "uav", tuple(p), tuple(v), setpoint)
        flown = np.array(f.commanded_velocity_m_s(result.setpoint, p))
        assert np.all(rows @ flown <= bounds + 1e-9)
        closest = minimize(
            lambda w, x=command: np.sum((w - x) ** 2),
            command,
            jac=lambda w, x=command: 2 * (w - x),
            constraints=[
                {"type": "ineq", "fun": lambda w, b=bounds, r=rows: b - r @ w,
                 "jac": lambda w, r=rows: -r}
            ],
            method="SLSQP",
            options={"ftol": 1e-14},
        ).x  # fmt: skip
        if np.hypot(*closest[:2]) < PARAMS.xy_speed_max_m_s and abs(closest[2]) < 1.0:
            np.testing.assert_allclose(flown, closest, atol=1e-6)
        if result.intervention is None:
            assert result.setpoint is setpoint and np.all(rows @ command <= bounds + 1e-9)
        checked += 1
        changed += result.intervention is not None
    assert changed >= 10


def test_the_numpy_distances_give_the_same_filter(monkeypatch):
    monkeypatch.setenv("LIGHTCREW_GEOMETRY_KERNEL", "python")  # the switch of every geometry kernel
    assert not ObstacleDistances(ObstacleMap.from_obstacles([_grille()])).compiled
    monkeypatch.delenv("LIGHTCREW_GEOMETRY_KERNEL")
    obstacle_map = ObstacleMap.from_obstacles([_grille()])
    compiled = SafetyFilter(obstacle_map, hull_reach_m=REACH_M)
    plain = SafetyFilter(ObstacleDistances(obstacle_map, use_kernel=False), hull_reach_m=REACH_M)
    assert compiled.obstacles.compiled and not plain.obstacles.compiled
    setpoint = TrajectorySetpoint(position_m=(3.0, 0.3, 1.5), velocity_m_s=(1.2, 0.1, 0.0))
    for clearance in (1.0, 0.5, 0.2):
        p = (_x_at_clearance(clearance), 0.1, 1.5)
        a = compiled.filter(0.0, "uav", p, (1.0, 0.0, 0.0), setpoint).setpoint
        b = plain.filter(0.0, "uav", p, (1.0, 0.0, 0.0), setpoint).setpoint
        np.testing.assert_allclose(a.position_m, b.position_m, atol=1e-12)
        np.testing.assert_allclose(a.velocity_m_s, b.velocity_m_s, atol=1e-12)


# --- parameters and records ----------------------------------------------------------------------


def test_parameters_are_checked_and_follow_the_flight_controller():
    with pytest.raises(ValueError, match=r"1.0 m is too short: a UAV at its top speed .* 2.021 m"):
        SafetyFilterParams(look_ahead_m=1.0)
    with pytest.raises(
        ValueError, match=r"a pair closing at max_closing_speed_m_s = 4.0 .* 3.300 m"
    ):
        SafetyFilterParams(max_closing_speed_m_s=4.0)
    with pytest.raises(ValueError, match="delay_s must be > 0"):
        SafetyFilterParams(delay_s=0.0)
    with pytest.raises(ValueError, match="brake_accel_m_s2 must be finite"):
        SafetyFilterParams(brake_accel_m_s2=math.nan)
    with pytest.raises(ValueError, match="hull_reach_m"):
        SafetyFilter(None, hull_reach_m=-0.1)
    # Any object with PX4's names (lightcrew.sim.fc_params.FlightControllerParams has them).
    fc = SimpleNamespace(
        mpc_xy_p=1.2, mpc_z_p=1.0, mpc_xy_vel_max=1.5, mpc_z_vel_max_up=1.0, mpc_z_vel_max_dn=0.8
    )
    params = SafetyFilterParams.for_flight_controller(fc, min_clearance_m=0.2)
    assert (params.position_gain_xy_1_s, params.xy_speed_max_m_s) == (1.2, 1.5)
    assert params.min_clearance_m == 0.2 and params.delay_s == PARAMS.delay_s
    # V is the inverse of the stopping distance: stop within s after the delay, braking at a.
    for s in (0.05, 0.4, 2.0):
        assert PARAMS.stopping_distance_m(PARAMS.allowed_closing_speed_m_s(s)) == pytest.approx(s)


def test_the_log_counts_interventions_and_merges_them_into_events():
    f = _filter()
    log = InterventionLog()
    towards = TrajectorySetpoint(velocity_m_s=(1.5, 0.0, 0.0))
    near, far = (_x_at_clearance(0.3), 0.0, 1.5), (-3.0, 0.0, 1.5)
    for k in range(30):  # 0.1 s near the grille, 0.1 s away, 0.1 s near again
        t = 0.01 * k
        position = far if 10 <= k < 20 else near
        log.record(f.filter(t, "key", position, (0.0, 0.0, 0.0), towards).intervention)
    log.record_all(f.filter_fleet(0.3, {"fill": (far, (0, 0, 0))}, {"fill": towards}))
    assert log.counts == {"key": 20}
    assert [(e.uav, e.ticks) for e in log.episodes] == [("key", 10), ("key", 10)]
    events = log.events()
    assert [e["t"] for e in events] == [0.0, 0.2]
    assert set(events[0]) == {"t", "uav", "kind", "detail"} and events[0]["kind"] == "safety_filter"
    assert "grille" in events[0]["detail"] and "0.300 m" in events[0]["detail"]
    summary = log.summary(["key", "fill"])
    assert summary["setpoints_changed"] == {"key": 20, "fill": 0}
    assert summary["episodes"] == {"key": 2, "fill": 0}
    removed = 1.5 - PARAMS.allowed_closing_speed_m_s(0.3 - D_MIN)
    assert summary["max_speed_removed_m_s"]["key"] == pytest.approx(removed, abs=1e-3)
    assert summary["min_clearance_while_active_m"] == {"key": 0.3, "fill": None}


# --- closed loop ---------------------------------------------------------------------------------


def _fly(f, plans, starts, seconds, plant, filtered=True):
    """Fly straight-line plans (start, velocity) from ``starts`` (position, velocity) at 100 Hz.

    The plant tracks the setpoint as PX4 does: v_sp = v_ff + K_p (p_sp − p), clipped to the
    speed limits, then ``plant``: ``"rate"`` moves v towards v_sp at no more than
    ``brake_accel_m_s2`` (the guarantee's weakest plant), ``"px4"`` commands
    a = a_ff + 1.8 (v_sp − v) limited to g·tan 30° and reaches it with a 0.2 s lag (attitude and
    motors). 10 substeps per setpoint; returns the smallest static and pair clearance seen and
    the final states."""
    names = list(plans)
    p = {n: np.array(starts[n][0], float) for n in names}
    v = {n: np.array(starts[n][1], float) for n in names}
    acc = {n: np.zeros(3) for n in names}
    gains = np.array([PARAMS.position_gain_xy_1_s] * 2 + [PARAMS.position_gain_z_1_s])
    lowest, lowest_pair, dt, sub = math.inf, math.inf, 0.01, 10
    for k in range(int(seconds / dt)):
        t = k * dt
        setpoints = {}
        for n in names:
            start, velocity = plans[n]
            setpoints[n] = TrajectorySetpoint(
                position_m=tuple(np.add(start, np.multiply(velocity, t))),
                velocity_m_s=tuple(velocity), acceleration_m_s2=(0.0, 0.0, 0.0),
            )  # fmt: skip
        if filtered:
            states = {n: (tuple(p[n]), tuple(v[n])) for n in names}
            setpoints = {n: r.setpoint for n, r in f.filter_fleet(t, states, setpoints).items()}
        commands = {}
        for n in names:
            s = setpoints[n]
            v_sp = np.array(s.velocity_m_s or (0.0, 0.0, 0.0)) + gains * (
                np.array(s.position_m) - p[n]
            )
            h = math.hypot(v_sp[0], v_sp[1])
            if h > PARAMS.xy_speed_max_m_s:
                v_sp[:2] *= PARAMS.xy_speed_max_m_s / h
            v_sp[2] = np.clip(v_sp[2], -PARAMS.z_speed_max_down_m_s, PARAMS.z_speed_max_up_m_s)
            a_cmd = np.array(s.acceleration_m_s2 or (0.0, 0.0, 0.0)) + 1.8 * (v_sp - v[n])
            limit = 9.81 * math.tan(math.radians(30.0))
            if np.linalg.norm(a_cmd) > limit:
                a_cmd *= limit / np.linalg.norm(a_cmd)
            commands[n] = (v_sp, a_cmd)
        h = dt / sub
        for _ in range(sub):
            for n in names:
                v_sp, a_cmd = commands[n]
                if plant == "rate":
                    error = v_sp - v[n]
                    norm = np.linalg.norm(error)
                    cap = PARAMS.brake_accel_m_s2 * h
                    acc[n] = error / h if norm <= cap else error / norm * PARAMS.brake_accel_m_s2
                else:
                    acc[n] = acc[n] + (a_cmd - acc[n]) * (1.0 - math.exp(-h / 0.2))
                p[n] = p[n] + v[n] * h + 0.5 * acc[n] * h * h
                v[n] = v[n] + acc[n] * h
                lowest = min(lowest, _grille_clearance(p[n]) if f.obstacles.count else math.inf)
            if len(names) == 2:
                lowest_pair = min(
                    lowest_pair, np.linalg.norm(p[names[0]] - p[names[1]]) - 2 * REACH_M
                )
    return lowest, lowest_pair, p, v


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["rate", "px4"])
@pytest.mark.parametrize(
    ("start", "velocity"),
    [((0.0, 0.0, 1.5), (1.5, 0.0, 0.0)),  # straight at the grille at 1.5 m/s
     ((0.0, -2.0, 1.5), (1.3, 0.75, 0.0)),  # 30° off its normal: slides along it
     ((-1.0, 0.0, 2.5), (1.9, 0.0, -0.5))],  # fast and descending
)  # fmt: skip
def test_closed_loop_a_plan_through_the_grille_never_undercuts_the_margin(plant, start, velocity):
    f = _filter()
    lowest, _, p, v = _fly(f, {"uav": (start, velocity)}, {"uav": (start, velocity)}, 5.0, plant)
    assert lowest >= D_MIN - 1e-9  # the hull clearance: reach sphere to the grille
    assert f.clearance_m(tuple(p["uav"])) < D_MIN + 0.03  # and it got there: it did not stop far
    assert p["uav"][0] < GRILLE_X_M  # still on this side
    if velocity[1]:
        assert p["uav"][1] > 1.5 and v["uav"][1] > 0.5  # slid along the grille
    unfiltered, *_ = _fly(
        f, {"uav": (start, velocity)}, {"uav": (start, velocity)}, 5.0, plant, False
    )
    assert unfiltered < -0.3  # the plan itself goes through the grille


@pytest.mark.slow
@pytest.mark.parametrize("clearance_m", [0.12, 0.15, 0.3])
def test_closed_loop_a_hold_drifting_towards_the_grille_is_braked_in_time(clearance_m):
    """A UAV that arrives no faster than V(s) but whose velocity loop brakes slowly (PX4-like
    plant: velocity P 1.8 1/s, 0.2 s lag) under a position hold: the P-loop alone overshoots
    the margin, the filter's braking feed-forward does not."""
    f = _filter()
    x0 = _x_at_clearance(clearance_m)
    u0 = PARAMS.allowed_closing_speed_m_s(clearance_m - D_MIN)
    hold = {"uav": ((x0, 0.0, 1.5), (0.0, 0.0, 0.0))}
    start = {"uav": ((x0, 0.0, 1.5), (u0, 0.0, 0.0))}
    lowest, *_ = _fly(f, hold, start, 3.0, "px4")
    assert lowest >= D_MIN - 1e-9
    unfiltered, *_ = _fly(f, hold, start, 3.0, "px4", filtered=False)
    assert unfiltered < D_MIN


@pytest.mark.parametrize("plant", ["rate", "px4"])
@pytest.mark.parametrize("offset_m", [0.0, 0.1])
def test_closed_loop_two_uavs_head_on_keep_their_team_margin(plant, offset_m):
    f = SafetyFilter(None, hull_reach_m=REACH_M)
    plans = {
        "key": ((0.0, 0.0, 2.0), (1.5, 0.0, 0.0)),
        "fill": ((8.0, offset_m, 2.0), (-1.5, 0, 0)),
    }
    _, lowest_pair, p, _ = _fly(f, plans, plans, 8.0, plant)
    assert lowest_pair >= PARAMS.team_min_clearance_m - 1e-9
    if offset_m == 0.0:  # exactly head-on: both stop, at the margin
        assert lowest_pair < PARAMS.team_min_clearance_m + 0.03
        assert p["key"][0] < p["fill"][0]
    else:  # 0.1 m off a collision course: each slides round the other (tangents are kept)
        assert p["key"][0] > p["fill"][0] + 1.0
