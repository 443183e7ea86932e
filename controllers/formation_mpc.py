"""The formation MPC and its control step (``../shared/method.md`` §6).

Order of solves every n·Δt:

1. the leader solves J_L,1 against the followers' latest plans → Ω*_L,1;
2. it aims the camera at the OoI of each point of Ω*_L,1 and solves J_L,2 → Ω*_L,2;
3. both plans are shared with the followers (in-process here);
4. follower j (in order) builds its desired positions (§5) and the view pyramid from the
   leader's new plans and solves J_j,1 against the leader's new plan and the other followers'
   latest plans (the ones already solved in this step are the new ones);
5. it solves J_j,2 (light heading);
6. the first n inputs are applied by the caller; all plans are shifted to warm-start the
   next step.

The parts: :mod:`~lightcrew.controllers.mpc_setup` builds the solvers (parameter vectors
preallocated, constant blocks written once: each step writes only the changing slices);
:mod:`~lightcrew.controllers.formation_tables` the followers' desired positions;
:mod:`~lightcrew.controllers.warm_start` the warm starts and the relaxed retry;
:mod:`~lightcrew.controllers.crew_policy` the reactions to faults, recorded in the crew's
:class:`~lightcrew.controllers.crew_status.CrewStatus` (:attr:`FormationMPC.crew`).

One piece (over 400 lines): the step and its position and heading solves share the plans, the
team view and the solvers' parameter buffers; split, each part would take them all as
arguments.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from lightcrew.controllers.backends import CONSTRAINT_TOLERANCE
from lightcrew.controllers.crew import CrewMonitor, PlanExchange
from lightcrew.controllers.crew_policy import FailureBrake, InjectedFailures, takeover_roles
from lightcrew.controllers.crew_status import LEADER, CrewEvent, CrewStatus
from lightcrew.controllers.formation_tables import FormationTables
from lightcrew.controllers.guidance import FormationGuide
from lightcrew.controllers.mpc_obstacles import obstacle_slots_for
from lightcrew.controllers.mpc_setup import (
    FormationSetup,
    ProblemSolver,
    SolverSetup,
    build_solvers,
    view_clearance,
)
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.plans import Plan, SolveResult, StepResult, UAVState, hover_plan
from lightcrew.controllers.problems import FAR_AWAY_M
from lightcrew.controllers.reference import MissionReference
from lightcrew.controllers.warm_start import (
    RestSeeds,
    failed_outcome,
    measured_input,
    relax_limits,
    restore_limits,
    reversing_heading,
)


class FormationMPC:
    """The paper's formation MPC for one camera leader and ``len(formation.follower_roles)``
    lights.

    ``obstacle_map`` gives ``casadi_distances``/``distances`` (an ``ObstacleMap``);
    ``formation`` the crew it plans for, ``solver`` how it solves (:mod:`.mpc_setup`). ``rng``
    draws the plan exchange's lost messages and neighbour noise (faults only; default: seeded
    with 0). UAV names: :data:`~lightcrew.controllers.crew_status.LEADER` and each follower by
    its role (:func:`~lightcrew.controllers.crew_status.uav_names`).
    """

    def __init__(
        self,
        params: MPCParams,
        obstacle_map,
        reference: MissionReference,
        formation: FormationSetup | None = None,
        solver: SolverSetup | None = None,
        *,
        rng: np.random.Generator | None = None,
        guide: FormationGuide | None = None,
        keep_shot: bool = False,
    ) -> None:
        formation = FormationSetup() if formation is None else formation
        solver = SolverSetup() if solver is None else solver
        self.params = params
        self.reference = reference
        self.formation = formation
        self.solvers = build_solvers(params, formation, solver)
        self.counters = self.solvers.counters
        self.height_bounds_m = self.solvers.height_bounds_m
        self.crew = CrewStatus(formation.follower_roles)
        """Who flies in the formation now (halted, lost, roles): read by the runner too."""
        self.names = self.crew.names
        self.followers = self.crew.followers
        self.obstacles = obstacle_slots_for(obstacle_map)
        self.obstacle_slots = solver.obstacle_slots
        self.tables = FormationTables(
            reference,
            self.crew.roles,
            formation.geometry,
            formation.intensity_cd,
            formation.offsets_m(),
            (
                view_clearance(
                    params, formation.fov_horizontal_deg, formation.aspect, formation.hull_reach_m
                )
                if keep_shot
                else None
            ),
        )
        self._desired_for: Plan | None = None
        p = params
        n = p.horizon_steps
        self.plans: dict[str, Plan] = {}
        """Each UAV's own latest plan (what it flies)."""
        self.exchange = PlanExchange(self.names, rng or np.random.default_rng(0))
        self.monitor = CrewMonitor(self.crew, p.control_period_s, n, p.step_s)
        self.brake = FailureBrake(self.crew, n, p.step_s)
        self.injected = InjectedFailures(self.crew)
        self.seeds = RestSeeds(params)
        self._view: dict[str, Plan] = {}
        self._view_positions = np.zeros((len(self.names), n, 3))
        """Positions of ``_view``'s plans in ``names`` order, (U, N, 3) m."""
        self._others_buffer = np.full((self.solvers.slots, n, 3), FAR_AWAY_M)
        self._near_obstacles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._step_targets: tuple[float, np.ndarray] = (math.nan, np.zeros((n, 3)))
        self._avoiding: set[tuple[str, str]] = set()
        """(UAV, lost member) pairs whose ``avoiding_lost`` reaction is recorded."""
        self.keep_shot = keep_shot
        """True: two additions beyond the paper that keep the shot (docs/mpc.md): every plan
        frames the segment filmed now until its end (the shot holds until the cut, where the
        paper's plan points past a segment's end already frame the next OoI), and each light's
        place is moved out along its bearing until it clears the camera's view barrier.
        False: the paper's references."""
        self.guide = guide
        """Place repair and routes above the paper's problems (:mod:`.guidance`); None: the
        paper's references as they are."""
        self.solve_log: list | None = None
        """Set to a list to collect ``(CheckedSolver, x0, p, lbx, ubx, kept outcome)`` per solve
        (benchmarks re-solve them with IPOPT); None (default) records nothing."""

    @property
    def events(self) -> list[CrewEvent]:
        """Detections and reactions, in time order (docs/faults.md): the crew's."""
        return self.crew.events

    # -- the followers' desired positions (§5) ------------------------------------------------
    def _rebuild_tables(self) -> None:
        self._desired_for = None  # the tables change: desired positions anew
        self.tables.rebuild(self.reference, self.crew.roles)

    def desired_positions(self, follower_index: int, leader_plan: Plan) -> np.ndarray:
        """p_j,d(k) (§5) for follower ``follower_index`` along the leader's plan, (N, 3) m
        (every follower's computed at once and kept for the same plan)."""
        if self._desired_for is not leader_plan:
            self._desired = self.desired_positions_all(leader_plan)
            self._desired_for = leader_plan
        return self._desired[follower_index]

    def desired_positions_all(self, leader_plan: Plan) -> np.ndarray:
        """p_j,d(k) of every follower along the leader's plan, vectorised, (F, N, 3) m."""
        return self.tables.desired_positions_all(
            leader_plan, self._ooi_targets(leader_plan), self._shot_now_s()
        )

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, time_s: float, states: Mapping[str, UAVState]) -> None:
        """Start every UAV with a hover plan at its current state (published to the team)."""
        p = self.params
        self.seeds.clear()
        self.plans = {
            name: hover_plan(name, time_s, states[name], p.horizon_steps, p.step_s)
            for name in self.names
        }
        for plan in self.plans.values():
            self.exchange.publish(plan, time_s)

    # -- faults and reactions (docs/faults.md); halting is the crew's (``crew.halt``) -----------
    def resume(self, name: str, time_s: float, state: UAVState) -> None:
        """Restart a halted member's MPC from a hover plan at ``state``."""
        if not self.crew.resume(name, time_s):
            return
        p = self.params
        self.plans[name] = hover_plan(name, time_s, state, p.horizon_steps, p.step_s)
        self.brake.reset(name)

    def force_failures(self, name: str, until_s: float, mode: str, time_s: float) -> None:
        """Make ``name``'s position solves fail (``mode`` "fail" or "timeout") until ``until_s``."""
        self.injected.force(name, until_s, mode, time_s)

    def perceive(self, obstacle_map, reference: MissionReference, time_s: float, why: str) -> None:
        """Plan against another map of the church from now on (a perceived, perturbed one)."""
        self.obstacles = obstacle_slots_for(obstacle_map)
        self.reference = reference
        self._rebuild_tables()
        self.crew.record(time_s, LEADER, "map_changed", why)

    def _update_roles(self, time_s: float) -> None:
        if self.crew.set_roles(takeover_roles(self.crew), time_s):
            self._rebuild_tables()

    # -- the team's plans ----------------------------------------------------------------------
    def _publish(self, name: str, plan: Plan, time_s: float) -> None:
        """Share ``plan``; teammates solved later in this step see it when it arrives now."""
        self.exchange.publish(plan, time_s)
        if name in self.crew.lost:
            return
        received = self.exchange.latest(name, time_s)
        if received is plan:
            self._view[name] = self.exchange.noisy(plan)
            self._view_positions[self.names.index(name)] = self._view[name].positions_m

    def _others(self, exclude: str) -> np.ndarray:
        """The teammates' plan positions as ``exclude`` sees them, padded far away,
        (slots, N, 3) m (a buffer reused by every call: the parameter vector copies it)."""
        i = self.names.index(exclude)
        view = self._view_positions
        others = self._others_buffer
        others[:i] = view[:i]
        others[i : len(view) - 1] = view[i + 1 :]
        return others

    def _log(self, solver: ProblemSolver, x0: np.ndarray, outcome) -> None:
        if self.solve_log is not None:
            entry = (solver.checked, x0.copy(), solver.p.copy(), solver.lbx, solver.ubx, outcome)
            self.solve_log.append(entry)

    # -- the solves ----------------------------------------------------------------------------
    def _solve_position(
        self, solver: ProblemSolver, name: str, state: UAVState, time_s: float, goal_m: np.ndarray
    ):
        previous = self.plans[name]
        warm = previous.shifted(self.params.applied_steps)
        state = reversing_heading(state, previous, warm)
        solver.set("pose0", state.pose)
        u_prev = measured_input(self.params, state, warm.previous_input)
        solver.set("u_prev", u_prev)
        z_low, z_high = self.height_bounds_m
        z_now = float(state.position_m[2])
        # A UAV that drifted past a height bound flies back from where it is (never farther out:
        # a bound that followed it would ratchet outwards with every overshoot).
        solver.set("z_min", min(z_low, z_now))
        solver.set("z_max", max(z_high, z_now))
        solver.set("others", self._others(name))
        slots, in_slots = self._near_obstacles[name]
        solver.set("obstacles", slots)
        checked = solver.checked
        r_a_slice = solver.slices["r_a"]

        def clear_of_all_obstacles(x: np.ndarray, rolled: np.ndarray) -> bool:
            positions = rolled.reshape(-1, 3)
            required = solver.p[r_a_slice][0] - CONSTRAINT_TOLERANCE
            # Obstacles in the slots are guaranteed by g ≥ 0 (their rounded boxes are bounds).
            return self.obstacles.exact_clearance(positions, required, in_slots) >= required

        checked.validate = clear_of_all_obstacles
        x0 = warm.inputs.T.ravel()
        forced = self.injected.active(name, time_s)
        if forced is not None:
            outcome = failed_outcome(solver, x0)
        else:
            outcome = self.seeds.best_of(solver, name, x0, state, goal_m)
        relaxed_m = 0.0
        if outcome.status == "fallback_shifted" and forced is None:
            relaxed_m, saved = relax_limits(solver, x0, self.params)
            retry = self.seeds.best_of(solver, name, x0, state, goal_m)
            outcome = replace(retry, solve_time_ms=retry.solve_time_ms + outcome.solve_time_ms)
            restore_limits(solver, saved)
        checked.record(outcome.status)
        self._log(solver, x0, outcome)
        if relaxed_m:
            outcome = replace(outcome, relaxed_m=relaxed_m)
        n = self.params.horizon_steps
        inputs = outcome.x.reshape(3, n).T
        plan = Plan(
            uav=name,
            start_time_s=time_s,
            step_s=self.params.step_s,
            start_pose=state.pose,
            start_gimbal_yaw_rad=float(state.gimbal_yaw_rad),
            inputs=inputs,
            gimbal_rates_rad_s=warm.gimbal_rates_rad_s,
            previous_input=u_prev,
            previous_gimbal_rate=warm.previous_gimbal_rate,
            gimbal_pitch_rad=warm.gimbal_pitch_rad,
        )
        if outcome.state is not None:
            plan.seed_positions(outcome.state.reshape(n, 3))
        return plan, outcome, warm

    def _find_near_obstacles(self, states: Mapping[str, UAVState]) -> None:
        """The obstacle slots of every UAV solved this step, in one vectorised search: the
        obstacles nearest to where it is and to its previous plan."""
        solved = [name for name in self.names if name not in self.crew.halted]
        if not solved:
            return
        near = np.stack(
            [np.vstack([states[name].position_m[None], self.plans[name].positions_m])
             for name in solved]
        )  # fmt: skip
        found = self.obstacles.nearest_many(near, self.obstacle_slots)
        self._near_obstacles = dict(zip(solved, found, strict=True))

    def _shot_now_s(self) -> float | None:
        """This step's time when the shot holds until its cut (:attr:`keep_shot`), else None."""
        start_s = self._step_targets[0]
        return start_s if self.keep_shot and not math.isnan(start_s) else None

    def _ooi_targets(self, plan: Plan) -> np.ndarray:
        """OoI targets at ``plan``'s transition points, (N, 3) m (this step's, computed once)."""
        start_s, targets = self._step_targets
        if plan.start_time_s == start_s and plan.horizon_steps == len(targets):
            return targets
        return self.reference.ooi_targets(plan.times_s, self._shot_now_s())

    def _solve_heading(
        self, solver: ProblemSolver, plan: Plan, warm: Plan, state: UAVState, log: bool = True
    ):
        targets = self._ooi_targets(plan)
        delta = targets - plan.positions_m
        desired = np.arctan2(delta[:, 1], delta[:, 0])
        aim = np.arctan2(delta[:, 2], np.hypot(delta[:, 0], delta[:, 1]))
        previous = self.plans[plan.uav]
        pitch = rate_limited(
            aim,
            float(previous.gimbal_pitch_rad[self.params.applied_steps - 1]),
            self.params.gimbal_rate_max_rad_s * self.params.step_s,
        )
        if "camera_pitch" in solver.slices:
            solver.set("camera_pitch", pitch)
        solver.set("phi0", state.gimbal_yaw_rad)
        solver.set("rate_prev", warm.previous_gimbal_rate)
        solver.set("desired_heading", desired)
        outcome = solver.checked.solve(
            warm.gimbal_rates_rad_s, solver.p, solver.lbx, solver.ubx, record=log
        )
        if log:
            self._log(solver, warm.gimbal_rates_rad_s, outcome)
        return plan.with_gimbal(outcome.x, pitch), outcome

    def step(self, time_s: float, states: Mapping[str, UAVState]) -> StepResult:
        """Run one control step at ``time_s`` from the UAVs' current ``states``.

        Halted members are not solved; lost members are seen by the others as hover plans at
        their observed positions (:class:`~lightcrew.controllers.crew.CrewMonitor`)."""
        started = time.perf_counter()
        if not self.plans:
            self.reset(time_s, states)
        self._view = self.monitor.team_view(self.exchange, time_s, states)
        self._view_positions[:] = [self._view[name].positions_m for name in self.names]
        self._update_roles(time_s)
        p = self.params
        solvers, halted = self.solvers, self.crew.halted
        times = time_s + p.step_s * np.arange(1, p.horizon_steps + 1)
        now_s = time_s if self.keep_shot else None
        self._step_targets = (time_s, self.reference.ooi_targets(times, now_s))
        self._find_near_obstacles(states)
        results: list[SolveResult] = []
        leader_state = states[LEADER]
        intended = None
        extra_solver_ms = 0.0  # solves that are not a result of their own (intended heading)
        if LEADER not in halted:
            expert = self.reference.expert_positions(times)
            if self.guide is not None:
                expert = self.guide.leader_reference(leader_state.position_m, expert, time_s)
            solvers.leader.set("expert_path", expert)
            solvers.leader.set("ooi_target", self._step_targets[1])
            plan, outcome, warm = self._solve_position(
                solvers.leader, LEADER, leader_state, time_s, expert[-1]
            )
            plan = self._braked(LEADER, plan, outcome, leader_state, time_s)
            self._note_lost_nearby(LEADER, plan, time_s)
            results.append(_result(LEADER, "leader_position", outcome))
            solvers.camera.set("camera_position", plan.positions_m)
            solvers.camera.set("others", self._others(LEADER))
            # Where the camera would look without its pan barrier: shown to the lights.
            intended, intended_outcome = self._solve_heading(
                solvers.camera_intended, plan, warm, leader_state, log=False
            )
            extra_solver_ms = intended_outcome.solve_time_ms
            plan, outcome = self._solve_heading(solvers.camera, plan, warm, leader_state)
            results.append(_result(LEADER, "camera_heading", outcome))
            self.plans[LEADER] = plan
            self._publish(LEADER, plan, time_s)
        # The followers frame the camera as they received it (itself when it arrived now).
        camera = self._view[LEADER]
        intended_yaw = (
            intended.gimbal_yaw_rad
            if intended is not None and camera.start_time_s == time_s
            else camera.gimbal_yaw_rad
        )
        for j, name in enumerate(self.followers):
            if name in halted:
                continue
            solver = solvers.followers[j]
            desired = self.desired_positions(j, camera)
            if self.guide is not None:
                segment = self.reference.segments[
                    int(self.reference.segment_indices(times[-1:], now_s)[0])
                ]
                desired = self.guide.follower_reference(
                    name,
                    states[name].position_m,
                    desired,
                    self._step_targets[1][-1],
                    time_s,
                    repair=segment.technique == "three_point",
                )
            solver.set("desired_position", desired)
            solver.set("camera_position", camera.positions_m)
            solver.set("camera_yaw", camera.gimbal_yaw_rad)
            solver.set("camera_pitch", camera.gimbal_pitch_rad)
            solver.set("camera_yaw_intended", intended_yaw)
            f_plan, outcome, f_warm = self._solve_position(
                solver, name, states[name], time_s, desired[-1]
            )
            f_plan = self._braked(name, f_plan, outcome, states[name], time_s)
            self._note_lost_nearby(name, f_plan, time_s)
            results.append(_result(name, "follower_position", outcome))
            f_plan, outcome = self._solve_heading(solvers.lights[j], f_plan, f_warm, states[name])
            results.append(_result(name, "light_heading", outcome))
            self.plans[name] = f_plan
            self._publish(name, f_plan, time_s)
        if self.guide is not None:
            for event in self.guide.events:
                self.crew.record(*event)
            self.guide.events.clear()
        solver_ms = sum(r.solve_time_ms for r in results) + extra_solver_ms
        total_ms = (time.perf_counter() - started) * 1e3
        return StepResult(time_s, dict(self.plans), tuple(results), solver_ms, total_ms - solver_ms)

    def _note_lost_nearby(self, name: str, plan: Plan, time_s: float) -> None:
        """The reaction to a lost teammate, as an event: ``avoiding_lost`` the first time
        ``name``'s plan comes within r_s of a lost member (seen as a static obstacle), once per
        pair and loss. Reads the plans only: nothing flown changes."""
        self._avoiding = {pair for pair in self._avoiding if pair[1] in self.crew.lost}
        for lost in self.crew.lost:
            if (name, lost) in self._avoiding or lost == name:
                continue
            other = self._view_positions[self.names.index(lost)]
            gaps = np.linalg.norm(plan.positions_m[:, None, :] - other[None, :, :], axis=2)
            distance_m = float(gaps.min())
            if distance_m < self.params.r_s_m:
                self._avoiding.add((name, lost))
                detail = f"plan {distance_m:.2f} m from lost {lost} (r_s {self.params.r_s_m:g} m)"
                self.crew.record(time_s, name, "avoiding_lost", detail)

    def _braked(self, name: str, plan: Plan, outcome, state: UAVState, time_s: float) -> Plan:
        """The plan flown after a position solve: shifted previous plan on a failure, a hover
        plan after too many (:class:`~lightcrew.controllers.crew_policy.FailureBrake`)."""
        failed = outcome.status == "fallback_shifted"
        return self.brake.after_solve(name, plan, failed, state, time_s)


