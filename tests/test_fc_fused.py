"""The compiled rate loop gives the bits of the reference one.

``RateControl.run_python`` composes the documented pieces (:func:`attitude_rates`, the rate PID
with its anti-windup, :meth:`Airframe.allocate`); ``sim/rate_loop.py`` compiles the same
arithmetic to C, on a buffer whose layout is one named table. The two must agree bit for bit on
random inputs that reach every clamp and saturation branch, and in closed loop.
"""

from __future__ import annotations

import copy
import logging
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis_tiers import examples

from lightcrew import native
from lightcrew.sim import rate_loop
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import FlightController, Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.rate_loop import FIELDS, LAYOUT, SIZE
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
    python.rate_control.slot = None
    return compiled, python


def test_the_compiled_rate_loop_is_built_here() -> None:
    # gcc is a dependency (the MPC compiles with it too): a missing kernel fails, not skips.
    assert rate_loop.kernel() is not None


@settings(max_examples=examples(150), deadline=None)
@given(st.lists(tick, min_size=1, max_size=6), st.booleans())
def test_compiled_rate_loop_equals_the_reference(airframe, ticks, rates_mode) -> None:
    compiled, python = controllers(airframe)
    assert compiled.rate_control.slot is not None and python.rate_control.slot is None
    for fc in (compiled, python):
        fc.commander.mode = Mode.OFFBOARD
    for q, w, qd, thrust, ff in ticks:
        for fc in (compiled, python):
            if rates_mode:
                fc.commander.setpoint = RatesSetpoint((w[2], -w[0], 0.5 * w[1]), thrust)
            fc.attitude_setpoint = unit(qd)
            fc.thrust_setpoint_n = thrust
            fc._yaw_rate_ff = ff
        s = state(q, w)
        assert compiled._inner(s) == python._inner(s)
        assert compiled.rates_setpoint == tuple(python.rates_setpoint)
        values = compiled.rate_control.slot.values
        assert values[FIELDS["RATE_INT"].slice] == python.rate_control.rate_integral
        assert values[FIELDS["RATE_DOT"].slice] == python.rate_control.rate_derivative


def fly(kernel: str, monkeypatch) -> np.ndarray:
    """5 s of two UAVs on a circle with feed-forward and a sweeping gimbal; the qpos history."""
    monkeypatch.setenv("LIGHTCREW_FC_KERNEL", kernel)
    sim = Simulation(
        Fleet.build([UavSpec("a", "camera", (0, 0, 2)), UavSpec("b", "light", (4, 0, 2))])
    )
    sim.reset()
    assert all((fc.rate_control.slot is None) == (kernel == "python") for fc in sim.controllers)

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


@pytest.mark.slow
def test_closed_loop_flight_is_the_same_with_either_rate_loop(monkeypatch) -> None:
    compiled = fly("c", monkeypatch)
    python = fly("python", monkeypatch)
    assert compiled.shape == python.shape
    assert np.array_equal(compiled, python), np.abs(compiled - python).max()


# ------------------------------------------------------------------------------- the layout


def test_the_buffer_layout_is_one_table_both_sides_read() -> None:
    # Offsets follow from the table's order; sections are contiguous and in order.
    offset = 0
    for section, name, length, _ in LAYOUT:
        field = FIELDS[name]
        assert (field.section, field.offset, field.length) == (section, offset, length)
        offset += length
    assert offset == SIZE == 78
    assert rate_loop.CONSTANTS.stop == SIZE
    assert (rate_loop.OUTPUTS.stop - rate_loop.OUTPUTS.start) == 7  # rates (3), thrusts (4)
    # The C source takes every offset from the generated defines, none written as a number.
    defines = dict(re.findall(r"^#define (\w+) (\d+) ", rate_loop.C_SOURCE, re.MULTILINE))
    assert defines == {name: str(f.offset) for name, f in FIELDS.items()}
    body = rate_loop.C_SOURCE[len(rate_loop.C_DEFINES) :]
    assert not re.search(r"\bb\s*\[\s*\d|\bb\s*\+\s*\d", body)
    for name in FIELDS:
        assert re.search(rf"\b{name}\b", body), f"{name} is not used by the C code"


def test_the_slot_takes_every_constant_by_name(airframe) -> None:
    fc = FlightController(airframe)
    constants = fc.rate_control.constants
    slot = rate_loop.Slot(constants)
    for name, value in constants.items():
        expected = (value,) if isinstance(value, float | int) else tuple(value)
        assert tuple(slot.values[FIELDS[name].slice]) == expected
    with pytest.raises(ValueError, match="constants"):
        rate_loop.Slot({k: v for k, v in constants.items() if k != "MIXER"})
    with pytest.raises(ValueError, match="MIXER"):
        rate_loop.Slot({**constants, "MIXER": (1.0,) * 15})


def test_without_a_compiler_one_warning_then_python(monkeypatch, tmp_path, caplog) -> None:
    kernel = copy.copy(rate_loop._KERNEL)
    kernel.forget()
    monkeypatch.setattr(rate_loop, "_KERNEL", kernel)
    monkeypatch.setattr(native, "COMPILER", "no-such-compiler-lightcrew")
    monkeypatch.setenv("LIGHTCREW_CACHE_DIR", str(tmp_path))
    with caplog.at_level(logging.WARNING, logger=rate_loop.__name__):
        assert rate_loop.kernel() is None
        assert rate_loop.kernel() is None
    warnings = [r for r in caplog.records if "rate loop in Python" in r.getMessage()]
    assert len(warnings) == 1 and "no-such-compiler-lightcrew" in warnings[0].getMessage()
