"""Warm starts of the position solves, their relaxed retry, and the plan kept on a failure.

Every position solve starts from the UAV's previous plan shifted by the applied steps. Three
helpers make that warm start usable:

- :func:`reversing_heading` and :func:`measured_input`: the plan starts from what the UAV is
  doing (its heading of travel, its measured speed), not from what it was told;
- :class:`RestSeeds`: a UAV at rest cannot start a turn by Gauss-Newton steps, so a solve stuck
  at rest is also tried from seeds that head for the goal;
- :func:`relax_limits` / :func:`restore_limits`: after a failed solve, one retry with the hard
  limits opened to what the warm start can meet.

:func:`failed_outcome` is the outcome of an injected failure: the shifted previous plan kept.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from lightcrew.controllers.backends import STATUS_RANK, CheckedOutcome
from lightcrew.controllers.mpc_setup import ProblemSolver
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.plans import Plan, UAVState

REST_SPEED_M_S = 0.05
"""A warm start slower than this everywhere is "at rest": a second, seeded solve is tried."""
REST_SEED_SPEED_M_S = 0.8
REST_SEED_MIN_DISTANCE_M = 0.5
SEED_RETRY_STEPS = 3
"""The seeded solve is tried only when the goal (end of the horizon's target) is this far."""
SIDESTEP_RAD = math.pi / 2
"""Extra rest seeds turn this far to either side of the goal's bearing."""
RELAX_MARGIN_M = 0.05
EMERGENCY_ACCEL_M_S2 = 3.0
"""Acceleration limits of a relaxed retry, m/s² (below the flight controller's ~3.4 m/s²)."""


def rest_seeds(params: MPCParams, state: UAVState, goal_m: np.ndarray) -> list[np.ndarray]:
    """Warm starts that turn at full curvature towards ``goal_m``, then fly straight.

    At rest (v = 0) the arc model's positions do not depend on K, so a Gauss-Newton step
    from a hover plan can never start a turn towards a goal beside or behind the UAV. For a
    goal behind (> 90° off the heading) both turning directions are offered: the shorter
    one may be blocked by an obstacle.
    """
    p = params
    n = p.horizon_steps
    delta = goal_m - state.position_m
    bearing_error = math.remainder(math.atan2(delta[1], delta[0]) - state.heading_rad, math.tau)
    speed = min(max(REST_SEED_SPEED_M_S, p.v_back_m_s), p.v_max_m_s)
    turns = [bearing_error]
    if abs(bearing_error) > math.pi / 2:
        turns.append(bearing_error - math.copysign(math.tau, bearing_error))
    # Blocked straight ahead (the goal behind an obstacle): also offer a sidestep on each
    # side, so the solve can go round the obstacle instead of waiting in front of it.
    turns += [math.remainder(bearing_error + side * SIDESTEP_RAD, math.tau) for side in (-1, 1)]
    ramp = p.accel_max_m_s2 * p.step_s * np.arange(1, n + 1)
    seeds = []
    for turn in turns:
        curvature = np.zeros(n)
        if p.curvature_max_1_m > 0 and speed > 0:
            steps = math.ceil(abs(turn) / (p.curvature_max_1_m * speed * p.step_s))
            curvature[: min(steps, n)] = math.copysign(p.curvature_max_1_m, turn)
        seeds.append(np.concatenate([np.minimum(speed, ramp), np.zeros(n), curvature]))
    return seeds


class RestSeeds:
    """Solves from the warm start and, when stuck at rest with the goal away, from
    :func:`rest_seeds` too (seeds that lose are retried only every :data:`SEED_RETRY_STEPS`)."""

    def __init__(self, params: MPCParams) -> None:
        self.params = params
        self._wait: dict[str, int] = {}

    def clear(self) -> None:
        self._wait.clear()

    def best_of(
        self,
        solver: ProblemSolver,
        name: str,
        x0: np.ndarray,
        state: UAVState,
        goal_m: np.ndarray,
    ) -> CheckedOutcome:
        """Solve from the warm start; if stuck at rest, also from seeds heading for the goal."""
        checked = solver.checked
        outcome = checked.solve(x0, solver.p, solver.lbx, solver.ubx, False)
        n = self.params.horizon_steps
        # Stuck at rest: the warm start and its solution both hover while the goal is away.
        stuck = max(np.max(np.abs(x0[:n])), np.max(np.abs(outcome.x[:n]))) < REST_SPEED_M_S
        far = np.linalg.norm(goal_m - state.position_m) > REST_SEED_MIN_DISTANCE_M
        wait = self._wait.get(name, 0)
        if stuck and far and wait > 0:
            self._wait[name] = wait - 1
        elif stuck and far:
            candidates = [outcome]
            for seed in rest_seeds(self.params, state, goal_m):
                # A seed is an extra candidate: no IPOPT fallback for it (20-200 ms).
                candidates.append(
                    checked.solve(seed, solver.p, solver.lbx, solver.ubx, False, fallback=False)
                )
            best = min(candidates, key=lambda o: (STATUS_RANK[o.status], o.cost))
            # Seeds that lose (truly stuck, e.g. a turn blocked by an obstacle) are retried
            # only every few steps.
            self._wait[name] = SEED_RETRY_STEPS if best is outcome else 0
            outcome = replace(
                best,
                solve_time_ms=sum(o.solve_time_ms for o in candidates),
                iterations=sum(o.iterations for o in candidates),
            )
        return outcome


def relax_limits(
    solver: ProblemSolver, x0: np.ndarray, params: MPCParams
) -> tuple[float, dict[str, np.ndarray]]:
    """Relax the hard limits for one retry after a ``fallback_shifted`` solve.

    The acceleration limits (trackability, not safety) open up to
    :data:`EMERGENCY_ACCEL_M_S2`, so a UAV that overshot its plan towards an obstacle may
    brake hard. A teammate that moved, a drifting plant or a pyramid that swung over a light
    can put the warm start inside a hard constraint, which then has no feasible first step:
    r_a / d_a are lowered to the warm start's clearance minus a margin (r_a never below
    ``solver.min_relaxed_r_a_m``: the hull reach plus the relaxed hull margin); the barrier,
    still built on r_s / d_s, keeps pushing outward, and the next steps return to the
    nominal limits. Returns the largest radius relaxation, m (0 when the warm start was
    feasible), and the values replaced (for :func:`restore_limits`).
    """
    saved: dict[str, np.ndarray] = {}
    if solver.distance_rows.size == 0 and solver.view_rows.size == 0:
        return 0.0, saved
    _, g = solver.checked.functions.evaluate(np.clip(x0, solver.lbx, solver.ubx), solver.p)
    relaxed = 0.0
    for name in ("accel_max", "lateral_accel_max"):
        saved[name] = solver.p[solver.slices[name]].copy()
        solver.set(name, max(EMERGENCY_ACCEL_M_S2, float(saved[name][0])))
    for name, rows, nominal, floor in (
        ("r_a", solver.distance_rows, params.r_a_m, solver.min_relaxed_r_a_m),
        ("d_a", solver.view_rows, solver.nominal_d_a, -np.inf),
    ):
        if rows.size == 0:
            continue
        clearance = float(g[rows].min())
        if clearance < 0.0:
            value = max(nominal + clearance - RELAX_MARGIN_M, floor)
            saved[name] = solver.p[solver.slices[name]].copy()
            solver.set(name, value)
            relaxed = max(relaxed, nominal - value)
    return relaxed, saved


def restore_limits(solver: ProblemSolver, saved: dict[str, np.ndarray]) -> None:
    """Undo :func:`relax_limits`."""
    for name, value in saved.items():
        solver.p[solver.slices[name]] = value


def failed_outcome(solver: ProblemSolver, x0: np.ndarray) -> CheckedOutcome:
    """An injected failure: the shifted previous plan kept, as after a real failed solve."""
    x = np.clip(x0, solver.lbx, solver.ubx)
    _, terms, min_g, state = solver.checked.check(x, solver.p, solver.lbx, solver.ubx)
    names = solver.checked.problem.term_names
    by_term = dict(zip(names, map(float, terms), strict=True))
    cost = float(np.sum(terms))
    return CheckedOutcome(x, "fallback_shifted", 0, 0.0, cost, by_term, float(min_g), state=state)


def reversing_heading(state: UAVState, previous: Plan, warm: Plan) -> UAVState:
    """A UAV flying its plan backwards (v < 0, ``v_min_m_s`` < 0) keeps the plan's heading θ.

    A caller that reads θ from the velocity's direction reports the opposite heading while it
    reverses; the arc model's θ is the heading the plan flies with, so it is restored here."""
    if previous.inputs[0, 0] >= 0.0:
        return state
    planned = float(warm.start_pose[3])
    if math.cos(state.heading_rad - planned) >= 0.0:
        return state
    return replace(state, heading_rad=math.remainder(state.heading_rad + math.pi, math.tau))


def measured_input(params: MPCParams, state: UAVState, planned: np.ndarray) -> np.ndarray:
    """u(0) = [v, w, K]: the measured speed along the heading and ascent speed (inside the
    input bounds) when the state has a velocity, else the input planned before."""
    if state.velocity_m_s is None:
        return np.asarray(planned, dtype=float)
    p = params
    vx, vy, vz = np.asarray(state.velocity_m_s, dtype=float)
    forward = vx * math.cos(state.heading_rad) + vy * math.sin(state.heading_rad)
    return np.array(
        [
            min(max(forward, p.v_back_m_s), p.v_max_m_s),
            min(max(vz, -p.w_max_m_s), p.w_max_m_s),
            float(planned[2]),
        ]
    )
