"""Closed-loop acceptance of the Pixhawk-like flight controller (the foundation issue's list).

Every figure asserted here is also reported in docs/flight.md ("Measured"), from these runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flight_helpers import Trace, first_time, go_offboard, last_time, make_sim

from lightcrew.sim.estimator import EstimatorNoise
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.fleet import UavSpec
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.setpoints import (
    AttitudeSetpoint,
    GimbalSetpoint,
    RatesSetpoint,
    TrajectorySetpoint,
)

pytestmark = pytest.mark.slow

HOME = np.array([0.0, 0.0, 2.0])
#: A realistic estimate: a few millimetres of localisation noise, IMU noise.
NOISY = EstimatorNoise(
    position_std_m=0.005, velocity_std_m_s=0.01, attitude_std_rad=0.002, gyro_std_rad_s=0.005
)


def test_hover_30_s_holds_position_without_drift() -> None:
    sim = make_sim(noise=NOISY, seed=1)
    trace = Trace(sim, "uav")
    sim.run(30.0)
    err = trace.position - HOME
    rms = math.sqrt(np.mean(np.sum(err**2, axis=1)))
    assert rms < 0.02
    n = len(err) // 6  # first and last 5 s
    assert np.abs(err[-n:].mean(axis=0) - err[:n].mean(axis=0)).max() < 0.01


def test_lateral_push_recovers_within_5_s() -> None:
    sim = make_sim()
    uav = sim.fleet.uav("uav")
    trace = Trace(sim, "uav")

    def push(s):  # 3 N along +x for 1 s from t = 1 s
        s.data.xfrc_applied[uav.body_id, 0] = 3.0 if 1.0 <= s.time_s < 2.0 else 0.0

    sim.every(sim.dt, push)
    sim.run(9.0)
    deviation = np.linalg.norm(trace.position - HOME, axis=1)
    peak = deviation.max()
    back = last_time(trace.t, deviation > 0.10) - 2.0  # from the end of the push
    print(f"push: peak deviation {peak:.3f} m, back within 10 cm {back:.2f} s after the push")
    assert 0.2 < peak < 0.6
    assert back < 5.0
    assert deviation[trace.t > 8.0].max() < 0.05


def test_velocity_step_rise_and_overshoot() -> None:
    sim = make_sim()
    trace = Trace(sim, "uav")
    go_offboard(sim, "uav", lambda t: TrajectorySetpoint(velocity_m_s=(1.0, 0.0, 0.0)))
    start = sim.time_s
    sim.run(6.0)
    vx = trace.velocity[:, 0]
    rise = first_time(trace.t, vx >= 0.9) - start
    overshoot = vx.max() - 1.0
    print(f"velocity step: 90 % after {rise:.2f} s, overshoot {100 * overshoot:.1f} %")
    assert rise < 1.5
    assert overshoot < 0.25
    assert vx[-1] == pytest.approx(1.0, abs=0.06)  # PX4's PI without feed-forward settles slowly
    assert np.abs(trace.position[:, 2] - 2.0).max() < 0.05


def smooth_circle(t: float, radius: float = 2.0, speed: float = 1.0, ramp: float = 4.0):
    """A circle flown from rest: speed rises as a smoothstep over ``ramp`` s, then constant."""
    if t < ramp:
        u = t / ramp
        arc, v, dv = (
            speed * ramp * (u**3 - u**4 / 2),
            speed * (3 * u**2 - 2 * u**3),
            speed * (6 * u - 6 * u**2) / ramp,
        )
    else:
        arc, v, dv = speed * (ramp / 2 + t - ramp), speed, 0.0
    th = arc / radius
    c, s = math.cos(th), math.sin(th)
    position = (radius * (c - 1), radius * s, 2.0)
    velocity = (-v * s, v * c, 0.0)
    acceleration = (-dv * s - v * v / radius * c, dv * c - v * v / radius * s, 0.0)
    return position, velocity, acceleration, th + math.pi / 2, v / radius


def test_tracks_a_smooth_planned_trajectory_with_feed_forward() -> None:
    sim = make_sim()
    trace = Trace(sim, "uav")

    def setpoint(t):
        p, v, a, yaw, yaw_rate = smooth_circle(t)
        return TrajectorySetpoint(p, v, a, yaw, yaw_rate)

    go_offboard(sim, "uav", setpoint, period_s=0.01)
    sim.run(20.0)
    ref = np.array([smooth_circle(t)[0] for t in trace.t])
    err = np.linalg.norm(trace.position - ref, axis=1)
    print(f"circle at 1 m/s: max error {err.max():.3f} m, RMS {math.sqrt(np.mean(err**2)):.3f} m")
    assert err.max() < 0.10
    assert np.linalg.norm(trace.velocity[-1]) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("yaw", [math.pi / 2, math.pi - 0.01])
def test_yaw_only_command_keeps_roll_and_pitch_under_1_deg(yaw: float) -> None:
    sim = make_sim()
    trace = Trace(sim, "uav")
    go_offboard(sim, "uav", lambda t: TrajectorySetpoint(position_m=tuple(HOME), yaw_rad=yaw))
    sim.run(6.0)
    assert np.abs(trace.roll_pitch_deg()).max() < 1.0
    assert math.degrees(trace.yaw[-1]) == pytest.approx(math.degrees(yaw), abs=1.0)
    assert np.linalg.norm(trace.position - HOME, axis=1).max() < 0.02


def test_tilt_limit_holds_under_aggressive_commands() -> None:
    sim = make_sim()
    trace = Trace(sim, "uav")
    tilt_max = sim.controller("uav").params.mpc_tiltmax_air_deg

    def setpoint(t):
        if t < 3.0:  # full speed one way, then the other
            return TrajectorySetpoint(velocity_m_s=(2.0, 0.0, 0.0))
        if t < 6.0:
            return TrajectorySetpoint(velocity_m_s=(-2.0, 0.0, 0.0))
        # a feed-forward far beyond the airframe: 2 g sideways
        return TrajectorySetpoint(velocity_m_s=(0.0, 0.0, 0.0), acceleration_m_s2=(0.0, 20.0, 0.0))

    go_offboard(sim, "uav", setpoint)
    sim.run(7.0)
    print(f"aggressive commands: peak tilt {trace.tilt_deg.max():.1f}° (limit {tilt_max}°)")
    assert trace.tilt_deg.max() < tilt_max + 1.0
    assert trace.tilt_deg.max() > tilt_max - 2.0, "the commands must reach the limit"
    assert np.abs(trace.position[:, 2] - 2.0).max() < 0.15


def test_rotor_saturation_does_not_wind_up_the_integrators() -> None:
    """A downward 14 N and sideways 5 N load for 1.5 s needs more than the rotors give.

    The failure detector is off: with it on, a UAV that cannot hold altitude for 0.5 s lands
    (the next test); here the integrators' anti-windup is what is tested."""
    home = np.array([0.0, 0.0, 8.0])
    sim = make_sim(
        UavSpec("uav", "camera", tuple(home)), fc_params=FlightControllerParams(fd_enabled=False)
    )
    uav = sim.fleet.uav("uav")
    fc = sim.controller("uav")
    trace = Trace(sim, "uav")
    saturated, vertical_integral = [], []

    def load(s):
        on = 1.0 <= s.time_s < 2.5
        s.data.xfrc_applied[uav.body_id, :3] = (5.0, 0.0, -14.0) if on else (0.0, 0.0, 0.0)
        if on:
            saturated.append(max(s.data.actuator_force[:4]) >= 8.55 - 1e-6)
        vertical_integral.append(fc.position_control.velocity_integral[2])

    sim.every(sim.dt, load)
    sim.run(12.0)
    assert np.mean(saturated) > 0.5, "the rotors must actually saturate"
    after = trace.t >= 2.5
    err = np.linalg.norm(trace.position - home, axis=1)
    print(
        f"saturation: sank {home[2] - trace.position[:, 2].min():.2f} m, overshoot "
        f"{trace.position[after, 2].max() - home[2]:.3f} m, back within 10 cm "
        f"{last_time(trace.t, err > 0.1) - 2.5:.2f} s after"
    )
    assert trace.position[after, 2].max() < home[2] + 0.1  # no wound-up climb past the setpoint
    assert trace.tilt_deg.max() < 35.0
    assert max(abs(v) for v in vertical_integral) <= 9.81
    assert last_time(trace.t, err > 0.1) - 2.5 < 8.0


