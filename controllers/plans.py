"""Typed plans and results of the formation MPC. SI units, ENU world frame, headings from +x.

A :class:`Plan` is one UAV's latest solution: constant inputs over N arcs of ``step_s`` from
``start_time_s``; transition point k (1..N) is reached at ``start_time_s + k·step_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from lightcrew.controllers.arc_model import rollout, rollout_gimbal


@dataclass(frozen=True)
class UAVState:
    """A UAV now: position (3,) m, heading of travel θ rad, gimbal yaw φ rad and, when
    measured, the world velocity (3,) m/s (a plan then starts from it: u(0), see step.py)."""

    position_m: np.ndarray
    heading_rad: float
    gimbal_yaw_rad: float
    velocity_m_s: np.ndarray | None = None

    @property
    def pose(self) -> np.ndarray:
        """(x, y, z, θ)."""
        return np.array([*self.position_m, self.heading_rad], dtype=float)


@dataclass(frozen=True)
class Plan:
    """One UAV's plan: inputs (N, 3) = [v m/s, w m/s, K 1/m] and gimbal rates (N,) rad/s.

    ``positions_m`` (N, 3), ``headings_rad`` (N,), ``gimbal_yaw_rad`` (N,) are the transition
    points 1..N; ``gimbal_pitch_rad`` (N,) the gimbal elevation aimed at the OoI target there.
    ``previous_input`` / ``previous_gimbal_rate`` are u(0), the input executed before the plan.
    """

    uav: str
    start_time_s: float
    step_s: float
    start_pose: np.ndarray
    start_gimbal_yaw_rad: float
    inputs: np.ndarray
    gimbal_rates_rad_s: np.ndarray
    previous_input: np.ndarray
    previous_gimbal_rate: float
    gimbal_pitch_rad: np.ndarray

    @cached_property
    def _rollout(self) -> tuple[np.ndarray, np.ndarray]:
        return rollout(
            self.start_pose, self.inputs[:, 0], self.inputs[:, 1], self.inputs[:, 2], self.step_s
        )

    def seed_positions(self, positions_m: np.ndarray) -> None:
        """Take the positions (N, 3) m as already rolled out from the inputs (the compiled check
        of a solve computes them: the plan is then exactly what was checked); headings follow
        from the inputs, θ_k = θ_0 + Σ_{i≤k} K_i v_i Δt."""
        turns = self.inputs[:, 2] * self.inputs[:, 0] * self.step_s
        headings = self.start_pose[3] + np.cumsum(turns)
        self.__dict__["_rollout"] = (np.asarray(positions_m, dtype=float), headings)

    @property
    def positions_m(self) -> np.ndarray:
        """Positions at transition points 1..N, (N, 3), m (computed once)."""
        return self._rollout[0]

    @property
    def headings_rad(self) -> np.ndarray:
        """Headings of travel θ at transition points 1..N, (N,), rad."""
        return self._rollout[1]

    @cached_property
    def gimbal_yaw_rad(self) -> np.ndarray:
        """Gimbal world yaw φ at transition points 1..N, (N,), rad."""
        return rollout_gimbal(self.start_gimbal_yaw_rad, self.gimbal_rates_rad_s, self.step_s)

    @property
    def horizon_steps(self) -> int:
        return int(self.inputs.shape[0])

    @property
    def times_s(self) -> np.ndarray:
        """Times of transition points 1..N, s."""
        return self.start_time_s + self.step_s * np.arange(1, self.horizon_steps + 1)

    def with_inputs(self, inputs: np.ndarray) -> Plan:
        return replace(self, inputs=np.asarray(inputs, dtype=float))

    def with_gimbal(self, rates: np.ndarray, pitch: np.ndarray) -> Plan:
        """The same flight with new gimbal rates and pitch (keeps the computed rollout)."""
        plan = replace(self, gimbal_rates_rad_s=np.asarray(rates, float), gimbal_pitch_rad=pitch)
        if "_rollout" in self.__dict__:
            plan.__dict__["_rollout"] = self._rollout
        return plan

    def shifted(self, steps: int = 1) -> Plan:
        """Warm start n·Δt later: drop the first ``steps`` arcs, repeat the last input."""
        inputs = np.concatenate([self.inputs[steps:], np.repeat(self.inputs[-1:], steps, 0)])
        rates = np.concatenate(
            [self.gimbal_rates_rad_s[steps:], np.repeat(self.gimbal_rates_rad_s[-1:], steps)]
        )
        pitch = np.concatenate(
            [self.gimbal_pitch_rad[steps:], np.repeat(self.gimbal_pitch_rad[-1:], steps)]
        )
        return replace(
            self,
            start_time_s=self.start_time_s + steps * self.step_s,
            start_pose=np.array([*self.positions_m[steps - 1], self.headings_rad[steps - 1]]),
            start_gimbal_yaw_rad=float(self.gimbal_yaw_rad[steps - 1]),
            inputs=inputs,
            gimbal_rates_rad_s=rates,
            previous_input=self.inputs[steps - 1].copy(),
            previous_gimbal_rate=float(self.gimbal_rates_rad_s[steps - 1]),
            gimbal_pitch_rad=pitch,
        )


def hover_plan(uav: str, time_s: float, state: UAVState, horizon_steps: int, step_s: float) -> Plan:
    """A plan that stays where the UAV is (all inputs zero): the start of every mission."""
    return Plan(
        uav=uav,
        start_time_s=time_s,
        step_s=step_s,
        start_pose=state.pose,
        start_gimbal_yaw_rad=float(state.gimbal_yaw_rad),
        inputs=np.zeros((horizon_steps, 3)),
        gimbal_rates_rad_s=np.zeros(horizon_steps),
        previous_input=np.zeros(3),
        previous_gimbal_rate=0.0,
        gimbal_pitch_rad=np.zeros(horizon_steps),
    )


STATUSES = ("ok", "fallback_ipopt", "fallback_shifted")
"""``ok``: the backend's own solution passed the checks; ``fallback_ipopt``: the fast solution
failed them and IPOPT's passed; ``fallback_shifted``: neither did, the shifted previous plan
was kept (a counted failure)."""


@dataclass(frozen=True)
class SolveResult:
    """One solve of one problem for one UAV."""

    uav: str
    problem: str  # "leader_position" | "camera_heading" | "follower_position" | "light_heading"
    status: str
    iterations: int
    solve_time_ms: float  # solver time including any fallback solve, ms
    cost: float
    cost_by_term: dict[str, float]
    min_constraint: float  # smallest g (≥ 0 is feasible; distances above r_a / d_a, m)
    relaxed_m: float = 0.0  # how far r_a or d_a was lowered for an infeasible warm start, m


@dataclass(frozen=True)
class StepResult:
    """One control step (§6): the new plans of every UAV and every solve's result."""

    time_s: float
    plans: dict[str, Plan]
    solves: tuple[SolveResult, ...]
    solver_time_ms: float  # sum of the solves' times (the camera's intended heading included)
    glue_time_ms: float  # the rest of the step's Python work

    @property
    def failures(self) -> int:
        """Solves that fell back to the shifted previous plan."""
        return sum(s.status == "fallback_shifted" for s in self.solves)
