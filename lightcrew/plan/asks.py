"""What each OoI asks (lux, key:fill, distances, dose limit by technique and material) and
whether the formation can give it with the camera at a given place, as the validator tests a
segment's waypoints (lightcrew.mission.checks)."""

from __future__ import annotations

import mujoco
import numpy as np

from lightcrew.controllers.formation import light_direction, role_illuminance_lux
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.mission.checks import ILLUMINANCE_TOLERANCE_STOPS, planned_light_illuminance
from lightcrew.mission.types import Formation, Segment
from lightcrew.plan import defaults
from lightcrew.sim.scene import ObjectOfInterest, SceneInfo, owning_obstacle_body


def material_of(model: mujoco.MjModel, ooi: ObjectOfInterest) -> defaults.MaterialLighting:
    """The most sensitive material class among the OoI's visual geoms' material names."""
    names = set()
    for g in range(model.ngeom):
        if owning_obstacle_body(model, int(model.geom_bodyid[g])) != ooi.body:
            continue
        if model.geom_matid[g] >= 0:
            names.add(
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MATERIAL, model.geom_matid[g]) or ""
            )
    for material in defaults.MATERIALS:
        if any(key in name.lower() for name in names for key in material.keywords):
            return material
    return defaults.UNKNOWN_MATERIAL


def ask_for(ooi: str, technique: str, material: defaults.MaterialLighting) -> Segment:
    """The segment an OoI asks for: its technique, and the lux, ratio, distances and dose
    limit of its material class (times filled in later)."""
    return Segment(
        t_start_s=0.0,
        t_end_s=1.0,
        ooi=ooi,
        technique=technique,
        target_lux=material.target_lux,
        key_fill_ratio=defaults.KEY_FILL_RATIO[technique],
        light_distance_min_m=defaults.LIGHT_DISTANCE_MIN_M,
        light_distance_max_m=defaults.LIGHT_DISTANCE_MAX_M,
        dose_limit_lux_h=material.dose_limit_lux_h,
    )


def formation_ok(
    ooi: ObjectOfInterest,
    ask: Segment,
    formation: Formation,
    scene: SceneInfo,
    obstacle_map: ObstacleMap,
    mpc: MPCParams,
    camera_m: np.ndarray,
) -> bool:
    """Whether the formation's lights are sound with the camera at a transit vertex, as the
    validator tests a segment's waypoints in front of its OoI (lightcrew.mission.checks):
    each light in front of the surface, within half a stop of its role's illuminance, inside
    the interior and at least r_a from obstacles."""
    camera = np.asarray(camera_m, dtype=float)
    if float((camera - ooi.target_m) @ ooi.normal) <= 0.0:
        return True  # the validator does not test a camera behind the OoI's surface
    for role in formation.followers:
        direction = light_direction(camera, ooi.target_m, role, ask.technique, formation.geometry)
        if float(direction @ ooi.normal) <= 0.0:
            return False
        place, lux = planned_light_illuminance(camera, ooi, role, ask, formation, mpc)
        asked = role_illuminance_lux(role, ask.target_lux, ask.key_fill_ratio)
        if not (lux[0] > 0 and abs(np.log2(lux[0] / asked)) <= ILLUMINANCE_TOLERANCE_STOPS):
            return False
        if not bool(scene.contains(place[0])):
            return False
        if float(obstacle_map.signed_distance(place)[0]) < mpc.r_a_m:
            return False
    return True
