"""Faults and reactions (docs/faults.md): the fault vocabulary, the plan exchange, the crew
monitor, the MPC's reactions on a synthetic world, and closed-loop runs with injected faults.

The MPC-level tests fly the arc model as the plant (tests/mpc_worlds.py) with halted members
held where they stopped; the closed-loop tests fly ci_short (or its first part) in MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from lightcrew.controllers.crew import (
    CrewMonitor,
    LinkFault,
    PlanExchange,
    aligned,
    expected_position,
)
from lightcrew.controllers.crew_policy import BRAKE_AFTER_FAILURES, takeover_roles
from lightcrew.controllers.crew_status import CrewStatus, uav_names
from lightcrew.controllers.formation_mpc import advance_states
from lightcrew.controllers.plans import UAVState, hover_plan
from lightcrew.controllers.reference import MissionReference
from lightcrew.errors import MissionError
from lightcrew.mission.fault_schema import FaultSpecError, parse_fault_spec
from lightcrew.mission.loader import load_mission
from lightcrew.mission.overrides import load_mission_with_faults
from lightcrew.paths import scenes_dir
from lightcrew.run.config import RunConfig
from lightcrew.run.runner import run_mission
from tests.mpc_worlds import make_mpc, segment, state

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
FOLLOWER_FAILURE = scenes_dir() / "saint_nicholas" / "missions" / "follower_failure.toml"


# -- the vocabulary ----------------------------------------------------------------------------
def test_fault_spec_text_becomes_a_fault_table() -> None:
    assert parse_fault_spec("follower_stop:fill@40") == {
        "kind": "follower_stop",
        "t_s": 40.0,
        "uav": "fill",
    }
    table = parse_fault_spec("gust:leader@30,force_n=0;4;0,duration_s=2")
    assert table["params"] == {"force_n": [0.0, 4.0, 0.0], "duration_s": 2.0}
    assert parse_fault_spec("solver_failure:key@5,mode=timeout")["params"] == {"mode": "timeout"}
    for bad in ("follower_stop:fill", "folower_stop@3", "gust@x", "gust@1,force_n"):
        with pytest.raises(FaultSpecError):
            parse_fault_spec(bad)


def test_bad_fault_spec_names_the_flag_and_the_text() -> None:
    with pytest.raises(MissionError) as caught:
        load_mission_with_faults(CI_SHORT, ["motor_loss:key@5,thrust_loss=2"])
    message = str(caught.value)
    assert "params.thrust_loss" in message and "from --fault" in message
    with pytest.raises(MissionError, match="--fault"):
        load_mission_with_faults(CI_SHORT, ["follower_stop@"])


def test_follower_failure_mission_stops_the_fill_for_good() -> None:
    (fault,) = load_mission(FOLLOWER_FAILURE).faults
    assert (fault.kind, fault.uav) == ("follower_stop", "fill")
    assert math.isinf(fault.params["duration_s"])


# -- the exchange and the monitor ------------------------------------------------------------
def _plan(name: str, t: float, x: float = 0.0, speed: float = 0.0):
    plan = hover_plan(name, t, UAVState(np.array([x, 0.0, 2.0]), 0.0, 0.0), 8, 0.5)
    inputs = plan.inputs.copy()
    inputs[:, 0] = speed
    return plan.with_inputs(inputs)


def test_exchange_loses_and_delays_one_senders_plans() -> None:
    exchange = PlanExchange(("leader", "key"), np.random.default_rng(0))
    exchange.publish(_plan("leader", 0.0), 0.0)
    exchange.set_link_fault("leader", LinkFault(0.5, 2.0, probability=1.0))
    assert not exchange.publish(_plan("leader", 0.5), 0.5)
    assert exchange.latest("leader", 0.5).start_time_s == 0.0  # the old one
    exchange.set_link_fault("leader", LinkFault(0.5, 5.0, probability=0.0, latency_s=0.7))
    exchange.publish(_plan("leader", 1.0), 1.0)
    assert exchange.latest("leader", 1.5).start_time_s == 0.0  # still in flight
    assert exchange.latest("leader", 1.7).start_time_s == 1.0  # arrived
    assert exchange.dropped["leader"] == 1


def test_stale_plan_is_aligned_in_time() -> None:
    plan = _plan("leader", 0.0, speed=1.0)
    moved = aligned(plan, 1.0)
    assert moved.start_time_s == pytest.approx(1.0)
    np.testing.assert_allclose(moved.start_pose[:3], plan.positions_m[1])
    np.testing.assert_allclose(expected_position(plan, 0.75), [0.75, 0.0, 2.0], atol=1e-9)
    # Linear between transition points, held before the start and after the end.
    points = np.vstack([plan.start_pose[:3], plan.positions_m])
    times = np.concatenate([[plan.start_time_s], plan.times_s])
    for t in (-1.0, 0.0, 0.2, 0.5, 1.3, times[-1], times[-1] + 2.0):
        expected = [np.interp(t, times, points[:, i]) for i in range(3)]
        np.testing.assert_allclose(expected_position(plan, t), expected, atol=1e-12)


def test_crew_status_names_the_crew_once_and_says_who_flies_which_role() -> None:
    assert uav_names(("key", "fill")) == ("leader", "key", "fill")
    assert uav_names(("key", "fill", "key")) == ("leader", "key", "fill", "key_2")
    crew = CrewStatus(("key", "fill", "back"))
    assert crew.followers == ("key", "fill", "back") and crew.flown_roles() == crew.base_roles
    crew.halt("key", 1.0, "test")
    crew.lose("back", 1.5, "plan_timeout", "silent")
    assert crew.set_roles(takeover_roles(crew), 1.5)
    assert crew.roles == ("key", "key", "back") and crew.flown_roles() == (None, "key", None)
    assert not crew.resume("fill", 2.0)  # not halted: nothing changes
    assert crew.resume("key", 2.0) and crew.halted == {}
    assert takeover_roles(crew) == crew.base_roles
    kinds = [(e.uav, e.kind) for e in crew.events]
    assert kinds == [
        ("key", "mpc_halted"),
        ("back", "lost_plan_timeout"),
        ("fill", "role_change"),
        ("key", "mpc_resumed"),
    ]


def test_monitor_loses_a_silent_member_and_one_off_its_plan_then_rejoins() -> None:
    crew = CrewStatus(("key",))
    names = crew.names
    assert names == ("leader", "key")
    exchange = PlanExchange(names, np.random.default_rng(0))
    monitor = CrewMonitor(crew, 0.5, 8, 0.5)
    here = {n: UAVState(np.array([0.0, 0.0, 2.0]), 0.0, 0.0) for n in names}
    for t in (0.0, 0.5):
        exchange.publish(_plan("leader", t), t)
        exchange.publish(_plan("key", t), t)
        monitor.team_view(exchange, t, here)
    assert monitor.lost == {}
    # the key light falls silent; the leader flies on.
    for t in (1.0, 1.5, 2.0):
        exchange.publish(_plan("leader", t), t)
        view = monitor.team_view(exchange, t, here)
    assert monitor.lost == {"key": "plan_timeout"} and crew.lost is monitor.lost
    np.testing.assert_allclose(view["key"].positions_m, np.tile([0.0, 0.0, 2.0], (8, 1)))
    # The leader is seen 1 m from its own (hover) plan: off plan.
    away = {**here, "leader": UAVState(np.array([1.0, 0.0, 2.0]), 0.0, 0.0)}
    exchange.publish(_plan("leader", 2.5), 2.5)
    monitor.team_view(exchange, 2.5, away)
    assert monitor.lost["leader"] == "off_plan"
    exchange.publish(_plan("leader", 3.0, x=1.0), 3.0)
    monitor.team_view(exchange, 3.0, away)
    assert "leader" not in monitor.lost
    kinds = [(e.uav, e.kind) for e in monitor.events]
    assert kinds == [
        ("key", "lost_plan_timeout"),
        ("leader", "lost_off_plan"),
        ("leader", "rejoined"),
    ]


# -- the MPC's reactions on a synthetic world (arc model as the plant) ------------------------
LANE_Y_M = 60.0  # far from the other scenarios of tests/mpc_worlds.py


def _lane_reference(length_m: float = 16.0, duration_s: float = 16.0) -> MissionReference:
    target = [40.0 + length_m / 2, LANE_Y_M + 8.0, 3.0]
    return MissionReference(
        np.array([0.0, duration_s]),
        np.array([[40.0, LANE_Y_M, 3.0], [40.0 + length_m, LANE_Y_M, 3.0]]),
        (segment(0.0, duration_s + 20, target, [0.0, -1.0, 0.0]),),
    )


def _fly_with_halted(mpc, states, steps, halted=()):
    """Closed loop; halted members stay where they are (they stopped dead)."""
    t = 0.0
    mpc.reset(t, states)
    for name in halted:
        mpc.crew.halt(name, t, "test")
    results = []
    for _ in range(steps):
        result = mpc.step(t, states)
        results.append(result)
        moved = advance_states(result.plans, mpc.params.applied_steps)
        states = {n: states[n] if n in mpc.crew.halted else moved[n] for n in states}
        t += mpc.params.control_period_s
        results[-1] = (result, states)
    return results


@pytest.mark.slow
def test_leader_flies_around_a_stopped_follower_on_its_path() -> None:
    mpc = make_mpc(_lane_reference(), v_max_m_s=1.5)
    start = {
        "leader": state(40.0, LANE_Y_M, 3.0),
        "key": state(38.0, LANE_Y_M + 2.5, 3.0),
        "fill": state(47.0, LANE_Y_M, 3.0),  # stopped dead on the expert path
    }
    flown = _fly_with_halted(mpc, start, 40, halted=("fill",))
    stopped = start["fill"].position_m
    r_a = mpc.params.r_a_m
    for result, _ in flown:
        for name in ("leader", "key"):
            gap = np.linalg.norm(result.plans[name].positions_m - stopped, axis=1).min()
            assert gap >= r_a - 1e-3, (result.time_s, name, gap)
    _, final = flown[-1]
    assert final["leader"].position_m[0] > 52.0  # it got past
    lost = [e for e in mpc.events if e.uav == "fill" and e.kind.startswith("lost_")]
    assert lost and lost[0].t_s <= mpc.monitor.plan_timeout_s + mpc.params.control_period_s


@pytest.mark.slow
def test_fill_takes_the_key_light_when_the_key_is_lost() -> None:
    mpc = make_mpc(_lane_reference())
    start = {
        "leader": state(40.0, LANE_Y_M, 3.0, heading=0.0, gimbal=math.pi / 2),
        "key": state(37.0, LANE_Y_M - 2.0, 3.0),
        "fill": state(37.0, LANE_Y_M + 2.0, 3.0),
    }
    _fly_with_halted(mpc, start, 6, halted=("key",))
    assert mpc.crew.roles == ("key", "key")
    assert mpc.crew.flown_roles() == (None, "key")
    (change,) = [e for e in mpc.events if e.kind == "role_change"]
    assert change.uav == "fill" and change.detail == "fill → key"
    plan = mpc.plans["leader"]
    np.testing.assert_allclose(
        mpc.desired_positions(1, plan),
        make_mpc(_lane_reference(), roles=("key",)).desired_positions(0, plan),
    )


@pytest.mark.slow
def test_failed_solves_keep_the_shifted_plan_then_brake_to_hover() -> None:
    mpc = make_mpc(_lane_reference(), v_max_m_s=1.5)
    start = {
        "leader": state(40.0, LANE_Y_M, 3.0),
        "key": state(38.0, LANE_Y_M - 2.5, 3.0),
        "fill": state(38.0, LANE_Y_M + 2.5, 3.0),
    }
    states, t = dict(start), 0.0
    mpc.reset(t, states)
    plans = []
    for step in range(16):
        if step == 6:
            mpc.force_failures("leader", t + 2.0, "fail", t)
        result = mpc.step(t, states)
        plans.append(result)
        states = advance_states(result.plans, 1)
        t += 0.5
    kinds = [e.kind for e in mpc.events if e.uav == "leader"]
    assert kinds == ["solver_fail", "brake", "solver_restored", "mpc_recovered"]
    brake = next(e for e in mpc.events if e.kind == "brake")
    assert brake.t_s == pytest.approx(3.0 + 0.5 * (BRAKE_AFTER_FAILURES - 1))
    statuses = [s.status for r in plans[6:10] for s in r.solves if s.problem == "leader_position"]
    assert statuses == ["fallback_shifted"] * 4
    braked = plans[6 + BRAKE_AFTER_FAILURES - 1].plans["leader"]
    assert np.all(braked.inputs == 0.0)  # hover where it is: the flight controller brakes
    assert plans[-1].plans["leader"].inputs[:, 0].max() > 0.3  # flying again


# -- closed loop in MuJoCo --------------------------------------------------------------------
def _positions(out, name: str) -> pd.DataFrame:
    return pd.read_parquet(out / "trajectories" / f"{name}.parquet")


def _kinds(metrics, uav=None):
    return [e.kind for e in metrics.events if uav is None or e.uav == uav]


@pytest.mark.slow
def test_stopped_follower_is_detected_and_avoided_in_closed_loop(tmp_path) -> None:
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None)
    m = run_mission(CI_SHORT, config, ["follower_stop:fill@20"]).metrics
    assert m.exit_status == "completed" and m.flight.collisions == 0
    assert m.flight.fov_intrusion_s == 0.0
    assert m.faults.injected == 1
    detected = [e for e in m.events if e.uav == "fill" and e.kind.startswith("lost_")]
    assert detected and 20.0 < detected[0].t_s <= 21.5 + 1e-6
    fill = _positions(tmp_path, "fill")
    after = fill.t_s >= detected[0].t_s
    stopped = fill.loc[after, ["x_m", "y_m", "z_m"]].to_numpy()
    assert np.ptp(stopped, axis=0).max() < 0.3  # it hovers where it stopped
    for name in ("leader", "key"):
        other = _positions(tmp_path, name).loc[after, ["x_m", "y_m", "z_m"]].to_numpy()
        assert np.linalg.norm(other - stopped, axis=1).min() >= m.r_a_m - 0.1
    assert m.lighting[-1].shot_lost is True  # the fill light is gone for the pulpit


@pytest.mark.slow
def test_setpoint_loss_fails_safe_lands_and_touches_down_without_collision(tmp_path) -> None:
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None)
    m = run_mission(CI_SHORT, config, ["setpoint_loss:key@10"]).metrics
    assert m.exit_status == "completed" and m.flight.collisions == 0
    key = _kinds(m, "key")
    for kind in ("fault_setpoint_loss", "fc_failsafe", "fc_landed", "touchdown"):
        assert kind in key, key
    assert any(k.startswith("lost_") for k in key)
    assert m.flight.min_separation_m > 0.2


@pytest.mark.slow
def test_land_and_drop_out_touch_down_and_the_leader_flies_on(tmp_path) -> None:
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None, duration_s=30.0)
    m = run_mission(CI_SHORT, config, ["land:key@8", "drop_out:fill@10"]).metrics
    assert m.exit_status == "cut_short" and m.flight.collisions == 0, m.exit_reason
    key, fill = _kinds(m, "key"), _kinds(m, "fill")
    assert {"mpc_halted", "touchdown", "fc_landed"} <= set(key), key
    assert {"mpc_halted", "fc_failsafe", "touchdown", "fc_landed"} <= set(fill), fill
    assert any(k.startswith("lost_") for k in key) and any(k.startswith("lost_") for k in fill)
    leader = _positions(tmp_path, "leader")
    assert leader["x_m"].diff().abs().sum() > 3.0  # still filming: the leader kept flying


@pytest.mark.slow
def test_plan_dropout_follower_still_avoids_the_leader(tmp_path) -> None:
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None, duration_s=30.0)
    faults = ["plan_drop:leader@5,duration_s=20", "plan_drop:key@5,duration_s=20,latency_s=0.4"]
    m = run_mission(CI_SHORT, config, faults).metrics
    assert m.exit_status == "cut_short" and m.flight.collisions == 0
    assert "lost_plan_timeout" in _kinds(m, "leader")
    leader = _positions(tmp_path, "leader")[["x_m", "y_m", "z_m"]].to_numpy()
    key = _positions(tmp_path, "key")[["x_m", "y_m", "z_m"]].to_numpy()
    assert np.linalg.norm(leader - key, axis=1).min() >= m.r_a_m - 0.2


@pytest.mark.slow
def test_gust_weak_motor_noise_and_solver_failure_end_safely_and_deterministically(
    tmp_path,
) -> None:
    faults = [
        "localisation_noise@0,position_std_m=0.02,neighbour_std_m=0.03",
        "map_perturbation@0,obstacle_sigma_m=0.05,ooi_sigma_m=0.05",
        "gust@8,force_n=3;0;0,duration_s=2",
        "motor_loss:key@12,motor=2,thrust_loss=0.3",
        "solver_failure:leader@16,duration_s=2",
    ]
    runs = []
    for seed, folder in ((0, "a"), (0, "b"), (1, "c")):
        config = RunConfig(
            out_dir=tmp_path / folder, seed=seed, progress=False, scoring=False, video=None,
            duration_s=24.0,
        )  # fmt: skip
        runs.append(run_mission(CI_SHORT, config, faults).metrics)
    for m in runs:
        assert m.exit_status == "cut_short" and m.flight.collisions == 0, m.exit_reason
        # A 30 % weak rotor still holds altitude: the failure detector must not land it.
        assert "fc_failure" not in _kinds(m, "key")
        assert m.faults.injected == 5
        assert {"brake", "map_changed", "fault_gust_end"} <= set(_kinds(m))
    same_a, same_b = (_positions(tmp_path / f, "leader") for f in ("a", "b"))
    pd.testing.assert_frame_equal(same_a, same_b)
    other = _positions(tmp_path / "c", "leader")
    assert not np.allclose(same_a["x_m"].to_numpy(), other["x_m"].to_numpy())


@pytest.mark.slow
def test_follower_failure_mission_completes_and_records_the_detection(tmp_path) -> None:
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None)
    m = run_mission(FOLLOWER_FAILURE, config).metrics
    assert m.exit_status == "completed" and m.flight.collisions == 0, m.exit_reason
    assert m.flight.fov_intrusion_s == 0.0
    detected = [e for e in m.events if e.uav == "fill" and e.kind.startswith("lost_")]
    assert detected and 120.0 < detected[0].t_s <= 121.5 + 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("thrust_loss", [0.5, 0.7])
def test_motor_loss_the_key_cannot_hold_is_detected_and_lands_the_crew_flies_on(
    tmp_path, thrust_loss
) -> None:
    """A rotor that loses half (or 70 %) of its thrust: the key sinks with its plans, so only
    the flight controller's failure detector can see it (rotor saturated, sinking below the
    velocity setpoint); it lands, its contacts with the floor are touchdowns, nobody else
    touches anything and the fill takes the key light."""
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None, duration_s=20.0)
    m = run_mission(CI_SHORT, config, [f"motor_loss:key@10,motor=2,thrust_loss={thrust_loss}"])
    m = m.metrics
    assert m.exit_status == "cut_short" and m.flight.collisions == 0, m.exit_reason
    key = [e for e in m.events if e.uav == "key"]
    kinds = [e.kind for e in key]
    failure = next(e for e in key if e.kind == "fc_failure")
    assert 10.0 < failure.t_s < 11.0 and "cannot hold altitude" in failure.detail
    assert kinds.index("fc_failure") < kinds.index("touchdown")
    assert "mpc_halted" in kinds and kinds.count("touchdown") == 1
    assert any(e.kind == "role_change" and "fill → key" in e.detail for e in m.events)
    leader = _positions(tmp_path, "leader")
    assert leader.loc[leader.t_s > 12.0, "x_m"].diff().abs().sum() > 1.0  # still filming
