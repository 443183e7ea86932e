"""Photometric model of the light UAVs' spotlights, consistent with MuJoCo's classic renderer.

A spotlight of on-axis intensity ``I`` (candela), aimed along unit ``direction``, gives a surface
point at distance ``d`` the illuminance

    E = I · cos^n(φ) · max(cos θ, 0) / d²      (φ ≤ cutoff, else 0; 0 if occluded)

with ``φ`` the angle off the spot axis, ``θ`` the incidence angle on the surface and occlusion
found by ray casting through the scene's visual geoms (``mujoco.mj_multiRay``). The renderer
draws exactly this with ``diffuse = I / full_scale_lux`` and ``attenuation="0 0 1"``, so a pixel
of albedo ``ρ`` lit by that light alone reads ``pixel/255 = ρ · E / full_scale_lux``
(:mod:`lightcrew.photometry`, ``../shared/notes/rendering.md``). World frame ENU, metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lightcrew.photometry import (
    DEFAULT_CUTOFF_DEG,
    DEFAULT_EXPONENT,
    DEFAULT_FULL_SCALE_LUX,
    DEFAULT_INTENSITY_CD,
    illuminance_lux,
    spot_factor,
)

VISUAL_GEOM_GROUPS = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)
"""Geom groups rays hit: 0-2 are drawn by the renderer; 3 (collision proxies) is not."""

OCCLUSION_TOLERANCE_M = 2e-3
"""A ray hit closer than this to the lit point counts as the point's own surface, m."""


@dataclass(frozen=True, eq=False)
class Spotlight:
    """One spotlight: ``position_m`` (3,) and unit ``direction`` (3,) in the world frame,
    on-axis ``intensity_cd`` (cd), half-angle ``cutoff_deg`` (deg), falloff ``exponent`` (cos^n),
    and the formation ``role`` it plays (``key``, ``fill``, ``back``, ``side``)."""

    position_m: np.ndarray
    direction: np.ndarray
    intensity_cd: float = DEFAULT_INTENSITY_CD
    cutoff_deg: float = DEFAULT_CUTOFF_DEG
    exponent: float = DEFAULT_EXPONENT
    role: str = ""

    def __post_init__(self) -> None:
        position = np.asarray(self.position_m, dtype=float).reshape(3)
        direction = np.asarray(self.direction, dtype=float).reshape(3)
        norm = float(np.linalg.norm(direction))
        if not norm > 0 or not np.all(np.isfinite(position)):
            raise ValueError("a spotlight needs a finite position and a non-zero direction")
        if self.intensity_cd < 0 or not 0 < self.cutoff_deg < 90 or self.exponent < 0:
            raise ValueError("need intensity_cd >= 0, 0 < cutoff_deg < 90 and exponent >= 0")
        object.__setattr__(self, "position_m", position)
        object.__setattr__(self, "direction", direction / norm)

    @staticmethod
    def aimed_at(position_m: np.ndarray, target_m: np.ndarray, **kwargs: float | str) -> Spotlight:
        """A spotlight at ``position_m`` aimed at ``target_m`` (other fields as keywords)."""
        position = np.asarray(position_m, dtype=float)
        return Spotlight(position, np.asarray(target_m, dtype=float) - position, **kwargs)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Exposure:
    """Camera exposure: ``full_scale_lux`` renders a white surface at pixel 255, lux."""

    full_scale_lux: float = DEFAULT_FULL_SCALE_LUX


DEFAULT_EXPOSURE = Exposure()
"""The default camera exposure (photometry.DEFAULT_FULL_SCALE_LUX at white)."""


@dataclass(frozen=True, eq=False)
class SurfacePoints:
    """Points on the scene's surfaces seen through pixels: ``points_m`` (N, 3) world, m,
    outward unit ``normals`` (N, 3) (towards the viewer), ``geom_ids`` (N,) (-1 where the ray
    hit nothing: then point and normal are NaN)."""

    points_m: np.ndarray
    normals: np.ndarray
    geom_ids: np.ndarray = field(repr=False)


def unoccluded_illuminance_lux(
    light: Spotlight, points_m: np.ndarray, normals: np.ndarray
) -> np.ndarray:
    """Illuminance of ``light`` at surface points without occlusion, (N,), lux."""
    points = np.atleast_2d(np.asarray(points_m, dtype=float))
    to_light = light.position_m - points
    distance = np.linalg.norm(to_light, axis=-1)
    unit = to_light / np.maximum(distance, 1e-12)[:, None]
    incidence_cos = np.sum(unit * np.atleast_2d(normals), axis=-1)
    off_axis = np.arccos(np.clip(-unit @ light.direction, -1.0, 1.0))
    spot = spot_factor(off_axis, light.exponent, math.radians(light.cutoff_deg))
    return illuminance_lux(light.intensity_cd, distance, incidence_cos, spot)


