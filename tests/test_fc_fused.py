"""The compiled rate loop gives the bits of the reference one.

``FlightController._inner_python`` composes the documented pieces (:func:`attitude_rates`, the
rate PID with its anti-windup, :meth:`Airframe.allocate`); ``sim/rate_loop.py`` compiles the same
arithmetic to C. The two must agree bit for bit on random inputs that reach every clamp and
saturation branch, and in closed loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lightcrew.sim import rate_loop
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import FlightController, Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import GimbalSetpoint, RatesSetpoint, TrajectorySetpoint


@pytest.fixture(scope="module")
def airframe():
    return Fleet.build([UavSpec("u", "camera")]).uavs[0].airframe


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
def test_compiled_rate_loop_equals_the_reference(airframe, ticks, rates_mode) -> None:
    compiled, python = controllers(airframe)
    assert compiled._slot is not None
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
        assert compiled._inner(s) == python._inner_python(s)
        assert compiled.rates_setpoint == tuple(python.rates_setpoint)
        values = compiled._slot.values
        assert values[rate_loop.RATE_INT : rate_loop.RATE_INT + 3] == python._rate_int
        assert values[rate_loop.RATE_DOT : rate_loop.RATE_DOT + 3] == python._rate_dot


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
