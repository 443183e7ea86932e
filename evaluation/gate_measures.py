"""The lighting gate's per-sample measures (definitions: :mod:`.lighting_gate`): signed role
angles and their errors, the spot model's gain at the target and the intensities the dimmer
would set, and the line of sight from lamps to the target through the obstacle map.

World frame ENU, metres; angles in radians.
"""

from __future__ import annotations

import numpy as np

from lightcrew.controllers.light_dimmer import MIN_GAIN_LUX_PER_CD
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.safety_geometry import bounding_radius_m
from lightcrew.evaluation.gate_types import SpotPhotometry
from lightcrew.photometry import spot_factor


def wrap_rad(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (−π, π], rad."""
    a = np.asarray(angle, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def signed_role_angle_rad(
    camera_m: np.ndarray, target_m: np.ndarray, light_m: np.ndarray
) -> np.ndarray:
    """Signed role angle χ of lights (:mod:`.lighting_gate`), rad; (..., 3) broadcast → (...)."""
    a = np.asarray(camera_m, dtype=float) - np.asarray(target_m, dtype=float)
    b = np.asarray(light_m, dtype=float) - np.asarray(target_m, dtype=float)
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.arctan2(cross, dot)


def angle_error_rad(
    camera_m: np.ndarray, target_m: np.ndarray, light_m: np.ndarray, requested_rad: float
) -> np.ndarray:
    """``wrap(χ − χ_requested)``, rad: > 0 counter-clockwise about +z (:mod:`.lighting_gate`)."""
    return wrap_rad(signed_role_angle_rad(camera_m, target_m, light_m) - requested_rad)


def spot_gains_lux_per_cd(
    light_m: np.ndarray,
    direction: np.ndarray | None,
    target_m: np.ndarray,
    normal: np.ndarray,
    photometry: SpotPhotometry,
) -> np.ndarray:
    """``cosⁿφ · max(cos θ, 0) / d²`` of lamps (N, 3) at the target, (N,) lux/cd; a lamp with no
    ``direction`` is taken as aimed at the target (φ = 0)."""
    light = np.asarray(light_m, dtype=float).reshape(-1, 3)
    to_light = light - np.asarray(target_m, dtype=float)
    d = np.linalg.norm(to_light, axis=-1)
    unit = to_light / np.maximum(d, 1e-12)[:, None]
    incidence = np.maximum(unit @ np.asarray(normal, dtype=float), 0.0)
    if direction is None:
        spot = np.ones(len(light))
    else:
        cos_off = np.clip(np.sum(-unit * np.asarray(direction, float).reshape(-1, 3), -1), -1, 1)
        spot = spot_factor(np.arccos(cos_off), photometry.exponent, photometry.cutoff_rad)
    return spot * incidence / np.maximum(d, 1e-12) ** 2


def modelled_intensities_cd(
    planned_lux: np.ndarray,
    gains: np.ndarray,
    active: np.ndarray,
    photometry: SpotPhotometry,
    hold_ratio: bool = True,
) -> np.ndarray:
    """Intensities (T, L), cd, when the flight did not record them: ``max_cd`` with dimming off;
    with dimming, the dimmer's rule metered at the target (``light_dimmer.dimmed_intensities_cd``
    per sample, vectorised: each
    active light gets its planned lux, and when one would need more than ``max_cd`` all are
    dimmed by the same factor; each clipped alone without ``hold_ratio``). ``planned_lux``,
    ``gains`` (lux/cd) and ``active`` are (T, L)."""
    max_cd = float(photometry.max_cd)
    gains = np.asarray(gains, dtype=float)
    if not photometry.dimming:
        return np.full(gains.shape, max_cd)
    reach = np.asarray(active, bool) & (gains > MIN_GAIN_LUX_PER_CD)
    required = np.where(reach, np.asarray(planned_lux, float) / np.where(reach, gains, 1.0), np.inf)
    scale = np.ones(gains.shape[:-1])
    if hold_ratio:
        scale = np.minimum(1.0, np.min(np.where(reach, max_cd / required, np.inf), axis=-1))
    return np.where(reach, np.minimum(scale[..., None] * required, max_cd), max_cd)


def rays_blocked(
    obstacle_map: ObstacleMap,
    starts_m: np.ndarray,
    target_m: np.ndarray,
    ignored: np.ndarray | None = None,
    ignored_near_target: np.ndarray | None = None,
    near_radius_m: float = 0.5,
    target_margin_m: float = 0.05,
    hit_m: float = 0.01,
    max_iterations: int = 4000,
) -> tuple[np.ndarray, np.ndarray]:
    """Whether the straight segment from each start (M, 3) to ``target_m`` enters an obstacle:
    (blocked (M,) bool, index of the obstacle hit (M,), −1 where clear).

    Sphere tracing on the map's exact signed distances (no thin obstacle is stepped over):
    a point closer than ``hit_m`` to an obstacle blocks. The segment's last ``target_margin_m``
    is not tested; obstacles flagged in ``ignored`` (n,) never block, those in
    ``ignored_near_target`` (n,) not within ``near_radius_m`` of the target. Obstacles whose
    bounding sphere no segment comes near are left out first (the exact distances of meshes and
    ellipsoids are the cost).
    """
    starts = np.asarray(starts_m, dtype=float).reshape(-1, 3)
    count, n = len(starts), len(obstacle_map)
    blocked = np.zeros(count, dtype=bool)
    blocker = np.full(count, -1, dtype=int)
    if n == 0 or count == 0:
        return blocked, blocker
    ignored = np.zeros(n, bool) if ignored is None else np.asarray(ignored, bool)
    near_only = (
        np.zeros(n, bool) if ignored_near_target is None else np.asarray(ignored_near_target, bool)
    )
    vec = np.asarray(target_m, dtype=float) - starts
    full = np.linalg.norm(vec, axis=-1)
    unit = vec / np.maximum(full, 1e-12)[:, None]
    length = full - target_margin_m
    # Cull: the obstacles some segment passes within its bounding sphere (+ hit_m) of.
    centres = np.array([o.position_m for o in obstacle_map.obstacles], dtype=float)
    radius = np.array([bounding_radius_m(o) for o in obstacle_map.obstacles])
    along = np.clip(
        np.einsum("mi,mni->mn", unit, centres[None] - starts[:, None]), 0, full[:, None]
    )
    closest = starts[:, None] + along[..., None] * unit[:, None]
    near_any = (np.linalg.norm(centres[None] - closest, axis=-1) <= radius + hit_m).any(axis=0)
    kept = np.flatnonzero(near_any & ~ignored)
    if kept.size == 0:
        return blocked, blocker
    world = ObstacleMap([obstacle_map.obstacles[k] for k in kept])
    near_only = near_only[kept]
    t = np.zeros(count)
    active = np.isfinite(length) & (length > 0)
    for _ in range(max_iterations):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        d = world.distances(starts[rows] + t[rows, None] * unit[rows])
        near = (full[rows] - t[rows]) < near_radius_m
        if near.any() and near_only.any():
            sub = d[near]
            sub[:, near_only] = np.inf
            d[near] = sub
        nearest = d.argmin(axis=1)
        distance = d[np.arange(rows.size), nearest]
        hit = distance < hit_m
        blocked[rows[hit]] = True
        blocker[rows[hit]] = kept[nearest[hit]]
        t[rows] += np.maximum(distance, hit_m)  # never past the nearest surface: no step-over
        active[rows[hit | (t[rows] >= length[rows])]] = False
    return blocked, blocker


__all__ = [
    "angle_error_rad",
    "modelled_intensities_cd",
    "rays_blocked",
    "signed_role_angle_rad",
    "spot_gains_lux_per_cd",
    "wrap_rad",
]
