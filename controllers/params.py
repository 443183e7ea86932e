"""Parameters of the formation MPC (``../shared/method.md`` §7), overridable per mission.

Coefficient names follow the paper's Greek letters spelled out; defaults are the paper's.
Values the paper does not give ([G] in method.md) are chosen here and documented per field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

MAX_HORIZON_STEPS = 200
"""Longest horizon accepted: each horizon compiles its own solvers (seconds per 10 steps)."""


@dataclass(frozen=True)
class MPCParams:
    """Horizon, weights and limits of the four MPC problems. SI units (m, s, rad)."""

    # Horizon (paper: n=1, N=8, Δt=0.5 s).
    horizon_steps: int = 8  # N, transition points
    applied_steps: int = 1  # n, inputs applied per solve; the MPC runs every n·Δt
    step_s: float = 0.5  # Δt, s
    # Leader position problem J_L,1.
    alpha: float = 1.5  # path following
    beta1: float = 0.2  # curvature smoothness
    beta2: float = 0.2  # forward-speed smoothness
    beta3: float = 0.2  # ascent-speed smoothness
    gamma: float = 0.2  # followers' plans avoidance
    delta: float = 0.01  # static obstacles (k-weighted)
    epsilon: float = 0.1  # stay on the OoI side (see controllers/problems.py and docs/mpc.md)
    epsilon_excess_share: float = 0.0  # 0: literal ‖p_OoI − p_L‖², 1: excess-distance reading
    # Leader (camera) heading problem J_L,2.
    zeta: float = 0.1  # heading tracking
    eta: float = 1.0  # gimbal-rate smoothness
    pan: float = 1.0  # [G] keep the camera's view from panning onto a light (docs/mpc.md)
    # Follower position problem J_j,1.
    vartheta: float = 1.5  # formation tracking
    iota1: float = 0.5  # curvature smoothness
    iota2: float = 0.5  # forward-speed smoothness
    iota3: float = 0.1  # ascent-speed smoothness
    kappa: float = 0.1  # other UAVs' plans avoidance
    lam: float = 0.1  # static obstacles (k-weighted); λ
    mu: float = 0.1  # keep out of the camera's view pyramid
    # Follower (light) heading problem J_j,2.
    nu: float = 0.1  # heading tracking
    xi: float = 1.0  # gimbal-rate smoothness
    # Radii [G]: avoidance r_a < safety r_s; view pyramid d_a < d_s.
    r_a_m: float = 1.0  # hard minimum distance to obstacles and other plans, m
    r_s_m: float = 2.0  # barrier starts acting at this distance, m
    # d_a / d_s are measured from the light's hull (the MPC adds the airframe's hull reach,
    # FormationMPC(hull_reach_m=...)); r_a / r_s from the body origin (r_a must exceed the reach).
    d_a_m: float = 0.6  # hard minimum hull clearance outside the view pyramid, m
    d_s_m: float = 1.5  # pyramid barrier starts acting at this hull clearance, m
    # The pyramid the lights keep out of is the camera's real FOV widened by this pointing
    # margin on every side [G]: the real view also turns with the camera's gimbal-yaw lag and
    # the airframe's roll, which the 2-axis gimbal does not take out (docs/mpc.md).
    view_margin_deg: float = 4.0
    # Height limits [G]: body origins stay this far (plus the hull reach) inside the interior
    # box's z range (floor / vault), a hard bound on z(k).
    height_margin_m: float = 0.3
    # Input bounds [G] (indoor limits, below the flight controller's).
    v_min_m_s: float = -1.5  # forward speed; -v_max: a multirotor backs up as fast (docs/mpc.md)
    v_max_m_s: float = 1.5
    w_max_m_s: float = 1.0  # |ascent speed|
    curvature_max_1_m: float = 1.5  # |K|
    gimbal_rate_max_rad_s: float = 0.5  # |ω| (MRS "slow" yaw limit)
    # Acceleration limits [G] (MRS "slow" preset): |v(k) − v(k−1)|, |w(k) − w(k−1)| ≤ a·Δt with
    # u(0) the measured velocity, and the turning (centripetal) acceleration |K v²|.
    accel_max_m_s2: float = 1.0
    lateral_accel_max_m_s2: float = 2.0

    def __post_init__(self) -> None:
        problems = []
        if not 2 <= self.horizon_steps <= MAX_HORIZON_STEPS:
            problems.append(f"horizon_steps must be in [2, {MAX_HORIZON_STEPS}]")
        if not 1 <= self.applied_steps < self.horizon_steps:
            problems.append("applied_steps must be in [1, horizon_steps)")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                problems.append(f"{f.name} must be finite")
            elif f.name not in ("v_min_m_s",) and value < 0:
                problems.append(f"{f.name} must be >= 0")
        if self.step_s <= 0:
            problems.append("step_s must be > 0")
        if not self.r_a_m < self.r_s_m:
            problems.append("r_a_m must be smaller than r_s_m")
        if not 0.0 <= self.view_margin_deg < 30.0:
            problems.append("view_margin_deg must be in [0, 30)")
        if not self.d_a_m < self.d_s_m:
            problems.append("d_a_m must be smaller than d_s_m")
        if not 0.0 <= self.epsilon_excess_share <= 1.0:
            problems.append("epsilon_excess_share must be in [0, 1]")
        if not self.v_min_m_s < self.v_max_m_s:
            problems.append("v_min_m_s must be smaller than v_max_m_s")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def v_back_m_s(self) -> float:
        """The lowest forward speed planned, m/s: ``v_min_m_s``, but never below
        ``-v_max_m_s`` (a crew slowed down backs up no faster than it flies forwards)."""
        return max(self.v_min_m_s, -self.v_max_m_s)

    @property
    def control_period_s(self) -> float:
        """Time between MPC solves, n·Δt, s."""
        return self.applied_steps * self.step_s
