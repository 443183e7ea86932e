"""Set-up of the formation MPC: what it plans for, how it solves, and its solvers built once.

:class:`FormationSetup` describes the crew the MPC plans for (roles, lights, camera, airframe
hull, the interior's height); :class:`SolverSetup` how its problems are solved (backend,
iterations, tolerances, slots). :func:`build_solvers` builds the four problems
(``../shared/method.md`` §6) once and gives each UAV's problems a :class:`ProblemSolver`: the
checked solver with its parameter vector preallocated and the constant blocks (weights, radii,
FOV) written once, so that each step writes only the changing slices.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from lightcrew.controllers.backends import CheckedSolver, SolveCounters, build_problems
from lightcrew.controllers.formation import FormationGeometry, ViewClearance
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.problems import FAR_AWAY_M
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.photometry import DEFAULT_INTENSITY_CD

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
MIN_RELAXED_RADIUS_M = 0.1
RELAXED_HULL_MARGIN_M = 0.15
"""A relaxed r_a never goes below the hull reach plus this margin (the hull stays clear)."""


@dataclass(frozen=True)
class FormationSetup:
    """The crew the MPC plans for.

    - ``follower_roles``: one role per light UAV, in fleet order (UAV names:
      :func:`~lightcrew.controllers.crew_status.uav_names`).
    - ``intensity_cd``: each light's on-axis intensity (its maximum when dimmed), cd.
    - ``fov_horizontal_deg``, ``aspect``: the camera's field of view (the view pyramid).
    - ``geometry``: the formation's angles and offsets.
    - ``distance_offsets_m`` (one per follower, default 0) is added to each light's distance,
      so two lights with the same role stand on the same bearing at different distances.
    - ``hull_reach_m``: farthest point of a UAV's collision hull from its body origin, m (the
      view limits d_a, d_s are hull clearances, so the problem bounds the origin by d + reach;
      r_a, an origin distance, must exceed it).
    - ``height_limits_m``: the interior's (z_low, z_high), m: by the scene convention the
      interior box bounds UAV body origins (scenes keep it clear of floor and vault by more than
      the hull's vertical extent), so origins are kept ``height_margin_m`` inside it (None: no
      height limit).
    """

    follower_roles: tuple[str, ...] = ("key", "fill")
    intensity_cd: float = DEFAULT_INTENSITY_CD
    fov_horizontal_deg: float = 90.0
    aspect: float = 4.0 / 3.0
    geometry: FormationGeometry = field(default_factory=FormationGeometry)
    distance_offsets_m: tuple[float, ...] | None = None
    hull_reach_m: float = 0.0
    height_limits_m: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "follower_roles", tuple(self.follower_roles))
        if self.distance_offsets_m is not None:
            offsets = tuple(float(d) for d in self.distance_offsets_m)
            object.__setattr__(self, "distance_offsets_m", offsets)
            if len(offsets) != len(self.follower_roles):
                raise ValueError("distance_offsets_m needs one value per follower")

    def offsets_m(self) -> np.ndarray:
        """The distance offsets, (F,) m (zeros when none are given)."""
        if self.distance_offsets_m is None:
            return np.zeros(len(self.follower_roles))
        return np.asarray(self.distance_offsets_m, dtype=float)


@dataclass(frozen=True)
class SolverSetup:
    """How the MPC's problems are solved.

    - ``backend``: ``"fast"`` (compiled Gauss-Newton SQP, default) or ``"ipopt"`` (converged).
    - ``fast_iterations``, ``heading_iterations``: the most trust-region SQP iterations of the
      fast backend for the position and the (almost linear) heading problems (it stops once
      converged).
    - ``follower_tolerance``: the fast backend's stopping tolerance (relative predicted
      decrease) of the followers' position problems; the leader's and the headings' keep the
      solver's default (see :data:`FOLLOWER_TOLERANCE`).
    - ``team_slots`` (default: all teammates) fixes the number of other-UAV plans each position
      problem reserves; unused slots are padded far away.
    - ``obstacle_slots``: how many of the nearest obstacles each position problem sees (every
      plan is still checked against all of them).
    - ``kappa_of_nearest``: the followers' κ term as eq. (4) writes it, A of the distance to the
      nearest teammate's plan; False (default): A summed over every teammate (docs/mpc.md,
      "κ: sum or nearest", has the measured difference).
    """

    backend: str = "fast"
    fast_iterations: int = 8
    heading_iterations: int = 8
    follower_tolerance: float = FOLLOWER_TOLERANCE
    team_slots: int | None = None
    obstacle_slots: int = 4
    kappa_of_nearest: bool = False


class ProblemSolver:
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
        self.distance_rows = np.flatnonzero((names == "obstacles") | (names == "team"))
        self.view_rows = np.flatnonzero(names == "view")
        self.min_relaxed_r_a_m = MIN_RELAXED_RADIUS_M
        # The view bound as packed (d_a plus the hull reach), NaN for the leader.
        self.nominal_d_a = float(self.p[self.slices["d_a"]][0]) if "d_a" in self.slices else np.nan

    def set(self, name: str, value) -> None:
        self.p[self.slices[name]] = np.ravel(value)


@dataclass
class MPCSolvers:
    """Every solver of one crew, built by :func:`build_solvers`."""

    leader: ProblemSolver
    """J_L,1: the leader's position problem."""
    camera: ProblemSolver
    """J_L,2: the camera heading, with its pan barrier."""
    camera_intended: ProblemSolver
    """The camera heading without its pan barrier (shown to the lights)."""
    followers: list[ProblemSolver]
    """J_j,1 per follower."""
    lights: list[ProblemSolver]
    """J_j,2 per follower (light heading)."""
    counters: SolveCounters
    slots: int
    """Other-UAV plans each position problem reserves."""
    height_bounds_m: tuple[float, float]
    """The body origins' (z_min, z_max), m."""


