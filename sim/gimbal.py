"""The 2-axis payload gimbal: world-frame optical-axis targets, rate-limited, turned into joints.

The target is the optical axis's heading (yaw, counter-clockwise from east) and elevation (pitch)
in the world. Each update moves it towards the setpoint at no more than the rate limits, then
solves the two joint angles that point the axis there from the UAV's current attitude: the
gimbal stabilises against the UAV's yaw and tilt (a yaw-pitch gimbal cannot undo the image's roll
about the optical axis). The joints are held by MuJoCo position servos whose reaction torques act
on the UAV.
"""

from __future__ import annotations

import math

from lightcrew.sim.attitude import Quat
from lightcrew.sim.setpoints import GimbalSetpoint, wrap_angle

_TAU = 2 * math.pi


class Gimbal:
    """Target state and joint solution of one UAV's gimbal."""

    def __init__(
        self,
        yaw_rate_max: float,
        pitch_rate_max: float,
        pitch_min: float,
        pitch_max: float,
    ) -> None:
        self.yaw_rate_max = yaw_rate_max
        self.pitch_rate_max = pitch_rate_max
        self.pitch_min = pitch_min
        self.pitch_max = pitch_max
        self.setpoint = GimbalSetpoint()
        self.yaw = 0.0
        """Current (rate-limited) target heading of the optical axis, rad."""
        self.pitch = 0.0
        """Current (rate-limited) target elevation of the optical axis, rad."""
        self.joint_yaw = 0.0
        """Commanded yaw joint angle, rad, unwrapped (the joint is continuous)."""
        self.joint_pitch = 0.0
        """Commanded pitch joint angle, rad."""

    def reset(self, yaw: float, pitch: float = 0.0, joint_yaw: float = 0.0) -> None:
        """Target the heading ``yaw`` and elevation ``pitch`` at once; forget the setpoint."""
        self.setpoint = GimbalSetpoint()
        self.yaw = wrap_angle(yaw)
        self.pitch = max(self.pitch_min, min(self.pitch_max, pitch))
        self.joint_yaw = joint_yaw

    def update(self, q: Quat, dt: float) -> tuple[float, float]:
        """Advance the target by ``dt`` s; return the joint angles (yaw, pitch) for attitude q."""
        sp = self.setpoint
        pi, tau = math.pi, _TAU
        step_yaw, step_pitch = self.yaw_rate_max * dt, self.pitch_rate_max * dt
        yaw, pitch = self.yaw, self.pitch
        # (a + pi) % tau - pi is wrap_angle(a), written out: this runs at 100 Hz per UAV.
        if sp.yaw_rad is not None:
            yaw += max(-step_yaw, min(step_yaw, (sp.yaw_rad - yaw + pi) % tau - pi))
        elif sp.yaw_rate_rad_s is not None:
            yaw += max(-step_yaw, min(step_yaw, sp.yaw_rate_rad_s * dt))
        self.yaw = yaw = (yaw + pi) % tau - pi
        if sp.pitch_rad is not None:
            pitch += max(-step_pitch, min(step_pitch, sp.pitch_rad - pitch))
        elif sp.pitch_rate_rad_s is not None:
            pitch += max(-step_pitch, min(step_pitch, sp.pitch_rate_rad_s * dt))
        self.pitch = pitch = max(self.pitch_min, min(self.pitch_max, pitch))
        # Optical axis in the world, then in body axes (Rᵀ d).
        cp = math.cos(pitch)
        dx, dy, dz = cp * math.cos(yaw), cp * math.sin(yaw), math.sin(pitch)
        w, x, y, z = q
        bx = (1 - 2 * (y * y + z * z)) * dx + 2 * (x * y + w * z) * dy + 2 * (x * z - w * y) * dz
        by = 2 * (x * y - w * z) * dx + (1 - 2 * (x * x + z * z)) * dy + 2 * (y * z + w * x) * dz
        bz = 2 * (x * z + w * y) * dx + 2 * (y * z - w * x) * dy + (1 - 2 * (x * x + y * y)) * dz
        h = math.hypot(bx, by)
        if h > 1e-6:  # at the zenith or nadir the yaw joint keeps its angle
            self.joint_yaw += (math.atan2(by, bx) - self.joint_yaw + pi) % tau - pi
        self.joint_pitch = max(self.pitch_min, min(self.pitch_max, math.atan2(bz, h)))
        return self.joint_yaw, self.joint_pitch


def gimbal_world_yaw(quaternion: Quat, joint_yaw_rad: float, joint_pitch_rad: float) -> float:
    """World heading of the optical axis, rad, from the UAV's attitude (body FLU to world ENU,
    (w, x, y, z)) and the gimbal's joint angles (yaw, then pitch; the axis is the body x axis
    at zero joints)."""
    w, x, y, z = quaternion
    jy, jp = joint_yaw_rad, joint_pitch_rad
    dx, dy, dz = math.cos(jp) * math.cos(jy), math.cos(jp) * math.sin(jy), math.sin(jp)
    wx = (1 - 2 * (y * y + z * z)) * dx + 2 * (x * y - w * z) * dy + 2 * (x * z + w * y) * dz
    wy = 2 * (x * y + w * z) * dx + (1 - 2 * (x * x + z * z)) * dy + 2 * (y * z - w * x) * dz
    return math.atan2(wy, wx)
