"""One camera viewpoint per object of interest, with the formation's light places around it.

For an OoI the preferred camera distance follows from its size and the camera's field of view
(the OoI fills :data:`~.defaults.FRAME_SHARE` of the frame's width or height, whichever binds),
along its filming normal at the target's height. Candidates round that (nearer and farther, up
to 30° off the normal, higher and lower) are tried cheapest first; the first that meets every
constraint wins (:data:`CONSTRAINTS`, in the order they are tested):

* the camera inside the interior box, ``height_margin_m`` inside its floor and vault;
* the camera at least r_a from every obstacle, in front of the OoI's surface, and on the crew's
  route graph (joined to the scene's largest free space);
* each follower's light place (:func:`lightcrew.mission.checks.planned_light_illuminance`,
  the formation's own geometry and distance rule) within half a stop of its role's illuminance
  (the distance range holds it), inside the interior, at least r_s from obstacles and the
  other UAVs where some candidate allows it (else halfway between r_a and r_s, else r_a +
  :data:`LIGHT_SLACK_M`: inside the avoidance barrier's band), outside the camera's view
  pyramid (widened by ``view_margin_deg``) by d_a + the hull reach +
  :data:`~.defaults.VIEW_CLEARANCE_M`, with a clear line of sight to the target (the
  lighting gate's test) and on the route graph.

Where no candidate passes, :class:`UnfilmableError` names the OoI, the constraint the most
promising candidate failed and a fix. Deterministic: a fixed candidate order, no randomness.
World frame ENU, metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lightcrew.controllers.formation import gimbal_angles_to_target, role_illuminance_lux
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.route_graph import RouteGraph
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.controllers.view_pyramid import signed_distance as view_signed_distance
from lightcrew.evaluation.gate_measures import rays_blocked
from lightcrew.mission.checks import ILLUMINANCE_TOLERANCE_STOPS, planned_light_illuminance
from lightcrew.mission.types import Formation, Segment
from lightcrew.plan.constraints import CONSTRAINTS, UnfilmableError
from lightcrew.plan.defaults import FRAME_SHARE, MIN_CAMERA_DISTANCE_M, VIEW_CLEARANCE_M
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.scene import ObjectOfInterest, SceneInfo, owning_obstacle_body

COLLISION_GROUP = 3
VISUAL_GROUP = 2
DISTANCE_FACTORS = (1.0, 0.85, 1.15, 0.7, 1.3, 0.55, 1.5, 0.45, 0.35, 0.25)
BEARING_OFFSETS_DEG = (0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0)
HEIGHT_OFFSETS_M = (0.0, 0.5, -0.5, 1.0, -1.0, 1.5, 2.0, 3.0)
LIGHT_SLACK_M = 0.2
"""The last resort of a light place's clearance: r_a plus this, m (the validator warns below
r_a; the MPC's avoidance barrier acts from r_s down to r_a)."""
MIN_IN_FRONT_M = 0.5
"""The camera stands at least this far in front of the OoI's surface plane, m."""


@dataclass(frozen=True, eq=False)
class Viewpoint:
    """Where the camera films one OoI, and where the formation puts its lights then.

    camera_m: (3,) camera (leader) position, m. lights_m: (F, 3) light places in follower
    order, m. lux: (F,) each light's planned illuminance at the target there, lux.
    size_m: (width, height) of the OoI across its normal, m. preferred_distance_m: the
    size-based camera distance, m; distance_m: the chosen one, m. frame_share: the share of
    the frame's binding side the OoI fills there. note: how the candidate departs from the
    preferred one ("" when it is the preferred one).
    """

    ooi: str
    camera_m: np.ndarray
    lights_m: np.ndarray
    lux: np.ndarray
    size_m: tuple[float, float]
    preferred_distance_m: float
    distance_m: float
    frame_share: float
    note: str