def height_bounds_m(params: MPCParams, formation: FormationSetup) -> tuple[float, float]:
    """The body origins' height bounds: the interior's, ``height_margin_m`` inside, m."""
    inset = params.height_margin_m
    if formation.height_limits_m is None:
        return (-FAR_AWAY_M, FAR_AWAY_M)
    low, high = formation.height_limits_m
    if not low + inset < high - inset:
        raise ValueError("height_limits_m leave no room for the height margin")
    return (float(low + inset), float(high - inset))


def view_half_angles_rad(
    params: MPCParams, fov_horizontal_deg: float, aspect: float
) -> tuple[float, float]:
    """Half-angles of the pyramid the lights keep out of: the camera's FOV widened by
    ``view_margin_deg`` on every side, (horizontal, vertical) rad."""
    half_h, half_v = half_angles_rad(fov_horizontal_deg, aspect)
    margin = math.radians(params.view_margin_deg)
    return min(half_h + margin, 1.5), min(half_v + margin, 1.5)


def view_clearance(
    params: MPCParams, fov_horizontal_deg: float, aspect: float, hull_reach_m: float
) -> ViewClearance:
    """Where the MPC's view barrier stops acting on a light's body origin (d_s plus the hull
    reach), for the formation's places (:class:`~lightcrew.controllers.formation.ViewClearance`)."""
    half_h, half_v = view_half_angles_rad(params, fov_horizontal_deg, aspect)
    return ViewClearance(half_h, half_v, params.d_s_m + hull_reach_m)


