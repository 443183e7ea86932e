"""The four optimisation problems of the formation MPC (``../shared/method.md`` §4) in CasADi SX.

Each problem is built once, symbolically, as a sum of squared residual blocks (one block per
cost term, so the Gauss-Newton solver linearises residuals and the cost by term is exact) and
a vector of inequality constraints ``g(x, p) ≥ 0``. Everything that changes between solves is
a parameter: the start state, the previous input, the tracking targets, the other UAVs' latest
plans, the view pyramid, and also the weights and radii (so one compiled artefact serves every
mission and every scene). Obstacles enter through a fixed number of parameter *slots*, each a
rounded box (``lightcrew.controllers.mpc_obstacles``) filled with the nearest obstacles.

Decision variables (``x``): position problems ``[v(1..N), w(1..N), K(1..N)]`` (m/s, m/s, 1/m);
heading problems ``ω(1..N)`` (rad/s). Inputs ``u(k)`` drive transition point ``k−1`` to ``k``;
``u(0)`` is the input executed just before this solve and enters only the "diff" terms,
``(·)diff(k) = (·)(k−1) − (·)(k)``.

Reading of ε (the OoI-side term, ``../shared/method.md`` §4.1 note). Two readings are built in
and blended by the runtime parameter ``epsilon_excess_share`` = s ∈ [0, 1]:

* literal (weight (1−s)·ε, the default s = 0): ``‖p_OoI(k) − p_L(k)‖²``. It pulls the camera
  towards the OoI by about ε/(α+ε) ≈ 6 % of the stand-off (0.19 m at 3 m with the paper's
  weights) — and that first-order pull is what makes a leader blocked by an obstacle pass it on
  the OoI side (the obstacle then stays behind the camera, out of the shot);
* excess (weight s·ε): ``max(0, ‖p_OoI(k) − p_L(k)‖ − ‖p_OoI(k) − p_ex(k)‖)²``, zero while the
  leader keeps the expert stand-off, penalising only detours away from the OoI. It has no
  bias, but with the paper's weights (ε = α/15) it is too weak to choose the side of a detour.

One piece (over 400 lines): the paper's four problems share their term builders (arc rollout,
avoidance, view pyramid); each problem reads as the paper's equation beside the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from lightcrew.controllers.arc_model import rollout_sx
from lightcrew.controllers.avoidance import (
    avoidance_curvature_weight_sx,
    avoidance_residual_sx,
)
from lightcrew.controllers.mpc_obstacles import SLOT_SIZE, rounded_box_distance_sx
from lightcrew.controllers.view_pyramid import signed_distance_sx

FAR_AWAY_M = 1.0e4
"""Coordinate used to pad absent teammates' plans: far from everything, inactive in every term."""


@dataclass
class ParameterLayout:
    """Names -> slices of a problem's flat parameter vector, for vectorised packing."""

    shapes: dict[str, tuple[int, ...]] = field(default_factory=dict)
    offsets: dict[str, int] = field(default_factory=dict)
    size: int = 0
    symbols: list[ca.SX] = field(default_factory=list)

    def add(self, name: str, *shape: int) -> ca.SX:
        """A new parameter block of ``shape`` (row-major), returned as a column symbol."""
        count = int(np.prod(shape)) if shape else 1
        self.shapes[name] = shape
        self.offsets[name] = self.size
        self.size += count
        symbol = ca.SX.sym(name, count)
        self.symbols.append(symbol)
        return symbol

    def vector(self) -> ca.SX:
        """The flat parameter symbol, blocks in the order they were added."""
        return ca.vertcat(*self.symbols)

    def slice(self, name: str) -> slice:
        start = self.offsets[name]
        return slice(start, start + int(np.prod(self.shapes[name] or (1,))))

    def pack(self, vector: np.ndarray, name: str, value: np.ndarray | float) -> None:
        """Write ``value`` (row-major, matching ``shape``) into ``vector`` in place."""
        vector[self.slice(name)] = np.ravel(value)


