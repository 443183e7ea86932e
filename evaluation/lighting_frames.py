"""What the light scorer needs at one instant, and which instants of a segment it scores.

A :class:`FrameState` is the camera pose, the spotlights (pose and photometry, in
``formation.followers`` order) and the light UAVs' hulls at a time ``t_s``. The closed-loop
runner builds it from its MuJoCo state; :func:`planned_frame_state` builds it from the expert
plan (camera on the path, each light at its desired formation position, aimed at the OoI), so
scoring works without the runner.

Frame rule (:func:`scoring_times`): a segment is scored at ``frames`` instants spread evenly over
its *settled* part: ``[t_start + settle, t_end]`` with ``settle = min(settle_s, 0.4 · duration)``
(the formation needs a few seconds to reach a new segment's geometry); instant ``k`` is the
middle of the ``k``-th of ``frames`` equal parts. With the default one frame per segment the
scorer renders once per segment: a modest share of a run's wall time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from lightcrew.controllers.formation import role_angle_rad
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation.light_renders import CameraPose, DronePose
from lightcrew.evaluation.photometric_model import Spotlight
from lightcrew.evaluation.preflight_geometry import planned_frame
from lightcrew.mission.loader import Mission
from lightcrew.mission.types import DEFAULT_SETTLE_S, Segment
from lightcrew.photometry import DEFAULT_FULL_SCALE_LUX, candela_from_diffuse
from lightcrew.sim.scene import SceneInfo


@dataclass(frozen=True, eq=False)
class FrameState:
    """Camera, spotlights (with their roles) and light-UAV hulls at ``t_s`` (s), world ENU."""

    t_s: float
    camera: CameraPose
    lights: tuple[Spotlight, ...]
    drones: tuple[DronePose, ...] = ()


def scoring_times(
    segment: Segment, frames: int = 1, settle_s: float = DEFAULT_SETTLE_S
) -> np.ndarray:
    """Instants at which ``segment`` is scored (module doc), (frames,), s."""
    if frames < 1:
        raise ValueError("frames must be >= 1")
    settle = min(settle_s, 0.4 * segment.duration_s)
    start = segment.t_start_s + settle
    part = (segment.t_end_s - start) / frames
    return start + part * (np.arange(frames) + 0.5)


def planned_frame_state(
    mission: Mission,
    scene: SceneInfo,
    t_s: float,
    with_drones: bool = True,
    obstacle_map: ObstacleMap | None = None,
) -> FrameState:
    """The expert plan at ``t_s``: camera on the path looking at the segment's OoI target, each
    follower's spotlight at its desired position aimed at the target, hulls behind the lights.

    With ``obstacle_map``, a desired position closer than ``mission.mpc.r_a_m`` to an obstacle
    is moved out to ``r_a_m`` along the obstacle's normal: where the MPC's hard bound holds the
    light (raking.toml asks for less than ``r_a_m`` from the wall on purpose)."""
    plan = planned_frame(mission, scene, t_s)
    target = scene.ooi(plan.ooi).target_m
    formation = mission.formation
    lights_m = plan.lights_m.copy()
    if obstacle_map is not None:
        for _ in range(3):  # a corner between two obstacles needs a second step
            distance, normal = obstacle_map.signed_distance_and_gradient(lights_m)
            inside = distance < mission.mpc.r_a_m - 1e-9
            lights_m[inside] += (mission.mpc.r_a_m - distance[inside])[:, None] * normal[inside]
    lights = tuple(
        Spotlight.aimed_at(
            lights_m[k],
            target,
            intensity_cd=formation.intensity_cd,
            cutoff_deg=formation.cutoff_deg,
            exponent=formation.exponent,
            role=role,
        )
        for k, role in enumerate(formation.followers)
    )
    camera = CameraPose.looking_at(plan.camera_m, target, formation.fov_vertical_deg)
    drones = tuple(DronePose.carrying(light) for light in lights) if with_drones else ()
    return FrameState(float(t_s), camera, lights, drones)


def frame_state_from_data(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    t_s: float,
    camera_id: int,
    lights: Sequence[tuple[str, int, int]],
    full_scale_lux: float = DEFAULT_FULL_SCALE_LUX,
) -> FrameState:
    """The state a closed-loop run is in: the camera ``camera_id`` as posed in ``data`` (its
    optical axis is the camera's −z; field of view ``model.cam_fovy``), and for each
    ``(role, light_id, hull_body_id)`` the spotlight as drawn (``data.light_xpos/xdir``,
    intensity from ``light_diffuse``, ``light_cutoff``, ``light_exponent``) and its UAV's hull
    (body position and heading). Needs ``mj_kinematics`` + ``mj_camlight`` (or ``mj_forward``)."""
    xmat = data.cam_xmat[camera_id].reshape(3, 3)
    camera = CameraPose(
        data.cam_xpos[camera_id].copy(), -xmat[:, 2].copy(), float(model.cam_fovy[camera_id])
    )
    spots, hulls = [], []
    for role, light_id, body_id in lights:
        spots.append(
            Spotlight(
                data.light_xpos[light_id].copy(),
                data.light_xdir[light_id].copy(),
                intensity_cd=candela_from_diffuse(
                    float(model.light_diffuse[light_id][0]), full_scale_lux
                ),
                cutoff_deg=float(model.light_cutoff[light_id]),
                exponent=float(model.light_exponent[light_id]),
                role=role,
            )
        )
        body_x = data.xmat[body_id].reshape(3, 3)[:, 0]
        hulls.append(DronePose(data.xpos[body_id].copy(), math.atan2(body_x[1], body_x[0])))
    return FrameState(float(t_s), camera, tuple(spots), tuple(hulls))


def achieved_role_angle_deg(
    camera_m: np.ndarray, target_m: np.ndarray, light_m: np.ndarray
) -> tuple[float, float]:
    """(role angle χ, elevation) a light actually has, deg, in the formation convention
    (``lightcrew.controllers.formation``: χ > 0 on the camera's right; elevation of the light
    seen from the target)."""
    a = np.asarray(target_m, float)[:2] - np.asarray(camera_m, float)[:2]
    away = np.asarray(target_m, float) - np.asarray(light_m, float)  # = d · R_z(χ) · a
    chi = math.atan2(a[0] * away[1] - a[1] * away[0], a @ away[:2])
    up = np.asarray(light_m, float) - np.asarray(target_m, float)
    elevation = math.atan2(up[2], float(np.linalg.norm(up[:2])))
    return math.degrees(chi), math.degrees(elevation)


def requested_role_angle_deg(role: str, technique: str, mission: Mission) -> float:
    """The role angle χ the mission asks of ``role``, deg (back light: 180)."""
    return math.degrees(role_angle_rad(role, technique, mission.formation.geometry))