def visible_from(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    origin_m: np.ndarray,
    points_m: np.ndarray,
    exclude_body: int = -1,
    geomgroup: np.ndarray = VISUAL_GEOM_GROUPS,
) -> np.ndarray:
    """Whether each point (N, 3) is visible from ``origin_m``: no drawn geom lies between,
    (N,) bool. Uses the geom poses in ``data`` (call mj_kinematics first)."""
    points = np.atleast_2d(np.asarray(points_m, dtype=float))
    origin = np.asarray(origin_m, dtype=float).reshape(3)
    vec = points - origin
    length = np.linalg.norm(vec, axis=-1)
    unit = vec / np.maximum(length, 1e-12)[:, None]
    n = len(points)
    geom_id = np.full(n, -1, dtype=np.int32)
    dist = np.full(n, -1.0)
    mujoco.mj_multiRay(
        model,
        data,
        origin,
        unit.reshape(-1),
        geomgroup,
        1,
        exclude_body,
        geom_id,
        dist,
        None,
        n,
        float(length.max()) + 1.0 if n else 1.0,
    )
    return (dist < 0) | (dist > length - OCCLUSION_TOLERANCE_M)


def illuminance_at(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    light: Spotlight,
    points_m: np.ndarray,
    normals: np.ndarray,
    occlusion: bool = True,
) -> np.ndarray:
    """Illuminance of ``light`` at surface points (N, 3) with outward normals (N, 3), lux;
    points the scene hides from the light get 0 (ray cast from the light)."""
    lux = unoccluded_illuminance_lux(light, points_m, normals)
    if occlusion:
        lit = lux > 0
        if lit.any():
            seen = visible_from(model, data, light.position_m, np.atleast_2d(points_m)[lit])
            lux[np.flatnonzero(lit)[~seen]] = 0.0
    return lux


def camera_ray_directions(
    camera_xmat: np.ndarray, fovy_deg: float, width: int, height: int
) -> np.ndarray:
    """World unit ray direction through each pixel centre of a MuJoCo camera, (H, W, 3).

    MuJoCo cameras look along their local −z with +y up; ``fovy_deg`` is the vertical field of
    view and pixels are square, so the horizontal extent follows from the aspect ratio.
    """
    half = math.tan(math.radians(fovy_deg) / 2.0)
    u = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * half * width / height
    v = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * half
    local = np.stack(np.broadcast_arrays(u[None, :], v[:, None], -np.ones((1, 1))), axis=-1)
    world = local @ np.asarray(camera_xmat, dtype=float).reshape(3, 3).T
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


def surface_points_through(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    origin_m: np.ndarray,
    directions: np.ndarray,
    exclude_body: int = -1,
) -> SurfacePoints:
    """The first drawn surface along each ray (..., 3) from ``origin_m``: points, normals, geoms
    (flattened to N = prod of the leading shape)."""
    unit = np.asarray(directions, dtype=float).reshape(-1, 3)
    n = len(unit)
    geom_id = np.full(n, -1, dtype=np.int32)
    dist = np.full(n, -1.0)
    normal = np.zeros((n, 3))
    mujoco.mj_multiRay(
        model,
        data,
        np.asarray(origin_m, dtype=float).reshape(3),
        unit.reshape(-1),
        VISUAL_GEOM_GROUPS,
        1,
        exclude_body,
        geom_id,
        dist,
        normal.reshape(-1),
        n,
        1e3,
    )
    hit = dist >= 0
    points = np.where(hit[:, None], origin_m + dist[:, None] * unit, np.nan)
    # Face the viewer: a ray's hit normal may come back pointing either way for flat geoms.
    facing = np.where(np.sum(normal * unit, axis=-1, keepdims=True) > 0, -normal, normal)
    return SurfacePoints(points, np.where(hit[:, None], facing, np.nan), geom_id)


def pixel_level(
    albedo: np.ndarray | float, lux: np.ndarray, exposure: Exposure = DEFAULT_EXPOSURE
) -> np.ndarray:
    """Linear pixel level in [0, 1] the renderer draws: ``min(albedo · E / full_scale, 1)``."""
    return np.minimum(np.asarray(albedo) * np.asarray(lux) / exposure.full_scale_lux, 1.0)


def lux_from_levels(
    light_level: np.ndarray,
    albedo_level: np.ndarray,
    exposure: Exposure = DEFAULT_EXPOSURE,
    albedo_floor: float = 0.02,
) -> np.ndarray:
    """Illuminance map from a render's linear level and the albedo render's level, lux.

    ``E = full_scale · level / albedo``; NaN where the albedo is below ``albedo_floor`` (black
    paint, background), since nothing can be read there.
    """
    albedo = np.asarray(albedo_level, dtype=float)
    safe = np.where(albedo >= albedo_floor, albedo, np.nan)
    return exposure.full_scale_lux * np.asarray(light_level, dtype=float) / safe
