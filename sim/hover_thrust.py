"""PX4's hover-thrust estimator (``mc_hover_thrust_estimator``): a zero-order one-state EKF.

Model: the vertical acceleration (ENU, m/s²) produced by a vertical thrust ``t`` (fraction of the
maximum collective thrust) is ``a = g · (t / h − 1)``, with ``h`` the hover thrust to estimate.
Measurements whose innovation exceeds the gate are rejected; when they keep being rejected on the
same side (a low-passed signed test ratio above 0.2, as PX4's ``isLargeOffsetDetected``), the state
variance is bumped so that the filter can move again. ``h`` stays within [0.1, 0.9].
"""

from __future__ import annotations

import math

from lightcrew.sim.airframe import GRAVITY_M_S2


class HoverThrustEstimator:
    """Estimate of the collective thrust fraction that holds the UAV's real mass."""

    def __init__(
        self, hover_thrust: float, noise: float, err_init: float, acc_noise: float, gate: float
    ) -> None:
        self._process_var = noise * noise
        self._err_init_var = err_init * err_init
        self._acc_var = acc_noise * acc_noise
        self._gate = gate
        self.reset(hover_thrust)

    def reset(self, hover_thrust: float) -> None:
        """Start again from ``hover_thrust`` with the initial uncertainty."""
        self.hover_thrust = hover_thrust
        self.variance = self._err_init_var
        self._signed_ratio_lpf = 0.0

    def update(self, acc_z: float, thrust_z: float, dt: float) -> float:
        """Fuse one measured vertical acceleration at vertical thrust ``thrust_z``; returns h."""
        g = GRAVITY_M_S2
        h = self.hover_thrust
        self.variance += self._process_var * dt
        jac = -g * thrust_z / (h * h)
        innov = acc_z - g * (thrust_z / h - 1.0)
        innov_var = jac * jac * self.variance + self._acc_var
        ratio = innov * innov / (self._gate * self._gate * innov_var)
        if ratio <= 1.0:
            gain = self.variance * jac / innov_var
            self.hover_thrust = max(0.1, min(0.9, h + gain * innov))
            self.variance = max(1e-10, (1.0 - gain * jac) * self.variance)
        elif abs(self._signed_ratio_lpf) > 0.2:
            self.variance += self._err_init_var * dt
        alpha = dt / (dt + 1.0)  # 1 s time constant
        self._signed_ratio_lpf += alpha * (
            math.copysign(min(ratio, 1.0), innov) - self._signed_ratio_lpf
        )
        return self.hover_thrust
