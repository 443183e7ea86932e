"""PX4's multicopter position control (``PositionControl``) and hover-thrust estimate, in ENU.

At the position rate (100 Hz): position P → velocity setpoint (+ feed-forward), limited per axis
group; velocity PID → acceleration (+ feed-forward), D on the low-passed measured velocity
derivative, anti-windup; acceleration → thrust vector (body z ∝ (a_x, a_y, g), tilt-limited;
collective thrust from a_z and the hover thrust; vertical priority with a horizontal margin);
thrust vector + yaw → attitude setpoint. The hover thrust is refined in flight by PX4's
hover-thrust estimator. Plain Python floats throughout (NumPy on 3-vectors costs more than the
whole cascade), with the constants unpacked from one tuple.

What to fly (the mode's position, velocity, acceleration and yaw) is decided by the commander
(:mod:`lightcrew.sim.commander`); the attitude and thrust go to the rate control
(:mod:`lightcrew.sim.rate_control`). :class:`lightcrew.sim.flight_controller.FlightController`
wires them.
"""

from __future__ import annotations

import math

from lightcrew.sim.airframe import GRAVITY_M_S2, Airframe
from lightcrew.sim.attitude import Quat, attitude_from_body_z
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.hover_thrust import HoverThrustEstimator

Vec3 = tuple[float, float, float]


def lowpass_alpha(cutoff_hz: float, dt: float) -> float:
    """Factor of a first-order low-pass at ``cutoff_hz`` sampled every ``dt`` s (1: no filter)."""
    if cutoff_hz <= 0:
        return 1.0
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


class PositionControl:
    """The position and velocity loops of one UAV, and its hover thrust.

    State: the velocity integrator (:attr:`velocity_integral`, m/s²), the low-passed velocity
    derivative (:attr:`velocity_derivative`, m/s²) and the hover thrust.
    """

    def __init__(
        self,
        airframe: Airframe,
        params: FlightControllerParams,
        outer_dt_s: float,
        name: str = "",
    ) -> None:
        p = self.params = params
        self.dt = outer_dt_s
        self.nominal_hover_thrust = (
            p.mpc_thr_hover if p.mpc_thr_hover is not None else airframe.hover_thrust
        )
        """Hover thrust without estimate, fraction of the maximum."""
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
        max_tilt = math.radians(p.mpc_tiltmax_air_deg)
        self._veld_alpha = lowpass_alpha(p.mpc_veld_lp, outer_dt_s)
        # Constants of the position loop, unpacked at once by update (one tuple: fewer lookups).
        self._k = (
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
            math.cos(max_tilt),
            math.sin(max_tilt),
            airframe.max_collective_thrust_n,
        )
        self.reset()

    def reset(self) -> None:
        """Integrator and derivative cleared."""
        self.velocity_integral = [0.0, 0.0, 0.0]
        self.velocity_derivative = [0.0, 0.0, 0.0]
        self._vel_prev: Vec3 | None = None
        self.thrust_z = 0.0
        """Vertical thrust of the latest setpoint, fraction of the maximum."""

    def reset_hover_thrust(self) -> None:
        """Back to the nominal hover thrust, the estimator restarted."""
        self.hover_thrust = self.nominal_hover_thrust
        self._hte.reset(self.hover_thrust)

    def hold_integrators(self) -> None:
        """Velocity integrator at zero (on the ground, as PX4's land detector holds it)."""
        self.velocity_integral = [0.0, 0.0, 0.0]

    def update_velocity_derivative(self, v: Vec3) -> None:
        """Low-pass the derivative of the measured velocity (every outer tick, in every mode)."""
        prev = self._vel_prev
        if prev is not None:
            a, dt, vd = self._veld_alpha, self.dt, self.velocity_derivative
            vd[0] += a * ((v[0] - prev[0]) / dt - vd[0])
            vd[1] += a * ((v[1] - prev[1]) / dt - vd[1])
            vd[2] += a * ((v[2] - prev[2]) / dt - vd[2])
        self._vel_prev = v

    def update_hover_thrust(self, s: UavState, in_air: bool) -> None:
        """Fuse the vertical acceleration into the hover thrust (in the air, not too fast)."""
        if not in_air or abs(s.velocity_m_s[2]) > self.params.hte_vz_thr:
            return
        # Unlike PX4's updateHoverThrust, the vertical integrator is not rescaled to keep the thrust
        # continuous: the estimate converges within a second and should act at once.
        self.hover_thrust = self._hte.update(self.velocity_derivative[2], self.thrust_z, self.dt)

    def update(
        self,
        s: UavState,
        pos_sp: Vec3 | None,
        vel_sp: Vec3 | None,
        acc_sp: Vec3 | None,
        yaw_rad: float,
        land_xy: tuple[float, float] | None = None,
    ) -> tuple[Quat, float, Vec3 | None]:
        """Position P, velocity PID, acceleration to thrust and attitude (PX4 PositionControl).

        Any of the position, velocity (feed-forward with a position) and acceleration
        (feed-forward) setpoints may be None; ``yaw_rad`` is the heading setpoint. ``land_xy``:
        descend at ``mpc_land_speed`` holding that x, y (the other setpoints are then not
        used). Returns the attitude setpoint (w, x, y, z), the collective thrust setpoint (N) and
        the velocity setpoint (m/s; None when the velocity is not controlled).
        """
        (
            xy_p, z_p, land_speed, xy_vel_max, z_vel_max_up, z_vel_max_dn,
            kxy, kz, dxy, dz, ixy, iz, thr_min, thr_max, thr_xy_marg,
            cos_tilt, sin_tilt, max_thrust_n,
        ) = self._k  # fmt: skip
        g = GRAVITY_M_S2
        dt = self.dt
        px, py, pz = s.position_m
        vx, vy, vz = s.velocity_m_s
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
        vint = self.velocity_integral
        velocity_setpoint: Vec3 | None
        if vsx is not None:
            h = math.hypot(vsx, vsy)
            if h > xy_vel_max:
                vsx, vsy = vsx * xy_vel_max / h, vsy * xy_vel_max / h
            vsz = max(-z_vel_max_dn, min(z_vel_max_up, vsz))
            velocity_setpoint = (vsx, vsy, vsz)
            # --- velocity PID → acceleration
            ex, ey, ez = vsx - vx, vsy - vy, vsz - vz
            vd = self.velocity_derivative
            vint[2] = max(-g, min(g, vint[2]))
            ax += kxy * ex + vint[0] - dxy * vd[0]
            ay += kxy * ey + vint[1] - dxy * vd[1]
            az += kz * ez + vint[2] - dz * vd[2]
        else:
            velocity_setpoint = None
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
        self.thrust_z = tz
        attitude = attitude_from_body_z(tx / norm, ty / norm, tz / norm, yaw_rad)
        return attitude, norm * max_thrust_n, velocity_setpoint
