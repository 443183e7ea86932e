"""One control step of the formation MPC (``../shared/method.md`` §6).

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

The glue is vectorised: parameter vectors are preallocated per problem with the constant
blocks (weights, radii, FOV) written once; each step writes only the changing slices.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from lightcrew.controllers.backends import (
    CONSTRAINT_TOLERANCE,
    STATUS_RANK,
    CheckedOutcome,
    CheckedSolver,
    SolveCounters,
    build_problems,
)
from lightcrew.controllers.crew import CrewEvent, CrewMonitor, PlanExchange
from lightcrew.controllers.formation import (
    FormationGeometry,
    desired_light_positions_along,
    role_angle_rad,
    role_illuminance_lux,
)
from lightcrew.controllers.mpc_obstacles import obstacle_slots_for
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.plans import Plan, SolveResult, StepResult, UAVState, hover_plan
from lightcrew.controllers.problems import FAR_AWAY_M
from lightcrew.controllers.reference import MissionReference
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.photometry import DEFAULT_INTENSITY_CD

LEADER = "leader"
REST_SPEED_M_S = 0.05
"""A warm start slower than this everywhere is "at rest": a second, seeded solve is tried."""
REST_SEED_SPEED_M_S = 0.8
REST_SEED_MIN_DISTANCE_M = 0.5
SEED_RETRY_STEPS = 3
"""The seeded solve is tried only when the goal (end of the horizon's target) is this far."""
SIDESTEP_RAD = math.pi / 2
"""Extra rest seeds turn this far to either side of the goal's bearing."""
RELAX_MARGIN_M = 0.05
MIN_RELAXED_RADIUS_M = 0.1
EMERGENCY_ACCEL_M_S2 = 3.0
"""Acceleration limits of a relaxed retry, m/s² (below the flight controller's ~3.4 m/s²)."""
RELAXED_HULL_MARGIN_M = 0.15
"""A relaxed r_a never goes below the hull reach plus this margin (the hull stays clear)."""
LEADER_WEIGHTS = (
    "alpha",
    "beta1",
    "beta2",
    "beta3",
    "gamma",
    "delta",
    "epsilon",
    "epsilon_excess_share",
)
FOLLOWER_WEIGHTS = ("vartheta", "iota1", "iota2", "iota3", "kappa", "lam", "mu")
FOLLOWER_TOLERANCE = 2e-3
"""Stopping tolerance of the followers' fast position solves (the solver's default, 5e-4, for
the leader and the headings). A follower re-plans every step against the leader's new plan, so
its optimum moves further between steps than the last 0.1 % of cost buys, and no one plans
against its cost; the leader's plan sets the camera path for the whole crew. At 2e-3 instead of
5e-4 a 7-UAV step takes ~13 % less solver time; the followers' excess cost over IPOPT stays
under 1 % (p95; docs/mpc.md gives the benchmark's figures)."""
BRAKE_AFTER_FAILURES = 2
"""Consecutive failed position solves (shifted previous plan kept) before braking to hover."""


def _follower_names(count: int) -> tuple[str, ...]:
    return tuple(f"follower_{j + 1}" for j in range(count))


class _Solver:
    """A checked solver with its preallocated parameter vector and input bounds."""

    def __init__(self, checked: CheckedSolver, constants: Mapping[str, float], bounds) -> None:
        self.checked = checked
        self.layout = checked.problem.layout
        self.p = np.zeros(self.layout.size)
        for name, value in constants.items():
            self.layout.pack(self.p, name, value)
        self.lbx, self.ubx = bounds
        self.slices = {name: self.layout.slice(name) for name in self.layout.shapes}

        names = np.array(checked.problem.constraint_names)
        self._distance_rows = np.flatnonzero((names == "obstacles") | (names == "team"))
        self._view_rows = np.flatnonzero(names == "view")
        self._saved: dict[str, np.ndarray] = {}
        self.min_relaxed_r_a_m = MIN_RELAXED_RADIUS_M
        # The view bound as packed (d_a plus the hull reach), NaN for the leader.
        self._nominal_d_a = float(self.p[self.slices["d_a"]][0]) if "d_a" in self.slices else np.nan

    def set(self, name: str, value) -> None:
        self.p[self.slices[name]] = np.ravel(value)

    def relax_for(self, x0: np.ndarray, params: MPCParams) -> float:
        """Relax the hard limits for one retry after a ``fallback_shifted`` solve, m.

        The acceleration limits (trackability, not safety) open up to
        :data:`EMERGENCY_ACCEL_M_S2`, so a UAV that overshot its plan towards an obstacle may
        brake hard. A teammate that moved, a drifting plant or a pyramid that swung over a light
        can put the warm start inside a hard constraint, which then has no feasible first step:
        r_a / d_a are lowered to the warm start's clearance minus a margin (r_a never below
        ``min_relaxed_r_a_m``: the hull reach plus :data:`RELAXED_HULL_MARGIN_M`); the barrier,
        still built on r_s / d_s, keeps pushing outward, and the next steps return to the
        nominal limits. Returns the largest radius relaxation (0 when the warm start was
        feasible).
        """
        if self._distance_rows.size == 0 and self._view_rows.size == 0:
            return 0.0
        _, g = self.checked.functions.evaluate(np.clip(x0, self.lbx, self.ubx), self.p)
        relaxed = 0.0
        for name in ("accel_max", "lateral_accel_max"):
            self._saved[name] = self.p[self.slices[name]].copy()
            self.set(name, max(EMERGENCY_ACCEL_M_S2, float(self._saved[name][0])))
        for name, rows, nominal, floor in (
            ("r_a", self._distance_rows, params.r_a_m, self.min_relaxed_r_a_m),
            ("d_a", self._view_rows, self._nominal_d_a, -np.inf),
        ):
            if rows.size == 0:
                continue
            clearance = float(g[rows].min())
            if clearance < 0.0:
                value = max(nominal + clearance - RELAX_MARGIN_M, floor)
                self._saved[name] = self.p[self.slices[name]].copy()
                self.set(name, value)
                relaxed = max(relaxed, nominal - value)
        return relaxed

    def restore(self) -> None:
        """Undo :meth:`relax_for`."""
        for name, value in self._saved.items():
            self.p[self.slices[name]] = value
        self._saved.clear()


class FormationMPC:
    """The paper's formation MPC for one camera leader and ``len(follower_roles)`` lights.

    ``obstacle_map`` gives ``casadi_distances``/``distances`` (an ``ObstacleMap``);
    ``backend`` is ``"fast"`` (compiled Gauss-Newton SQP, default) or ``"ipopt"`` (converged).
    UAV names: ``"leader"`` and ``"follower_1"``, ``"follower_2"``, … in role order.
    """

    def __init__(
        self,
        params: MPCParams,
        obstacle_map,
        reference: MissionReference,
        follower_roles: Sequence[str] = ("key", "fill"),
        *,
        backend: str = "fast",
        intensity_cd: float = DEFAULT_INTENSITY_CD,
        fov_horizontal_deg: float = 90.0,
        aspect: float = 4.0 / 3.0,
        geometry: FormationGeometry | None = None,
        fast_iterations: int = 8,
        heading_iterations: int = 8,
        follower_tolerance: float = FOLLOWER_TOLERANCE,
        team_slots: int | None = None,
        distance_offsets_m: Sequence[float] | None = None,
        obstacle_slots: int = 4,
        hull_reach_m: float = 0.0,
        height_limits_m: tuple[float, float] | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        """``team_slots`` (default: all teammates) fixes the number of other-UAV plans each
        position problem reserves; unused slots are padded far away. ``fast_iterations`` and
        ``heading_iterations``: the most trust-region SQP iterations of the fast backend for the
        position and the (almost linear) heading problems (it stops once converged).
        ``follower_tolerance``: the fast backend's stopping tolerance (relative predicted
        decrease) of the followers' position problems; the leader's and the headings' keep the
        solver's default (see :data:`FOLLOWER_TOLERANCE`).
        ``distance_offsets_m`` (one per follower, default 0) is added to each light's distance,
        so two lights with the same role stand on the same bearing at different distances.
        ``obstacle_slots``: how many of the nearest obstacles each position problem sees (every
        plan is still checked against all of them).
        ``hull_reach_m``: farthest point of a UAV's collision hull from its body origin, m (the
        view limits d_a, d_s are hull clearances, so the problem bounds the origin by d + reach;
        r_a, an origin distance, must exceed it). ``height_limits_m``: the interior's (z_low,
        z_high), m: by the scene convention the interior box bounds UAV body origins (scenes keep
        it clear of floor and vault by more than the hull's vertical extent), so origins are kept
        ``height_margin_m`` inside it (None: no height limit). ``rng`` draws the plan exchange's
        lost messages and neighbour noise (faults only; default: seeded with 0)."""
        if not 0.0 <= hull_reach_m < params.r_a_m:
            raise ValueError(
                f"hull_reach_m = {hull_reach_m} must be in [0, r_a_m = {params.r_a_m}): r_a bounds "
                "the body origin, so it has to leave room for the hull"
            )
        self.hull_reach_m = float(hull_reach_m)
        inset = params.height_margin_m
        if height_limits_m is None:
            self.height_bounds_m = (-FAR_AWAY_M, FAR_AWAY_M)
        else:
            low, high = height_limits_m
            if not low + inset < high - inset:
                raise ValueError("height_limits_m leave no room for the height margin")
            self.height_bounds_m = (float(low + inset), float(high - inset))
        self.params = params
        self.reference = reference
        self.base_roles = tuple(follower_roles)
        self.roles = self.base_roles
        """Roles flown now: a follower may take over a lost teammate's key light."""
        offsets = np.zeros(len(self.roles)) if distance_offsets_m is None else distance_offsets_m
        self.distance_offsets_m = np.asarray(offsets, dtype=float)
        if self.distance_offsets_m.shape != (len(self.roles),):
            raise ValueError("distance_offsets_m needs one value per follower")
        self.followers = _follower_names(len(self.roles))
        self.names = (LEADER, *self.followers)
        self.intensity_cd = intensity_cd
        self.geometry = geometry or FormationGeometry()
        self.counters = SolveCounters()
        n = params.horizon_steps
        slots = team_slots if team_slots is not None else len(self.names) - 1
        if slots < len(self.names) - 1:
            raise ValueError("team_slots must be at least the number of teammates")
        keys = [("leader_position", n, slots, obstacle_slots), ("heading", n, 0, 0)]
        keys.append(("camera_heading", n, slots, 0))
        if self.followers:
            keys.append(("follower_position", n, slots, obstacle_slots))
        self.obstacles = obstacle_slots_for(obstacle_map)
        self.obstacle_slots = obstacle_slots
        built = build_problems(keys)
        self.slots = slots

        def checked(key):
            problem, compiled = built[key]
            heading = key[0] in ("heading", "camera_heading")
            iterations = heading_iterations if heading else fast_iterations
            tolerance = follower_tolerance if key[0] == "follower_position" else None
            # DAQP: 30-40 µs per position QP where qpOASES took 30-80 (docs/mpc.md).
            return CheckedSolver(
                problem, compiled, backend, self.counters, iterations, "daqp", tolerance
            )

        p = params
        position_bounds = (
            np.concatenate([np.full(n, p.v_min_m_s), np.full(n, -p.w_max_m_s),
                            np.full(n, -p.curvature_max_1_m)]),
            np.concatenate([np.full(n, p.v_max_m_s), np.full(n, p.w_max_m_s),
                            np.full(n, p.curvature_max_1_m)]),
        )  # fmt: skip
        rate_bounds = (np.full(n, -p.gimbal_rate_max_rad_s), np.full(n, p.gimbal_rate_max_rad_s))
        radii = {
            "r_s": p.r_s_m,
            "r_a": p.r_a_m,
            "step_s": p.step_s,
            "z_min": self.height_bounds_m[0],
            "z_max": self.height_bounds_m[1],
            "accel_max": p.accel_max_m_s2,
            "lateral_accel_max": p.lateral_accel_max_m_s2,
        }
        leader_weights = {k: getattr(p, k) for k in LEADER_WEIGHTS}
        self._leader = _Solver(checked(keys[0]), {**leader_weights, **radii}, position_bounds)
        heading_checked = checked(keys[1])
        half_h, half_v = half_angles_rad(fov_horizontal_deg, aspect)
        margin = math.radians(p.view_margin_deg)
        half_h, half_v = min(half_h + margin, 1.5), min(half_v + margin, 1.5)
        camera_constants = {
            "track": p.zeta,
            "smooth": p.eta,
            "step_s": p.step_s,
            "pan": p.pan,
            "half_h": half_h,
            "half_v": half_v,
            # Idle while the lights keep their own hard bound; steep down to their hull.
            "d_s": p.d_a_m + hull_reach_m,
            "d_a": hull_reach_m,
        }
        self._camera = _Solver(checked(keys[2]), camera_constants, rate_bounds)
        # The camera heading without its pan barrier (pan = 0 leaves exactly J_L,2): the
        # plain heading problem, a fifth of the camera heading problem's work.
        self._camera_intended = _Solver(
            heading_checked, {"track": p.zeta, "smooth": p.eta, "step_s": p.step_s}, rate_bounds
        )
        follower_weights = {k: getattr(p, k) for k in FOLLOWER_WEIGHTS}
        view = {
            "d_s": p.d_s_m + hull_reach_m,
            "d_a": p.d_a_m + hull_reach_m,
            "half_h": half_h,
            "half_v": half_v,
        }
        self._followers: list[_Solver] = []
        self._lights: list[_Solver] = []
        if self.followers:
            follower_checked = checked(keys[3])
            for _ in self.followers:
                self._followers.append(
                    _Solver(follower_checked, {**follower_weights, **radii, **view},
                            position_bounds)
                )  # fmt: skip
                self._lights.append(
                    _Solver(heading_checked, {"track": p.nu, "smooth": p.xi, "step_s": p.step_s},
                            rate_bounds)
                )  # fmt: skip
        floor = max(MIN_RELAXED_RADIUS_M, hull_reach_m + RELAXED_HULL_MARGIN_M)
        for solver in (self._leader, *self._followers):
            solver.min_relaxed_r_a_m = min(floor, p.r_a_m)
        self._segment_tables()
        self.plans: dict[str, Plan] = {}
        """Each UAV's own latest plan (what it flies)."""
        self.exchange = PlanExchange(self.names, rng or np.random.default_rng(0))
        self.monitor = CrewMonitor(self.names, p.control_period_s, n, p.step_s)
        self.events: list[CrewEvent] = self.monitor.events
        """Detections and reactions, in time order (docs/faults.md)."""
        self.halted: set[str] = set()
        """Members whose onboard MPC has stopped (an injected fault): no solves, no plans."""
        self.forced_failures: dict[str, tuple[float, str]] = {}
        """Members whose position solves are made to fail until a time: name → (end s, mode)."""
        self._failure_streak = dict.fromkeys(self.names, 0)
        self._view: dict[str, Plan] = {}
        self._view_positions = np.zeros((len(self.names), n, 3))
        """Positions of ``_view``'s plans in ``names`` order, (U, N, 3) m."""
        self._others_buffer = np.full((slots, n, 3), FAR_AWAY_M)
        self._near_obstacles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._step_targets: tuple[float, np.ndarray] = (math.nan, np.zeros((n, 3)))
        self._seed_wait: dict[str, int] = {}
        self.solve_log: list | None = None
        """Set to a list to collect ``(CheckedSolver, x0, p, lbx, ubx, kept outcome)`` per solve
        (benchmarks re-solve them with IPOPT); None (default) records nothing."""

    # -- formation tables (per segment × role), so per-step lookups are fancy indexing --------
    def _segment_tables(self) -> None:
        self._desired_for: Plan | None = None  # the tables change: desired positions anew
        segments = self.reference.segments
        roles = self.roles
        self._seg_normal = np.array([s.ooi_normal for s in segments], dtype=float)
        self._seg_min = np.array([s.light_distance_min_m for s in segments])
        self._seg_max = np.array([s.light_distance_max_m for s in segments])
        shape = (len(segments), max(len(roles), 1))
        self._chi = np.zeros(shape)
        self._elevation = np.zeros(shape)
        self._lux = np.ones(shape)
        for i, s in enumerate(segments):
            for j, role in enumerate(roles):
                self._chi[i, j] = role_angle_rad(role, s.technique, self.geometry)
                if role == "back":
                    self._elevation[i, j] = math.radians(self.geometry.back_elevation_deg)
                self._lux[i, j] = role_illuminance_lux(role, s.target_lux, s.key_fill_ratio)

    def desired_positions(self, follower_index: int, leader_plan: Plan) -> np.ndarray:
        """p_j,d(k) (§5) for follower ``follower_index`` along the leader's plan, (N, 3) m
        (every follower's computed at once and kept for the same plan)."""
        if self._desired_for is not leader_plan:
            self._desired = self.desired_positions_all(leader_plan)
            self._desired_for = leader_plan
        return self._desired[follower_index]

    def desired_positions_all(self, leader_plan: Plan) -> np.ndarray:
        """p_j,d(k) of every follower along the leader's plan, vectorised, (F, N, 3) m."""
        count = len(self.roles)
        segment = self.reference.segment_indices(leader_plan.times_s)
        n = len(segment)
        offsets = np.repeat(self.distance_offsets_m, n)
        positions = desired_light_positions_along(
            np.tile(leader_plan.positions_m, (count, 1)),
            np.tile(self._ooi_targets(leader_plan), (count, 1)),
            np.tile(self._seg_normal[segment], (count, 1)),
            self._chi[segment, :count].T.ravel(),
            self._elevation[segment, :count].T.ravel(),
            self._lux[segment, :count].T.ravel(),
            np.tile(self._seg_min[segment], count) + offsets,
            np.tile(self._seg_max[segment], count) + offsets,
            self.intensity_cd,
            self.geometry.light_height_offset_m,
        )
        return positions.reshape(count, n, 3)

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, time_s: float, states: Mapping[str, UAVState]) -> None:
        """Start every UAV with a hover plan at its current state (published to the team)."""
        p = self.params
        self._seed_wait.clear()
        self.plans = {
            name: hover_plan(name, time_s, states[name], p.horizon_steps, p.step_s)
            for name in self.names
        }
        for plan in self.plans.values():
            self.exchange.publish(plan, time_s)

    # -- faults and reactions (docs/faults.md) -------------------------------------------------
    def halt(self, name: str, time_s: float, why: str) -> None:
        """Stop ``name``'s onboard MPC: it neither solves nor publishes until :meth:`resume`."""
        self.halted.add(name)
        self.events.append(CrewEvent(time_s, name, "mpc_halted", why))

    def resume(self, name: str, time_s: float, state: UAVState) -> None:
        """Restart a halted member's MPC from a hover plan at ``state``."""
        if name not in self.halted:
            return
        self.halted.discard(name)
        p = self.params
        self.plans[name] = hover_plan(name, time_s, state, p.horizon_steps, p.step_s)
        self._failure_streak[name] = 0
        self.events.append(CrewEvent(time_s, name, "mpc_resumed", "planning again from hover"))

    def force_failures(self, name: str, until_s: float, mode: str, time_s: float) -> None:
        """Make ``name``'s position solves fail (``mode`` "fail" or "timeout") until ``until_s``."""
        self.forced_failures[name] = (until_s, mode)
        self.events.append(
            CrewEvent(time_s, name, f"solver_{mode}", f"injected until t = {until_s:.2f} s")
        )

    def perceive(self, obstacle_map, reference: MissionReference, time_s: float, why: str) -> None:
        """Plan against another map of the church from now on (a perceived, perturbed one)."""
        self.obstacles = obstacle_slots_for(obstacle_map)
        self.reference = reference
        self._segment_tables()
        self.events.append(CrewEvent(time_s, LEADER, "map_changed", why))

    def _effective_roles(self) -> tuple[str, ...]:
        """The lost-role policy: when no active follower flies the key light, the first active
        fill light takes it (the key models the OoI; the fill only softens its shadows)."""
        out = set(self.halted) | set(self.monitor.lost)
        roles = list(self.base_roles)
        active = [j for j, name in enumerate(self.followers) if name not in out]
        if active and not any(roles[j] == "key" for j in active) and "key" in self.base_roles:
            fills = [j for j in active if roles[j] == "fill"]
            if fills:
                roles[fills[0]] = "key"
        return tuple(roles)

    def _update_roles(self, time_s: float) -> None:
        roles = self._effective_roles()
        if roles == self.roles:
            return
        for name, old, new in zip(self.followers, self.roles, roles, strict=True):
            if old != new:
                self.events.append(CrewEvent(time_s, name, "role_change", f"{old} → {new}"))
        self.roles = roles
        self._segment_tables()

    def _publish(self, name: str, plan: Plan, time_s: float) -> None:
        """Share ``plan``; teammates solved later in this step see it when it arrives now."""
        self.exchange.publish(plan, time_s)
        if name in self.monitor.lost:
            return
        received = self.exchange.latest(name, time_s)
        if received is plan:
            self._view[name] = self.exchange.noisy(plan)
            self._view_positions[self.names.index(name)] = self._view[name].positions_m

    def _forced(self, name: str, time_s: float) -> str | None:
        entry = self.forced_failures.get(name)
        if entry is None:
            return None
        until_s, mode = entry
        if time_s >= until_s:
            del self.forced_failures[name]
            self.events.append(CrewEvent(time_s, name, "solver_restored", "injected failure ended"))
            return None
        return mode

    def _after_position_solve(
        self, name: str, plan: Plan, outcome, state: UAVState, time_s: float
    ) -> Plan:
        """Shifted previous plan on a failure; after :data:`BRAKE_AFTER_FAILURES` in a row,
        brake and hover where the UAV is (the flight controller brakes to the hover setpoint)."""
        if outcome.status != "fallback_shifted":
            if self._failure_streak[name] >= BRAKE_AFTER_FAILURES:
                self.events.append(CrewEvent(time_s, name, "mpc_recovered", "solves succeed"))
            self._failure_streak[name] = 0
            return plan
        self._failure_streak[name] += 1
        if self._failure_streak[name] < BRAKE_AFTER_FAILURES:
            return plan
        if self._failure_streak[name] == BRAKE_AFTER_FAILURES:
            self.events.append(
                CrewEvent(time_s, name, "brake", f"{BRAKE_AFTER_FAILURES} failed solves in a row")
            )
        p = self.params
        braked = hover_plan(name, time_s, state, p.horizon_steps, p.step_s)
        return replace(braked, gimbal_rates_rad_s=plan.gimbal_rates_rad_s)

    def _others(self, exclude: str) -> np.ndarray:
        """The teammates' plan positions as ``exclude`` sees them, padded far away,
        (slots, N, 3) m (a buffer reused by every call: the parameter vector copies it)."""
        i = self.names.index(exclude)
        view = self._view_positions
        others = self._others_buffer
        others[:i] = view[:i]
        others[i : len(view) - 1] = view[i + 1 :]
        return others

    def _log(self, solver: _Solver, x0: np.ndarray, outcome) -> None:
        if self.solve_log is not None:
            entry = (solver.checked, x0.copy(), solver.p.copy(), solver.lbx, solver.ubx, outcome)
            self.solve_log.append(entry)

    def _rest_seeds(self, state: UAVState, goal_m: np.ndarray) -> list[np.ndarray]:
        """Warm starts that turn at full curvature towards ``goal_m``, then fly straight.

        At rest (v = 0) the arc model's positions do not depend on K, so a Gauss-Newton step
        from a hover plan can never start a turn towards a goal beside or behind the UAV. For a
        goal behind (> 90° off the heading) both turning directions are offered: the shorter
        one may be blocked by an obstacle.
        """
        p = self.params
        n = p.horizon_steps
        delta = goal_m - state.position_m
        bearing_error = math.remainder(math.atan2(delta[1], delta[0]) - state.heading_rad, math.tau)
        speed = min(max(REST_SEED_SPEED_M_S, p.v_min_m_s), p.v_max_m_s)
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

    def _best_of_seeds(
        self, solver: _Solver, name: str, x0: np.ndarray, state: UAVState, goal_m: np.ndarray
    ):
        """Solve from the warm start; if stuck at rest, also from seeds heading for the goal."""
        checked = solver.checked
        outcome = checked.solve(x0, solver.p, solver.lbx, solver.ubx, False)
        n = self.params.horizon_steps
        # Stuck at rest: the warm start and its solution both hover while the goal is away.
        stuck = max(np.max(np.abs(x0[:n])), np.max(np.abs(outcome.x[:n]))) < REST_SPEED_M_S
        far = np.linalg.norm(goal_m - state.position_m) > REST_SEED_MIN_DISTANCE_M
        wait = self._seed_wait.get(name, 0)
        if stuck and far and wait > 0:
            self._seed_wait[name] = wait - 1
        elif stuck and far:
            candidates = [outcome]
            for seed in self._rest_seeds(state, goal_m):
                # A seed is an extra candidate: no IPOPT fallback for it (20-200 ms).
                candidates.append(
                    checked.solve(seed, solver.p, solver.lbx, solver.ubx, False, fallback=False)
                )
            best = min(candidates, key=lambda o: (STATUS_RANK[o.status], o.cost))
            # Seeds that lose (truly stuck, e.g. a turn blocked by an obstacle) are retried
            # only every few steps.
            self._seed_wait[name] = SEED_RETRY_STEPS if best is outcome else 0
            outcome = replace(
                best,
                solve_time_ms=sum(o.solve_time_ms for o in candidates),
                iterations=sum(o.iterations for o in candidates),
            )
        return outcome

    def _solve_position(
        self, solver: _Solver, name: str, state: UAVState, time_s: float, goal_m: np.ndarray
    ):
        previous = self.plans[name]
        warm = previous.shifted(self.params.applied_steps)
        state = _reversing_heading(state, previous, warm)
        solver.set("pose0", state.pose)
        u_prev = self._measured_input(state, warm.previous_input)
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
        forced = self._forced(name, time_s)
        if forced is not None:
            outcome = _failed_outcome(solver, x0)
        else:
            outcome = self._best_of_seeds(solver, name, x0, state, goal_m)
        relaxed_m = 0.0
        if outcome.status == "fallback_shifted" and forced is None:
            relaxed_m = solver.relax_for(x0, self.params)
            retry = self._best_of_seeds(solver, name, x0, state, goal_m)
            outcome = replace(retry, solve_time_ms=retry.solve_time_ms + outcome.solve_time_ms)
            solver.restore()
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

    def _measured_input(self, state: UAVState, planned: np.ndarray) -> np.ndarray:
        """u(0) = [v, w, K]: the measured speed along the heading and ascent speed (inside the
        input bounds) when the state has a velocity, else the input planned before."""
        if state.velocity_m_s is None:
            return np.asarray(planned, dtype=float)
        p = self.params
        vx, vy, vz = np.asarray(state.velocity_m_s, dtype=float)
        forward = vx * math.cos(state.heading_rad) + vy * math.sin(state.heading_rad)
        return np.array(
            [
                min(max(forward, p.v_min_m_s), p.v_max_m_s),
                min(max(vz, -p.w_max_m_s), p.w_max_m_s),
                float(planned[2]),
            ]
        )

    def _find_near_obstacles(self, states: Mapping[str, UAVState]) -> None:
        """The obstacle slots of every UAV solved this step, in one vectorised search: the
        obstacles nearest to where it is and to its previous plan."""
        solved = [name for name in self.names if name not in self.halted]
        if not solved:
            return
        near = np.stack(
            [np.vstack([states[name].position_m[None], self.plans[name].positions_m])
             for name in solved]
        )  # fmt: skip
        found = self.obstacles.nearest_many(near, self.obstacle_slots)
        self._near_obstacles = dict(zip(solved, found, strict=True))

    def _ooi_targets(self, plan: Plan) -> np.ndarray:
        """OoI targets at ``plan``'s transition points, (N, 3) m (this step's, computed once)."""
        start_s, targets = self._step_targets
        if plan.start_time_s == start_s and plan.horizon_steps == len(targets):
            return targets
        return self.reference.ooi_targets(plan.times_s)

    def _solve_heading(
        self, solver: _Solver, plan: Plan, warm: Plan, state: UAVState, log: bool = True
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
        times = time_s + p.step_s * np.arange(1, p.horizon_steps + 1)
        self._step_targets = (time_s, self.reference.ooi_targets(times))
        self._find_near_obstacles(states)
        results: list[SolveResult] = []
        leader_state = states[LEADER]
        intended = None
        extra_solver_ms = 0.0  # solves that are not a result of their own (intended heading)
        if LEADER not in self.halted:
            expert = self.reference.expert_positions(times)
            self._leader.set("expert_path", expert)
            self._leader.set("ooi_target", self._step_targets[1])
            plan, outcome, warm = self._solve_position(
                self._leader, LEADER, leader_state, time_s, expert[-1]
            )
            plan = self._after_position_solve(LEADER, plan, outcome, leader_state, time_s)
            results.append(_result(LEADER, "leader_position", outcome))
            self._camera.set("camera_position", plan.positions_m)
            self._camera.set("others", self._others(LEADER))
            # Where the camera would look without its pan barrier: shown to the lights.
            intended, intended_outcome = self._solve_heading(
                self._camera_intended, plan, warm, leader_state, log=False
            )
            extra_solver_ms = intended_outcome.solve_time_ms
            plan, outcome = self._solve_heading(self._camera, plan, warm, leader_state)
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
            if name in self.halted:
                continue
            solver = self._followers[j]
            desired = self.desired_positions(j, camera)
            solver.set("desired_position", desired)
            solver.set("camera_position", camera.positions_m)
            solver.set("camera_yaw", camera.gimbal_yaw_rad)
            solver.set("camera_pitch", camera.gimbal_pitch_rad)
            solver.set("camera_yaw_intended", intended_yaw)
            f_plan, outcome, f_warm = self._solve_position(
                solver, name, states[name], time_s, desired[-1]
            )
            f_plan = self._after_position_solve(name, f_plan, outcome, states[name], time_s)
            results.append(_result(name, "follower_position", outcome))
            f_plan, outcome = self._solve_heading(self._lights[j], f_plan, f_warm, states[name])
            results.append(_result(name, "light_heading", outcome))
            self.plans[name] = f_plan
            self._publish(name, f_plan, time_s)
        solver_ms = sum(r.solve_time_ms for r in results) + extra_solver_ms
        total_ms = (time.perf_counter() - started) * 1e3
        return StepResult(time_s, dict(self.plans), tuple(results), solver_ms, total_ms - solver_ms)


def _failed_outcome(solver: _Solver, x0: np.ndarray) -> CheckedOutcome:
    """An injected failure: the shifted previous plan kept, as after a real failed solve."""
    x = np.clip(x0, solver.lbx, solver.ubx)
    _, terms, min_g, state = solver.checked.check(x, solver.p, solver.lbx, solver.ubx)
    names = solver.checked.problem.term_names
    by_term = dict(zip(names, map(float, terms), strict=True))
    cost = float(np.sum(terms))
    return CheckedOutcome(x, "fallback_shifted", 0, 0.0, cost, by_term, float(min_g), state=state)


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


def _reversing_heading(state: UAVState, previous: Plan, warm: Plan) -> UAVState:
    """A UAV flying its plan backwards (v < 0, ``v_min_m_s`` < 0) keeps the plan's heading θ.

    A caller that reads θ from the velocity's direction reports the opposite heading while it
    reverses; the arc model's θ is the heading the plan flies with, so it is restored here."""
    if previous.inputs[0, 0] >= 0.0:
        return state
    planned = float(warm.start_pose[3])
    if math.cos(state.heading_rad - planned) >= 0.0:
        return state
    return replace(state, heading_rad=math.remainder(state.heading_rad + math.pi, math.tau))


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
