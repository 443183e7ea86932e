"""Closed-loop behaviour of the formation MPC with its own arc model as the plant (no MuJoCo).

All tests share one obstacle map and team size (``mpc_worlds``), so the compiled problems are
built once per session.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpc_worlds import (
    PILLAR_CENTRE_M,
    PILLAR_RADIUS_M,
    TEAM_SLOTS,
    WORLD,
    fly,
    make_mpc,
    segment,
    state,
)

from lightcrew.controllers.arc_model import wrap_angle
from lightcrew.controllers.formation_mpc import FormationMPC, FormationSetup, SolverSetup
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.reference import MissionReference
from lightcrew.controllers.view_pyramid import half_angles_rad, signed_distance

HALF_H, HALF_V = half_angles_rad(90.0, 4.0 / 3.0)
DEFAULT_PARAMS = MPCParams()


def _assert_every_plan_feasible(results, params: MPCParams = DEFAULT_PARAMS):
    for result in results:
        for solve in result.solves:
            assert solve.status != "fallback_shifted", solve
            assert solve.min_constraint >= -1e-6, solve
            assert solve.relaxed_m == 0.0, solve
        for plan in result.plans.values():
            assert np.all(plan.inputs[:, 0] >= params.v_back_m_s - 1e-9)
            assert np.all(
                np.abs(plan.inputs[:, 1:]) <= [params.w_max_m_s, params.curvature_max_1_m]
            )
            assert np.all(np.abs(plan.gimbal_rates_rad_s) <= params.gimbal_rate_max_rad_s + 1e-9)


def _positions(results, name):
    return np.array([r.plans[name].start_pose[:3] for r in results])


def _signed_angle_deg(camera, target, light):
    a, b = (camera - target)[:2], (light - target)[:2]
    return math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b))


@pytest.mark.slow
def test_leader_dodges_an_obstacle_on_the_ooi_side_and_rejoins():
    ooi = np.array([10.0, 5.0, 2.0])
    reference = MissionReference(
        np.array([0.0, 40.0]),
        np.array([[0.0, 0.0, 1.5], [20.0, 0.0, 1.5]]),  # straight through the pillar's axis
        (segment(0, 60, ooi, [0, -1, 0]),),
    )
    mpc = make_mpc(reference, roles=())
    results = fly(mpc, {"leader": state(0, 0, 1.5, 0.0, math.pi / 2)}, 100)
    _assert_every_plan_feasible(results)
    path = _positions(results, "leader")
    clearance = np.hypot(*(path[:, :2] - PILLAR_CENTRE_M[:2]).T) - PILLAR_RADIUS_M
    assert clearance.min() >= mpc.params.r_a_m - 1e-6
    beside = np.abs(path[:, 0] - PILLAR_CENTRE_M[0]) < 0.5
    assert beside.any() and np.all(path[beside, 1] > 1.0)  # passed on the OoI (+y) side
    # Rejoined: at rest at the end, the leader sits at the optimum of path + OoI terms,
    # (α p_ex + ε p_OoI)/(α + ε) — the literal ε reading's documented pull.
    p = mpc.params
    equilibrium = (p.alpha * np.array([20.0, 0.0, 1.5]) + p.epsilon * ooi) / (p.alpha + p.epsilon)
    assert np.linalg.norm(path[-1] - equilibrium) < 0.1


@pytest.mark.slow
def test_fast_backend_matches_ipopt_along_the_dodge():
    reference = MissionReference(
        np.array([0.0, 40.0]),
        np.array([[4.0, 0.0, 1.5], [24.0, 0.0, 1.5]]),
        (segment(0, 60, [10.0, 5.0, 2.0], [0, -1, 0]),),
    )
    mpc = make_mpc(reference, roles=())
    solver = mpc.solvers.leader
    states = {"leader": state(4, 0, 1.5)}
    mpc.reset(0.0, states)
    worst = 0.0
    for step in range(30):
        warm = mpc.plans["leader"].shifted(1).inputs.T.ravel()
        result = mpc.step(0.5 * step, states)
        fast_cost = result.solves[0].cost
        # Same parameters, converged IPOPT from the same warm start.
        reference_solution = solver.checked.ipopt.solve(warm, solver.p, solver.lbx, solver.ubx)
        optimum = float(
            np.sum(solver.checked.functions.evaluate(reference_solution.x, solver.p)[0])
        )
        worst = max(worst, (fast_cost - optimum) / max(optimum, 1e-9))
        states = {"leader": state(*result.plans["leader"].positions_m[0],
                                  result.plans["leader"].headings_rad[0])}  # fmt: skip
    assert worst <= 0.01


@pytest.mark.slow
def test_fast_follower_solves_stay_near_the_ipopt_optimum():
    """The followers' looser stopping tolerance (mpc_setup.FOLLOWER_TOLERANCE) costs little: every
    follower position solve of a formation flight with a moving leader against IPOPT."""
    reference = MissionReference(
        np.array([0.0, 30.0]),
        np.array([[44.0, 0.0, 1.5], [56.0, 4.0, 2.0]]),
        (segment(0, 60, [50.0, 6.0, 2.0], [0, -1, 0]),),
    )
    mpc = make_mpc(reference)
    states = {"leader": state(44, 0, 1.5), "key": state(41, -2, 1.5),
              "fill": state(47, -2.5, 1.5)}  # fmt: skip
    mpc.solve_log = []
    fly(mpc, states, 40)
    excess = []
    for checked, x0, p, lbx, ubx, outcome in mpc.solve_log:
        if checked.problem.kind != "follower_position":
            continue
        if outcome.status != "ok":  # a fallback's plan is IPOPT's own (or the warm start)
            continue
        # IPOPT from the same warm start and from the fast solution; the lower cost counts
        # (IPOPT's restoration gives up on one early, crowded step the fast solver gets through).
        costs = [
            float(np.sum(checked.functions.evaluate(solution.x, p)[0]))
            for solution in (checked.ipopt.solve(start, p, lbx, ubx) for start in (x0, outcome.x))
            if solution.success
        ]
        if costs:
            excess.append((outcome.cost - min(costs)) / max(min(costs), 1e-3))
    assert len(excess) >= 75
    # p95 5e-4 at the 2e-3 tolerance; a 1e-2 tolerance gives 3.5e-3 and fails this bound.
    assert np.percentile(excess, 95) <= 0.002 and max(excess) <= 0.03, sorted(excess)[-5:]


@pytest.mark.slow
def test_follower_crossing_the_camera_view_goes_around_the_pyramid():
    class ScriptedCrossing(FormationMPC):
        """The follower's target slides left to right through the view, 1 m above the camera."""

        def desired_positions(self, follower_index, leader_plan):
            t = leader_plan.times_s
            x = np.clip(36.0 + 0.3 * (t - 5.0), 36.0, 44.0)
            return np.stack([x, np.full_like(t, 3.0), np.full_like(t, 2.5)], axis=-1)

    reference = MissionReference(
        np.array([0.0]), np.array([[40.0, 0.0, 1.5]]), (segment(0, 100, [40, 6, 1.5], [0, -1, 0]),)
    )
    # The real FOV (no pointing margin): the pyramid this test measures against.
    params = MPCParams(view_margin_deg=0.0)
    mpc = ScriptedCrossing(
        params, WORLD, reference, FormationSetup(("key",)), SolverSetup(team_slots=TEAM_SLOTS)
    )
    states = {"leader": state(40, 0, 1.5, math.pi / 2, math.pi / 2),
              "key": state(36, 3, 2.5)}  # fmt: skip
    results = fly(mpc, states, 100)
    _assert_every_plan_feasible(results)
    follower = _positions(results, "key")
    s = [
        signed_distance(f, r.plans["leader"].start_pose[:3], r.plans["leader"].start_gimbal_yaw_rad,
                        r.plans["leader"].gimbal_pitch_rad[0], HALF_H, HALF_V)
        for f, r in zip(follower[1:], results[:-1], strict=True)
    ]  # fmt: skip
    assert min(s) >= mpc.params.d_a_m - 0.05  # never in the shot, on the flown positions
    assert follower[:, 2].max() > 3.0  # went over the top of the pyramid
    np.testing.assert_allclose(follower[-1], [44.0, 3.0, 2.5], atol=0.3)