def test_an_overload_the_rotors_cannot_hold_is_a_failure_and_lands() -> None:
    """The same load with the failure detector on: saturated and sinking for 0.5 s → LAND."""
    sim = make_sim(UavSpec("uav", "camera", (0.0, 0.0, 8.0)))
    uav = sim.fleet.uav("uav")
    fc = sim.controller("uav")

    def load(s):
        on = 1.0 <= s.time_s < 2.5
        s.data.xfrc_applied[uav.body_id, :3] = (5.0, 0.0, -14.0) if on else (0.0, 0.0, 0.0)

    sim.every(sim.dt, load)
    sim.run(3.0)
    failures = [e for e in fc.events if e.kind == "failure"]
    assert len(failures) == 1 and "cannot hold altitude" in failures[0].detail
    assert 1.5 <= failures[0].time_s < 2.5
    assert fc.mode is Mode.LAND


def test_setpoint_stream_loss_holds_then_lands_softly() -> None:
    sim = make_sim()
    fc = sim.controller("uav")
    trace = Trace(sim, "uav")
    go_offboard(
        sim, "uav", lambda t: TrajectorySetpoint(position_m=(0.5, 0.0, 2.0)) if t < 4.0 else None
    )
    sim.run(16.0)
    modes = [(e.time_s, e.detail.split()[0]) for e in fc.events if e.kind == "mode"]
    last_setpoint = 3.98  # the 50 Hz stream's last message
    hold_at = next(t for t, m in modes if m == "hold" and t > 1.0)
    land_at = next(t for t, m in modes if m == "land")
    assert (
        last_setpoint + fc.params.com_of_loss_t
        <= hold_at
        <= last_setpoint + fc.params.com_of_loss_t + 0.011
    )
    assert land_at == pytest.approx(hold_at + fc.params.hold_then_land_s, abs=0.011)
    holding = (trace.t > hold_at) & (trace.t < land_at)
    assert np.linalg.norm(trace.position[holding] - (0.5, 0.0, 2.0), axis=1).max() < 0.05
    # Soft landing: touchdown (skids on the floor) at the land speed or less, disarmed, upright.
    touchdown = first_time(trace.t, trace.position[:, 2] < 0.205)
    vz = trace.velocity[np.searchsorted(trace.t, touchdown) - 1, 2]
    print(f"stream loss: hold {hold_at - last_setpoint:.2f} s after, touchdown at {-vz:.2f} m/s")
    assert -vz <= fc.params.mpc_land_speed + 0.05
    assert fc.mode is Mode.DISARMED and any(e.kind == "landed" for e in fc.events)
    assert trace.position[-1, 2] == pytest.approx(0.2, abs=0.01)
    assert trace.tilt_deg[-1] < 2.0
    assert np.abs(trace.position[-1, :2] - (0.5, 0.0)).max() < 0.1


