"""The link from the MPC plans to the flight controller (the low-level layer tracks the plan).

At the flight controller's outer rate (100 Hz) each UAV's current plan is sampled along its
arcs (:func:`lightcrew.controllers.arc_model.sample_arc`, exact): position, velocity and the
centripetal acceleration feed-forward, yaw along the direction of travel (θ, with yaw rate
K·v), and the gimbal's world yaw φ (rate ω) and pitch (linear between transition points,
aimed at the OoI target). Past the end of the plan the UAV holds the last point at rest.

Plain floats per call (no NumPy on 3-vectors): this runs 100 times a second per UAV.
"""

from __future__ import annotations

import math

from lightcrew.controllers.plans import Plan
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint


class PlanSampler:
    """Samples one plan at arbitrary times (s, same clock as the plan's ``start_time_s``)."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        n = plan.horizon_steps
        self._t0 = float(plan.start_time_s)
        self._dt = float(plan.step_s)
        starts = [tuple(map(float, plan.start_pose))]
        starts += [
            (*map(float, plan.positions_m[k]), float(plan.headings_rad[k])) for k in range(n)
        ]
        self._starts = starts
        self._inputs = [tuple(map(float, row)) for row in plan.inputs]
        self._phi = [float(plan.start_gimbal_yaw_rad), *map(float, plan.gimbal_yaw_rad)]
        self._rates = [float(r) for r in plan.gimbal_rates_rad_s]
        self._pitch = [float(plan.gimbal_pitch_rad[0]), *map(float, plan.gimbal_pitch_rad)]
        self._n = n

    def sample(self, time_s: float) -> tuple[TrajectorySetpoint, GimbalSetpoint]:
        """Trajectory and gimbal setpoints at ``time_s``."""
        elapsed = max(time_s - self._t0, 0.0)
        k = min(int(elapsed / self._dt), self._n - 1)
        tau = elapsed - k * self._dt
        if tau > self._dt:  # beyond the horizon: hold the final point at rest
            x, y, z, theta = self._starts[self._n]
            trajectory = TrajectorySetpoint((x, y, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), theta, 0.0)
            gimbal = GimbalSetpoint(yaw_rad=self._phi[self._n], pitch_rad=self._pitch[self._n])
            return trajectory, gimbal
        x0, y0, z0, theta0 = self._starts[k]
        v, w, curvature = self._inputs[k]
        turn = curvature * v * tau
        half = turn / 2.0
        sinc = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
        chord = v * tau * sinc
        heading = theta0 + turn
        cos_h, sin_h = math.cos(heading), math.sin(heading)
        centripetal = curvature * v * v
        trajectory = TrajectorySetpoint(
            position_m=(
                x0 + chord * math.cos(theta0 + half),
                y0 + chord * math.sin(theta0 + half),
                z0 + w * tau,
            ),
            velocity_m_s=(v * cos_h, v * sin_h, w),
            acceleration_m_s2=(-centripetal * sin_h, centripetal * cos_h, 0.0),
            yaw_rad=_wrap(heading),
            yaw_rate_rad_s=curvature * v,
        )
        fraction = tau / self._dt
        pitch = self._pitch[k] + fraction * (self._pitch[k + 1] - self._pitch[k])
        gimbal = GimbalSetpoint(
            yaw_rad=_wrap(self._phi[k] + self._rates[k] * tau),
            pitch_rad=pitch,
        )
        return trajectory, gimbal


class SetpointLink:
    """Holds every UAV's latest plan and turns it into setpoints at the outer-loop rate."""

    def __init__(self) -> None:
        self._samplers: dict[str, PlanSampler] = {}

    def update(self, plans: dict[str, Plan]) -> None:
        """Take the plans of a new control step (replaces each UAV's previous plan)."""
        for name, plan in plans.items():
            self._samplers[name] = PlanSampler(plan)

    def setpoints(self, uav: str, time_s: float) -> tuple[TrajectorySetpoint, GimbalSetpoint]:
        """Setpoints of ``uav`` at ``time_s``; KeyError if it has no plan yet."""
        return self._samplers[uav].sample(time_s)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
