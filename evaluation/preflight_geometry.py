"""Geometry the pre-flight preview draws: obstacle outlines, camera headings, planned lights.

World frame ENU, z up, metres. Outlines are the convex hulls of an obstacle's surface points
projected on a view plane (top: x-y, side: x-z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.formation import gimbal_angles_to_target
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.mission.checks import planned_light_illuminance
from lightcrew.mission.loader import Mission
from lightcrew.sim.scene import SceneInfo

_RING = 32  # points per circle of a round shape


def _sphere_points(radii: np.ndarray) -> np.ndarray:
    azimuth, elevation = np.meshgrid(
        np.linspace(0, 2 * np.pi, _RING, endpoint=False), np.linspace(-np.pi / 2, np.pi / 2, 13)
    )
    unit = np.stack(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ],
        axis=-1,
    ).reshape(-1, 3)
    return unit * radii


def surface_points(obstacle: ConvexObstacle) -> np.ndarray:
    """Points on (or spanning) the obstacle's surface, world frame, (P, 3), m."""
    size = np.asarray(obstacle.size_m, dtype=float)
    if obstacle.kind == "box":
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        local = signs * size[:3]
    elif obstacle.kind == "sphere":
        local = _sphere_points(np.full(3, size[0]))
    elif obstacle.kind == "ellipsoid":
        local = _sphere_points(size[:3])
    elif obstacle.kind == "cylinder":
        angle = np.linspace(0, 2 * np.pi, _RING, endpoint=False)
        ring = np.stack([size[0] * np.cos(angle), size[0] * np.sin(angle)], axis=-1)
        local = np.concatenate(
            [np.column_stack([ring, np.full(_RING, z)]) for z in (-size[1], size[1])]
        )
    elif obstacle.kind == "capsule":
        ball = _sphere_points(np.full(3, size[0]))
        offset = np.array([0.0, 0.0, size[1]])
        local = np.concatenate([ball - offset, ball + offset])
    elif obstacle.kind == "mesh":
        local = np.asarray(obstacle.hull_triangles, dtype=float).reshape(-1, 3)
    else:
        raise ValueError(f"unknown obstacle kind {obstacle.kind!r}")
    return obstacle.position_m + local @ np.asarray(obstacle.rotation).T


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull of 2D points (monotone chain), (H, 2)."""
    unique = np.unique(np.round(np.asarray(points, dtype=float), 9), axis=0)
    if len(unique) < 3:
        return unique
    ordered = unique[np.lexsort((unique[:, 1], unique[:, 0]))]

    def half(sequence: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for point in sequence:
            while len(chain) >= 2:
                (ox, oy), (ax, ay) = chain[-2], chain[-1]
                if (ax - ox) * (point[1] - oy) - (ay - oy) * (point[0] - ox) > 0:
                    break
                chain.pop()
            chain.append(point)
        return chain

    lower, upper = half(ordered), half(ordered[::-1])
    return np.array(lower[:-1] + upper[:-1])


def outline(obstacle: ConvexObstacle, axes: tuple[int, int]) -> np.ndarray:
    """Projected outline of an obstacle on the plane of world ``axes`` (0=x, 1=y, 2=z), (H, 2)."""
    return convex_hull_2d(surface_points(obstacle)[:, list(axes)])


@dataclass(frozen=True, eq=False)
class PlannedFrame:
    """The expert plan at one instant: camera pose, OoI and desired light positions.

    t_s: time, s. camera_m: (3,) camera position, m. yaw_rad / pitch_rad: camera heading at the
    OoI target (yaw from +x towards +y, pitch positive up), rad. ooi: OoI id. segment: index.
    lights_m: (F, 3) desired position of each follower, in formation.followers order, m.
    """

    t_s: float
    camera_m: np.ndarray
    yaw_rad: float
    pitch_rad: float
    ooi: str
    segment: int
    lights_m: np.ndarray


def planned_frame(mission: Mission, scene: SceneInfo, t_s: float) -> PlannedFrame:
    """Camera pose and desired light positions of the expert plan at ``t_s`` (§5 of method.md)."""
    index = mission.path.segment_index_at(t_s)
    segment = mission.path.segments[index]
    ooi = scene.ooi(segment.ooi)
    camera = mission.path.position_at(t_s)
    yaw, pitch = gimbal_angles_to_target(camera, ooi.target_m)
    formation = mission.formation
    lights = [
        planned_light_illuminance(camera[None], ooi, role, segment, formation)[0][0]
        for role in formation.followers
    ]
    return PlannedFrame(
        t_s=float(t_s),
        camera_m=camera,
        yaw_rad=float(yaw),
        pitch_rad=float(pitch),
        ooi=segment.ooi,
        segment=index,
        lights_m=np.array(lights).reshape(len(formation.followers), 3),
    )


def waypoint_clearance_m(mission: Mission, obstacle_map: ObstacleMap) -> np.ndarray:
    """Signed distance of each waypoint to the nearest obstacle, (M,), m (< 0 inside)."""
    return obstacle_map.signed_distance(mission.path.positions_m)