def test_offboard_needs_a_setpoint_stream_and_an_armed_uav() -> None:
    sim = make_sim()
    fc, state = sim.controller("uav"), sim.state("uav")
    assert not fc.request_mode(Mode.OFFBOARD, state)
    fc.submit(TrajectorySetpoint(position_m=tuple(HOME)))
    sim.run(0.6)  # older than 1 / offboard_min_rate_hz
    assert not fc.request_mode(Mode.OFFBOARD, sim.state("uav"))
    fc.submit(TrajectorySetpoint(position_m=tuple(HOME)))
    assert fc.request_mode(Mode.OFFBOARD, sim.state("uav"))
    fc.disarm()
    assert fc.mode is Mode.DISARMED and not fc.request_mode(Mode.HOLD, sim.state("uav"))
    with pytest.raises(TypeError):
        fc.submit("up")  # type: ignore[arg-type]


def test_takeoff_from_the_ground() -> None:
    sim = make_sim(UavSpec("uav", "camera", (0.0, 0.0, 0.2)), airborne=False)
    fc = sim.controller("uav")
    trace = Trace(sim, "uav")
    sim.run(0.5)
    assert trace.position[-1, 2] == pytest.approx(0.2, abs=0.005), "disarmed: stays on the floor"
    fc.arm(sim.state("uav"))
    go_offboard(sim, "uav", lambda t: TrajectorySetpoint(position_m=(0.0, 0.0, 1.5)))
    sim.run(8.0)
    assert any(e.kind == "takeoff" for e in fc.events)
    assert trace.position[:, 2].max() < 1.5 + 0.1
    assert trace.position[-1] == pytest.approx((0.0, 0.0, 1.5), abs=0.02)


def test_attitude_and_rates_setpoints() -> None:
    sim = make_sim()
    fc = sim.controller("uav")
    trace = Trace(sim, "uav")
    weight = fc.airframe.mass_kg * 9.81
    roll = math.radians(10)
    quat = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    go_offboard(sim, "uav", lambda t: AttitudeSetpoint(quat, weight / math.cos(roll)))
    sim.run(1.0)
    assert trace.roll_pitch_deg()[-1] == pytest.approx((10.0, 0.0), abs=0.3)
    yaw_rate = math.radians(30)
    sim2 = make_sim()
    trace2 = Trace(sim2, "uav")
    go_offboard(sim2, "uav", lambda t: RatesSetpoint((0.0, 0.0, yaw_rate), weight))
    sim2.run(3.0)
    assert math.degrees(trace2.body_rates[-1, 2]) == pytest.approx(30.0, abs=0.3)
    assert trace2.tilt_deg.max() < 1.0


