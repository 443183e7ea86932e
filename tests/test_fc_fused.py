"""The fast rate loops give the bits of the reference one.

``FlightController._inner_python`` writes the attitude law and the mixer out in one function and
``sim/rate_loop.py`` compiles the same code to C. Both must equal, bit for bit, the composition of
the documented pieces (:func:`attitude_rates`, :meth:`Airframe.allocate`, the rate PID with its
anti-windup), on random inputs that reach every clamp and saturation branch, and in closed loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lightcrew.sim import rate_loop
from lightcrew.sim.attitude import attitude_rates
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import FlightController, Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import GimbalSetpoint, RatesSetpoint, TrajectorySetpoint


@pytest.fixture(scope="module")
def airframe():
    return Fleet.build([UavSpec("u", "camera")]).uavs[0].airframe


class ReferenceRateLoop:
    """The rate loop as it was written before it was fused: the pieces called one by one."""

    def __init__(self, fc: FlightController) -> None:
        self.fc = fc
        self.rate_int = [0.0, 0.0, 0.0]
        self.rate_dot = [0.0, 0.0, 0.0]
        self.rate_prev: tuple[float, float, float] | None = None

    def step(self, s: UavState) -> tuple[tuple[float, ...], tuple[float, float, float]]:
        fc, p = self.fc, self.fc.params
        sp = fc._setpoint
        if fc.mode is Mode.OFFBOARD and isinstance(sp, RatesSetpoint):
            rsp, thrust = sp.body_rates_rad_s, sp.thrust_n
        else:
            rate_max = tuple(
                math.radians(v)
                for v in (p.mc_rollrate_max_deg, p.mc_pitchrate_max_deg, p.mc_yawrate_max_deg)
            )
            rsp = attitude_rates(
                s.quaternion,
                fc.attitude_setpoint,
                (p.mc_roll_p, p.mc_pitch_p, p.mc_yaw_p),
                p.mc_yaw_weight,
                fc._yaw_rate_ff,
                rate_max,
            )
            thrust = fc.thrust_setpoint_n
        wx, wy, wz = s.body_rates_rad_s
        ex, ey, ez = rsp[0] - wx, rsp[1] - wy, rsp[2] - wz
        rd, prev = self.rate_dot, self.rate_prev
        if prev is not None:
            a, inv_dt = fc._rated_alpha, 1.0 / fc.inner_dt
            rd[0] += a * ((wx - prev[0]) * inv_dt - rd[0])
            rd[1] += a * ((wy - prev[1]) * inv_dt - rd[1])
            rd[2] += a * ((wz - prev[2]) * inv_dt - rd[2])
        self.rate_prev = (wx, wy, wz)
        ri = self.rate_int
        kpx, kpy, kpz = p.rate_roll_p, p.rate_pitch_p, p.rate_yaw_p
        kix, kiy, kiz = p.rate_roll_i, p.rate_pitch_i, p.rate_yaw_i
        kdx, kdy, kdz = p.rate_roll_d, p.rate_pitch_d, p.rate_yaw_d
        lim_rp, lim_y = p.rate_int_lim_rp, p.rate_int_lim_yaw
        alx = kpx * ex + ri[0] - kdx * rd[0]
        aly = kpy * ey + ri[1] - kdy * rd[1]
        alz = kpz * ez + ri[2] - kdz * rd[2]
        jx, jy, jz = fc.airframe.inertia_kg_m2
        alloc = fc.airframe.allocate(
            thrust,
            jx * alx + (jz - jy) * wy * wz,
            jy * aly + (jx - jz) * wz * wx,
            jz * alz + (jy - jx) * wx * wy,
        )
        dt = fc.inner_dt
        if alloc.roll_pitch_scale >= 1.0 or ex * alx < 0.0:
            v = ri[0] + kix * ex * dt
            ri[0] = lim_rp if v > lim_rp else (-lim_rp if v < -lim_rp else v)
        if alloc.roll_pitch_scale >= 1.0 or ey * aly < 0.0:
            v = ri[1] + kiy * ey * dt
            ri[1] = lim_rp if v > lim_rp else (-lim_rp if v < -lim_rp else v)
        if alloc.yaw_scale >= 1.0 or ez * alz < 0.0:
            v = ri[2] + kiz * ez * dt
            ri[2] = lim_y if v > lim_y else (-lim_y if v < -lim_y else v)
        return alloc.thrusts_n, tuple(rsp)


def unit(v: list[float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(a * a for a in v))
    return tuple(a / n for a in v)  # type: ignore[return-value]


quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda v: sum(a * a for a in v) > 0.01
)
rates = st.lists(st.floats(-12, 12), min_size=3, max_size=3)
tick = st.tuples(quats, rates, quats, st.floats(0, 60), st.sampled_from([0.0, 0.4, -1.2]))


def state(q, w) -> UavState:
    return UavState(0.0, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0), unit(q), tuple(w), 0.0, 0.0)


def controllers(airframe) -> tuple[FlightController, FlightController]:
    compiled = FlightController(airframe)
    python = FlightController(airframe)
    python._slot = None
    return compiled, python


def test_the_compiled_rate_loop_is_built_here() -> None:
    # gcc is a dependency (the MPC compiles with it too): a missing kernel fails, not skips.
    assert rate_loop.kernel() is not None


@settings(max_examples=150, deadline=None)
@given(st.lists(tick, min_size=1, max_size=6), st.booleans())
def test_fused_and_compiled_rate_loops_equal_the_reference(airframe, ticks, rates_mode) -> None:
    compiled, python = controllers(airframe)
    assert compiled._slot is not None
    reference = ReferenceRateLoop(python)
    for fc in (compiled, python):
        fc.mode = Mode.OFFBOARD
    for q, w, qd, thrust, ff in ticks:
        for fc in (compiled, python):
            if rates_mode:
                fc._setpoint = RatesSetpoint((w[2], -w[0], 0.5 * w[1]), thrust)
            fc.attitude_setpoint = unit(qd)
            fc.thrust_setpoint_n = thrust
            fc._yaw_rate_ff = ff
        s = state(q, w)
        want_thrusts, want_rates = reference.step(s)
        assert python._inner_python(s) == want_thrusts
        assert python.rates_setpoint == want_rates
        assert compiled._inner(s) == want_thrusts
        assert compiled.rates_setpoint == want_rates
        values = compiled._slot.values
        assert values[rate_loop.RATE_INT : rate_loop.RATE_INT + 3] == reference.rate_int
        assert python._rate_int == reference.rate_int
        assert values[rate_loop.RATE_DOT : rate_loop.RATE_DOT + 3] == reference.rate_dot


def fly(kernel: str, monkeypatch) -> np.ndarray:
    """5 s of two UAVs on a circle with feed-forward and a sweeping gimbal; the qpos history."""
    monkeypatch.setenv("LIGHTCREW_FC_KERNEL", kernel)
    sim = Simulation(
        Fleet.build([UavSpec("a", "camera", (0, 0, 2)), UavSpec("b", "light", (4, 0, 2))])
    )
    sim.reset()
    assert all((fc._slot is None) == (kernel == "python") for fc in sim.controllers)

    def stream(s: Simulation) -> None:
        t = s.time_s
        c, sn = math.cos(t), math.sin(t)
        for i, fc in enumerate(s.controllers):
            fc.submit(
                TrajectorySetpoint(
                    position_m=(4.0 * i + c - 1.0, sn, 2.0),
                    velocity_m_s=(-sn, c, 0.0),
                    acceleration_m_s2=(-c, -sn, 0.0),
                    yaw_rad=t + math.pi / 2,
                    yaw_rate_rad_s=1.0,
                )
            )
            fc.submit_gimbal(GimbalSetpoint(yaw_rad=-t, pitch_rad=-0.3 * sn))

    history = []
    sim.every(0.01, stream)
    sim.every(0.02, lambda s: history.append(s.data.qpos.copy()))
    sim.step(1)
    for fc, st_ in zip(sim.controllers, sim.states(), strict=True):
        assert fc.request_mode(Mode.OFFBOARD, st_)
    sim.run(5.0)
    return np.array(history)


def test_closed_loop_flight_is_the_same_with_either_rate_loop(monkeypatch) -> None:
    compiled = fly("c", monkeypatch)
    python = fly("python", monkeypatch)
    assert compiled.shape == python.shape
    assert np.array_equal(compiled, python), np.abs(compiled - python).max()
