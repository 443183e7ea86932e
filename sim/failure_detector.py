"""The flight controller's failure detector: a UAV that can no longer hold its attitude or its
altitude lands at once (PX4's ``failure_detector`` module, with one check of our own).

Two checks, each a condition that must hold without a break for its trigger time:

- **attitude** (PX4 ``FD_FAIL_R`` / ``FD_FAIL_P``, ``FD_FAIL_R_TTRI``): the tilt from level
  beyond ``fd_fail_tilt_deg`` for ``fd_fail_ttri_s``;
- **altitude** (ours; PX4 finds a failed motor from its ESC's current, ``FD_ACT_EN``, which a
  simulated ESC cannot report): a rotor commanded at its thrust limit (``fd_sat_share`` of it)
  while the UAV sinks more than ``fd_sink_m_s`` below the position loop's vertical velocity
  setpoint, for ``fd_sink_ttri_s``. That is a UAV whose rotors cannot give the thrust asked —
  a damaged or weak rotor, an unknown payload beyond its reserve.

A saturated rotor alone is no failure (a climb or a hard brake saturates one for a few tenths of
a second), nor is a velocity error alone (a gust); both together, for half a second, are. The
MPC replans from the state it is given, so its plans sink with the UAV; the detector therefore
compares against the flight controller's own setpoints, never the plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lightcrew.sim.fc_params import FlightControllerParams


@dataclass(frozen=True)
class FailureCheck:
    """What the detector measured at one outer tick."""

    tilt_rad: float
    """Angle between the body's z axis and the world's, rad."""
    rotor_share_max: float
    """Largest commanded rotor thrust as a share of the rotor's limit."""
    rotor_index: int
    """Which rotor (1..4, PX4 order) that is."""
    sink_error_m_s: float
    """Vertical velocity setpoint minus vertical velocity, m/s (positive: sinking below it)."""


class FailureDetector:
    """Debounced attitude and altitude checks of one UAV (call :meth:`update` at the outer rate)."""

    def __init__(self, params: FlightControllerParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Forget the conditions seen so far."""
        self._tilted_since: float | None = None
        self._sinking_since: float | None = None

    def update(self, time_s: float, check: FailureCheck) -> str | None:
        """The failure found at ``time_s`` (a sentence for the event log), or None."""
        p = self.params
        tilted = check.tilt_rad > math.radians(p.fd_fail_tilt_deg)
        self._tilted_since = _since(self._tilted_since, tilted, time_s)
        if self._tilted_since is not None and time_s - self._tilted_since >= p.fd_fail_ttri_s:
            return (
                f"attitude failure: tilted {math.degrees(check.tilt_rad):.0f}° "
                f"(> {p.fd_fail_tilt_deg:g}°) for {p.fd_fail_ttri_s:g} s"
            )
        sinking = check.rotor_share_max >= p.fd_sat_share and check.sink_error_m_s > p.fd_sink_m_s
        self._sinking_since = _since(self._sinking_since, sinking, time_s)
        if self._sinking_since is not None and time_s - self._sinking_since >= p.fd_sink_ttri_s:
            return (
                f"cannot hold altitude: rotor {check.rotor_index} at its thrust limit and "
                f"sinking {check.sink_error_m_s:.2f} m/s below the setpoint "
                f"(> {p.fd_sink_m_s:g} m/s) for {p.fd_sink_ttri_s:g} s"
            )
        return None


def _since(since_s: float | None, holds: bool, time_s: float) -> float | None:
    if not holds:
        return None
    return time_s if since_s is None else since_s