def ooi_size_m(model: mujoco.MjModel, ooi: ObjectOfInterest) -> tuple[float, float]:
    """(width, height) of the OoI across its filming normal, m: the world bounding box of its
    collision geom nearest the target (the filmed part: a painting's frame, not its altar
    table), else of its visual geoms; (1, 1) when it has neither."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    visual: list[tuple[np.ndarray, np.ndarray]] = []
    for g in range(model.ngeom):
        if owning_obstacle_body(model, int(model.geom_bodyid[g])) != ooi.body:
            continue
        rotation = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + rotation @ model.geom_aabb[g, :3]
        half = np.abs(rotation) @ model.geom_aabb[g, 3:]
        if model.geom_group[g] == COLLISION_GROUP:
            gap = float(np.linalg.norm(np.maximum(np.abs(ooi.target_m - centre) - half, 0.0)))
            if best is None or gap < best[0]:
                best = (gap, centre, half)
        elif model.geom_group[g] == VISUAL_GROUP:
            visual.append((centre - half, centre + half))
    if best is not None:
        half = best[2]
    elif visual:
        low = np.min([v[0] for v in visual], axis=0)
        high = np.max([v[1] for v in visual], axis=0)
        half = (high - low) / 2
    else:
        return 1.0, 1.0
    normal = np.asarray(ooi.normal, dtype=float)
    across = np.cross([0.0, 0.0, 1.0], normal)
    across = across / np.linalg.norm(across) if np.linalg.norm(across) > 1e-6 else np.eye(3)[0]
    up = np.cross(normal, across)
    return float(2 * np.abs(across) @ half), float(2 * np.abs(up) @ half)


def preferred_distance_m(size_m: tuple[float, float], formation: Formation) -> float:
    """Camera distance at which the OoI fills FRAME_SHARE of the frame's binding side, m."""
    half_h, half_v = half_angles_rad(formation.fov_horizontal_deg, formation.aspect_ratio)
    width, height = size_m
    by_width = width / (2 * FRAME_SHARE * math.tan(half_h))
    by_height = height / (2 * FRAME_SHARE * math.tan(half_v))
    return max(by_width, by_height, MIN_CAMERA_DISTANCE_M)


def frame_share(size_m: tuple[float, float], distance_m: float, formation: Formation) -> float:
    """Share of the frame's binding side the OoI fills from ``distance_m``."""
    half_h, half_v = half_angles_rad(formation.fov_horizontal_deg, formation.aspect_ratio)
    return max(
        size_m[0] / (2 * distance_m * math.tan(half_h)),
        size_m[1] / (2 * distance_m * math.tan(half_v)),
    )


def _candidates(ooi: ObjectOfInterest, preferred_m: float) -> list[tuple[float, np.ndarray, str]]:
    """(cost, camera position, note) in the order tried: near the preferred distance, on the
    normal and at the target's height first."""
    normal = np.asarray(ooi.normal, dtype=float)
    horizontal = np.array([normal[0], normal[1], 0.0])
    horizontal = horizontal / max(np.linalg.norm(horizontal), 1e-9)
    out = []
    for factor in DISTANCE_FACTORS:
        d = max(preferred_m * factor, MIN_CAMERA_DISTANCE_M)
        for bearing_deg in BEARING_OFFSETS_DEG:
            b = math.radians(bearing_deg)
            c, s = math.cos(b), math.sin(b)
            direction = np.array(
                [c * horizontal[0] - s * horizontal[1], s * horizontal[0] + c * horizontal[1], 0]
            )
            for dh in HEIGHT_OFFSETS_M:
                camera = ooi.target_m + d * direction + np.array([0.0, 0.0, dh])
                cost = abs(math.log(factor)) + 0.015 * abs(bearing_deg) + 0.15 * abs(dh)
                parts = []
                if factor != 1.0:
                    parts.append(f"{factor:g} x the size-based distance")
                if bearing_deg:
                    parts.append(f"{bearing_deg:+g} deg off the normal")
                if dh:
                    parts.append(f"{dh:+g} m above the target")
                out.append((cost, camera, ", ".join(parts)))
    out.sort(key=lambda item: item[0])  # stable: ties keep the generation order
    return out


@dataclass(frozen=True, eq=False)
class PlanContext:
    """What every viewpoint is planned against: the scene, the formation, the limits, the
    obstacle map, the crew's route graph (clearance r_a) and a point of its main free space."""

    scene: SceneInfo
    formation: Formation
    mpc: MPCParams
    obstacle_map: ObstacleMap
    graph: RouteGraph
    hub_m: np.ndarray
    low_m: np.ndarray
    high_m: np.ndarray