def build_solvers(params: MPCParams, formation: FormationSetup, solver: SolverSetup) -> MPCSolvers:
    """Build the problems of the leader and of ``len(formation.follower_roles)`` followers once
    (on-disk cache of compiled code: ``controllers/codegen_cache.py``) and their solvers."""
    hull_reach_m = formation.hull_reach_m
    if not 0.0 <= hull_reach_m < params.r_a_m:
        raise ValueError(
            f"hull_reach_m = {hull_reach_m} must be in [0, r_a_m = {params.r_a_m}): r_a bounds "
            "the body origin, so it has to leave room for the hull"
        )
    heights = height_bounds_m(params, formation)
    followers = len(formation.follower_roles)
    counters = SolveCounters()
    n = params.horizon_steps
    slots = solver.team_slots if solver.team_slots is not None else followers
    if slots < followers:
        raise ValueError("team_slots must be at least the number of teammates")
    keys = [("leader_position", n, slots, solver.obstacle_slots), ("heading", n, 0, 0)]
    keys.append(("camera_heading", n, slots, 0))
    if followers:
        kind = "follower_position_nearest" if solver.kappa_of_nearest else "follower_position"
        keys.append((kind, n, slots, solver.obstacle_slots))
    built = build_problems(keys)

    def checked(key):
        problem, compiled = built[key]
        heading = key[0] in ("heading", "camera_heading")
        iterations = solver.heading_iterations if heading else solver.fast_iterations
        tolerance = solver.follower_tolerance if key[0].startswith("follower_") else None
        # DAQP: 30-40 µs per position QP where qpOASES took 30-80 (docs/mpc.md).
        return CheckedSolver(
            problem, compiled, solver.backend, counters, iterations, "daqp", tolerance
        )

    p = params
    position_bounds = (
        np.concatenate([np.full(n, p.v_back_m_s), np.full(n, -p.w_max_m_s),
                        np.full(n, -p.curvature_max_1_m)]),
        np.concatenate([np.full(n, p.v_max_m_s), np.full(n, p.w_max_m_s),
                        np.full(n, p.curvature_max_1_m)]),
    )  # fmt: skip
    rate_bounds = (np.full(n, -p.gimbal_rate_max_rad_s), np.full(n, p.gimbal_rate_max_rad_s))
    radii = {
        "r_s": p.r_s_m,
        "r_a": p.r_a_m,
        "step_s": p.step_s,
        "z_min": heights[0],
        "z_max": heights[1],
        "accel_max": p.accel_max_m_s2,
        "lateral_accel_max": p.lateral_accel_max_m_s2,
    }
    leader_weights = {k: getattr(p, k) for k in LEADER_WEIGHTS}
    leader = ProblemSolver(checked(keys[0]), {**leader_weights, **radii}, position_bounds)
    heading_checked = checked(keys[1])
    half_h, half_v = view_half_angles_rad(p, formation.fov_horizontal_deg, formation.aspect)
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
    camera = ProblemSolver(checked(keys[2]), camera_constants, rate_bounds)
    # The camera heading without its pan barrier (pan = 0 leaves exactly J_L,2): the
    # plain heading problem, a fifth of the camera heading problem's work.
    camera_intended = ProblemSolver(
        heading_checked, {"track": p.zeta, "smooth": p.eta, "step_s": p.step_s}, rate_bounds
    )
    follower_weights = {k: getattr(p, k) for k in FOLLOWER_WEIGHTS}
    view = {
        "d_s": p.d_s_m + hull_reach_m,
        "d_a": p.d_a_m + hull_reach_m,
        "half_h": half_h,
        "half_v": half_v,
    }
    position_solvers: list[ProblemSolver] = []
    light_solvers: list[ProblemSolver] = []
    if followers:
        follower_checked = checked(keys[3])
        for _ in range(followers):
            position_solvers.append(
                ProblemSolver(follower_checked, {**follower_weights, **radii, **view},
                              position_bounds)
            )  # fmt: skip
            light_solvers.append(
                ProblemSolver(heading_checked, {"track": p.nu, "smooth": p.xi, "step_s": p.step_s},
                              rate_bounds)
            )  # fmt: skip
    floor = max(MIN_RELAXED_RADIUS_M, hull_reach_m + RELAXED_HULL_MARGIN_M)
    for one in (leader, *position_solvers):
        one.min_relaxed_r_a_m = min(floor, p.r_a_m)
    return MPCSolvers(
        leader=leader,
        camera=camera,
        camera_intended=camera_intended,
        followers=position_solvers,
        lights=light_solvers,
        counters=counters,
        slots=slots,
        height_bounds_m=heights,
    )
