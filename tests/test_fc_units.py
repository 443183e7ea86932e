"""Pieces of the flight controller on their own: setpoints, parameters, attitude law, mixer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_tiers import examples

from lightcrew.sim.attitude import (
    attitude_from_body_z,
    attitude_rates,
    limit_tilt,
    quat_from_yaw,
    quat_multiply,
    tilt_of,
    yaw_of,
)
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.hover_thrust import HoverThrustEstimator
from lightcrew.sim.setpoints import (
    AttitudeSetpoint,
    GimbalSetpoint,
    RatesSetpoint,
    TrajectorySetpoint,
    enu_from_ned,
    wrap_angle,
    yaw_enu_from_ned,
)

NO_LIMIT = (1e9, 1e9, 1e9)


@pytest.fixture(scope="module")
def airframe():
    return Fleet.build([UavSpec("u", "camera")]).uavs[0].airframe


def rotate(q, v):
    w, x, y, z = q
    p = quat_multiply(quat_multiply(q, (0.0, *v)), (w, -x, -y, -z))
    return np.array(p[1:])


unit_quats = (
    st.lists(st.floats(-1, 1), min_size=4, max_size=4)
    .filter(lambda v: sum(a * a for a in v) > 0.01)
    .map(lambda v: tuple(np.array(v) / np.linalg.norm(v)))
)


# ------------------------------------------------------------------------------- setpoints


def test_trajectory_setpoint_fields_and_validation() -> None:
    sp = TrajectorySetpoint(position_m=[1, 2, 3], yaw_rad=0.5)
    assert sp.position_m == (1.0, 2.0, 3.0) and sp.velocity_m_s is None
    with pytest.raises(ValueError, match="needs a position"):
        TrajectorySetpoint(yaw_rad=1.0)
    with pytest.raises(ValueError, match="finite"):
        TrajectorySetpoint(position_m=(0, math.nan, 0))
    with pytest.raises(ValueError, match="three numbers"):
        TrajectorySetpoint(velocity_m_s=(1, 2))
    with pytest.raises(ValueError, match="finite"):
        TrajectorySetpoint(velocity_m_s=(0, 0, 0), yaw_rate_rad_s=math.inf)


def test_other_setpoints() -> None:
    att = AttitudeSetpoint((2, 0, 0, 0), 20.0)
    assert att.quaternion == (1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        AttitudeSetpoint((1, 0, 0, 0), -1.0)
    with pytest.raises(ValueError, match="non-zero"):
        AttitudeSetpoint((0, 0, 0, 0), 1.0)
    assert RatesSetpoint((0, 0, 1), 10).body_rates_rad_s == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="required"):
        RatesSetpoint(None, 10)  # type: ignore[arg-type]
    assert GimbalSetpoint(yaw_rad=1).pitch_rad is None
    with pytest.raises(ValueError, match="finite"):
        GimbalSetpoint(pitch_rad=math.nan)


def test_ned_enu_conversions() -> None:
    assert enu_from_ned((1.0, 2.0, -3.0)) == (2.0, 1.0, 3.0)
    assert enu_from_ned(enu_from_ned((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)
    assert yaw_enu_from_ned(0.0) == pytest.approx(math.pi / 2)  # north
    assert yaw_enu_from_ned(math.pi / 2) == pytest.approx(0.0)  # east
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)


def test_params_validation() -> None:
    FlightControllerParams()
    with pytest.raises(ValueError, match="mpc_tiltmax_air_deg"):
        FlightControllerParams(mpc_tiltmax_air_deg=95)
    with pytest.raises(ValueError, match="mpc_xy_p must be >= 0"):
        FlightControllerParams(mpc_xy_p=-1)
    with pytest.raises(ValueError, match="finite"):
        FlightControllerParams(mpc_z_p=math.nan)
    with pytest.raises(ValueError, match="mc_yaw_weight"):
        FlightControllerParams(mc_yaw_weight=0)
    with pytest.raises(ValueError, match="hover"):
        FlightControllerParams(mpc_thr_hover=0.05)


# ------------------------------------------------------------------------------- attitude


@given(unit_quats, st.floats(-math.pi, math.pi))
def test_attitude_from_body_z_keeps_thrust_axis_and_heading(q, yaw) -> None:
    bz = rotate(q, (0, 0, 1))
    if bz[2] < 0.2:  # the controller never asks for more than 80° of tilt
        return
    qd = attitude_from_body_z(*bz, yaw)
    assert rotate(qd, (0, 0, 1)) == pytest.approx(bz, abs=1e-9)
    assert sum(c * c for c in qd) == pytest.approx(1.0)
    forward = rotate(qd, (1, 0, 0))
    assert abs(wrap_angle(math.atan2(forward[1], forward[0]) - yaw)) < 1e-6


def test_limit_tilt() -> None:
    b = limit_tilt(math.sin(0.9), 0.0, math.cos(0.9), 0.5)
    assert math.acos(b[2]) == pytest.approx(0.5)
    assert limit_tilt(0.0, 0.1, math.sqrt(1 - 0.01), 0.5) == (0.0, 0.1, math.sqrt(1 - 0.01))


@given(unit_quats)
def test_attitude_rates_vanish_at_the_setpoint(q) -> None:
    assert attitude_rates(q, q, (6.5, 6.5, 2.8), 0.4, 0.0, NO_LIMIT) == pytest.approx(
        (0, 0, 0), abs=1e-7
    )


@settings(max_examples=examples(200))
@given(unit_quats, unit_quats)
def test_attitude_rates_turn_towards_the_setpoint(q, qd) -> None:
    """Small steps along the commanded rates shrink the attitude error (yaw weight 1)."""
    err = lambda a: 1 - abs(sum(u * v for u, v in zip(a, qd, strict=True)))  # noqa: E731
    if err(q) < 1e-6:
        return
    w = np.array(attitude_rates(q, qd, (1.0, 1.0, 1.0), 1.0, 0.0, NO_LIMIT))
    h = 1e-4
    step = quat_multiply(q, (1.0, *(0.5 * h * w)))
    step = tuple(np.array(step) / np.linalg.norm(step))
    assert err(step) <= err(q) + 1e-12


def test_attitude_rates_pure_yaw_and_weight() -> None:
    q, qd = quat_from_yaw(0.0), quat_from_yaw(0.2)
    p, r, y = attitude_rates(q, qd, (6.5, 6.5, 2.8), 0.4, 0.0, NO_LIMIT)
    assert p == pytest.approx(0.0, abs=1e-12) and r == pytest.approx(0.0, abs=1e-12)
    # Yaw P 2.8 on a 0.2 rad error, with the weight's rescaling undone for small angles.
    assert y == pytest.approx(2.8 * 0.2, rel=1e-2)
    assert attitude_rates(q, quat_from_yaw(3.0), (6.5, 6.5, 2.8), 0.4, 0.0, (4, 4, 1.0))[2] == 1.0
    # Yaw-rate feed-forward about world z, seen from a level body: all on body z.
    assert attitude_rates(q, q, (6.5, 6.5, 2.8), 0.4, 0.3, NO_LIMIT) == pytest.approx((0, 0, 0.3))


def test_yaw_and_tilt_helpers() -> None:
    assert yaw_of(quat_from_yaw(2.0)) == pytest.approx(2.0)
    roll = (math.cos(0.15), math.sin(0.15), 0.0, 0.0)
    assert tilt_of(roll) == pytest.approx(0.3)


# ------------------------------------------------------------------------------- mixer


def wrench(airframe, thrusts):
    return np.linalg.inv(np.array(airframe.mixer)) @ np.array(thrusts)


def test_mixer_is_exact_inside_the_envelope(airframe) -> None:
    demand = (22.0, 0.3, -0.2, 0.05)
    alloc = airframe.allocate(*demand)
    assert wrench(airframe, alloc.thrusts_n) == pytest.approx(demand, abs=1e-9)
    assert (alloc.roll_pitch_scale, alloc.yaw_scale, alloc.thrust_shift_n) == (1.0, 1.0, 0.0)


def test_mixer_gives_up_yaw_first_then_thrust_then_roll_pitch(airframe) -> None:
    # Too much yaw at hover: roll, pitch and thrust kept, yaw cut.
    alloc = airframe.allocate(22.0, 0.5, 0.0, 2.0)
    w = wrench(airframe, alloc.thrusts_n)
    assert w[:3] == pytest.approx((22.0, 0.5, 0.0), abs=1e-9)
    assert 0 < alloc.yaw_scale < 1 and w[3] == pytest.approx(2.0 * alloc.yaw_scale)
    # Full thrust and a roll demand: the collective gives way, roll is kept.
    alloc = airframe.allocate(34.2, 1.0, 0.0, 0.0)
    w = wrench(airframe, alloc.thrusts_n)
    assert w[1] == pytest.approx(1.0) and alloc.thrust_shift_n < 0 and w[0] < 34.2
    # A roll demand beyond the rotors' spread: scaled, never out of range.
    alloc = airframe.allocate(17.0, 5.0, 0.0, 0.0)
    assert alloc.roll_pitch_scale < 1
    assert max(alloc.thrusts_n) == pytest.approx(8.55) and min(alloc.thrusts_n) == pytest.approx(
        0.0
    )


@given(st.floats(0, 60), st.floats(-5, 5), st.floats(-5, 5), st.floats(-1, 1))
def test_mixer_output_always_in_range(airframe, thrust, tx, ty, tz) -> None:
    alloc = airframe.allocate(thrust, tx, ty, tz)
    assert all(0.0 <= f <= airframe.rotor_thrust_max_n for f in alloc.thrusts_n)
    w = wrench(airframe, alloc.thrusts_n)
    # Roll and pitch keep their direction, scaled by the reported fraction.
    assert w[1] == pytest.approx(tx * alloc.roll_pitch_scale, abs=1e-6)
    assert w[2] == pytest.approx(ty * alloc.roll_pitch_scale, abs=1e-6)


# ------------------------------------------------------------------------------- hover thrust


def test_hover_thrust_estimator_converges_and_recovers_from_rejections() -> None:
    g = 9.81
    for true_hover, acc_noise in ((0.78, 0.5), (0.78, 0.2), (0.55, 0.5)):
        hte = HoverThrustEstimator(0.65, 0.0036, 0.1, acc_noise, 3.0)
        for _ in range(300):  # 3 s at 100 Hz; the thrust that holds the true hover
            hte.update(g * (0.7 / true_hover - 1), 0.7, 0.01)
        assert hte.hover_thrust == pytest.approx(true_hover, abs=0.005)
