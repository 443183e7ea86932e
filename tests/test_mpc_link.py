"""The link from plans to flight-controller setpoints, sampled at the outer rate (100 Hz)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lightcrew.controllers.plans import Plan
from lightcrew.controllers.setpoint_link import PlanSampler, SetpointLink
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

OUTER_RATE_HZ = 100.0


def _plan() -> Plan:
    rng = np.random.default_rng(4)
    n = 8
    inputs = np.column_stack(
        [rng.uniform(0.2, 1.5, n), rng.uniform(-1, 1, n), rng.uniform(-1.5, 1.5, n)]
    )
    return Plan(
        uav="key", start_time_s=10.0, step_s=0.5,
        start_pose=np.array([1.0, 2.0, 1.5, 0.4]), start_gimbal_yaw_rad=3.0,
        inputs=inputs, gimbal_rates_rad_s=rng.uniform(-0.5, 0.5, n),
        previous_input=np.zeros(3), previous_gimbal_rate=0.0,
        gimbal_pitch_rad=np.linspace(-0.3, 0.1, n),
    )  # fmt: skip


def test_samples_hit_the_plan_points_and_carry_consistent_feed_forward():
    plan = _plan()
    sampler = PlanSampler(plan)
    times = plan.start_time_s + np.arange(0, 4.0, 1.0 / OUTER_RATE_HZ)
    samples = [sampler.sample(t) for t in times]
    trajectory = [s[0] for s in samples]
    assert all(isinstance(t, TrajectorySetpoint) for t in trajectory)
    assert all(isinstance(s[1], GimbalSetpoint) for s in samples)
    position = np.array([t.position_m for t in trajectory])
    velocity = np.array([t.velocity_m_s for t in trajectory])
    acceleration = np.array([t.acceleration_m_s2 for t in trajectory])
    # Transition points: sample index 50·k is the start of arc k (k = 1..7).
    for k in range(1, 8):
        np.testing.assert_allclose(position[50 * k], plan.positions_m[k - 1], atol=1e-9)
        gimbal = samples[50 * k][1]
        assert gimbal.yaw_rad == pytest.approx(math.remainder(plan.gimbal_yaw_rad[k - 1], math.tau))
        assert gimbal.pitch_rad == pytest.approx(plan.gimbal_pitch_rad[k - 1])
    # Feed-forward is the derivative of the sampled path (within each arc).
    dt = 1.0 / OUTER_RATE_HZ
    inner = np.ones(len(times), bool)
    inner[::50] = False
    inner[49::50] = False
    finite_velocity = np.gradient(position, dt, axis=0)
    np.testing.assert_allclose(finite_velocity[inner][1:-1], velocity[inner][1:-1], atol=2e-3)
    finite_acceleration = np.gradient(velocity, dt, axis=0)
    np.testing.assert_allclose(
        finite_acceleration[inner][1:-1], acceleration[inner][1:-1], atol=2e-2
    )
    # Yaw follows the direction of travel, its rate is K·v.
    for t in trajectory[::37]:
        assert math.atan2(t.velocity_m_s[1], t.velocity_m_s[0]) == pytest.approx(
            t.yaw_rad, abs=1e-9
        )
    assert trajectory[10].yaw_rate_rad_s == pytest.approx(plan.inputs[0, 2] * plan.inputs[0, 0])


def test_past_the_horizon_the_uav_holds_the_last_point_at_rest():
    plan = _plan()
    link = SetpointLink()
    link.update({"key": plan})
    trajectory, gimbal = link.setpoints("key", plan.start_time_s + 9.0)
    np.testing.assert_allclose(trajectory.position_m, plan.positions_m[-1])
    assert trajectory.velocity_m_s == (0.0, 0.0, 0.0)
    assert gimbal.pitch_rad == pytest.approx(plan.gimbal_pitch_rad[-1])
    with pytest.raises(KeyError):
        link.setpoints("leader", 0.0)
