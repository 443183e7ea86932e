"""Narrow openings on a path: how much clearance the tightest places along it leave (issue 22).

A cheap measure for ``lightcrew validate`` (the route graph's ``passage_clearance`` answers the
same question exactly but takes seconds). Along each leg of a polyline, points every
``spacing_m`` are tested against the exact signed distance of the :class:`ObstacleMap`; where
an obstacle beside the path comes within ``threshold_m`` of it, the leg's tightest point is
examined in its *cross-section*: the plane through it perpendicular to the leg, sampled on a
square grid (49 x 49 points, ``window_m`` = 1.3 m either side, 5.4 cm apart, against the
obstacles near it only). The free pixels (signed distance >= ``free_m``, the body's reach, and
inside the origin box when one is given) connected to the path's point form its opening in
that plane; the largest distance inside it, ``best_clearance_m``, is the most clearance a body
origin can keep while crossing there. A gate W wide in a grille gives ``best_clearance_m`` =
W/2 (to the pixel); a lamp over the path or a pier beside it leaves the cross-section open and
a large value. Deterministic; 2-400 ms per mission here (``max_openings`` caps the count).

What it does not see: an opening that is only narrow obliquely to the leg (the cross-section is
perpendicular to the leg), and a way round through another opening outside the window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.safety_geometry import bounding_radius_m


@dataclass(frozen=True)
class Opening:
    """The tightest place of one leg: ``leg`` i is ``positions[i] -> positions[i + 1]``;
    ``fraction`` in [0, 1] along it; ``point_m`` the path's point there (world ENU, m);
    ``best_clearance_m`` the largest obstacle distance a body origin can have in that
    cross-section's opening (0 when none is free), m; ``width_m`` = 2·best_clearance_m, the
    opening's width; ``bounded_by`` the bodies nearest to its best point."""

    leg: int
    fraction: float
    point_m: tuple[float, float, float]
    best_clearance_m: float
    width_m: float
    bounded_by: tuple[str, ...]


def _plane_basis(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane perpendicular to ``direction``: a horizontal one
    and the one above it (x and y for a vertical leg)."""
    u = direction / np.linalg.norm(direction)
    side = np.cross([0.0, 0.0, 1.0], u)
    if np.linalg.norm(side) < 1e-6:
        return np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    return side, np.cross(u, side)


def _local_map(obstacle_map: ObstacleMap, point: np.ndarray, reach_m: float) -> ObstacleMap:
    """The obstacles whose bounding ball comes within ``reach_m`` of ``point``."""
    return ObstacleMap(
        [
            o
            for o in obstacle_map.obstacles
            if np.linalg.norm(np.asarray(o.position_m, float) - point) - bounding_radius_m(o)
            <= reach_m
        ]
    )


def cross_section_clearance(
    obstacle_map: ObstacleMap,
    point_m: np.ndarray,
    direction: np.ndarray,
    *,
    free_m: float,
    cap_m: float,
    window_m: float = 1.3,
    pixels: int = 49,
    box_m: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[float, np.ndarray]:
    """(best clearance, its point) of the opening through ``point_m`` in the plane
    perpendicular to ``direction`` (module doc), distances capped at ``cap_m`` (exact below
    it); (0, point) when no free pixel is within ``window_m / 2`` of the point. The plane is
    sampled on ``pixels`` x ``pixels`` points ``window_m`` either side of the point."""
    point = np.asarray(point_m, float)
    side, up = _plane_basis(np.asarray(direction, float))
    offsets = np.linspace(-window_m, window_m, pixels)
    a, b = np.meshgrid(offsets, offsets, indexing="ij")
    points = point + a[..., None] * side + b[..., None] * up
    local = _local_map(obstacle_map, point, window_m * np.sqrt(2.0) + cap_m)
    distance = np.minimum(local.signed_distance(points.reshape(-1, 3)), cap_m).reshape(a.shape)
    free = distance >= free_m
    if box_m is not None:
        low, high = (np.asarray(v, float) for v in box_m)
        free &= np.all((points >= low) & (points <= high), axis=-1)
    labels, _ = ndimage.label(free)
    radius = np.hypot(a, b)
    near = free & (radius <= 0.5 * window_m)
    if not near.any():
        return 0.0, point
    seed = np.unravel_index(np.argmin(np.where(near, radius, np.inf)), a.shape)
    inside = labels == labels[seed]
    best = np.unravel_index(np.argmax(np.where(inside, distance, -np.inf)), a.shape)
    return float(distance[best]), points[best]


def narrow_openings(
    positions_m: np.ndarray,
    obstacle_map: ObstacleMap,
    *,
    threshold_m: float,
    free_m: float,
    box_m: tuple[np.ndarray, np.ndarray] | None = None,
    spacing_m: float = 0.1,
    max_openings: int = 8,
) -> list[Opening]:
    """The tightest place of every leg of ``positions_m`` (N, 3) where an obstacle *beside*
    the path (its distance gradient within 60° of square to the leg) comes within
    ``threshold_m`` of it, examined in its cross-section (module doc) with distances exact up
    to ``threshold_m`` + 0.5 m; at most ``max_openings`` of them (the tightest first), in leg
    order. A cross-section whose best point is bounded by an obstacle ahead or behind (over
    41° off square: a corner the path leaves) is no opening. Points where the path is inside
    an obstacle or within ``free_m`` of one are left to the leg checks."""
    positions = np.asarray(positions_m, float)
    candidates = []
    for i in range(len(positions) - 1):
        a, b = positions[i], positions[i + 1]
        length = float(np.linalg.norm(b - a))
        if length < 1e-6:
            continue
        u = (b - a) / length
        fractions = np.linspace(0.0, 1.0, max(int(length / spacing_m), 1) + 1)
        samples = a + fractions[:, None] * (b - a)
        distance, gradient = obstacle_map.signed_distance_and_gradient(samples)
        beside = np.abs(gradient @ u) <= 0.5
        close = np.flatnonzero(beside & (distance < threshold_m) & (distance >= free_m))
        if close.size == 0:
            continue
        k = close[np.argmin(distance[close])]
        candidates.append((float(distance[k]), i, float(fractions[k]), samples[k], u))
    candidates.sort(key=lambda c: c[0])
    openings = []
    for _, i, fraction, point, direction in candidates[:max_openings]:
        best, where = cross_section_clearance(
            obstacle_map, point, direction, free_m=free_m, cap_m=threshold_m + 0.5, box_m=box_m
        )
        _, normal = obstacle_map.signed_distance_and_gradient(where[None, :])
        if best > 0.0 and abs(float(normal[0] @ direction)) > 0.75:
            continue  # bounded by an obstacle ahead or behind (a corner), not beside: no opening
        near = obstacle_map.distances(where[None, :])[0]
        bodies = dict.fromkeys(
            obstacle_map.obstacles[j].body for j in np.argsort(near) if near[j] <= best + 0.1
        )
        openings.append(
            Opening(
                leg=i,
                fraction=fraction,
                point_m=tuple(float(v) for v in point),
                best_clearance_m=best,
                width_m=2.0 * best,
                bounded_by=tuple(sorted(bodies)),
            )
        )
    return sorted(openings, key=lambda o: (o.leg, o.fraction))
