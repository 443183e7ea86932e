"""Each MPC cost term and constraint against hand-computed values on tiny (N = 2) problems."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from lightcrew.controllers.avoidance import avoidance, avoidance_paper, avoidance_residual
from lightcrew.controllers.mpc_obstacles import ObstacleSlots
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.controllers.problems import (
    FAR_AWAY_M,
    camera_heading_problem,
    follower_position_problem,
    heading_problem,
    leader_position_problem,
)
from lightcrew.controllers.view_pyramid import half_angles_rad, signed_distance

SPHERE = ConvexObstacle(
    name="ball", body="obstacle_ball", kind="sphere", position_m=np.array([0.5, -2.0, 1.5]),
    rotation=np.eye(3), size_m=np.array([0.5, 0.0, 0.0]), hull_halfspaces=None,
)  # fmt: skip
SLOTS = ObstacleSlots(ObstacleMap.from_obstacles([SPHERE])).nearest(np.zeros((1, 3)), 1)[0]
# Inputs v = 1, w = 0, K = 0 from (0, 0, 1.5) heading +x, Δt = 0.5: p(1) = (0.5, 0, 1.5),
# p(2) = (1, 0, 1.5).
X_STRAIGHT = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])


def _evaluate(problem, x, values: dict) -> tuple[dict[str, float], np.ndarray]:
    p = np.zeros(problem.layout.size)
    for name, value in values.items():
        problem.layout.pack(p, name, value)
    function = ca.Function(
        "f", [problem.x, problem.p], [problem.term_costs(), problem.constraints()]
    )
    terms, g = function(x, p)
    return dict(zip(problem.term_names, terms.full().ravel(), strict=True)), g.full().ravel()


def _barrier(d, r_s=2.0, r_a=1.0):
    return ((d - r_s) / (d - r_a)) ** 2 if d < r_s else 0.0


LEADER_VALUES = {
    "pose0": [0, 0, 1.5, 0], "u_prev": [0.5, 0.2, 0.1], "step_s": 0.5, "obstacles": SLOTS,
    "others": [[0.5, 1.5, 1.5], [FAR_AWAY_M] * 3],
    "expert_path": [[0.5, 1.0, 1.5], [1.0, 0.0, 3.5]], "ooi_target": [[0.5, 3.0, 1.5]] * 2,
    "alpha": 1.5, "beta1": 0.2, "beta2": 0.2, "beta3": 0.2, "gamma": 0.2, "delta": 0.01,
    "epsilon": 0.1, "epsilon_excess_share": 0.0, "r_s": 2.0, "r_a": 1.0,
    "z_min": 1.0, "z_max": 2.0, "accel_max": 1.0, "lateral_accel_max": 0.4,
}  # fmt: skip


def test_leader_terms_match_hand_values():
    problem = leader_position_problem(2, 1, 1)
    terms, g = _evaluate(problem, X_STRAIGHT, LEADER_VALUES)
    n = 2
    assert terms["path"] == pytest.approx(1.5 / n * (1.0 + 4.0))
    assert terms["smooth_speed"] == pytest.approx(0.2 / n * 0.5**2)
    assert terms["smooth_ascent"] == pytest.approx(0.2 / n * 0.2**2)
    assert terms["smooth_curvature"] == pytest.approx(0.2 / n * 0.1**2)
    d_team = [1.5, math.hypot(0.5, 1.5)]
    assert terms["team"] == pytest.approx(0.2 / n * (_barrier(d_team[0]) + _barrier(d_team[1])))
    d_obstacle = [1.5, math.hypot(0.5, 2.0) - 0.5]
    expected_obstacles = 0.01 / n * (1 * _barrier(d_obstacle[0]) + 2 * _barrier(d_obstacle[1]))
    assert terms["obstacles"] == pytest.approx(expected_obstacles)
    assert terms["ooi_side"] == pytest.approx(0.1 / n * (9.0 + 9.25))
    names = np.array(problem.constraint_names)
    np.testing.assert_allclose(
        g[(names == "obstacles") | (names == "team")],
        [d_obstacle[0] - 1, d_obstacle[1] - 1, d_team[0] - 1, d_team[1] - 1],
    )
    # Height: z = 1.5 in [1, 2]. Dynamics (a·Δt = 0.5): v changes 0.5 -> 1 -> 1, w 0.2 -> 0 -> 0,
    # K = 0 (no turning acceleration, a_lat = 0.4 left on both sides).
    np.testing.assert_allclose(g[names == "height"], [0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(
        g[names == "dynamics"],
        [0.0, 0.5, 1.0, 0.5, 0.7, 0.5, 0.3, 0.5, 0.4, 0.4, 0.4, 0.4],
        atol=1e-12,
    )


def test_turning_acceleration_and_height_bounds_are_hard_rows():
    problem = leader_position_problem(2, 1, 1)
    # v = 1, K = 0.5 -> K v² = 0.5 > a_lat = 0.4; w = 1 climbs to z = 2.0, 2.5 (z_max 1.9).
    x = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 0.5])
    values = {**LEADER_VALUES, "z_max": 1.9, "u_prev": [1.0, 1.0, 0.5]}
    _, g = _evaluate(problem, x, values)
    names = np.array(problem.constraint_names)
    height, dynamics = g[names == "height"], g[names == "dynamics"]
    np.testing.assert_allclose(height, [1.0, 1.5, 1.9 - 2.0, 1.9 - 2.5])
    np.testing.assert_allclose(dynamics[-4:], [0.4 - 0.5, 0.4 - 0.5, 0.9, 0.9])


def test_leader_ooi_side_excess_reading():
    problem = leader_position_problem(2, 1, 1)
    terms, _ = _evaluate(problem, X_STRAIGHT, {**LEADER_VALUES, "epsilon_excess_share": 1.0})
    # k=1: |o − p| = 3, expert stand-off |o − p_ex| = 2 -> excess 1; k=2: leader closer -> 0.
    assert terms["ooi_side"] == pytest.approx(0.1 / 2 * 1.0**2)


def test_follower_terms_match_hand_values():
    problem = follower_position_problem(2, 1, 1)
    half_h, half_v = half_angles_rad(90.0, 4 / 3)
    values = {
        "pose0": [0, 0, 1.5, 0], "u_prev": [1.0, 0.0, 0.0], "step_s": 0.5, "obstacles": SLOTS,
        "others": [[FAR_AWAY_M] * 3] * 2,
        "desired_position": [[0.5, 0.0, 2.5], [1.0, 1.0, 1.5]],
        # Camera at the start point looking along +y: p(1), p(2) lie 0.5 m and 1 m to its right.
        "camera_position": [[0.0, 0.0, 1.5]] * 2, "camera_yaw": [math.pi / 2] * 2,
        "camera_pitch": [0.0, 0.0], "half_h": half_h, "half_v": half_v,
        "vartheta": 1.5, "iota1": 0.5, "iota2": 0.5, "iota3": 0.1, "kappa": 0.1, "lam": 0.1,
        "mu": 0.1, "r_s": 2.0, "r_a": 1.0, "d_s": 1.0, "d_a": 0.3,
    }  # fmt: skip
    terms, g = _evaluate(problem, X_STRAIGHT, values)
    assert terms["formation"] == pytest.approx(1.5 / 2 * 2.0)
    assert terms["team"] == 0.0
    assert terms["smooth_speed"] == 0.0
    # Distance right of the optical axis x at 45° half-angle: s = x·cos 45°.
    s = [0.5 * math.cos(math.pi / 4), 1.0 * math.cos(math.pi / 4)]
    expected_view = 0.1 / 2 * sum(((si - 1.0) / (si - 0.3)) ** 2 for si in s)
    assert terms["view"] == pytest.approx(expected_view)
    # The camera's intended view (here along +x, the points straight ahead) pushes as well.
    assert terms["view_ahead"] > 100 * terms["view"]
    same = _evaluate(problem, X_STRAIGHT, {**values, "camera_yaw_intended": [math.pi / 2] * 2})[0]
    assert same["view_ahead"] == pytest.approx(terms["view"])
    names = np.array(problem.constraint_names)
    np.testing.assert_allclose(g[names == "view"], [s[0] - 0.3, s[1] - 0.3])


def test_heading_terms_use_the_shortest_angle():
    problem = heading_problem(2)
    values = {"phi0": 3.0, "rate_prev": 0.5, "step_s": 0.5, "desired_heading": [-3.1, 3.0],
              "track": 0.1, "smooth": 1.0}  # fmt: skip
    terms, g = _evaluate(problem, np.array([0.2, 0.0]), values)
    # φ(1) = φ(2) = 3.1; −3.1 is 2π − 6.2 = 0.0832 rad away, not 6.2.
    errors = [2 * math.pi - 6.2, -0.1]
    assert terms["heading"] == pytest.approx(0.1 / 2 * sum(e * e for e in errors))
    assert terms["smooth_rate"] == pytest.approx(1.0 / 2 * (0.3**2 + 0.2**2))
    assert g.size == 0


def test_camera_pan_barrier_on_the_lights_view_distance():
    problem = camera_heading_problem(2, 1)
    half_h, half_v = half_angles_rad(90.0, 4 / 3)
    values = {"phi0": 0.0, "rate_prev": 0.0, "step_s": 0.5, "desired_heading": [0.0, 0.0],
              "track": 0.1, "smooth": 1.0, "camera_position": [[0.0, 0.0, 1.0]] * 2,
              "camera_pitch": [0.0, 0.0], "others": [[2.0, 2.5, 1.0], [0.0, 3.0, 5.0]],
              "half_h": half_h, "half_v": half_v, "pan": 1.0, "d_s": 1.5, "d_a": 0.5}  # fmt: skip
    terms, _ = _evaluate(problem, np.zeros(2), values)
    # k=1: 0.5 m beyond the left side plane along the axis, s = (2.5 − 2)·cos 45° = 0.354 m,
    # inside d_a (guarded); k=2: 3.2 m above the top plane, free.
    s_1 = signed_distance([2.0, 2.5, 1.0], np.array([0.0, 0.0, 1.0]), 0.0, 0.0, half_h, half_v)
    assert s_1 == pytest.approx(0.5 * math.cos(math.pi / 4))
    expected = avoidance_residual(np.array([s_1]), 1.5, 0.5)[0] ** 2 / 2
    assert terms["view_pan"] == pytest.approx(expected)
    far = {**values, "others": [[FAR_AWAY_M] * 3] * 2}
    assert _evaluate(problem, np.zeros(2), far)[0]["view_pan"] == 0.0


def test_avoidance_function_and_its_guard():
    d = np.array([0.5, 1.0, 1.02, 1.2, 1.5, 1.99, 2.0, 3.0])
    paper = avoidance_paper(d, 2.0, 1.0)
    guarded = avoidance(d, 2.0, 1.0)
    assert paper[0] == 0.0 and paper[1] == 0.0  # the paper's literal form vanishes inside r_a
    np.testing.assert_allclose(guarded[3:], paper[3:])  # identical above the guard
    assert guarded[-2:].tolist() == [0.0, 0.0]
    assert np.all(np.diff(guarded) <= 0.0)  # monotone: never a pull into r_a
    assert guarded[0] > guarded[1] > guarded[2] > 100.0
    assert np.all(avoidance_residual(d, 2.0, 1.0) <= 0.0)


def test_view_pyramid_half_angles_and_signed_distance():
    half_h, half_v = half_angles_rad(90.0, 4 / 3)
    assert math.degrees(half_h) == pytest.approx(45.0)
    assert math.degrees(half_v) == pytest.approx(math.degrees(math.atan(0.75)))
    apex = np.zeros(3)
    # On the axis at 2 m: nearest border is the top/bottom plane, 2·sin(36.87°) = 1.2 m away.
    assert signed_distance([2, 0, 0], apex, 0.0, 0.0, half_h, half_v) == pytest.approx(-1.2)
    # On the left border plane, and outside to the right.
    assert signed_distance([2, 2, 0], apex, 0.0, 0.0, half_h, half_v) == pytest.approx(0.0)
    assert signed_distance([0, -3, 0], apex, 0.0, 0.0, half_h, half_v) == pytest.approx(
        3 * math.cos(half_h)
    )
    # Pitched up 30°: a point on the new axis is inside, the old axis point nearer the border.
    pitched = signed_distance(
        [math.cos(0.5236), 0, math.sin(0.5236)], apex, 0, 0.5236, half_h, half_v
    )
    assert pitched == pytest.approx(-math.sin(half_v), abs=1e-4)
    # Vectorised over points and apexes.
    many = signed_distance(np.array([[2, 0, 0], [0, -3, 0]]), apex, 0.0, 0.0, half_h, half_v)
    assert many.shape == (2,)


def _compact(problem, x, values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.zeros(problem.layout.size)
    for name, value in values.items():
        problem.layout.pack(p, name, value)
    h, lower, upper = (problem.in_inputs(e) for e in problem.compact_rows())
    rows = ca.Function("rows", [problem.x, problem.p], [h, lower, upper])(x, p)
    return tuple(r.full().ravel() for r in rows)


@pytest.mark.parametrize("kind", ["leader", "follower"])
def test_compact_qp_rows_have_the_feasible_set_of_g(kind):
    # The fast solver's QPs see lower ≤ h ≤ upper (nearest slot and teammate per point,
    # two-sided limits): its smallest margin must equal min g for any inputs.
    if kind == "leader":
        problem, values = leader_position_problem(2, 2, 2), dict(LEADER_VALUES)
        values["others"] = [[0.5, 1.5, 1.5], [1.0, -1.2, 1.5], [2.0, 0.5, 1.0], [0.2, 0.8, 1.9]]
    else:
        problem = follower_position_problem(2, 2, 2)
        half_h, half_v = half_angles_rad(90.0, 4 / 3)
        values = {
            **{k: LEADER_VALUES[k] for k in ("pose0", "u_prev", "step_s", "z_min", "z_max")},
            "others": [[0.5, 1.5, 1.5], [1.0, -1.2, 1.5], [2.0, 0.5, 1.0], [0.2, 0.8, 1.9]],
            "desired_position": [[0.5, 0.0, 2.5], [1.0, 1.0, 1.5]],
            "camera_position": [[0.0, 0.0, 1.5]] * 2, "camera_yaw": [math.pi / 2] * 2,
            "camera_pitch": [0.0, 0.0], "half_h": half_h, "half_v": half_v, "r_s": 2.0,
            "r_a": 1.0, "d_s": 1.0, "d_a": 0.3, "accel_max": 1.0, "lateral_accel_max": 0.4,
        }  # fmt: skip
    values["obstacles"] = np.vstack([SLOTS, SLOTS + np.r_[1.0, 0.5, 0.0, np.zeros(13)]])
    # Loose motion limits so that the distances decide feasibility on some samples.
    values |= {"accel_max": 3.0, "lateral_accel_max": 3.0, "z_min": 0.0, "z_max": 3.0}
    rng = np.random.default_rng(3)
    feasible = 0
    for _ in range(200):
        x = rng.uniform([-0.3] * 2 + [-1.0] * 2 + [-1.5] * 2, [1.5] * 2 + [1.0] * 2 + [1.5] * 2)
        _, g = _evaluate(problem, x, values)
        h, lower, upper = _compact(problem, x, values)
        assert len(h) < len(g)
        margin = min((h - lower).min(), (upper - h).min())
        assert margin == pytest.approx(g.min(), abs=1e-12)
        feasible += g.min() >= 0
    assert 0 < feasible < 200  # both sides of the boundary were sampled
