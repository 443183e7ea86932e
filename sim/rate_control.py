"""PX4's attitude control, rate control and control allocation of one UAV, at the rate-loop rate.

Quaternion attitude P (reduced attitude first, yaw weighted by ``mc_yaw_weight``, yaw-rate
feed-forward) → body-rate setpoint, limited → body-rate PID in physical units (D on the low-passed
measured rate derivative), τ = J·α + ω × Jω → allocation with PX4's priorities (roll/pitch, then
collective, yaw last) → four rotor thrusts. The rate integrators stop integrating towards a torque
the mixer had to cut and are clamped.

Two implementations of the same arithmetic: the compiled kernel (:mod:`lightcrew.sim.rate_loop`,
one buffer of doubles per UAV with a named layout) where there is one, else
:meth:`RateControl.run_python`, the composition of
:func:`lightcrew.sim.attitude.attitude_rates` and :meth:`lightcrew.sim.airframe.Airframe.allocate`
that the kernel is checked against bit for bit (``tests/test_fc_fused.py``).
"""

from __future__ import annotations

import math

from lightcrew.sim import rate_loop
from lightcrew.sim.airframe import Airframe
from lightcrew.sim.attitude import Quat, attitude_rates
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.position_control import lowpass_alpha

Vec3 = tuple[float, float, float]
_INPUTS_ATTITUDE = rate_loop.INPUTS_ATTITUDE
_INPUTS_RATES = rate_loop.INPUTS_RATES
_OUTPUTS = rate_loop.OUTPUTS


