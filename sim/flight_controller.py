"""The Pixhawk-like flight controller of one UAV: PX4's multicopter cascade, modes and failsafe.

Cascade (PX4 ``PositionControl``, ``AttitudeControl``, rate control, control allocation), ENU:

    outer loop (position rate, 100 Hz):
      position P  → velocity setpoint (+ feed-forward), limited per axis group
      velocity PID → acceleration (+ feed-forward), D on the measured velocity, anti-windup
      acceleration → thrust vector: body z ∝ (a_x, a_y, g), tilt-limited; collective thrust from
                     a_z and the hover thrust; vertical priority with a horizontal margin
      thrust vector + yaw → attitude setpoint; gimbal joints
    inner loop (rate loop, 500 Hz):
      quaternion attitude P → body-rate setpoint (+ yaw-rate feed-forward), limited
      body-rate PID (physical units) → torques = J·α + ω × Jω
      allocation (mixer with desaturation) → four rotor thrusts

Modes: DISARMED (rotors off), HOLD (brake and hold position and heading), OFFBOARD (follow the
latest setpoint), LAND (descend at ``mpc_land_speed``, disarm on touchdown). Failsafe: in
OFFBOARD, a setpoint stream older than ``com_of_loss_t`` switches to HOLD; still no stream after
``hold_then_land_s`` more, to LAND. Every change is a :class:`FlightEvent`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from lightcrew.sim import rate_loop
from lightcrew.sim.airframe import GRAVITY_M_S2, Airframe
from lightcrew.sim.attitude import (
    Quat,
    attitude_from_body_z,
    attitude_rates,
    quat_from_yaw,
    yaw_of,
)
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.gimbal import Gimbal
from lightcrew.sim.hover_thrust import HoverThrustEstimator
from lightcrew.sim.setpoints import (
    AttitudeSetpoint,
    GimbalSetpoint,
    RatesSetpoint,
    Setpoint,
    TrajectorySetpoint,
)


class Mode(enum.Enum):
    """Flight mode of the flight controller."""

    DISARMED = "disarmed"
    HOLD = "hold"
    OFFBOARD = "offboard"
    LAND = "land"


@dataclass(frozen=True)
class FlightEvent:
    """Something the flight controller did.

    ``kind`` is one of armed, disarmed, mode, failsafe, takeoff, landed; ``detail`` says more.
    """

    time_s: float
    kind: str
    detail: str


def _lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    if cutoff_hz <= 0:
        return 1.0
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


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
        self.nominal_hover_thrust = (
            p.mpc_thr_hover if p.mpc_thr_hover is not None else airframe.hover_thrust
        )
        if not p.mpc_thr_min < self.nominal_hover_thrust < p.mpc_thr_max:
            raise ValueError(
                f"{name}: hover thrust {self.nominal_hover_thrust:.2f} of the maximum is outside "
                f"[mpc_thr_min, mpc_thr_max]: the airframe cannot hover"
            )
        self.hover_thrust = self.nominal_hover_thrust
        """Hover thrust in use, fraction of the maximum (refined in flight by the estimator)."""
        self._hte = HoverThrustEstimator(
            self.nominal_hover_thrust,
            p.hte_ht_noise,
            p.hte_ht_err_init,
            p.hte_acc_noise,
            p.hte_acc_gate,
        )
        self._max_tilt = math.radians(p.mpc_tiltmax_air_deg)
        self._att_gains = (p.mc_roll_p, p.mc_pitch_p, p.mc_yaw_p)
        self._rate_max = tuple(
            math.radians(v)
            for v in (p.mc_rollrate_max_deg, p.mc_pitchrate_max_deg, p.mc_yawrate_max_deg)
        )
        self._veld_alpha = _lowpass_alpha(p.mpc_veld_lp, outer_dt_s)
        self._rated_alpha = _lowpass_alpha(p.rate_d_lp, inner_dt_s)
        jx, jy, jz = airframe.inertia_kg_m2
        mixer = tuple(v for row in airframe.mixer for v in row)
        if len(mixer) != 16:
            raise ValueError(f"{name}: the mixer must be 4 x 4, got {airframe.mixer!r}")
        # Constants of the rate loop, unpacked at once by _inner (one tuple: fewer lookups).
        self._inner_k = (
            *self._att_gains[:2],
            p.mc_yaw_p / p.mc_yaw_weight,
            p.mc_yaw_weight,
            *self._rate_max,
            self._rated_alpha,
            1.0 / inner_dt_s,
            inner_dt_s,
            p.rate_roll_p,
            p.rate_pitch_p,
            p.rate_yaw_p,
            p.rate_roll_i,
            p.rate_pitch_i,
            p.rate_yaw_i,
            p.rate_roll_d,
            p.rate_pitch_d,
            p.rate_yaw_d,
            p.rate_int_lim_rp,
            p.rate_int_lim_yaw,
            jx,
            jz - jy,
            jy,
            jx - jz,
            jz,
            jy - jx,
            airframe.rotor_thrust_max_n,
            *mixer,
        )
        # Constants of the position loop, unpacked at once by _trajectory.
        self._outer_k = (
            p.mpc_xy_p,
            p.mpc_z_p,
            p.mpc_land_speed,
            p.mpc_xy_vel_max,
            p.mpc_z_vel_max_up,
            p.mpc_z_vel_max_dn,
            p.mpc_xy_vel_p_acc,
            p.mpc_z_vel_p_acc,
            p.mpc_xy_vel_d_acc,
            p.mpc_z_vel_d_acc,
            p.mpc_xy_vel_i_acc,
            p.mpc_z_vel_i_acc,
            p.mpc_thr_min,
            p.mpc_thr_max,
            p.mpc_thr_xy_marg,
            math.cos(self._max_tilt),
            math.sin(self._max_tilt),
            airframe.max_collective_thrust_n,
        )
        self._kernel = rate_loop.kernel()
        self._slot = rate_loop.Slot(self._inner_k) if self._kernel is not None else None
        """The compiled rate loop's buffer, which then holds the rate loop's state (derivative,
        previous rates, integrator) instead of ``_rate_dot``, ``_rate_prev``, ``_rate_int``."""
        self.gimbal = Gimbal(
            p.gimbal_yaw_rate_max_rad_s,
            p.gimbal_pitch_rate_max_rad_s,
            p.gimbal_pitch_min_rad,
            p.gimbal_pitch_max_rad,
        )
        self.events: list[FlightEvent] = []
        self.mode = Mode.DISARMED
        self.now_s = 0.0
        """The controller's clock, s: set by each update and, at the start of every tick, by the
        loop owner (so that a setpoint submitted by a task is stamped with that tick's time)."""
        self._setpoint: Setpoint | None = None
        self._last_setpoint_s = -math.inf
        self._failsafe_since: float | None = None
        self.in_air = False
        """False from arming on the ground until the UAV has climbed 0.1 m (integrators held at
        zero meanwhile, as PX4's land detector does), and again after landing."""
        self._takeoff_z = 0.0
        self._reset_loops((0.0, 0.0, 0.0), 0.0)
        self.command: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        """Latest actuator command: rotor thrusts 1..4 (N), gimbal yaw and pitch joints (rad)."""

    # ----------------------------------------------------------------------------- lifecycle

    def _reset_loops(self, position: tuple[float, float, float], yaw: float) -> None:
        self._vel_int = [0.0, 0.0, 0.0]
        self._vel_dot = [0.0, 0.0, 0.0]
        self._vel_prev: tuple[float, float, float] | None = None
        self._rate_int = [0.0, 0.0, 0.0]
        self._rate_dot = [0.0, 0.0, 0.0]
        self._rate_prev: tuple[float, float, float] | None = None
        if self._slot is not None:
            self._slot.reset()
        self._yaw_sp = yaw
        self._hold_position = position
        self._land_still_since: float | None = None
        self.attitude_setpoint: Quat = quat_from_yaw(yaw)
        """Latest attitude setpoint, (w, x, y, z)."""
        self.thrust_setpoint_n = 0.0
        """Latest collective thrust setpoint, N."""
        self.rates_setpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
        """Latest body-rate setpoint, rad/s."""
        self.velocity_setpoint: tuple[float, float, float] | None = None
        """Latest velocity setpoint of the position loop (None when not controlled), m/s."""
        self._yaw_rate_ff = 0.0
        self._thrust_z = 0.0  # vertical thrust of the latest setpoint, fraction of the maximum

    def reset(self, state: UavState, armed: bool = True) -> None:
        """Start from ``state``: integrators cleared, holding its position and heading if armed."""
        yaw = yaw_of(state.quaternion)
        self.now_s = state.time_s
        self.events = []
        self._setpoint = None
        self._last_setpoint_s = -math.inf
        self._failsafe_since = None
        self._reset_loops(state.position_m, yaw)
        self.hover_thrust = self.nominal_hover_thrust
        self._hte.reset(self.hover_thrust)
        self.gimbal.reset(yaw, 0.0, state.gimbal_yaw_rad)
        self.mode = Mode.DISARMED
        self.command = (0.0, 0.0, 0.0, 0.0, state.gimbal_yaw_rad, state.gimbal_pitch_rad)
        if armed:
            self.arm(state)
            self.in_air = True

    def arm(self, state: UavState) -> None:
        """Arm in HOLD at the current position and heading (no-op when already armed).

        The UAV counts as on the ground until it has climbed 0.1 m above where it was armed.
        """
        if self.mode is not Mode.DISARMED:
            return
        self._reset_loops(state.position_m, yaw_of(state.quaternion))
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
            self._hold_position = state.position_m
        self._set_mode(mode, "requested")
        return True

    def submit(self, setpoint: Setpoint) -> None:
        """Receive an offboard setpoint (keeps the stream alive; used in OFFBOARD)."""
        if not isinstance(setpoint, TrajectorySetpoint | AttitudeSetpoint | RatesSetpoint):
            raise TypeError(f"not a setpoint: {setpoint!r}")
        self._setpoint = setpoint
        self._last_setpoint_s = self.now_s
        if self._failsafe_since is not None and self.mode is not Mode.LAND:
            self._failsafe_since = None
            self._event("failsafe", "setpoint stream regained: holding until offboard is requested")

    def submit_gimbal(self, setpoint: GimbalSetpoint) -> None:
        """Point the payload (applies in every mode)."""
        if not isinstance(setpoint, GimbalSetpoint):
            raise TypeError(f"not a GimbalSetpoint: {setpoint!r}")
        self.gimbal.setpoint = setpoint

    @property
    def setpoint_age_s(self) -> float:
        """Time since the latest offboard setpoint arrived, s (inf before the first)."""
        return self.now_s - self._last_setpoint_s

    # ----------------------------------------------------------------------------- the loops

    def update(self, state: UavState, outer: bool) -> tuple[float, ...]:
        """One inner tick (and the outer loop first when ``outer``): returns :attr:`command`."""
        self.now_s = state.time_s
        if outer:
            self._outer(state)
        if self.mode is Mode.DISARMED:
            self._rate_int = [0.0, 0.0, 0.0]
            if self._slot is not None:
                self._slot.values[rate_loop.RATE_INT : rate_loop.OUT_RATES_SP] = (0.0, 0.0, 0.0)
            f1 = f2 = f3 = f4 = 0.0
        else:
            f1, f2, f3, f4 = self._inner(state)
        g = self.gimbal
        self.command = (f1, f2, f3, f4, g.joint_yaw, g.joint_pitch)
        return self.command

    def _outer(self, s: UavState) -> None:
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
            self._hold_position = s.position_m
            self._set_mode(Mode.LAND, "failsafe")
        mode = self.mode
        self.gimbal.update(s.quaternion, self.outer_dt)
        self._update_vel_dot(s.velocity_m_s)
        if mode is Mode.DISARMED:
            return
        if not self.in_air:
            if s.position_m[2] > self._takeoff_z + 0.1:
                self.in_air = True
                self._event("takeoff", f"at z = {s.position_m[2]:.3f} m")
            else:
                self._vel_int = [0.0, 0.0, 0.0]
        if mode is Mode.OFFBOARD:
            sp = self._setpoint
            if isinstance(sp, TrajectorySetpoint):
                self._trajectory(
                    s,
                    sp.position_m,
                    sp.velocity_m_s,
                    sp.acceleration_m_s2,
                    sp.yaw_rad,
                    sp.yaw_rate_rad_s,
                )
            elif isinstance(sp, AttitudeSetpoint):
                self.attitude_setpoint = sp.quaternion
                self.thrust_setpoint_n = sp.thrust_n
                self._yaw_rate_ff = sp.yaw_rate_rad_s or 0.0
                self.velocity_setpoint = None
            # A RatesSetpoint is used directly by the inner loop.
        elif mode is Mode.HOLD:
            self._trajectory(s, self._hold_position, None, None, self._yaw_sp, None)
        else:  # LAND
            hx, hy, _ = self._hold_position
            self._trajectory(s, None, None, None, self._yaw_sp, None, land_xy=(hx, hy))
            self._detect_landing(s)
            return
        if self.params.mpc_use_hte and self.velocity_setpoint is not None:
            self._update_hover_thrust(s)

    def _update_hover_thrust(self, s: UavState) -> None:
        """Fuse the vertical acceleration into the hover thrust (in the air, not too fast)."""
        if not self.in_air or abs(s.velocity_m_s[2]) > self.params.hte_vz_thr:
            return
        # Unlike PX4's updateHoverThrust, the vertical integrator is not rescaled to keep the thrust
        # continuous: the estimate converges within a second and should act at once.
        self.hover_thrust = self._hte.update(self._vel_dot[2], self._thrust_z, self.outer_dt)

    def _update_vel_dot(self, v: tuple[float, float, float]) -> None:
        prev = self._vel_prev
        if prev is not None:
            a, dt, vd = self._veld_alpha, self.outer_dt, self._vel_dot
            vd[0] += a * ((v[0] - prev[0]) / dt - vd[0])
            vd[1] += a * ((v[1] - prev[1]) / dt - vd[1])
            vd[2] += a * ((v[2] - prev[2]) / dt - vd[2])
        self._vel_prev = v

    def _trajectory(
        self,
        s: UavState,
        pos_sp: tuple[float, float, float] | None,
        vel_sp: tuple[float, float, float] | None,
        acc_sp: tuple[float, float, float] | None,
        yaw_sp: float | None,
        yaw_rate: float | None,
        land_xy: tuple[float, float] | None = None,
    ) -> None:
        """Position P, velocity PID, acceleration to thrust and attitude (PX4 PositionControl)."""
        (
            xy_p, z_p, land_speed, xy_vel_max, z_vel_max_up, z_vel_max_dn,
            kxy, kz, dxy, dz, ixy, iz, thr_min, thr_max, thr_xy_marg,
            cos_tilt, sin_tilt, max_thrust_n,
        ) = self._outer_k  # fmt: skip
        g = GRAVITY_M_S2
        dt = self.outer_dt
        px, py, pz = s.position_m
        vx, vy, vz = s.velocity_m_s
        # --- yaw setpoint
        if yaw_sp is not None:
            self._yaw_sp = yaw_sp
        elif yaw_rate is not None:
            self._yaw_sp += yaw_rate * dt
        self._yaw_rate_ff = yaw_rate or 0.0
        # --- position P → velocity setpoint
        if land_xy is not None:
            vsx = xy_p * (land_xy[0] - px)
            vsy = xy_p * (land_xy[1] - py)
            vsz = -land_speed
        elif pos_sp is not None:
            fx, fy, fz = vel_sp if vel_sp is not None else (0.0, 0.0, 0.0)
            vsx = fx + xy_p * (pos_sp[0] - px)
            vsy = fy + xy_p * (pos_sp[1] - py)
            vsz = fz + z_p * (pos_sp[2] - pz)
        elif vel_sp is not None:
            vsx, vsy, vsz = vel_sp
        else:
            vsx = vsy = vsz = None
        ax, ay, az = acc_sp if acc_sp is not None else (0.0, 0.0, 0.0)
        vint = self._vel_int
        if vsx is not None:
            h = math.hypot(vsx, vsy)
            if h > xy_vel_max:
                vsx, vsy = vsx * xy_vel_max / h, vsy * xy_vel_max / h
            vsz = max(-z_vel_max_dn, min(z_vel_max_up, vsz))
            self.velocity_setpoint = (vsx, vsy, vsz)
            # --- velocity PID → acceleration
            ex, ey, ez = vsx - vx, vsy - vy, vsz - vz
            vd = self._vel_dot
            vint[2] = max(-g, min(g, vint[2]))
            ax += kxy * ex + vint[0] - dxy * vd[0]
            ay += kxy * ey + vint[1] - dxy * vd[1]
            az += kz * ez + vint[2] - dz * vd[2]
        else:
            self.velocity_setpoint = None
            ex = ey = ez = 0.0
        # --- acceleration → thrust vector (normalised to the maximum collective thrust)
        n = math.sqrt(ax * ax + ay * ay + g * g)
        bx, by, bz = ax / n, ay / n, g / n
        if not bz >= cos_tilt:  # limit_tilt, written out
            h = math.hypot(bx, by)
            if h < 1e-9:
                bx, by, bz = 0.0, 0.0, 1.0
            else:
                k = sin_tilt / h
                bx, by, bz = bx * k, by * k, cos_tilt
        hover = self.hover_thrust
        thr = max(thr_min, hover * (1.0 + az / g) / bz)
        tx, ty, tz = bx * thr, by * thr, bz * thr
        # Vertical anti-windup: no integration towards a saturated vertical thrust.
        if (tz <= thr_min and ez <= 0.0) or (tz >= thr_max and ez >= 0.0):
            ez = 0.0
        # Vertical priority with a horizontal margin.
        txy = math.hypot(tx, ty)
        margin = min(txy, thr_xy_marg)
        tz = min(tz, math.sqrt(thr_max * thr_max - margin * margin))
        txy_max = math.sqrt(max(0.0, thr_max * thr_max - tz * tz))
        if txy > txy_max:
            tx, ty = tx * txy_max / txy, ty * txy_max / txy
        if vsx is not None:
            # Tracking anti-windup in the horizontal plane (PX4): integrate what was produced.
            gain = g / hover
            px_, py_ = tx * gain, ty * gain
            if ax * ax + ay * ay > px_ * px_ + py_ * py_:
                arw = 2.0 / kxy
                ex -= arw * (ax - px_)
                ey -= arw * (ay - py_)
            vint[0] += ixy * ex * dt
            vint[1] += ixy * ey * dt
            vint[2] += iz * ez * dt
        # --- thrust vector + yaw → attitude setpoint
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        self._thrust_z = tz
        self.attitude_setpoint = attitude_from_body_z(tx / norm, ty / norm, tz / norm, self._yaw_sp)
        self.thrust_setpoint_n = norm * max_thrust_n

    def _inner(self, s: UavState) -> tuple[float, float, float, float]:
        """Attitude P and body-rate PID, then allocation (PX4 AttitudeControl + RateControl):
        the compiled rate loop (:mod:`lightcrew.sim.rate_loop`) when there is one, else
        :meth:`_inner_python`; the two give the same bits."""
        slot = self._slot
        if slot is None:
            return self._inner_python(s)
        b = slot.values
        sp = self._setpoint
        if self.mode is Mode.OFFBOARD and isinstance(sp, RatesSetpoint):
            b[0:17] = (
                *s.quaternion,
                *s.body_rates_rad_s,
                *self.attitude_setpoint,
                sp.thrust_n,
                self._yaw_rate_ff,
                1.0,
                *sp.body_rates_rad_s,
            )
        else:
            b[0:14] = (
                *s.quaternion,
                *s.body_rates_rad_s,
                *self.attitude_setpoint,
                self.thrust_setpoint_n,
                self._yaw_rate_ff,
                0.0,
            )
        self._kernel(slot.pointer)
        rp, rq, rr, f0, f1, f2, f3 = b[27:34]
        self.rates_setpoint = (rp, rq, rr)
        return f0, f1, f2, f3

    def _inner_python(self, s: UavState) -> tuple[float, float, float, float]:
        """:meth:`_inner` in Python: :func:`lightcrew.sim.attitude.attitude_rates`, the rate PID
        and :meth:`lightcrew.sim.airframe.Airframe.allocate`, the reference the compiled loop is
        checked against bit for bit (``tests/test_fc_fused.py``)."""
        p = self.params
        sp = self._setpoint
        if self.mode is Mode.OFFBOARD and isinstance(sp, RatesSetpoint):
            rsp = sp.body_rates_rad_s
            thrust = sp.thrust_n
        else:
            rsp = attitude_rates(
                s.quaternion,
                self.attitude_setpoint,
                self._att_gains,
                p.mc_yaw_weight,
                self._yaw_rate_ff,
                self._rate_max,
            )
            thrust = self.thrust_setpoint_n
        self.rates_setpoint = rsp
        wx, wy, wz = s.body_rates_rad_s
        ex, ey, ez = rsp[0] - wx, rsp[1] - wy, rsp[2] - wz
        # Rate derivative on the measurement, low-passed.
        rd = self._rate_dot
        prev = self._rate_prev
        if prev is not None:
            a, inv_dt = self._rated_alpha, 1.0 / self.inner_dt
            rd[0] += a * ((wx - prev[0]) * inv_dt - rd[0])
            rd[1] += a * ((wy - prev[1]) * inv_dt - rd[1])
            rd[2] += a * ((wz - prev[2]) * inv_dt - rd[2])
        self._rate_prev = (wx, wy, wz)
        ri = self._rate_int
        kpx, kpy, kpz, kix, kiy, kiz, kdx, kdy, kdz, lim_rp, lim_y = self._inner_k[10:21]
        alx = kpx * ex + ri[0] - kdx * rd[0]
        aly = kpy * ey + ri[1] - kdy * rd[1]
        alz = kpz * ez + ri[2] - kdz * rd[2]
        jx, jy, jz = self.airframe.inertia_kg_m2
        # τ = J·α + ω × (J·ω)
        alloc = self.airframe.allocate(
            thrust,
            jx * alx + (jz - jy) * wy * wz,
            jy * aly + (jx - jz) * wz * wx,
            jz * alz + (jy - jx) * wx * wy,
        )
        # Integrate, except towards a torque the mixer could not deliver.
        dt = self.inner_dt
        if alloc.roll_pitch_scale >= 1.0 or ex * alx < 0.0:
            v = ri[0] + kix * ex * dt
            ri[0] = lim_rp if v > lim_rp else (-lim_rp if v < -lim_rp else v)
        if alloc.roll_pitch_scale >= 1.0 or ey * aly < 0.0:
            v = ri[1] + kiy * ey * dt
            ri[1] = lim_rp if v > lim_rp else (-lim_rp if v < -lim_rp else v)
        if alloc.yaw_scale >= 1.0 or ez * alz < 0.0:
            v = ri[2] + kiz * ez * dt
            ri[2] = lim_y if v > lim_y else (-lim_y if v < -lim_y else v)
        return alloc.f1, alloc.f2, alloc.f3, alloc.f4

    # ----------------------------------------------------------------------------- modes

    def _enter_hold(self, s: UavState) -> None:
        """Hold where a brake at ``mpc_acc_hor`` would stop, at the current heading."""
        a = self.params.mpc_acc_hor
        (px, py, pz), (vx, vy, vz) = s.position_m, s.velocity_m_s
        k = math.sqrt(vx * vx + vy * vy + vz * vz) / (2.0 * a) if a > 0 else 0.0
        self._hold_position = (px + k * vx, py + k * vy, pz + k * vz)
        self._yaw_sp = yaw_of(s.quaternion)

    def _detect_landing(self, s: UavState) -> None:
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

    def _set_mode(self, mode: Mode, reason: str) -> None:
        if mode is not self.mode:
            self.mode = mode
            self._event("mode", f"{mode.value} ({reason})")

    def _event(self, kind: str, detail: str) -> None:
        self.events.append(FlightEvent(self.now_s, kind, detail))
