"""PX4's commander for one UAV: arming, flight modes, the offboard stream and its failsafe.

Modes: DISARMED (rotors off), HOLD (brake and hold position and heading), OFFBOARD (follow the
latest setpoint), LAND (descend at ``mpc_land_speed``, disarm on touchdown). Failsafe: in
OFFBOARD, a setpoint stream older than ``com_of_loss_t`` switches to HOLD; still no stream after
``hold_then_land_s`` more, to LAND. The land detector (takeoff after a 0.1 m climb, touchdown when
still for ``land_detect_s``) lives here too, and the emergency landing that the failure detector
(:mod:`lightcrew.sim.failure_detector`) asks for. Every change is a :class:`FlightEvent`.

The commander decides *what* to fly — the latest offboard setpoint, the hold position, the
heading setpoint — and the position control (:mod:`lightcrew.sim.position_control`) flies it;
:class:`lightcrew.sim.flight_controller.FlightController` wires them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from lightcrew.sim.attitude import yaw_of
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.setpoints import AttitudeSetpoint, RatesSetpoint, Setpoint, TrajectorySetpoint


class Mode(enum.Enum):
    """Flight mode of the flight controller."""

    DISARMED = "disarmed"
    HOLD = "hold"
    OFFBOARD = "offboard"
    LAND = "land"


@dataclass(frozen=True)
class FlightEvent:
    """Something the flight controller did.

    ``kind`` is one of armed, disarmed, mode, failsafe, failure, takeoff, landed; ``detail`` says
    more.
    """

    time_s: float
    kind: str
    detail: str


class Commander:
    """Modes, arming, the offboard setpoint stream and the failsafe of one UAV."""

    def __init__(self, params: FlightControllerParams) -> None:
        self.params = params
        self.events: list[FlightEvent] = []
        self.mode = Mode.DISARMED
        self.now_s = 0.0
        """The clock, s: set by each update and, at the start of every tick, by the loop owner
        (so that a setpoint submitted by a task is stamped with that tick's time)."""
        self.setpoint: Setpoint | None = None
        """The latest offboard setpoint (flown in OFFBOARD)."""
        self._last_setpoint_s = -math.inf
        self._failsafe_since: float | None = None
        self.in_air = False
        """False from arming on the ground until the UAV has climbed 0.1 m (integrators held at
        zero meanwhile, as PX4's land detector does), and again after landing."""
        self._takeoff_z = 0.0
        self.hold_targets((0.0, 0.0, 0.0), 0.0)

    def hold_targets(self, position: tuple[float, float, float], yaw: float) -> None:
        """Hold ``position`` and heading ``yaw`` (rad), the land detector restarted."""
        self.hold_position = position
        """Where HOLD holds, m; LAND descends at its x, y."""
        self.yaw_setpoint_rad = yaw
        """The heading setpoint, rad: held in HOLD and LAND, set or advanced by the offboard
        trajectory setpoints (:meth:`offboard_heading`)."""
        self._land_still_since: float | None = None

    def reset(self, state: UavState) -> None:
        """DISARMED at ``state``'s time, position and heading; no events, no stream."""
        self.now_s = state.time_s
        self.events = []
        self.setpoint = None
        self._last_setpoint_s = -math.inf
        self._failsafe_since = None
        self.hold_targets(state.position_m, yaw_of(state.quaternion))
        self.mode = Mode.DISARMED

    def arm(self, state: UavState) -> None:
        """Arm in HOLD at ``state``'s position and heading (the caller checks it is disarmed).

        The UAV counts as on the ground until it has climbed 0.1 m above where it was armed.
        """
        self.hold_targets(state.position_m, yaw_of(state.quaternion))
        self.in_air = False
        self._takeoff_z = state.position_m[2]
        self._event("armed", "")
        self._set_mode(Mode.HOLD, "armed")

    def disarm(self) -> None:
        """Rotors off at once (a kill switch: the UAV falls if airborne)."""
        if self.mode is not Mode.DISARMED:
            self._set_mode(Mode.DISARMED, "disarm command")
            self._event("disarmed", "command")

    def request_mode(self, mode: Mode, state: UavState) -> bool:
        """Ask for ``mode``; False (and no change) when refused.

        OFFBOARD needs an armed UAV and a setpoint stream of at least ``offboard_min_rate_hz``
        (a setpoint younger than its period), as PX4 requires. HOLD holds ``state``'s position;
        LAND descends from it. DISARMED is :meth:`disarm`.
        """
        if mode is Mode.DISARMED:
            self.disarm()
            return True
        if self.mode is Mode.DISARMED:
            return False
        if mode is Mode.OFFBOARD:
            if self.now_s - self._last_setpoint_s > 1.0 / self.params.offboard_min_rate_hz:
                return False
            self._failsafe_since = None
        elif mode is Mode.HOLD:
            self._enter_hold(state)
        elif mode is Mode.LAND:
            self.hold_position = state.position_m
        self._set_mode(mode, "requested")
        return True

    def submit(self, setpoint: Setpoint) -> None:
        """Receive an offboard setpoint (keeps the stream alive; used in OFFBOARD)."""
        if not isinstance(setpoint, TrajectorySetpoint | AttitudeSetpoint | RatesSetpoint):
            raise TypeError(f"not a setpoint: {setpoint!r}")
        self.setpoint = setpoint
        self._last_setpoint_s = self.now_s
        if self._failsafe_since is not None and self.mode is not Mode.LAND:
            self._failsafe_since = None
            self._event("failsafe", "setpoint stream regained: holding until offboard is requested")

    @property
    def setpoint_age_s(self) -> float:
        """Time since the latest offboard setpoint arrived, s (inf before the first)."""
        return self.now_s - self._last_setpoint_s

    # ----------------------------------------------------------------------------- each tick

    def update_failsafe(self, s: UavState) -> Mode:
        """At each outer tick: OFFBOARD → HOLD when the stream is lost, HOLD → LAND when it stays
        lost; returns the mode to fly."""
        p = self.params
        now = s.time_s
        mode = self.mode
        if mode is Mode.OFFBOARD and now - self._last_setpoint_s > p.com_of_loss_t:
            self._failsafe_since = now
            self._event("failsafe", f"setpoint stream lost for {p.com_of_loss_t:.2f} s: hold")
            self._enter_hold(s)
            self._set_mode(Mode.HOLD, "failsafe")
        elif (
            mode is Mode.HOLD
            and self._failsafe_since is not None
            and now - self._failsafe_since >= p.hold_then_land_s
        ):
            self._event(
                "failsafe", f"no setpoint stream after {p.hold_then_land_s:.1f} s of hold: land"
            )
            self.hold_position = s.position_m
            self._set_mode(Mode.LAND, "failsafe")
        return self.mode

    def offboard_heading(
        self, yaw_rad: float | None, yaw_rate_rad_s: float | None, dt: float
    ) -> float:
        """The heading setpoint for a trajectory setpoint's ``yaw_rad`` and ``yaw_rate_rad_s``:
        its yaw; without one the heading advanced by the yaw rate over ``dt`` s; with neither the
        heading held."""
        if yaw_rad is not None:
            self.yaw_setpoint_rad = yaw_rad
        elif yaw_rate_rad_s is not None:
            self.yaw_setpoint_rad += yaw_rate_rad_s * dt
        return self.yaw_setpoint_rad

    def emergency_land(self, s: UavState, reason: str) -> None:
        """The failure detector found ``reason``: LAND from where the UAV is, now."""
        self._event("failure", reason)
        self._failsafe_since = None
        self.hold_position = s.position_m
        self._set_mode(Mode.LAND, "failure detected")

    def update_takeoff(self, s: UavState) -> bool:
        """Whether the UAV is in the air (the takeoff event once it has climbed 0.1 m)."""
        if not self.in_air and s.position_m[2] > self._takeoff_z + 0.1:
            self.in_air = True
            self._event("takeoff", f"at z = {s.position_m[2]:.3f} m")
        return self.in_air

    def detect_landing(self, s: UavState) -> None:
        """In LAND: touchdown (no vertical motion for ``land_detect_s``) disarms."""
        vx, vy, vz = s.velocity_m_s
        still = abs(vz) < 0.1 and vx * vx + vy * vy < 0.04
        if not still:
            self._land_still_since = None
        elif self._land_still_since is None:
            self._land_still_since = s.time_s
        elif s.time_s - self._land_still_since >= self.params.land_detect_s:
            self._event("landed", f"at z = {s.position_m[2]:.3f} m")
            self.in_air = False
            self._set_mode(Mode.DISARMED, "landed")
            self._event("disarmed", "landed")

    # ----------------------------------------------------------------------------- helpers

    def _enter_hold(self, s: UavState) -> None:
        """Hold where a brake at ``mpc_acc_hor`` would stop, at the current heading."""
        a = self.params.mpc_acc_hor
        (px, py, pz), (vx, vy, vz) = s.position_m, s.velocity_m_s
        k = math.sqrt(vx * vx + vy * vy + vz * vz) / (2.0 * a) if a > 0 else 0.0
        self.hold_position = (px + k * vx, py + k * vy, pz + k * vz)
        self.yaw_setpoint_rad = yaw_of(s.quaternion)

    def _set_mode(self, mode: Mode, reason: str) -> None:
        if mode is not self.mode:
            self.mode = mode
            self._event("mode", f"{mode.value} ({reason})")

    def _event(self, kind: str, detail: str) -> None:
        self.events.append(FlightEvent(self.now_s, kind, detail))
