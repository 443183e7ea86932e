"""``plan_mission``: a flyable, lit mission from a scene and a list of objects (issue 18).

Restorers say *what* to document and *how* (this altarpiece under three-point light); the
planner turns that into the documented mission format (docs/missions.md):

1. the lighting ask per OoI from its technique and material (:mod:`.defaults`);
2. a camera viewpoint per OoI with its light places (:mod:`.viewpoints`), or one clear
   :class:`~.constraints.UnfilmableError` (planned round with ``skip_unfilmable``);
3. the order (given or the shortest tour) and the collision-free, timed path between the
   viewpoints on the crew's route graph (:mod:`.tour`);
4. segments tiling the path: each OoI's segment is its transit and its dwell, ``settle_s`` the
   transit time plus a margin, so that the lighting gate judges only the settled dwell.

:func:`lightcrew.plan.writer.write_plan` writes the TOML and loads it back with the mission loader,
returning its warnings (a planned mission should have none). Deterministic: the same scene and
request give the same file.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lightcrew.controllers.formation import (
    FormationGeometry,
    role_illuminance_lux,
)
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.route_graph import scene_route_graph
from lightcrew.errors import InputError
from lightcrew.mission.checks import (
    follower_starts,
)
from lightcrew.mission.types import TECHNIQUES, ExpertPath, Formation, Segment
from lightcrew.plan import defaults
from lightcrew.plan.asks import ask_for, formation_ok, material_of
from lightcrew.plan.constraints import UnfilmableDoseError, UnfilmableError
from lightcrew.plan.tour import (
    Transit,
    leg_times_s,
    repair_route,
    route_polyline,
    shortest_order,
    timed_waypoints,
    transit,
)
from lightcrew.plan.viewpoints import (
    PlanContext,
    Viewpoint,
    hub_point,
    plan_viewpoint,
)
from lightcrew.sim.scene import ObjectOfInterest, SceneInfo, load_scene

ORDERS = ("given", "shortest")
CAMERA_CONSTRAINTS = ("interior", "camera_clearance", "in_front", "camera_reachable")
"""Constraints on the camera alone: no light intensity films an OoI that fails one."""
ROUTE_SLACK_M = 0.15
"""The narrowest routes keep r_a plus this, m: above the validator's PASSAGE_SLACK_M (0.1 m,
what the route graph's grid needs to pass an opening; lightcrew.mission.checks)."""
FOLLOWERS = ("key", "fill")
"""The planned crew: key and fill, the roles both techniques use (docs/missions.md)."""


@dataclass(frozen=True)
class PlanRequest:
    """What to film and how.

    scene: a bundled scene's name or a scene.xml path (or its folder). oois: OoI ids in the
    given order, or None for every OoI of the scene (model order). techniques: OoI id ->
    ``three_point`` / ``side_light`` (default three_point). order: ``given`` or ``shortest``.
    dwell_s: least time the camera holds each viewpoint, s. v_max_m_s, r_a_m, r_s_m: limits
    (None: MPCParams' defaults). skip_unfilmable: plan the rest when an OoI cannot be filmed.
    """

    scene: str | Path
    oois: tuple[str, ...] | None = None
    techniques: Mapping[str, str] = field(default_factory=dict)
    order: str = "given"
    dwell_s: float = defaults.DWELL_S
    v_max_m_s: float | None = None
    r_a_m: float | None = None
    r_s_m: float | None = None
    skip_unfilmable: bool = False