@pytest.mark.parametrize("variant", ["camera", "light"])
def test_gimbal_reaches_its_target_within_rate_limits(variant: str) -> None:
    sim = make_sim(UavSpec("uav", variant, tuple(HOME), yaw_rad=0.3))
    uav, fc = sim.fleet.uav("uav"), sim.controller("uav")
    trace = Trace(sim, "uav")
    axes = []

    def optical_axis(s):
        if uav.camera_id is not None:
            axes.append(-s.data.cam_xmat[uav.camera_id].reshape(3, 3)[:, 2])
        else:
            axes.append(s.data.light_xdir[uav.light_id].copy())

    sim.every(sim.dt, optical_axis)
    sim.run(0.5)
    target_yaw, target_pitch = math.radians(120), math.radians(-30)
    fc.submit_gimbal(GimbalSetpoint(yaw_rad=target_yaw, pitch_rad=target_pitch))
    sim.run(3.5)
    a = np.array(axes)
    yaw, pitch = np.unwrap(np.arctan2(a[:, 1], a[:, 0])), np.arcsin(np.clip(a[:, 2], -1, 1))
    assert math.degrees(abs(yaw[-1] - target_yaw)) < 2.0
    assert math.degrees(abs(pitch[-1] - target_pitch)) < 2.0
    p = fc.params
    assert np.abs(np.diff(yaw)).max() / sim.dt <= p.gimbal_yaw_rate_max_rad_s * 1.05
    assert np.abs(np.diff(pitch)).max() / sim.dt <= p.gimbal_pitch_rate_max_rad_s * 1.05
    # The servos' reaction torques do not upset the UAV.
    assert trace.tilt_deg.max() < 1.0
    assert np.linalg.norm(trace.position - HOME, axis=1).max() < 0.02
    # A yaw of the UAV itself: the gimbal keeps the optical axis on target (stabilised).
    go_offboard(sim, "uav", lambda t: TrajectorySetpoint(position_m=tuple(HOME), yaw_rad=-1.0))
    sim.run(4.0)
    a = np.array(axes[-1])
    assert math.degrees(abs(math.atan2(a[1], a[0]) - target_yaw)) < 2.0


@pytest.mark.parametrize("where", ["hull", "gimbal"])
def test_unmodelled_heavier_payload_still_hovers(where: str) -> None:
    """20 % of the UAV's mass more than the controller knows: on the hull (at the centre of mass),
    or on the gimbal, 12 cm ahead of it (the centre of mass moves 2 cm forward too)."""
    sim = make_sim()
    uav, fc = sim.fleet.uav("uav"), sim.controller("uav")
    body = uav.body_id if where == "hull" else uav.payload_body_id
    sim.model.body_mass[body] += 0.2 * uav.airframe.mass_kg
    trace = Trace(sim, "uav")
    sim.run(10.0)
    err = np.linalg.norm(trace.position - HOME, axis=1)
    print(
        f"+20 % on the {where}: deviation {err.max():.3f} m at most, "
        f"{err[trace.t >= 5].max() * 100:.1f} cm after 5 s, peak tilt {trace.tilt_deg.max():.1f}°"
    )
    assert err[trace.t >= 5.0].max() < 0.05
    assert fc.hover_thrust == pytest.approx(1.2 * fc.nominal_hover_thrust, rel=0.02)
    assert np.abs(trace.roll_pitch_deg()[trace.t >= 5.0]).max() < 1.0


def flight(seed: int) -> np.ndarray:
    sim = make_sim(
        UavSpec("a", "camera", (0.0, 0.0, 2.0)),
        UavSpec("b", "light", (3.0, 0.0, 2.0)),
        noise=NOISY,
        seed=seed,
    )
    trace = Trace(sim, "b")
    go_offboard(sim, "a", lambda t: TrajectorySetpoint(velocity_m_s=(0.5, 0.0, 0.0)))
    go_offboard(sim, "b", lambda t: TrajectorySetpoint(position_m=smooth_circle(t)[0]))
    sim.run(3.0)
    return np.hstack(
        [trace.position, trace.quaternion, sim.data.qpos[None, :].repeat(len(trace.t), 0)]
    )


def test_same_seed_and_commands_give_identical_trajectories() -> None:
    first, again, other = flight(5), flight(5), flight(6)
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)
