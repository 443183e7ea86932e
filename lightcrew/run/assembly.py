"""From a loaded mission to the things a run flies: the fleet, the MPC and its reference.

Naming: one set of UAV names for the fleet, the MPC, the faults and the outputs: ``leader`` and
the followers' roles (``key``, ``fill``...), in fleet order
(:func:`lightcrew.controllers.crew_status.uav_names`).
Start poses: the leader on the first waypoint; each follower behind the camera on its role's
side, outside the camera's view and clear of obstacles (its desired formation position may lie
inside the view: the MPC's view term then moves it out); every UAV hovering, facing the first OoI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.crew_status import uav_names
from lightcrew.controllers.formation_mpc import FormationMPC, FormationSetup
from lightcrew.controllers.guidance import FormationGuide, GuidanceParams
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.reference import LightingSegment, MissionReference
from lightcrew.controllers.route_graph import scene_route_graph
from lightcrew.evaluation.preflight_geometry import planned_frame
from lightcrew.mission.checks import follower_starts
from lightcrew.mission.loader import Mission
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.fleet import UavSpec
from lightcrew.sim.scene import SceneInfo


@dataclass(frozen=True)
class CrewNames:
    """The UAVs' names (``leader``, then the roles) in fleet order: the fleet's, the MPC's and
    the outputs' alike."""

    fleet: tuple[str, ...]

    @property
    def leader(self) -> str:
        return self.fleet[0]

    @property
    def followers(self) -> tuple[str, ...]:
        return self.fleet[1:]


def crew_names(mission: Mission) -> CrewNames:
    return CrewNames(uav_names(mission.formation.followers))


def mission_reference(mission: Mission, scene: SceneInfo) -> MissionReference:
    """The MPC's view of the mission: timed expert path and lighting segments with OoI targets."""
    segments = []
    for s in mission.segments:
        ooi = scene.ooi(s.ooi)
        segments.append(
            LightingSegment(
                t_start_s=s.t_start_s,
                t_end_s=s.t_end_s,
                ooi_target_m=np.asarray(ooi.target_m, dtype=float),
                ooi_normal=np.asarray(ooi.normal, dtype=float),
                technique=s.technique,
                target_lux=s.target_lux,
                key_fill_ratio=s.key_fill_ratio,
                light_distance_min_m=s.light_distance_min_m,
                light_distance_max_m=s.light_distance_max_m,
                places=s.light_places,
            )
        )
    return MissionReference(
        np.asarray(mission.path.times_s, dtype=float),
        np.asarray(mission.path.positions_m, dtype=float),
        tuple(segments),
    )


def build_mpc(
    mission: Mission,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
    rng: np.random.Generator | None = None,
    guided: bool = True,
) -> FormationMPC:
    """The formation MPC of the mission (its MPCParams, roles, lights and camera) avoiding
    ``obstacle_map`` (the scene's obstacles, ``ObstacleMap.from_model``: the floor and ceiling
    are the MPC's own height limits, ``FormationSetup.height_limits_m``, from the scene's
    interior); ``rng`` draws the plan exchange's faults (lost messages, neighbour noise).
    ``guided``: with place repair and routes on the scene's free space (:func:`build_guide`)."""
    formation = mission.formation
    setup = FormationSetup(
        follower_roles=formation.followers,
        intensity_cd=formation.intensity_cd,
        fov_horizontal_deg=formation.fov_horizontal_deg,
        aspect=formation.aspect_ratio,
        geometry=formation.geometry,
        hull_reach_m=hull_reach_m(),
        height_limits_m=(float(scene.interior_min_m[2]), float(scene.interior_max_m[2])),
    )
    reference = mission_reference(mission, scene)
    guide = build_guide(mission, scene, obstacle_map) if guided else None
    return FormationMPC(
        mission.mpc, obstacle_map, reference, setup, rng=rng, guide=guide, keep_shot=guided
    )


def build_guide(mission: Mission, scene: SceneInfo, obstacle_map: ObstacleMap) -> FormationGuide:
    """The crew's guidance (controllers/guidance.py) on the scene's route graph at the MPC's
    hard clearance r_a, inside the interior and its height margins."""
    p = mission.mpc
    graph = scene_route_graph(scene, obstacle_map, p.r_a_m, height_margin_m=p.height_margin_m)
    wide_m = 0.5 * (p.r_a_m + p.r_s_m)
    wide = (
        scene_route_graph(scene, obstacle_map, wide_m, height_margin_m=p.height_margin_m)
        if wide_m - p.r_a_m >= WIDE_ROUTE_MIN_GAIN_M
        else None
    )
    lift = np.array([0.0, 0.0, p.height_margin_m])
    low = np.asarray(scene.interior_min_m, dtype=float) + lift
    high = np.asarray(scene.interior_max_m, dtype=float) - lift
    closest = min(p.r_a_m + PLACE_MARGIN_M, 0.5 * (p.r_a_m + p.r_s_m))
    levels = tuple(dict.fromkeys((p.r_s_m, 0.5 * (p.r_a_m + p.r_s_m), closest)))
    # Along a route the reference moves ahead at most at this share of v_max: a reference that
    # runs away from a slow crew (v_max 0.6 m/s) pulled lights against a 1.6 m gate's bars.
    speed = min(GuidanceParams.speed_m_s, ROUTE_SPEED_SHARE * p.v_max_m_s)
    params = GuidanceParams(speed_m_s=speed, place_clearances_m=levels)
    return FormationGuide(graph, low, high, p.step_s, params, wide_graph=wide)


ROUTE_SPEED_SHARE = 0.8
"""The route reference's speed as a share of the mission's v_max (1.2 m/s at the default 1.5)."""


WIDE_ROUTE_MIN_GAIN_M = 0.2
"""Routes are first searched halfway between r_a and r_s when that is at least this much wider
than r_a, m (controllers/guidance.py: a route at r_a runs inside the MPC's barrier)."""


PLACE_MARGIN_M = 0.1
"""A light's place keeps r_a plus this from obstacles (at most halfway to r_s), m: close to the
hard limit, so raking lights may still hug their wall."""


def follower_start_positions(
    mission: Mission, scene: SceneInfo, obstacle_map: ObstacleMap
) -> np.ndarray:
    """Start positions of the followers, (F, 3), m: planned, never fallen back
    (:func:`lightcrew.mission.checks.follower_starts`, the same call ``validate`` makes)."""
    return follower_starts(
        mission.file, mission.path, mission.formation, mission.mpc, scene, obstacle_map
    )


def fleet_specs(mission: Mission, scene: SceneInfo, obstacle_map: ObstacleMap) -> list[UavSpec]:
    """Leader on the first waypoint, followers from :func:`follower_start_positions`, all facing
    the first OoI."""
    start = planned_frame(mission, scene, float(mission.path.times_s[0]))
    yaw = float(start.yaw_rad)
    leader, *followers = crew_names(mission).fleet
    specs = [UavSpec(leader, "camera", tuple(map(float, start.camera_m)), yaw)]
    lights = follower_start_positions(mission, scene, obstacle_map)
    for name, position in zip(followers, lights, strict=True):
        specs.append(
            UavSpec(name, "light", tuple(map(float, position)), yaw, mission.formation.intensity_cd)
        )
    return specs
