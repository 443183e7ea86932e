"""The Pixhawk-like flight controller of one UAV: PX4's commander, position control and rate
control, wired as PX4 wires its modules.

    commander (:mod:`lightcrew.sim.commander`): arming, modes, the offboard stream, failsafes,
        the land detector; decides what to fly (the setpoint, the hold position, the heading)
    outer loop (position rate, 100 Hz), :mod:`lightcrew.sim.position_control`:
      position P → velocity PID → acceleration → thrust vector → attitude setpoint and
      collective thrust; the hover-thrust estimate; the gimbal joints (:mod:`lightcrew.sim.gimbal`);
      the failure detector (:mod:`lightcrew.sim.failure_detector`), which lands a UAV that cannot
      hold its attitude or altitude
    inner loop (rate loop, 500 Hz), :mod:`lightcrew.sim.rate_control`:
      quaternion attitude P → body-rate PID → allocation → four rotor thrusts (compiled:
      :mod:`lightcrew.sim.rate_loop`, a named buffer layout shared with its C code)

:class:`FlightController` is the one object the loop owner, the fleet, the runner and the
setpoint link talk to; it holds the setpoints passed between the stages (PX4's uORB topics:
:attr:`~FlightController.attitude_setpoint`, :attr:`~FlightController.thrust_setpoint_n`,
:attr:`~FlightController.velocity_setpoint`, :attr:`~FlightController.rates_setpoint`).
"""

from __future__ import annotations

import math

from lightcrew.sim.airframe import Airframe
from lightcrew.sim.attitude import Quat, quat_from_yaw, yaw_of
from lightcrew.sim.commander import Commander, FlightEvent, Mode
from lightcrew.sim.estimator import UavState
from lightcrew.sim.failure_detector import FailureCheck, FailureDetector
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.gimbal import Gimbal
from lightcrew.sim.position_control import PositionControl
from lightcrew.sim.rate_control import RateControl
from lightcrew.sim.setpoints import (
    AttitudeSetpoint,
    GimbalSetpoint,
    RatesSetpoint,
    Setpoint,
    TrajectorySetpoint,
)

__all__ = ["FlightController", "FlightEvent", "Mode"]