@pytest.mark.slow
def test_followers_settle_at_their_lighting_angles():
    target = np.array([60.0, 3.0, 1.5])
    reference = MissionReference(
        np.array([0.0]),
        np.array([[60.0, 0.5, 1.5]]),
        (segment(0, 40, target, [0, -1, 0]), segment(40, 100, target, [0, -1, 0], "side_light")),
    )
    # The view margins of the first design: the wider defaults (d_a 0.6, d_s 1.5, hull
    # clearances) push a grazing side light a few degrees off its angle, by design; so does the
    # pointing margin of the pyramid (view_margin_deg, 4°: -82° here).
    mpc = make_mpc(reference, roles=("key", "fill"), d_a_m=0.3, d_s_m=1.0, view_margin_deg=0.0)
    states = {"leader": state(60, 0.5, 1.5, 0.0, math.pi / 2),
              "key": state(57, -1.5, 1.5), "fill": state(63, -1.5, 1.5)}  # fmt: skip
    results = fly(mpc, states, 160)
    _assert_every_plan_feasible(results)
    # Step 70 (t = 35 s) is before the horizon previews the switch to side light at 40 s.
    for index, expected in ((70, (-45.0, 45.0)), (159, (-90.0, 90.0))):
        plans = results[index].plans
        camera = plans["leader"].start_pose[:3]
        for name, angle in zip(("key", "fill"), expected, strict=True):
            measured = _signed_angle_deg(camera, target, plans[name].start_pose[:3])
            assert measured == pytest.approx(angle, abs=5.0), (name, index)