@dataclass(frozen=True, eq=False)
class PlannedShot:
    """One OoI's segment: its ask, viewpoint, transit (None for the first) and times, s."""

    segment: Segment
    material: defaults.MaterialLighting
    viewpoint: Viewpoint
    transit: Transit | None
    arrive_s: float


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned mission: the scene, formation, limits, the timed leader path (t_s, (3,) m,
    note) and one shot per filmed OoI in flight order; ``skipped``: (OoI, why) left out."""

    scene: SceneInfo
    request: PlanRequest
    formation: Formation
    mpc: MPCParams
    waypoints: tuple[tuple[float, np.ndarray, str], ...]
    shots: tuple[PlannedShot, ...]
    skipped: tuple[tuple[str, str], ...]
    hold_s: float = defaults.HOLD_S

    @property
    def duration_s(self) -> float:
        return float(self.waypoints[-1][0])


def _limits(request: PlanRequest) -> MPCParams:
    changes = {
        name: value
        for name, value in (
            ("v_max_m_s", request.v_max_m_s),
            ("r_a_m", request.r_a_m),
            ("r_s_m", request.r_s_m),
        )
        if value is not None
    }
    try:
        return dataclasses.replace(MPCParams(), **changes)
    except ValueError as error:
        raise InputError(
            None, "limits", f"the limits asked are invalid: {error}", "e.g. keep r_a_m < r_s_m"
        ) from error


def _techniques(request: PlanRequest, ids: list[str], scene: SceneInfo) -> dict[str, str]:
    for ooi, technique in request.techniques.items():
        if ooi not in ids:
            raise InputError(
                scene.path,
                "--technique",
                f"{ooi!r} is not among the objects planned ({', '.join(ids)})",
                "name an object given with --oois (or any of the scene's with --all)",
            )
        planned = tuple(t for t in TECHNIQUES if t != "rti")  # a dome is written by hand
        if technique not in planned:
            raise InputError(
                scene.path,
                "--technique",
                f"unknown technique {technique!r} for {ooi!r}",
                f"use one of: {', '.join(planned)} (an RTI dome: docs/missions.md)",
            )
    return {ooi: request.techniques.get(ooi, "three_point") for ooi in ids}


def plan_mission(request: PlanRequest) -> Plan:
    """Plan a mission (module doc); InputError (UnfilmableError for an OoI no viewpoint can
    film, unless ``skip_unfilmable``) naming the constraint and a fix."""
    if request.order not in ORDERS:
        raise InputError(None, "--order", f"unknown order {request.order!r}", "given or shortest")
    if not (np.isfinite(request.dwell_s) and 0.0 < request.dwell_s <= 600.0):
        raise InputError(None, "--dwell-s", f"{request.dwell_s} s", "give 1-600 s")
    scene, model = load_scene(request.scene)
    ids = list(request.oois) if request.oois is not None else [o.name for o in scene.oois]
    if not ids:
        raise InputError(scene.path, "oois", "no object of interest to film", "add ooi_* bodies")
    if len(set(ids)) != len(ids):
        raise InputError(scene.path, "--oois", f"repeats an object in {ids}", "name each once")
    oois = [scene.ooi(name) for name in ids]  # InputError for an unknown id
    techniques = _techniques(request, ids, scene)
    mpc = _limits(request)
    geometry = FormationGeometry(side_angle_deg=defaults.SIDE_ANGLE_DEG)
    obstacle_map = ObstacleMap.from_model(model)
    margin = {"height_margin_m": mpc.height_margin_m}
    wide_graph = scene_route_graph(scene, obstacle_map, mpc.r_s_m, **margin)
    # Routes keep r_s where the free space allows, else r_a + ROUTE_SLACK_M: the validator
    # warns of openings a body origin passes with less (lightcrew.mission.checks).
    narrow = min(mpc.r_a_m + ROUTE_SLACK_M, 0.5 * (mpc.r_a_m + mpc.r_s_m))
    narrow_graph = scene_route_graph(scene, obstacle_map, narrow, **margin)
    lift = np.array([0.0, 0.0, mpc.height_margin_m])
    best = None
    for intensity_cd in defaults.INTENSITIES_CD:
        formation = Formation(followers=FOLLOWERS, intensity_cd=intensity_cd, geometry=geometry)
        ctx = PlanContext(
            scene,
            formation,
            mpc,
            obstacle_map,
            narrow_graph,
            hub_point(narrow_graph),
            np.asarray(scene.interior_min_m, float) + lift,
            np.asarray(scene.interior_max_m, float) - lift,
        )
        planned, failures = _viewpoints(oois, techniques, model, ctx)
        if best is None or len(planned) > len(best[1]):
            best = (ctx, planned, failures)
        if all(error.constraint in CAMERA_CONSTRAINTS for error in failures):
            break  # nothing left that the lights' intensity could change
    ctx, planned, failures = best
    formation = ctx.formation
    if failures and not request.skip_unfilmable:
        raise failures[0]
    skipped = [(e.ooi, f"{e.field}: {e.problem}. Fix: {e.fix}") for e in failures]
    if not planned:
        raise failures[0]
    graphs = (wide_graph, narrow_graph)
    if request.order == "shortest" and len(planned) > 2:
        n = len(planned)
        cost = np.zeros((n, n))
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                a, b = planned[i][3].camera_m, planned[j][3].camera_m
                what = f"{planned[i][0].name} and {planned[j][0].name}"
                path = route_polyline(graphs, a, b, what, scene.path)
                ok = functools.partial(
                    formation_ok, planned[j][0], planned[j][1], formation, scene,
                    obstacle_map, mpc,
                )  # fmt: skip
                path = repair_route(path, ok, graphs[-1])
                refused = sum(not ok(p) for p in path[1:-1])
                cost[i, j] = float(leg_times_s(path, mpc).sum()) + REFUSED_PENALTY_S * refused
        planned = [planned[k] for k in shortest_order(cost)]

    def replan(entry, skip: int):
        return (*entry[:3], plan_viewpoint(entry[0], entry[1], model, ctx, skip))

    return _timed_plan(
        request, scene, formation, mpc, obstacle_map, graphs, planned, skipped, replan
    )


def _first_settle_s(scene, formation, mpc, obstacle_map, graphs, first) -> float:
    """Time the followers need from their planned starts to their first places, s."""
    ooi, ask, _, view = first
    path = ExpertPath(
        times_s=np.array([0.0, 1.0]),
        positions_m=np.vstack([view.camera_m, view.camera_m]),
        segments=(dataclasses.replace(ask, t_start_s=0.0, t_end_s=1.0),),
    )
    starts = follower_starts(scene.path, path, formation, mpc, scene, obstacle_map)
    times = [
        float(
            leg_times_s(
                route_polyline(graphs, a, b, f"the start of {ooi.name}", scene.path), mpc
            ).sum()
        )
        for a, b in zip(starts, view.lights_m, strict=True)
    ]
    return max(defaults.FIRST_SETTLE_S, max(times) + defaults.SETTLE_MARGIN_S)


def _viewpoints(oois, techniques, model, ctx):
    """The viewpoint of each OoI that can be filmed, and the errors of those that cannot."""
    planned: list[tuple[ObjectOfInterest, Segment, defaults.MaterialLighting, Viewpoint]] = []
    failures: list[UnfilmableError] = []
    for ooi in oois:
        material = material_of(model, ooi)
        ask = ask_for(ooi.name, techniques[ooi.name], material)
        try:
            planned.append((ooi, ask, material, plan_viewpoint(ooi, ask, model, ctx)))
        except UnfilmableError as error:
            failures.append(error)
    return planned, failures


REFUSED_PENALTY_S = 1000.0
"""What the shortest tour charges for each transit vertex where the formation cannot light
the next OoI (the validator would warn of it), s: a longer clean tour wins."""

APPROACH_TRIES = 12
"""Viewpoint candidates tried per OoI when the route into one passes where the formation
cannot light (lightcrew.plan.tour.leader_route)."""


def _timed_plan(
    request, scene, formation, mpc, obstacle_map, graphs, planned, skipped, replan
) -> Plan:
    margin = defaults.SETTLE_MARGIN_S
    first = planned[0]
    settle = _first_settle_s(scene, formation, mpc, obstacle_map, graphs, first)
    dwell = max(request.dwell_s, 2.0 * settle)
    waypoints = [(0.0, first[3].camera_m, f"viewpoint of {first[0].name} (leader start)")]
    waypoints.append((dwell, first[3].camera_m, f"leave {first[0].name}"))
    shots = [
        PlannedShot(
            dataclasses.replace(first[1], t_start_s=0.0, t_end_s=dwell, settle_s=round(settle, 1)),
            first[2],
            first[3],
            None,
            0.0,
        )
    ]
    previous = planned[0]
    for current in planned[1:]:
        t0 = waypoints[-1][0]
        check = functools.partial(
            formation_ok, current[0], current[1], formation, scene, obstacle_map, mpc
        )
        best = None
        for skip in range(APPROACH_TRIES):
            if skip:
                try:
                    current = replan(current, skip)
                except UnfilmableError:
                    break
            move = transit(
                graphs,
                previous[3].camera_m,
                current[3].camera_m,
                previous[3].lights_m,
                current[3].lights_m,
                formation.followers,
                mpc,
                f"{previous[0].name} and {current[0].name}",
                scene.path,
                check,
                current[0].target_m,
            )
            if best is None or move.refused < best[1].refused:
                best = (current, move)
            if move.refused == 0:
                break
        current, move = best
        legs = timed_waypoints(move, t0, mpc)
        arrive = legs[-1][0]
        for t, p in legs[:-1]:
            waypoints.append((t, p, "route vertex"))
        waypoints.append((arrive, current[3].camera_m, f"viewpoint of {current[0].name}"))
        transit_s = arrive - t0
        settle = transit_s + margin
        hold = max(request.dwell_s, transit_s + 2.0 * margin)
        waypoints.append((arrive + hold, current[3].camera_m, f"leave {current[0].name}"))
        segment = dataclasses.replace(
            current[1], t_start_s=t0, t_end_s=arrive + hold, settle_s=round(settle, 1)
        )
        shots.append(PlannedShot(segment, current[2], current[3], move, arrive))
        previous = current
    rounded = tuple((round(t, 1), p, note) for t, p, note in waypoints)
    shots = [
        dataclasses.replace(
            s,
            segment=dataclasses.replace(
                s.segment,
                t_start_s=round(s.segment.t_start_s, 1),
                t_end_s=round(s.segment.t_end_s, 1),
            ),
        )
        for s in shots
    ]
    plan = Plan(scene, request, formation, mpc, rounded, tuple(shots), tuple(skipped))
    _check_dose(plan)
    return plan


def _check_dose(plan: Plan) -> None:
    """The planned dose of each OoI against its material's limit, as the validator counts it."""
    for k, shot in enumerate(plan.shots):
        s = shot.segment
        if s.dose_limit_lux_h is None:
            continue
        lux = sum(role_illuminance_lux(r, s.target_lux, s.key_fill_ratio) for r in FOLLOWERS)
        lit_s = s.duration_s + (plan.hold_s if k == len(plan.shots) - 1 else 0.0)
        dose = lux * lit_s / 3600.0
        if dose > s.dose_limit_lux_h:
            raise UnfilmableDoseError(plan.scene, s.ooi, dose, s.dose_limit_lux_h, lit_s)