def hub_point(graph: RouteGraph) -> np.ndarray:
    """A free node of the graph's largest component (the scene's main free space), (3,), m:
    the one nearest the route box's centre."""
    labels = graph.labels
    free = np.flatnonzero(labels >= 0)
    if not free.size:
        return np.asarray(graph.field.low_m, dtype=float)
    counts = np.bincount(labels[free])
    main = free[labels[free] == int(np.argmax(counts))]
    points = graph.field.node_points(main)
    centre = (np.asarray(graph.field.low_m) + np.asarray(graph.field.high_m)) / 2
    return points[int(np.argmin(np.linalg.norm(points - centre, axis=1)))]


def _reachable(ctx: PlanContext, point: np.ndarray) -> bool:
    if not bool(ctx.graph.is_free(point[None])[0]):
        return False
    return ctx.graph.connected(ctx.hub_m, point)


def _screen(
    ctx: PlanContext, ooi: ObjectOfInterest, segment: Segment, cameras: np.ndarray
) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray, np.ndarray]:
    """The batched tests of every candidate: (index of the first failed constraint, −1 where
    all batched tests pass (N,); a detail per candidate; light places (N, F, 3); their lux
    (N, F); each light's clearance from obstacles (N, F), m)."""
    mpc, om, roles = ctx.mpc, ctx.obstacle_map, ctx.formation.followers
    order = list(CONSTRAINTS)
    n = len(cameras)
    failed = np.full(n, -1)
    details = [""] * n

    def fail(mask: np.ndarray, name: str, detail) -> None:
        for k in np.flatnonzero(mask & (failed < 0)):
            failed[k] = order.index(name)
            details[k] = detail(k)

    inside = np.all((cameras >= ctx.low_m) & (cameras <= ctx.high_m), axis=1)
    fail(~inside, "interior", lambda k: f"camera at {np.round(cameras[k], 2).tolist()} m")
    clearance = om.signed_distance(cameras)
    fail(
        clearance < mpc.r_a_m,
        "camera_clearance",
        lambda k: f"{clearance[k]:.2f} m < r_a_m {mpc.r_a_m:g} m",
    )
    front = (cameras - ooi.target_m) @ ooi.normal >= MIN_IN_FRONT_M
    fail(~front, "in_front", lambda k: "camera behind or beside the surface")
    lights = np.zeros((n, len(roles), 3))
    lux = np.zeros((n, len(roles)))
    for j, role in enumerate(roles):
        lights[:, j], lux[:, j] = planned_light_illuminance(
            cameras, ooi, role, segment, ctx.formation, mpc
        )
    for j, role in enumerate(roles):
        asked = role_illuminance_lux(role, segment.target_lux, segment.key_fill_ratio)
        with np.errstate(divide="ignore", invalid="ignore"):
            stops = np.abs(np.log2(lux[:, j] / asked))
        ok = (lux[:, j] > 0) & (stops <= ILLUMINANCE_TOLERANCE_STOPS)
        fail(
            ~ok,
            "light_illuminance",
            lambda k, j=j, r=role, a=asked: f"{r}: {lux[k, j]:.0f} lux for {a:g}",
        )
    for j, role in enumerate(roles):
        ok = np.all((lights[:, j] >= ctx.low_m) & (lights[:, j] <= ctx.high_m), axis=1)
        fail(
            ~ok,
            "light_interior",
            lambda k, j=j, r=role: f"{r} at {np.round(lights[k, j], 2).tolist()} m",
        )
    light_clear = om.signed_distance(lights.reshape(-1, 3)).reshape(n, len(roles))
    return failed, details, lights, lux, light_clear


