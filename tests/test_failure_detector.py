"""The flight controller's failure detector (sim/failure_detector.py): each condition must hold
without a break for its trigger time, and a saturated rotor or a velocity error alone is no
failure."""

from __future__ import annotations

import math

import pytest

from lightcrew.sim.failure_detector import FailureCheck, FailureDetector
from lightcrew.sim.fc_params import FlightControllerParams

LEVEL = 0.05  # rad


def _run(detector, checks, dt_s=0.01):
    """Feed ``checks`` (one per 10 ms tick); the first failure's time and text, or None."""
    for i, check in enumerate(checks):
        failure = detector.update(i * dt_s, check)
        if failure is not None:
            return i * dt_s, failure
    return None


def _ticks(n, tilt=LEVEL, share=0.6, sink=0.0):
    return [FailureCheck(tilt, share, 2, sink)] * n


def test_saturated_and_sinking_for_half_a_second_is_a_failure() -> None:
    found = _run(FailureDetector(FlightControllerParams()), _ticks(100, share=1.0, sink=0.6))
    assert found is not None
    t_s, text = found
    assert t_s == pytest.approx(0.5)
    assert "cannot hold altitude" in text and "rotor 2" in text


@pytest.mark.parametrize(
    "checks",
    [
        _ticks(300, share=1.0, sink=0.0),  # a long climb: saturated, on its setpoint
        _ticks(300, share=0.7, sink=1.0),  # a downdraft: far below the setpoint, thrust to spare
        (_ticks(40, share=1.0, sink=0.6) + _ticks(1)) * 5,  # 0.4 s episodes with a break
    ],
    ids=["saturated only", "sinking only", "short episodes"],
)
def test_one_condition_alone_or_short_episodes_are_no_failure(checks) -> None:
    assert _run(FailureDetector(FlightControllerParams()), checks) is None


def test_tilt_beyond_60_degrees_for_0_3_s_is_an_attitude_failure() -> None:
    tilted = _ticks(50, tilt=math.radians(70.0))
    t_s, text = _run(FailureDetector(FlightControllerParams()), tilted)
    assert t_s == pytest.approx(0.3) and "attitude failure" in text
    brief = _ticks(20, tilt=math.radians(70.0)) + _ticks(100)
    assert _run(FailureDetector(FlightControllerParams()), brief) is None


def test_thresholds_are_parameters_and_checked() -> None:
    strict = FlightControllerParams(fd_sink_ttri_s=0.2)
    t_s, _ = _run(FailureDetector(strict), _ticks(100, share=1.0, sink=0.6))
    assert t_s == pytest.approx(0.2)
    with pytest.raises(ValueError, match="fd_sat_share"):
        FlightControllerParams(fd_sat_share=1.5)