def test_camera_heading_follows_a_discontinuous_desired_heading_within_its_rate_bound():
    reference = MissionReference(
        np.array([0.0]),
        np.array([[80.0, 0.0, 1.5]]),
        (segment(0, 10, [80, 6, 1.5], [0, -1, 0]), segment(10, 60, [74, 0, 1.5], [1, 0, 0])),
    )
    mpc = make_mpc(reference, roles=())
    results = fly(mpc, {"leader": state(80, 0, 1.5, 0.0, math.pi / 2)}, 60)
    _assert_every_plan_feasible(results)
    heading = np.unwrap([r.plans["leader"].start_gimbal_yaw_rad for r in results])
    rates = np.diff(heading) / mpc.params.step_s
    assert np.all(np.abs(rates) <= mpc.params.gimbal_rate_max_rad_s + 1e-9)
    assert rates.max() > 0.8 * mpc.params.gimbal_rate_max_rad_s  # it did turn, at the limit
    assert np.all(np.abs(np.diff(rates)) <= mpc.params.gimbal_rate_max_rad_s + 1e-9)  # no bang
    before = heading[:10]  # until the horizon (4 s) previews the switch at 10 s
    assert np.all(np.abs(wrap_angle(before - math.pi / 2)) < math.radians(2.0))
    after = heading[-10:]
    desired = math.atan2(0.0 - 0.0, 74.0 - 80.0)
    assert np.all(np.abs(wrap_angle(after - desired)) < math.radians(2.0))
    assert heading.max() <= heading[-1] + math.radians(5.0)  # overshoot (η ≫ ζ) stays small


def test_a_failing_solver_is_counted_never_raised(monkeypatch):
    reference = MissionReference(
        np.array([0.0]), np.array([[90.0, 0.0, 1.5]]), (segment(0, 60, [90, 6, 1.5], [0, -1, 0]),)
    )
    mpc = make_mpc(reference, roles=())

    def broken(*args, **kwargs):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(mpc.solvers.leader.checked.fast, "solve", broken)
    results = fly(mpc, {"leader": state(90, 0, 1.5)}, 3)
    assert [r.solves[0].status for r in results] == ["fallback_ipopt"] * 3
    monkeypatch.setattr(mpc.solvers.leader.checked.ipopt, "solve", broken)
    result = mpc.step(2.0, {"leader": state(90, 0, 1.5)})
    assert result.solves[0].status == "fallback_shifted"
    assert result.failures == 1 and mpc.counters.failures == 1
    assert mpc.counters.exceptions >= 5