class FlightController:
    """One UAV's flight controller. The loop owner calls :meth:`update` every inner tick.

    ``outer_dt_s`` and ``inner_dt_s`` are the periods of the position and rate loops (the loop
    owner validates them against the physics step). The airframe is the *nominal* one: a payload
    the model does not know about is absorbed by the integrators.
    """

    def __init__(
        self,
        airframe: Airframe,
        params: FlightControllerParams | None = None,
        outer_dt_s: float = 0.01,
        inner_dt_s: float = 0.002,
        name: str = "",
    ) -> None:
        self.airframe = airframe
        self.params = p = params or FlightControllerParams()
        self.name = name
        self.outer_dt = outer_dt_s
        self.inner_dt = inner_dt_s
        self.position_control = PositionControl(airframe, p, outer_dt_s, name)
        self.rate_control = RateControl(airframe, p, inner_dt_s, name)
        self.commander = Commander(p)
        self.failure_detector = FailureDetector(p)
        self.gimbal = Gimbal(
            p.gimbal_yaw_rate_max_rad_s,
            p.gimbal_pitch_rate_max_rad_s,
            p.gimbal_pitch_min_rad,
            p.gimbal_pitch_max_rad,
        )
        self._reset_loops(0.0)
        self.command: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        """Latest actuator command: rotor thrusts 1..4 (N), gimbal yaw and pitch joints (rad)."""

    # ----------------------------------------------------------------------------- the commander

    @property
    def mode(self) -> Mode:
        """The flight mode."""
        return self.commander.mode

    @property
    def events(self) -> list[FlightEvent]:
        """Every change since :meth:`reset`, in order."""
        return self.commander.events

    @property
    def now_s(self) -> float:
        """The controller's clock, s: set by each update and, at the start of every tick, by the
        loop owner (so that a setpoint submitted by a task is stamped with that tick's time)."""
        return self.commander.now_s

    @now_s.setter
    def now_s(self, value: float) -> None:
        self.commander.now_s = value

    @property
    def in_air(self) -> bool:
        """False from arming on the ground until the UAV has climbed 0.1 m (integrators held at
        zero meanwhile, as PX4's land detector does), and again after landing."""
        return self.commander.in_air

    @property
    def setpoint_age_s(self) -> float:
        """Time since the latest offboard setpoint arrived, s (inf before the first)."""
        return self.commander.setpoint_age_s

    @property
    def hover_thrust(self) -> float:
        """Hover thrust in use, fraction of the maximum (refined in flight by the estimator)."""
        return self.position_control.hover_thrust

    @property
    def nominal_hover_thrust(self) -> float:
        """Hover thrust without estimate, fraction of the maximum."""
        return self.position_control.nominal_hover_thrust

    @property
    def rates_setpoint(self) -> tuple[float, float, float]:
        """Latest body-rate setpoint, rad/s."""
        return self.rate_control.rates_setpoint

    # ----------------------------------------------------------------------------- lifecycle

    def _reset_loops(self, yaw: float) -> None:
        self.position_control.reset()
        self.rate_control.reset()
        self.attitude_setpoint: Quat = quat_from_yaw(yaw)
        """Latest attitude setpoint, (w, x, y, z)."""
        self.thrust_setpoint_n = 0.0
        """Latest collective thrust setpoint, N."""
        self.velocity_setpoint: tuple[float, float, float] | None = None
        """Latest velocity setpoint of the position loop (None when not controlled), m/s."""
        self._yaw_rate_ff = 0.0
        self.failure_detector.reset()

    def reset(self, state: UavState, armed: bool = True) -> None:
        """Start from ``state``: integrators cleared, holding its position and heading if armed."""
        yaw = yaw_of(state.quaternion)
        self.commander.reset(state)
        self._reset_loops(yaw)
        self.position_control.reset_hover_thrust()
        self.gimbal.reset(yaw, 0.0, state.gimbal_yaw_rad)
        self.command = (0.0, 0.0, 0.0, 0.0, state.gimbal_yaw_rad, state.gimbal_pitch_rad)
        if armed:
            self.arm(state)
            self.commander.in_air = True

    def arm(self, state: UavState) -> None:
        """Arm in HOLD at the current position and heading (no-op when already armed).

        The UAV counts as on the ground until it has climbed 0.1 m above where it was armed.
        """
        if self.commander.mode is not Mode.DISARMED:
            return
        self._reset_loops(yaw_of(state.quaternion))
        self.commander.arm(state)

    def disarm(self) -> None:
        """Rotors off at once (a kill switch: the UAV falls if airborne)."""
        self.commander.disarm()

    def request_mode(self, mode: Mode, state: UavState) -> bool:
        """Ask for ``mode``; False (and no change) when refused.

        OFFBOARD needs an armed UAV and a setpoint stream of at least ``offboard_min_rate_hz``
        (a setpoint younger than its period), as PX4 requires. HOLD holds ``state``'s position;
        LAND descends from it. DISARMED is :meth:`disarm`.
        """
        return self.commander.request_mode(mode, state)

    def submit(self, setpoint: Setpoint) -> None:
        """Receive an offboard setpoint (keeps the stream alive; used in OFFBOARD)."""
        self.commander.submit(setpoint)

    def submit_gimbal(self, setpoint: GimbalSetpoint) -> None:
        """Point the payload (applies in every mode)."""
        if not isinstance(setpoint, GimbalSetpoint):
            raise TypeError(f"not a GimbalSetpoint: {setpoint!r}")
        self.gimbal.setpoint = setpoint

    # ----------------------------------------------------------------------------- the loops

    def update(self, state: UavState, outer: bool) -> tuple[float, ...]:
        """One inner tick (and the outer loop first when ``outer``): returns :attr:`command`."""
        commander = self.commander
        commander.now_s = state.time_s
        if outer:
            self._outer(state)
        if commander.mode is Mode.DISARMED:
            self.rate_control.clear_integrator()
            f1 = f2 = f3 = f4 = 0.0
        else:
            f1, f2, f3, f4 = self._inner(state)
        g = self.gimbal
        self.command = (f1, f2, f3, f4, g.joint_yaw, g.joint_pitch)
        return self.command

    def _outer(self, s: UavState) -> None:
        """The position-rate tick: failsafe, gimbal, then what the mode flies."""
        commander = self.commander
        position = self.position_control
        mode = commander.update_failsafe(s)
        self.gimbal.update(s.quaternion, self.outer_dt)
        position.update_velocity_derivative(s.velocity_m_s)
        if mode is Mode.DISARMED:
            return
        if not commander.update_takeoff(s):
            position.hold_integrators()
        if mode is Mode.OFFBOARD:
            sp = commander.setpoint
            if isinstance(sp, TrajectorySetpoint):
                yaw_rate = sp.yaw_rate_rad_s
                self._fly(
                    s,
                    sp.position_m,
                    sp.velocity_m_s,
                    sp.acceleration_m_s2,
                    commander.offboard_heading(sp.yaw_rad, yaw_rate, self.outer_dt),
                    yaw_rate or 0.0,
                )
            elif isinstance(sp, AttitudeSetpoint):
                self.attitude_setpoint = sp.quaternion
                self.thrust_setpoint_n = sp.thrust_n
                self._yaw_rate_ff = sp.yaw_rate_rad_s or 0.0
                self.velocity_setpoint = None
            # A RatesSetpoint is used directly by the inner loop.
        elif mode is Mode.HOLD:
            self._fly(s, commander.hold_position, None, None, commander.yaw_setpoint_rad, 0.0)
        else:  # LAND
            hx, hy, _ = commander.hold_position
            self._fly(s, None, None, None, commander.yaw_setpoint_rad, 0.0, land_xy=(hx, hy))
            commander.detect_landing(s)
            return
        if self.params.mpc_use_hte and self.velocity_setpoint is not None:
            position.update_hover_thrust(s, commander.in_air)
        if self.params.fd_enabled and commander.in_air:
            self._detect_failure(s)

    def _detect_failure(self, s: UavState) -> None:
        """PX4's failure detector on this tick's attitude, the latest rotor commands and the
        position loop's vertical velocity setpoint; a failure lands the UAV at once."""
        _, qx, qy, _ = s.quaternion
        rotors = self.command[:4]
        top = max(range(4), key=rotors.__getitem__)
        vsp = self.velocity_setpoint
        check = FailureCheck(
            tilt_rad=math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))),
            rotor_share_max=rotors[top] / self.airframe.rotor_thrust_max_n,
            rotor_index=top + 1,
            sink_error_m_s=(vsp[2] - s.velocity_m_s[2]) if vsp is not None else 0.0,
        )
        failure = self.failure_detector.update(s.time_s, check)
        if failure is not None:
            self.commander.emergency_land(s, failure)
            self.failure_detector.reset()

    def _fly(
        self,
        s: UavState,
        pos_sp: tuple[float, float, float] | None,
        vel_sp: tuple[float, float, float] | None,
        acc_sp: tuple[float, float, float] | None,
        yaw_rad: float,
        yaw_rate_ff: float,
        land_xy: tuple[float, float] | None = None,
    ) -> None:
        """The position control's attitude and thrust become the rate loop's setpoints."""
        self._yaw_rate_ff = yaw_rate_ff
        self.attitude_setpoint, self.thrust_setpoint_n, self.velocity_setpoint = (
            self.position_control.update(s, pos_sp, vel_sp, acc_sp, yaw_rad, land_xy)
        )

    def _inner(self, s: UavState) -> tuple[float, float, float, float]:
        """The rate-loop tick (PX4 AttitudeControl + RateControl + allocation): rotor thrusts."""
        commander = self.commander
        sp = commander.setpoint
        if commander.mode is Mode.OFFBOARD and isinstance(sp, RatesSetpoint):
            return self.rate_control.run(
                s, self.attitude_setpoint, sp.thrust_n, self._yaw_rate_ff, sp.body_rates_rad_s
            )
        return self.rate_control.run(
            s, self.attitude_setpoint, self.thrust_setpoint_n, self._yaw_rate_ff, None
        )