@dataclass
class ProblemDefinition:
    """A built problem: symbols, residual blocks per cost term and constraints ``g ≥ 0``."""

    name: str
    kind: str  # "leader_position" | "follower_position" | "heading"
    horizon_steps: int
    n_others: int
    x: ca.SX
    p: ca.SX
    layout: ParameterLayout
    residuals: dict[str, ca.SX]
    g: ca.SX
    constraint_names: tuple[str, ...]
    # Residuals and g are written in an intermediate state symbol (positions or gimbal
    # headings at points 1..N) so solvers can condense Jacobians cheaply: d/dx = ∂/∂x + ∂/∂s·ds/dx.
    state: ca.SX
    state_of_inputs: ca.SX
    # Per residual block, the generalised Gauss-Newton Hessian weights (blocks not listed: 1).
    hessian_weights: dict[str, ca.SX] = field(default_factory=dict)
    # The same feasible set as g ≥ 0 in fewer, two-sided rows ``lower ≤ h ≤ upper`` (in the
    # state symbol) for the fast solver's QPs: the nearest teammate and obstacle slot per point
    # (min over the rows of g), height and acceleration limits as one row each. None: g ≥ 0.
    qp_rows: tuple[ca.SX, ca.SX, ca.SX] | None = None

    @property
    def n_x(self) -> int:
        return int(self.x.numel())

    @property
    def n_g(self) -> int:
        return int(self.g.numel())

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(self.residuals)

    def residual_vector(self) -> ca.SX:
        """All residual blocks stacked, in the state symbol (see :meth:`in_inputs`)."""
        return ca.vertcat(*self.residuals.values())

    def hessian_weight_vector(self) -> ca.SX:
        """Weights W of the Gauss-Newton Hessian JᵀWJ, one per residual (see avoidance.py)."""
        blocks = [
            self.hessian_weights.get(name, ca.SX.ones(block.numel()))
            for name, block in self.residuals.items()
        ]
        return ca.vertcat(*blocks)

    def in_inputs(self, expression: ca.SX) -> ca.SX:
        """``expression`` with the state symbol replaced by the rollout of the inputs."""
        return ca.substitute(expression, self.state, self.state_of_inputs)

    def cost(self) -> ca.SX:
        """Total cost J(x, p) (sum of squared residuals)."""
        return self.in_inputs(ca.sumsqr(self.residual_vector()))

    def term_costs(self) -> ca.SX:
        """Cost of each term, in :attr:`term_names` order, as a function of (x, p)."""
        return self.in_inputs(ca.vertcat(*(ca.sumsqr(r) for r in self.residuals.values())))

    def constraints(self) -> ca.SX:
        """Constraints g(x, p) ≥ 0 as a function of (x, p)."""
        return self.in_inputs(self.g)

    def compact_rows(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(h, lower, upper), in the state symbol: ``lower ≤ h ≤ upper`` holds exactly where
        g ≥ 0 does (:attr:`qp_rows`, else h = g with bounds [0, ∞))."""
        if self.qp_rows is not None:
            return self.qp_rows
        return self.g, ca.SX.zeros(self.n_g), ca.inf * ca.SX.ones(self.n_g)


def _diff_residual(weight: ca.SX, previous: ca.SX, values: ca.SX, n: int) -> ca.SX:
    """sqrt(weight/N)·(u(k−1) − u(k)), k = 1..N, with u(0) = ``previous``."""
    shifted = ca.vertcat(previous, values[: n - 1])
    return ca.sqrt(weight / n) * (shifted - values)


def _min_distance_to_plan(point: ca.SX, plan: ca.SX, n: int) -> ca.SX:
    """Distance from ``point`` (3×1) to the nearest of a plan's N points (plan: 3N×1, xyz rows)."""
    norms = [ca.norm_2(point - plan[3 * m : 3 * m + 3]) for m in range(n)]
    return ca.mmin(ca.vertcat(*norms))


def _position_core(layout: ParameterLayout, n: int, n_others: int, slots: int):
    """Inputs, start parameters and the state symbol shared by both position problems."""
    v, w, curvature = ca.SX.sym("v", n), ca.SX.sym("w", n), ca.SX.sym("K", n)
    x = ca.vertcat(v, w, curvature)
    pose0 = layout.add("pose0", 4)
    u_prev = layout.add("u_prev", 3)
    step_s = layout.add("step_s")
    others = layout.add("others", n_others, n, 3)
    layout.add("obstacles", slots, SLOT_SIZE)
    rolled, _ = rollout_sx(pose0, v, w, curvature, step_s)
    state = ca.SX.sym("positions", 3 * n)
    positions = [state[3 * k : 3 * k + 3] for k in range(n)]
    return x, state, ca.vertcat(*rolled), u_prev, others, positions, (v, w, curvature)


def _team_and_obstacles(
    layout, positions, others, n, n_others, slots, team_weight, obstacle_weight, r_s, r_a,
    team_of_nearest=False,
):  # fmt: skip
    """Team and obstacle terms and rows. The team term is A summed over every teammate's plan
    (``team_of_nearest`` False, the default: the leader's γ term as the paper writes it, and the
    followers' κ term as built here), or A of the distance to the nearest teammate's plan
    (True: the followers' κ term as eq. (4) writes it). The hard rows ``d − r_a ≥ 0`` are per
    teammate either way (eq. (4)'s ``r_a − min dist ≤ 0`` is the same set)."""
    team_res, team_g, obstacle_res, obstacle_g = [], [], [], []
    team_w, obstacle_w = [], []
    nearest_team: list[list[ca.SX]] = [[] for _ in range(n)]
    nearest_obstacle = []
    for j in range(n_others):
        plan = others[3 * n * j : 3 * n * (j + 1)]
        for k in range(n):
            d = _min_distance_to_plan(positions[k], plan, n)
            if not team_of_nearest:
                team_res.append(ca.sqrt(team_weight / n) * avoidance_residual_sx(d, r_s, r_a))
                team_w.append(avoidance_curvature_weight_sx(d, r_s, r_a))
            team_g.append(d - r_a)
            nearest_team[k].append(d)
    if team_of_nearest and n_others:
        for k in range(n):
            d = ca.mmin(ca.vertcat(*nearest_team[k]))
            team_res.append(ca.sqrt(team_weight / n) * avoidance_residual_sx(d, r_s, r_a))
            team_w.append(avoidance_curvature_weight_sx(d, r_s, r_a))
    for k in range(n):
        if slots == 0:
            continue
        table = layout.symbols[list(layout.shapes).index("obstacles")]
        d_all = ca.vertcat(
            *(rounded_box_distance_sx(positions[k], table[SLOT_SIZE * i : SLOT_SIZE * (i + 1)])
              for i in range(slots))
        )  # fmt: skip
        d_min = ca.mmin(d_all)
        # The paper's k-weighting: later points (less certain, farther away) weigh more.
        obstacle_res.append(
            ca.sqrt(obstacle_weight * (k + 1) / n) * avoidance_residual_sx(d_min, r_s, r_a)
        )
        obstacle_w.append(avoidance_curvature_weight_sx(d_min, r_s, r_a))
        obstacle_g.append(d_all - r_a)
        nearest_obstacle.append(d_min)
    weights = {"team": ca.vertcat(*team_w), "obstacles": ca.vertcat(*obstacle_w)}
    # Compact rows: distance to the nearest obstacle slot and teammate per point, ≥ r_a.
    nearest = ca.vertcat(*nearest_obstacle, *(ca.mmin(ca.vertcat(*d)) for d in nearest_team if d))
    compact = (nearest, r_a * ca.SX.ones(nearest.numel()), ca.inf * ca.SX.ones(nearest.numel()))
    return (
        ca.vertcat(*team_res),
        ca.vertcat(*team_g),
        ca.vertcat(*obstacle_res),
        ca.vertcat(*obstacle_g),
        weights,
        compact,
    )


def _motion_limits(layout, positions, u_prev, step_s, v, w, curvature, n):
    """Hard height bounds and acceleration limits, ``g ≥ 0`` rows (height, dynamics).

    Height: ``z(k) − z_min ≥ 0`` and ``z_max − z(k) ≥ 0`` (body origins; the caller puts the
    hull reach and a margin into the bounds). Dynamics: ``a·Δt ∓ (u(k) − u(k−1)) ≥ 0`` for the
    forward and the ascent speed, k = 1..N with u(0) the measured velocity, and the turning
    acceleration ``a_lat ∓ K(k)·v(k)² ≥ 0``. Also returns the same limits as compact rows
    (h, lower, upper): z, the speed changes and K·v², each between its two bounds.
    """
    z_min, z_max = layout.add("z_min"), layout.add("z_max")
    accel = layout.add("accel_max")
    lateral = layout.add("lateral_accel_max")
    z = ca.vertcat(*(position[2] for position in positions))
    height = ca.vertcat(z - z_min, z_max - z)
    rows, changes = [], []
    for previous, values in ((u_prev[0], v), (u_prev[1], w)):
        change = values - ca.vertcat(previous, values[: n - 1])
        rows += [accel * step_s - change, accel * step_s + change]
        changes.append(change)
    turning = curvature * v * v
    rows += [lateral - turning, lateral + turning]
    # The same limits as two-sided rows (one per quantity) for the fast solver's QPs.
    ones = ca.SX.ones(n)
    compact = (
        ca.vertcat(z, *changes, turning),
        ca.vertcat(z_min * ones, -accel * step_s * ones, -accel * step_s * ones, -lateral * ones),
        ca.vertcat(z_max * ones, accel * step_s * ones, accel * step_s * ones, lateral * ones),
    )
    return height, ca.vertcat(*rows), compact


def _named_rows(**blocks: ca.SX) -> tuple[ca.SX, tuple[str, ...]]:
    """Stack constraint blocks (in keyword order) and name each row after its block."""
    names: tuple[str, ...] = ()
    for name, block in blocks.items():
        names += (name,) * block.numel()
    return ca.vertcat(*blocks.values()), names


def _stack_rows(*blocks: tuple[ca.SX, ca.SX, ca.SX]) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Stack (h, lower, upper) row blocks."""
    return tuple(ca.vertcat(*parts) for parts in zip(*blocks, strict=True))  # type: ignore[return-value]


def leader_position_problem(
    horizon_steps: int, n_others: int, obstacle_slots: int
) -> ProblemDefinition:
    """J_L,1 (§4.1): path following, smooth inputs, followers' plans, obstacles, OoI side."""
    n = horizon_steps
    layout = ParameterLayout()
    x, state, rolled, u_prev, others, positions, (v, w, curvature) = _position_core(
        layout, n, n_others, obstacle_slots
    )
    expert = layout.add("expert_path", n, 3)
    ooi = layout.add("ooi_target", n, 3)
    weights = {name: layout.add(name) for name in ("alpha", "beta1", "beta2", "beta3")}
    weights |= {name: layout.add(name) for name in ("gamma", "delta", "epsilon")}
    weights |= {name: layout.add(name) for name in ("epsilon_excess_share", "r_s", "r_a")}
    p_stack = state
    path = ca.sqrt(weights["alpha"] / n) * (expert - p_stack)
    excess = []
    for k in range(n):
        ooi_k, ex_k = ooi[3 * k : 3 * k + 3], expert[3 * k : 3 * k + 3]
        excess.append(ca.fmax(0.0, ca.norm_2(ooi_k - positions[k]) - ca.norm_2(ooi_k - ex_k)))
    share = weights["epsilon_excess_share"]
    literal = ca.sqrt((1.0 - share) * weights["epsilon"] / n) * (ooi - p_stack)
    excess_residual = ca.sqrt(share * weights["epsilon"] / n) * ca.vertcat(*excess)
    team_res, team_g, obstacle_res, obstacle_g, hessian_weights, near = _team_and_obstacles(
        layout, positions, others, n, n_others, obstacle_slots,
        weights["gamma"], weights["delta"], weights["r_s"], weights["r_a"],
    )  # fmt: skip
    residuals = {
        "path": path,
        "smooth_curvature": _diff_residual(weights["beta1"], u_prev[2], curvature, n),
        "smooth_speed": _diff_residual(weights["beta2"], u_prev[0], v, n),
        "smooth_ascent": _diff_residual(weights["beta3"], u_prev[1], w, n),
        "team": team_res,
        "obstacles": obstacle_res,
        "ooi_side": ca.vertcat(literal, excess_residual),
    }
    step_s = layout.symbols[list(layout.shapes).index("step_s")]
    height_g, dynamics_g, motion = _motion_limits(
        layout, positions, u_prev, step_s, v, w, curvature, n
    )
    g, names = _named_rows(obstacles=obstacle_g, team=team_g, height=height_g, dynamics=dynamics_g)
    return ProblemDefinition(
        f"leader_position_n{n}_o{n_others}_s{obstacle_slots}", "leader_position", n, n_others,
        x, layout.vector(), layout, residuals, g, names, state, rolled, hessian_weights,
        _stack_rows(near, motion),
    )  # fmt: skip


def follower_position_problem(
    horizon_steps: int, n_others: int, obstacle_slots: int, kappa_of_nearest: bool = False
) -> ProblemDefinition:
    """J_j,1 (§4.3): formation tracking, smooth inputs, team, obstacles, out of the camera view.

    ``kappa_of_nearest``: the κ term as eq. (4) writes it, A of the distance to the nearest
    teammate's plan at each point; False (default): A summed over every teammate (docs/mpc.md,
    "κ: sum or nearest", has the measured difference)."""
    n = horizon_steps
    layout = ParameterLayout()
    x, state, rolled, u_prev, others, positions, (v, w, curvature) = _position_core(
        layout, n, n_others, obstacle_slots
    )
    desired = layout.add("desired_position", n, 3)
    apex = layout.add("camera_position", n, 3)
    cam_yaw = layout.add("camera_yaw", n)
    cam_pitch = layout.add("camera_pitch", n)
    cam_yaw_intended = layout.add("camera_yaw_intended", n)
    half_h = layout.add("half_h")
    half_v = layout.add("half_v")
    names_w = ("vartheta", "iota1", "iota2", "iota3", "kappa", "lam", "mu")
    weights = {name: layout.add(name) for name in (*names_w, "r_s", "r_a", "d_s", "d_a")}
    p_stack = state
    team_res, team_g, obstacle_res, obstacle_g, hessian_weights, near = _team_and_obstacles(
        layout, positions, others, n, n_others, obstacle_slots,
        weights["kappa"], weights["lam"], weights["r_s"], weights["r_a"], kappa_of_nearest,
    )  # fmt: skip
    view_s = ca.vertcat(
        *(
            signed_distance_sx(
                positions[k], apex[3 * k : 3 * k + 3], cam_yaw[k], cam_pitch[k], half_h, half_v
            )
            for k in range(n)
        )
    )
    ahead_s = ca.vertcat(
        *(
            signed_distance_sx(
                positions[k], apex[3 * k : 3 * k + 3], cam_yaw_intended[k], cam_pitch[k],
                half_h, half_v,
            )
            for k in range(n)
        )
    )  # fmt: skip
    residuals = {
        "formation": ca.sqrt(weights["vartheta"] / n) * (desired - p_stack),
        "smooth_curvature": _diff_residual(weights["iota1"], u_prev[2], curvature, n),
        "smooth_speed": _diff_residual(weights["iota2"], u_prev[0], v, n),
        "smooth_ascent": _diff_residual(weights["iota3"], u_prev[1], w, n),
        "team": team_res,
        "obstacles": obstacle_res,
        "view": ca.sqrt(weights["mu"] / n)
        * avoidance_residual_sx(view_s, weights["d_s"], weights["d_a"]),
        # Where the camera would look without the lights (its pan barrier holds it back at a
        # light in the way): the light clears that view too, so the pan can go on.
        "view_ahead": ca.sqrt(weights["mu"] / n)
        * avoidance_residual_sx(ahead_s, weights["d_s"], weights["d_a"]),
    }
    hessian_weights["view"] = avoidance_curvature_weight_sx(view_s, weights["d_s"], weights["d_a"])
    hessian_weights["view_ahead"] = avoidance_curvature_weight_sx(
        ahead_s, weights["d_s"], weights["d_a"]
    )
    step_s = layout.symbols[list(layout.shapes).index("step_s")]
    height_g, dynamics_g, motion = _motion_limits(
        layout, positions, u_prev, step_s, v, w, curvature, n
    )
    g, names = _named_rows(
        obstacles=obstacle_g,
        team=team_g,
        view=view_s - weights["d_a"],
        height=height_g,
        dynamics=dynamics_g,
    )
    view_rows = (view_s, weights["d_a"] * ca.SX.ones(n), ca.inf * ca.SX.ones(n))
    return ProblemDefinition(
        f"follower_position_n{n}_o{n_others}_s{obstacle_slots}{'_nearest' * kappa_of_nearest}",
        "follower_position", n, n_others,
        x, layout.vector(), layout, residuals, g, names, state, rolled, hessian_weights,
        _stack_rows(near, view_rows, motion),
    )  # fmt: skip


def heading_problem(horizon_steps: int) -> ProblemDefinition:
    """J_L,2 / J_j,2 (§4.2, §4.4): gimbal heading tracking with smooth gimbal rate.

    Weights ``track`` (ζ or ν) and ``smooth`` (η or ξ) are parameters, so the camera and the
    lights share one problem. Tracking uses diff_ang² = wrap(φ_des − φ)², via atan2(sin, cos).
    """
    n = horizon_steps
    layout = ParameterLayout()
    rate = ca.SX.sym("omega", n)
    phi0 = layout.add("phi0")
    rate_prev = layout.add("rate_prev")
    step_s = layout.add("step_s")
    desired = layout.add("desired_heading", n)
    track = layout.add("track")
    smooth = layout.add("smooth")
    phi = ca.SX.sym("phi", n)
    error = desired - phi
    residuals = {
        "heading": ca.sqrt(track / n) * ca.atan2(ca.sin(error), ca.cos(error)),
        "smooth_rate": _diff_residual(smooth, rate_prev, rate, n),
    }
    return ProblemDefinition(
        f"heading_n{n}", "heading", n, 0, rate, layout.vector(), layout,
        residuals, ca.SX(0, 1), (), phi, phi0 + ca.cumsum(rate) * step_s,
    )  # fmt: skip


def camera_heading_problem(horizon_steps: int, n_others: int) -> ProblemDefinition:
    """J_L,2 (§4.2) plus a pan barrier: the camera does not pan its view onto a light.

    The paper's camera heading ignores the lights, so a pan to the next OoI (0.5 rad/s, a view
    edge sweeping at 2–3 m/s at the lights' distance) can sweep over a light faster than it can
    fly out of the view. The added block ``view_pan`` is the avoidance barrier on the signed
    view-pyramid distance ``s(k)`` of each light's latest plan point k from the camera's view at
    heading φ(k) (pitch given), from ``d_s`` (the lights' own hard bound: idle while they keep
    it) down to ``d_a`` (their hull), weight ``pan``. A cost, never a constraint. The lights
    see where the camera *intends* to look (follower term ``view_ahead``) and clear the way.
    """
    n = horizon_steps
    base = heading_problem(n)
    layout = base.layout
    camera = layout.add("camera_position", n, 3)
    pitch = layout.add("camera_pitch", n)
    others = layout.add("others", n_others, n, 3)
    half_h, half_v = layout.add("half_h"), layout.add("half_v")
    pan, d_s, d_a = layout.add("pan"), layout.add("d_s"), layout.add("d_a")
    phi = base.state
    residuals, weights = [], []
    for j in range(n_others):
        for k in range(n):
            point = others[3 * (n * j + k) : 3 * (n * j + k) + 3]
            apex = camera[3 * k : 3 * k + 3]
            s = signed_distance_sx(point, apex, phi[k], pitch[k], half_h, half_v)
            # Padded (absent) teammates sit FAR_AWAY_M off: never in the view.
            s = ca.if_else(ca.norm_2(point - apex) > FAR_AWAY_M / 10, FAR_AWAY_M, s)
            residuals.append(ca.sqrt(pan / n) * avoidance_residual_sx(s, d_s, d_a))
            weights.append(avoidance_curvature_weight_sx(s, d_s, d_a))
    block = ca.vertcat(*residuals) if residuals else ca.SX(0, 1)
    hessian = {"view_pan": ca.vertcat(*weights)} if weights else {}
    return ProblemDefinition(
        f"camera_heading_n{n}_o{n_others}", "camera_heading", n, n_others, base.x,
        layout.vector(), layout, {**base.residuals, "view_pan": block}, base.g,
        base.constraint_names, base.state, base.state_of_inputs, hessian,
    )  # fmt: skip