class RateControl:
    """Attitude P, body-rate PID and allocation of one UAV (``inner_dt_s``: the rate-loop period).

    ``constants`` maps each constant field of :data:`lightcrew.sim.rate_loop.LAYOUT` to its
    value(s); ``slot`` is the compiled loop's buffer (None: the Python code runs), which then
    holds the loop's state instead of :attr:`rate_integral`, :attr:`rate_derivative` and the
    previous rates.
    """

    def __init__(
        self,
        airframe: Airframe,
        params: FlightControllerParams,
        inner_dt_s: float,
        name: str = "",
    ) -> None:
        p = params
        self.airframe = airframe
        self.dt = inner_dt_s
        self._att_gains = (p.mc_roll_p, p.mc_pitch_p, p.mc_yaw_p)
        self._yaw_weight = p.mc_yaw_weight
        self._rate_max = tuple(
            math.radians(v)
            for v in (p.mc_rollrate_max_deg, p.mc_pitchrate_max_deg, p.mc_yawrate_max_deg)
        )
        self._rated_alpha = lowpass_alpha(p.rate_d_lp, inner_dt_s)
        jx, jy, jz = airframe.inertia_kg_m2
        mixer = tuple(v for row in airframe.mixer for v in row)
        if len(mixer) != 16:
            raise ValueError(f"{name}: the mixer must be 4 x 4, got {airframe.mixer!r}")
        self._rate_p = (p.rate_roll_p, p.rate_pitch_p, p.rate_yaw_p)
        self._rate_i = (p.rate_roll_i, p.rate_pitch_i, p.rate_yaw_i)
        self._rate_d = (p.rate_roll_d, p.rate_pitch_d, p.rate_yaw_d)
        self._int_lim = (p.rate_int_lim_rp, p.rate_int_lim_yaw)
        self.constants: dict[str, float | tuple[float, ...]] = {
            "ATT_P": self._att_gains[:2],
            "YAW_P_WEIGHTED": p.mc_yaw_p / p.mc_yaw_weight,
            "YAW_WEIGHT": p.mc_yaw_weight,
            "RATE_MAX": self._rate_max,
            "RATE_D_ALPHA": self._rated_alpha,
            "INV_DT": 1.0 / inner_dt_s,
            "DT": inner_dt_s,
            "RATE_P": self._rate_p,
            "RATE_I": self._rate_i,
            "RATE_D": self._rate_d,
            "INT_LIM_RP": p.rate_int_lim_rp,
            "INT_LIM_YAW": p.rate_int_lim_yaw,
            "INERTIA": (jx, jy, jz),
            "INERTIA_CROSS": (jz - jy, jx - jz, jy - jx),
            "THRUST_MAX": airframe.rotor_thrust_max_n,
            "MIXER": mixer,
        }
        """The rate loop's constants by field of :data:`lightcrew.sim.rate_loop.LAYOUT`."""
        self._kernel = rate_loop.kernel()
        self.slot = rate_loop.Slot(self.constants) if self._kernel is not None else None
        self.reset()

    def reset(self) -> None:
        """Integrator, derivative and previous rates cleared."""
        self.rate_integral = [0.0, 0.0, 0.0]
        self.rate_derivative = [0.0, 0.0, 0.0]
        self._rate_prev: Vec3 | None = None
        if self.slot is not None:
            self.slot.reset()
        self.rates_setpoint: Vec3 = (0.0, 0.0, 0.0)
        """Latest body-rate setpoint, rad/s."""

    def clear_integrator(self) -> None:
        """Rate integrator at zero (while disarmed)."""
        self.rate_integral = [0.0, 0.0, 0.0]
        if self.slot is not None:
            self.slot.clear_integrator()

    def run(
        self,
        s: UavState,
        attitude_setpoint: Quat,
        thrust_n: float,
        yaw_rate_ff: float,
        rates_setpoint: Vec3 | None,
    ) -> tuple[float, float, float, float]:
        """One tick: rotor thrusts 1..4 (N) for the attitude setpoint, or for ``rates_setpoint``
        (rad/s) flown directly when given; the compiled loop when there is one, else
        :meth:`run_python` (the two give the same bits)."""
        slot = self.slot
        if slot is None:
            return self.run_python(s, attitude_setpoint, thrust_n, yaw_rate_ff, rates_setpoint)
        b = slot.values
        if rates_setpoint is not None:
            b[_INPUTS_RATES] = (
                *s.quaternion,
                *s.body_rates_rad_s,
                *attitude_setpoint,
                thrust_n,
                yaw_rate_ff,
                1.0,
                *rates_setpoint,
            )
        else:
            b[_INPUTS_ATTITUDE] = (
                *s.quaternion,
                *s.body_rates_rad_s,
                *attitude_setpoint,
                thrust_n,
                yaw_rate_ff,
                0.0,
            )
        self._kernel(slot.pointer)
        rp, rq, rr, f0, f1, f2, f3 = b[_OUTPUTS]
        self.rates_setpoint = (rp, rq, rr)
        return f0, f1, f2, f3

    def run_python(
        self,
        s: UavState,
        attitude_setpoint: Quat,
        thrust_n: float,
        yaw_rate_ff: float,
        rates_setpoint: Vec3 | None,
    ) -> tuple[float, float, float, float]:
        """:meth:`run` in Python: :func:`lightcrew.sim.attitude.attitude_rates`, the rate PID and
        :meth:`lightcrew.sim.airframe.Airframe.allocate`, the reference the compiled loop is
        checked against bit for bit (``tests/test_fc_fused.py``)."""
        if rates_setpoint is not None:
            rsp = rates_setpoint
        else:
            rsp = attitude_rates(
                s.quaternion,
                attitude_setpoint,
                self._att_gains,
                self._yaw_weight,
                yaw_rate_ff,
                self._rate_max,
            )
        thrust = thrust_n
        self.rates_setpoint = rsp
        wx, wy, wz = s.body_rates_rad_s
        ex, ey, ez = rsp[0] - wx, rsp[1] - wy, rsp[2] - wz
        # Rate derivative on the measurement, low-passed.
        rd = self.rate_derivative
        prev = self._rate_prev
        if prev is not None:
            a, inv_dt = self._rated_alpha, 1.0 / self.dt
            rd[0] += a * ((wx - prev[0]) * inv_dt - rd[0])
            rd[1] += a * ((wy - prev[1]) * inv_dt - rd[1])
            rd[2] += a * ((wz - prev[2]) * inv_dt - rd[2])
        self._rate_prev = (wx, wy, wz)
        ri = self.rate_integral
        kpx, kpy, kpz = self._rate_p
        kix, kiy, kiz = self._rate_i
        kdx, kdy, kdz = self._rate_d
        lim_rp, lim_y = self._int_lim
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
        dt = self.dt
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
