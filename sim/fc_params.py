"""Parameters of the Pixhawk-like flight controller (one set per UAV, overridable per mission).

Field names are PX4's parameter names in lower case where PX4 has the parameter and its unit is
physical; the comment gives PX4's default where this testbed chooses another value. Limits are
indoor ones (a church interior), tighter than PX4's outdoor defaults. The body-rate loop uses
physical units (angular acceleration per rate error), not PX4's normalised torque gains, which only
make sense with a particular airframe's actuator effectiveness. ``../shared/notes/flight.md`` and
``docs/flight.md`` give the sources and the tuning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class FlightControllerParams:
    """Gains, limits and timeouts of one UAV's flight controller. SI units unless named."""

    # Position P (PX4 MPC_XY_P, MPC_Z_P), 1/s.
    mpc_xy_p: float = 0.95
    mpc_z_p: float = 1.0
    # Velocity PID to acceleration (PX4 MPC_*_VEL_{P,I,D}_ACC): P in 1/s, I in 1/s², D unitless.
    mpc_xy_vel_p_acc: float = 1.8
    mpc_xy_vel_i_acc: float = 0.4
    mpc_xy_vel_d_acc: float = 0.2
    mpc_z_vel_p_acc: float = 4.0
    mpc_z_vel_i_acc: float = 2.0
    mpc_z_vel_d_acc: float = 0.0
    mpc_veld_lp: float = 5.0  # low-pass of the velocity derivative (D term), Hz
    # Indoor velocity and tilt limits (PX4: 12 m/s, 3 m/s, 1.5 m/s, 45°).
    mpc_xy_vel_max: float = 2.0  # m/s
    mpc_z_vel_max_up: float = 1.0  # m/s
    mpc_z_vel_max_dn: float = 1.0  # m/s
    mpc_tiltmax_air_deg: float = 30.0  # deg
    # Collective thrust, as a fraction of the four rotors' maximum thrust.
    mpc_thr_min: float = 0.12
    mpc_thr_max: float = 1.0
    mpc_thr_xy_marg: float = 0.3  # horizontal thrust kept free when vertical thrust saturates
    mpc_thr_hover: float | None = (
        None  # None: from the airframe's nominal mass (PX4: 0.5 + estimator)
    )
    # Hover-thrust estimator (PX4 mc_hover_thrust_estimator): a one-state Kalman filter that
    # refines the hover thrust in flight from the vertical acceleration, so that a payload the
    # airframe model does not know of is absorbed quickly, not only by the slow integrator.
    mpc_use_hte: bool = True
    hte_ht_noise: float = 0.0036  # process noise of the hover thrust, 1/s
    hte_ht_err_init: float = 0.1  # initial standard deviation of the hover thrust
    hte_acc_noise: float = 0.5  # standard deviation of the vertical-acceleration measurement, m/s²
    hte_acc_gate: float = 3.0  # innovation gate, standard deviations
    hte_vz_thr: float = 2.0  # update only below this vertical speed, m/s
    mpc_acc_hor: float = 3.0  # braking deceleration that places the hold point, m/s²
    mpc_land_speed: float = 0.5  # descent speed in land mode, m/s (PX4: 0.7)
    # Attitude P on the quaternion error (PX4 MC_*_P, 1/s; MC_YAW_WEIGHT unitless).
    mc_roll_p: float = 6.5
    mc_pitch_p: float = 6.5
    mc_yaw_p: float = 2.8
    mc_yaw_weight: float = 0.4
    # Body-rate limits (PX4 MC_*RATE_MAX: 220, 220, 200 °/s; yaw indoor as MPC_YAWRAUTO_MAX).
    mc_rollrate_max_deg: float = 220.0
    mc_pitchrate_max_deg: float = 220.0
    mc_yawrate_max_deg: float = 60.0
    # Body-rate PID in physical units: angular acceleration = P·e + I·∫e − D·d(rate)/dt.
    rate_roll_p: float = 20.0  # 1/s
    rate_pitch_p: float = 20.0  # 1/s
    rate_yaw_p: float = 8.0  # 1/s
    rate_roll_i: float = 60.0  # 1/s²
    rate_pitch_i: float = 60.0  # 1/s²
    rate_yaw_i: float = 8.0  # 1/s²
    rate_roll_d: float = 0.05  # unitless (s·1/s)
    rate_pitch_d: float = 0.05
    rate_yaw_d: float = 0.0
    rate_d_lp: float = 60.0  # low-pass of the rate derivative, Hz
    rate_int_lim_rp: float = 30.0  # |integral| of roll and pitch, rad/s²
    rate_int_lim_yaw: float = 3.0  # |integral| of yaw, rad/s²
    # Offboard and failsafe.
    com_of_loss_t: float = 1.0  # setpoint stream age that triggers the failsafe (hold), s
    hold_then_land_s: float = 5.0  # hold this long without a stream, then land, s
    offboard_min_rate_hz: float = 2.0  # stream needed before offboard is accepted, Hz
    land_detect_s: float = 1.0  # no vertical motion this long in land mode: landed, disarm, s
    # Failure detector (sim/failure_detector.py): land at once when the UAV cannot hold its
    # attitude (PX4 FD_FAIL_R/FD_FAIL_P 60°, FD_FAIL_R_TTRI 0.3 s) or its altitude (ours: a rotor at
    # its limit while sinking below the vertical velocity setpoint).
    fd_enabled: bool = True
    fd_fail_tilt_deg: float = 60.0  # deg
    fd_fail_ttri_s: float = 0.3  # s
    fd_sat_share: float = 0.98  # share of the rotor's thrust limit that counts as saturated
    fd_sink_m_s: float = 0.3  # m/s below the vertical velocity setpoint
    fd_sink_ttri_s: float = 0.5  # s
    # Gimbal (world-frame optical axis) rate limits and pitch range.
    gimbal_yaw_rate_max_rad_s: float = 1.5
    gimbal_pitch_rate_max_rad_s: float = 1.0
    gimbal_pitch_min_rad: float = -math.pi / 2
    gimbal_pitch_max_rad: float = math.pi / 4

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or isinstance(value, bool):
                continue
            if not math.isfinite(value):
                problems.append(f"{f.name} must be finite")
            elif value < 0 and f.name != "gimbal_pitch_min_rad":
                problems.append(f"{f.name} must be >= 0")
        if not 0 < self.mpc_tiltmax_air_deg < 90:
            problems.append("mpc_tiltmax_air_deg must be in (0, 90)")
        if not 0 <= self.mpc_thr_min < self.mpc_thr_max <= 1:
            problems.append("need 0 <= mpc_thr_min < mpc_thr_max <= 1")
        if not 0 <= self.mpc_thr_xy_marg < self.mpc_thr_max:
            problems.append("mpc_thr_xy_marg must be in [0, mpc_thr_max)")
        if (
            self.mpc_thr_hover is not None
            and not self.mpc_thr_min < self.mpc_thr_hover < self.mpc_thr_max
        ):
            problems.append("mpc_thr_hover must lie between mpc_thr_min and mpc_thr_max")
        if not 0 < self.mc_yaw_weight <= 1:
            problems.append("mc_yaw_weight must be in (0, 1]")
        if self.com_of_loss_t <= 0 or self.offboard_min_rate_hz <= 0:
            problems.append("com_of_loss_t and offboard_min_rate_hz must be > 0")
        if not 0 < self.fd_fail_tilt_deg < 180:
            problems.append("fd_fail_tilt_deg must be in (0, 180)")
        if not 0 < self.fd_sat_share <= 1:
            problems.append("fd_sat_share must be in (0, 1]")
        if not self.gimbal_pitch_min_rad < self.gimbal_pitch_max_rad:
            problems.append("gimbal_pitch_min_rad must be smaller than gimbal_pitch_max_rad")
        if problems:
            raise ValueError("FlightControllerParams: " + "; ".join(problems))
