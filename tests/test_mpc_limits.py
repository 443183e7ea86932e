"""Safety limits of the MPC: height bounds, acceleration limits from the measured velocity,
the hull reach in the view bound, dead ends, and a silent qpOASES."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from mpc_worlds import TEAM_SLOTS, WORLD, fly, segment, state

from lightcrew.controllers.formation_mpc import (
    FormationMPC,
    FormationSetup,
    SolverSetup,
    advance_states,
)
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.plans import UAVState
from lightcrew.controllers.reference import MissionReference
from lightcrew.controllers.solvers import quiet_stdout
from lightcrew.sim.airframe import hull_reach_m

HEIGHT_LIMITS_M = (0.3, 6.0)
REACH_M = 0.4


def _leader_only(path_m, times_s, ooi_m=(100.0, 20.0, 1.5), **params) -> FormationMPC:
    reference = MissionReference(
        np.asarray(times_s, float),
        np.asarray(path_m, float),
        (segment(0, 1000, ooi_m, [0, -1, 0]),),
    )
    formation = FormationSetup((), hull_reach_m=REACH_M, height_limits_m=HEIGHT_LIMITS_M)
    solvers = SolverSetup(team_slots=TEAM_SLOTS)
    return FormationMPC(MPCParams(**params), WORLD, reference, formation, solvers)


def test_plans_keep_inside_the_interior_height_range_by_the_margin():
    # The expert path dives through the floor, then climbs through the vault.
    mpc = _leader_only([[100, 0, 2.0], [104, 0, -2.0], [108, 0, 9.0]], [0.0, 8.0, 20.0])
    low, high = mpc.height_bounds_m
    # The interior box bounds body origins (scene convention): only the margin is inset.
    assert low == pytest.approx(0.3 + mpc.params.height_margin_m)
    assert high == pytest.approx(6.0 - mpc.params.height_margin_m)
    results = fly(mpc, {"leader": state(100, 0, 2.0)}, 50)
    heights = np.concatenate([r.plans["leader"].positions_m[:, 2] for r in results])
    assert heights.min() >= low - 1e-6 and heights.max() <= high + 1e-6
    assert heights.min() < low + 0.05 and heights.max() > high - 0.05  # the bounds were active
    assert all(r.failures == 0 for r in results)


def test_plans_start_from_the_measured_velocity_within_the_acceleration_limits():
    mpc = _leader_only([[100, 0, 2.0], [130, 0, 2.0]], [0.0, 20.0])
    a_dt = mpc.params.accel_max_m_s2 * mpc.params.step_s
    states = {"leader": state(100, 0, 2.0)}
    mpc.reset(0.0, states)
    measured = [0.0, 0.2, 1.2, 0.4]
    for k, speed in enumerate(measured):
        moving = UAVState(states["leader"].position_m, 0.0, 0.0, np.array([speed, 0.0, 0.0]))
        result = mpc.step(0.5 * k, {"leader": moving})
        plan = result.plans["leader"]
        assert plan.previous_input[0] == pytest.approx(speed)
        speeds = np.concatenate([[speed], plan.inputs[:, 0]])
        assert np.all(np.abs(np.diff(speeds)) <= a_dt + 1e-6)
        turning = np.abs(plan.inputs[:, 2] * plan.inputs[:, 0] ** 2)
        assert np.all(turning <= mpc.params.lateral_accel_max_m_s2 + 1e-6)
        states = advance_states(result.plans)
    # Without a measured velocity, u(0) is the input planned before.
    result = mpc.step(2.0, states)
    assert result.plans["leader"].previous_input[0] == pytest.approx(plan.inputs[0, 0])


def test_view_bound_is_a_hull_clearance_and_r_a_must_leave_room_for_the_hull():
    reference = MissionReference(
        np.array([0.0]),
        np.array([[100.0, 0.0, 1.5]]),
        (segment(0, 100, [100, 6, 1.5], [0, -1, 0]),),
    )
    formation = FormationSetup(("key",), hull_reach_m=REACH_M)
    solvers = SolverSetup(team_slots=TEAM_SLOTS)
    mpc = FormationMPC(MPCParams(), WORLD, reference, formation, solvers)
    solver = mpc.solvers.followers[0]
    assert solver.p[solver.slices["d_a"]][0] == pytest.approx(MPCParams().d_a_m + REACH_M)
    assert solver.min_relaxed_r_a_m >= REACH_M
    with pytest.raises(ValueError, match="hull_reach_m"):
        FormationMPC(MPCParams(r_a_m=0.35, r_s_m=2.0), WORLD, reference, formation, solvers)


def test_hull_reach_is_read_from_the_airframes():
    # x500 rotor guards: 0.246 m off the origin horizontally, 0.06 m up, radius 0.165 m.
    assert 0.38 <= hull_reach_m() <= 0.42


def test_leader_facing_a_wall_backs_out_and_turns_round():
    # Goal (and OoI) straight behind the leader, the pillar 1.3 m ahead: it cannot turn round
    # forwards without coming within r_a of the pillar.
    mpc = _leader_only([[10.0, 0.0, 3.0], [4.0, 0.0, 3.0]], [0.0, 1.0], ooi_m=(1.0, 0.0, 3.0))
    results = fly(mpc, {"leader": state(8.3, 0.0, 3.0, 0.0)}, 40)
    final = results[-1].plans["leader"].positions_m[-1]
    assert np.linalg.norm(final[:2] - [4.0, 0.0]) < 0.5
    assert all(r.failures == 0 for r in results)


def test_qpoases_banner_is_silenced(capfd):
    x = ca.MX.sym("x", 2)
    with quiet_stdout():
        qp = ca.conic("banner_check", "qpoases", {"h": ca.Sparsity.dense(2, 2),
                      "a": ca.Sparsity.dense(1, 2)}, {"printLevel": "none"})  # fmt: skip
        solve = ca.Function("f", [x], [qp(h=ca.DM.eye(2), g=x, a=ca.DM.ones(1, 2), lba=-1)["x"]])
        solve(np.ones(2))
    assert "qpOASES" not in capfd.readouterr().out
    assert math.isfinite(float(solve(np.ones(2))[0]))  # still solves (banner may print here)


def test_fast_solver_stops_early_at_the_converged_optimum():
    # Trust-region SQP with an early stop: from a poor start it reaches IPOPT's optimum within
    # the stopping tolerance, in fewer than its most iterations, with g ≥ 0.
    from lightcrew.controllers.backends import build_problems
    from lightcrew.controllers.solvers import FastSolver, IpoptSolver, ProblemFunctions

    problem, compiled = build_problems([("leader_position", 4, 1, 1)])[("leader_position", 4, 1, 1)]
    p = np.zeros(problem.layout.size)
    values = {
        "pose0": [0, 0, 1.5, 0], "u_prev": [0.5, 0.0, 0.0], "step_s": 0.5,
        "others": [[0.0, 3.0, 1.5]] * 4, "obstacles": [[2.0, -1.5, 1.5, *np.eye(3).ravel(),
        0.5, 0.5, 2.0, 0.0]], "expert_path": [[0.5 * k, 0.5 * k, 1.5] for k in range(1, 5)],
        "ooi_target": [[3.0, 4.0, 1.5]] * 4, "alpha": 1.5, "beta1": 0.2, "beta2": 0.2,
        "beta3": 0.2, "gamma": 0.2, "delta": 0.01, "epsilon": 0.1, "epsilon_excess_share": 0.0,
        "r_s": 2.0, "r_a": 1.0, "z_min": 0.5, "z_max": 5.0, "accel_max": 1.0,
        "lateral_accel_max": 2.0,
    }  # fmt: skip
    for name, value in values.items():
        problem.layout.pack(p, name, value)
    lbx = np.r_[np.full(4, -0.3), np.full(4, -1.0), np.full(4, -1.5)]
    ubx = -lbx + np.r_[np.full(4, 1.2), np.zeros(8)]
    x0 = np.r_[np.full(4, 1.0), np.zeros(4), np.full(4, 1.0)]  # turning away from the path
    fast = FastSolver(problem, compiled, max_iterations=15).solve(x0, p, lbx, ubx)
    reference = IpoptSolver(problem).solve(x0, p, lbx, ubx)
    functions = ProblemFunctions(problem, compiled)
    fast_terms, g = functions.evaluate(fast.x, p)
    optimum = functions.evaluate(reference.x, p)[0].sum()
    assert reference.success and fast.success
    assert 1 < fast.iterations < 15
    assert g.min() >= -1e-6
    assert fast_terms.sum() <= optimum * (1 + 1e-2) + 1e-6