def rate_limited(values: np.ndarray, start: float, max_step: float) -> np.ndarray:
    """``values`` (N,) followed from ``start`` moving at most ``max_step`` per element.

    The gimbal pitch of a plan: aimed at the OoI, but tilting at the gimbal rate bound ω_max,
    so at a change of OoI the view pyramid the followers avoid is where the camera really looks
    (a pitch that jumped in the plan would let the real view sweep over a light)."""
    out = np.empty(len(values))
    current = start
    for k, value in enumerate(values):
        current += min(max(float(value) - current, -max_step), max_step)
        out[k] = current
    return out


def _result(uav: str, problem: str, outcome) -> SolveResult:
    return SolveResult(
        uav=uav,
        problem=problem,
        status=outcome.status,
        iterations=outcome.iterations,
        solve_time_ms=outcome.solve_time_ms,
        cost=outcome.cost,
        cost_by_term=outcome.cost_by_term,
        min_constraint=outcome.min_constraint,
        relaxed_m=outcome.relaxed_m,
    )


def advance_states(plans: Mapping[str, Plan], steps: int = 1) -> dict[str, UAVState]:
    """The arc model as the plant: each UAV's state after flying its plan for ``steps`` arcs."""
    return {
        name: UAVState(
            plan.positions_m[steps - 1].copy(),
            float(plan.headings_rad[steps - 1]),
            float(plan.gimbal_yaw_rad[steps - 1]),
        )
        for name, plan in plans.items()
    }


__all__ = ["CrewStatus", "FormationMPC", "FormationSetup", "SolverSetup", "advance_states"]