def _first_failure(
    ctx: PlanContext,
    ooi: ObjectOfInterest,
    camera: np.ndarray,
    lights_m: np.ndarray,
    light_clear_m: np.ndarray,
    light_clearance_m: float,
) -> tuple[str | None, str]:
    """The remaining tests of one candidate, in order: (failed constraint or None, detail);
    the lights keep ``light_clearance_m`` from obstacles and the other UAVs."""
    mpc, om, roles = ctx.mpc, ctx.obstacle_map, ctx.formation.followers
    for role, d in zip(roles, light_clear_m, strict=True):
        if d < light_clearance_m:
            return (
                "light_clearance",
                f"{role}: {d:.2f} m from an obstacle, {light_clearance_m:g} m needed",
            )
    others = np.vstack([camera[None], lights_m])
    gaps = np.linalg.norm(others[:, None] - others[None], axis=-1) + np.eye(len(others)) * 1e9
    if gaps.min() < light_clearance_m:
        return (
            "light_clearance",
            f"two UAVs {gaps.min():.2f} m apart, {light_clearance_m:g} m needed",
        )
    yaw, pitch = gimbal_angles_to_target(camera, ooi.target_m)
    half_h, half_v = half_angles_rad(ctx.formation.fov_horizontal_deg, ctx.formation.aspect_ratio)
    widen = math.radians(mpc.view_margin_deg)
    view = view_signed_distance(lights_m, camera, yaw, pitch, half_h + widen, half_v + widen)
    needed = mpc.d_a_m + hull_reach_m() + VIEW_CLEARANCE_M
    if float(view.min()) < needed:
        role = roles[int(np.argmin(view))]
        return (
            "light_out_of_view",
            f"{role}: {float(view.min()):.2f} m outside the view, {needed:.2f} m needed",
        )
    own = np.array([o.body == ooi.body for o in om.obstacles], dtype=bool)
    at_target = om.distances(ooi.target_m[None])[0] <= 0.05 if len(om) else np.zeros(0, dtype=bool)
    blocked, _ = rays_blocked(om, lights_m, ooi.target_m, own & at_target, own & ~at_target)
    if blocked.any():
        return (
            "light_line_of_sight",
            f"{roles[int(np.argmax(blocked))]}'s ray to the target is blocked",
        )
    if not _reachable(ctx, camera):
        return "camera_reachable", "not joined to the main free space"
    for role, place in zip(roles, lights_m, strict=True):
        if not _reachable(ctx, place):
            return "light_reachable", f"{role} not joined to the main free space"
    return None, ""


def plan_viewpoint(
    ooi: ObjectOfInterest,
    segment: Segment,
    model: mujoco.MjModel,
    ctx: PlanContext,
    skip: int = 0,
) -> Viewpoint:
    """The viewpoint filming ``ooi`` as ``segment`` asks (module doc), passing over the first
    ``skip`` candidates that meet every constraint (a route cannot approach them);
    UnfilmableError when no (further) candidate meets every constraint."""
    size = ooi_size_m(model, ooi)
    preferred = preferred_distance_m(size, ctx.formation)
    candidates = _candidates(ooi, preferred)
    cameras = np.array([c[1] for c in candidates])
    failed, details, lights, lux, light_clear = _screen(ctx, ooi, segment, cameras)
    order = list(CONSTRAINTS)
    r_a, r_s = ctx.mpc.r_a_m, ctx.mpc.r_s_m
    deepest = (-1, "", "")
    for clearance in dict.fromkeys((r_s, 0.5 * (r_a + r_s), min(r_a + LIGHT_SLACK_M, r_s))):
        deepest = (-1, "", "")
        for k in range(len(candidates)):
            if failed[k] >= 0:
                if failed[k] > deepest[0]:
                    deepest = (int(failed[k]), order[failed[k]], details[k])
                continue
            name, detail = _first_failure(
                ctx, ooi, cameras[k], lights[k], light_clear[k], clearance
            )
            if name is not None:
                if order.index(name) > deepest[0]:
                    deepest = (order.index(name), name, detail)
                continue
            if skip > 0:
                skip -= 1
                continue
            note = candidates[k][2]
            if clearance < r_s:
                extra = f"lights {clearance:g} m clear of obstacles (r_s_m fits nowhere)"
                note = f"{note}, {extra}" if note else extra
            distance = float(np.linalg.norm(cameras[k] - ooi.target_m))
            return Viewpoint(
                ooi.name,
                cameras[k],
                lights[k],
                lux[k],
                size,
                preferred,
                distance,
                frame_share(size, distance, ctx.formation),
                note,
            )
    if deepest[0] < 0:
        deepest = (0, "interior", "no further candidate")
    raise UnfilmableError(ctx.scene, ooi.name, deepest[1], deepest[2])
