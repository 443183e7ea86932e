"""The obstacles the MPC optimises against: nearest convex obstacles as rounded boxes in slots.

Every obstacle of the :class:`ObstacleMap` is represented by a *rounded box* — the Minkowski sum
of a box (centre, rotation, half extents h) and a ball of radius ρ — that contains it, so the
rounded-box distance is a lower bound of the true signed distance (a plan clearing ``r_a``
against it clears the real shape):

* box: itself (ρ = 0), sphere: h = 0, ρ = r, capsule: h = (0, 0, L), ρ = r — all exact;
* cylinder: the capsule over it (exact on the side, up to r too close beyond its flat ends);
* ellipsoid and convex mesh: their bounding box in the geom frame (ρ = 0).

Each position problem has a fixed number of obstacle *slots* whose geometry is a parameter.
Before every solve the glue fills them with the obstacles nearest to the warm-start plan
(vectorised NumPy); empty slots hold a tiny box far away. So the generated code does not depend
on the scene (one compiled artefact for every church), and the QP stays small. After each solve
the plan is checked against the **exact** distances of all obstacles (``exact_clearance``); a
plan that comes too close to an obstacle outside the slots is rejected like any violation.

Distances use a smoothed norm ``sqrt(‖v‖² + 1e-12)`` so their gradients stay finite everywhere
(the value changes by at most 1 µm).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from lightcrew.controllers.obstacle_map import ObstacleMap

SLOT_SIZE = 16
"""Parameters per slot: centre (3), world-from-box rotation row-major (9), half extents (3), ρ."""
FAR_AWAY_M = 1.0e4
_NORM_EPS2 = 1e-12


def rounded_box_distance_sx(p: ca.SX, slot: ca.SX) -> ca.SX:
    """Signed distance of the world point ``p`` (3×1) to the rounded box in ``slot`` (16×1), m."""
    centre = slot[0:3]
    rotation = ca.reshape(slot[3:12], 3, 3).T  # row-major storage
    half, rounding = slot[12:15], slot[15]
    q = ca.mtimes(rotation.T, p - centre)
    excess = ca.fabs(q) - half
    clipped = ca.fmax(excess, 0.0)
    outside = ca.sqrt(ca.sumsqr(clipped) + _NORM_EPS2)
    inside = ca.fmin(ca.mmax(excess), 0.0)
    return outside + inside - rounding


def rounded_box_distances(points_m: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """NumPy form of :func:`rounded_box_distance_sx`: (M, 3) points, (S, 16) slots -> (M, S), m."""
    points = np.atleast_2d(np.asarray(points_m, dtype=float))
    centre, rotation = slots[:, 0:3], slots[:, 3:12].reshape(-1, 3, 3)
    half, rounding = slots[:, 12:15], slots[:, 15]
    q = np.einsum("sji,msj->msi", rotation, points[:, None, :] - centre[None])
    excess = np.abs(q) - half
    outside = np.sqrt(np.sum(np.maximum(excess, 0.0) ** 2, axis=-1) + _NORM_EPS2)
    inside = np.minimum(excess.max(axis=-1), 0.0)
    return outside + inside - rounding


def _rounded_box(obstacle) -> np.ndarray:
    """The slot vector of the rounded box containing ``obstacle``."""
    size = np.resize(np.asarray(obstacle.size_m, dtype=float), 3)
    rotation = np.asarray(obstacle.rotation, dtype=float)
    centre = np.asarray(obstacle.position_m, dtype=float)
    rounding = 0.0
    if obstacle.kind == "box":
        half = size
    elif obstacle.kind == "sphere":
        half, rounding = np.zeros(3), size[0]
    elif obstacle.kind in ("capsule", "cylinder"):
        half, rounding = np.array([0.0, 0.0, size[1]]), size[0]
    elif obstacle.kind == "ellipsoid":
        half = size
    else:  # convex mesh: bounding box of its hull in the geom frame
        vertices = np.asarray(obstacle.hull_triangles, dtype=float).reshape(-1, 3)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        half = (high - low) / 2.0
        centre = centre + rotation @ ((high + low) / 2.0)
    return np.concatenate([centre, rotation.ravel(), half, [rounding]])


def far_slot() -> np.ndarray:
    """An empty slot: a tiny box far from everything."""
    return np.concatenate([np.full(3, FAR_AWAY_M), np.eye(3).ravel(), np.full(3, 1e-3), [0.0]])


class ObstacleSlots:
    """All obstacles of a map as rounded boxes; picks the nearest ones for a solve."""

    def __init__(self, obstacle_map: ObstacleMap) -> None:
        self.map = obstacle_map
        self.boxes = (
            np.array([_rounded_box(o) for o in obstacle_map.obstacles])
            if len(obstacle_map.obstacles)
            else np.zeros((0, SLOT_SIZE))
        )
        self._submaps: dict[tuple[int, ...], ObstacleMap] = {}
        # Box-frame coordinates of all boxes in one product: q = p·W − o, with W the stacked
        # rotations (3, 3n) and o the centres in box frames (half the cost of the einsum form).
        rotation = self.boxes[:, 3:12].reshape(-1, 3, 3)
        self._world_to_boxes = rotation.transpose(1, 0, 2).reshape(3, -1).copy()
        self._box_offsets = np.einsum("sj,sji->si", self.boxes[:, 0:3], rotation).ravel()
        self._half = self.boxes[:, 12:15]
        self._rounding = self.boxes[:, 15]

    def clearances(self, points_m: np.ndarray) -> np.ndarray:
        """Rounded-box distances (lower bounds of the exact ones) of every obstacle to the
        nearest of ``points_m`` (..., M, 3): (..., n), m (leading axes are batches)."""
        points = np.asarray(points_m, dtype=float)
        count = len(self.boxes)
        q = points @ self._world_to_boxes - self._box_offsets
        q = q.reshape(*points.shape[:-1], count, 3)
        excess = np.abs(q)
        excess -= self._half
        outer = np.maximum(excess, 0.0)
        distance = np.sqrt(np.einsum("...i,...i->...", outer, outer) + _NORM_EPS2)
        distance += np.minimum(excess.max(axis=-1), 0.0)
        return distance.min(axis=-2) - self._rounding

    def nearest(self, points_m: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``count`` obstacles nearest to any of ``points_m`` (M, 3), nearest first.

        Returns their (count, 16) slots (padded with far-away slots) and their indices.
        """
        return self.nearest_many(np.asarray(points_m, dtype=float)[None], count)[0]

    def nearest_many(self, points_m: np.ndarray, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`nearest` for each of U point sets (U, M, 3) in one vectorised call."""
        empty = np.tile(far_slot(), (count, 1))
        if count == 0 or len(self.boxes) == 0:
            return [(empty.copy(), np.zeros(0, dtype=int)) for _ in range(len(points_m))]
        order = np.argsort(self.clearances(points_m), axis=-1)[:, :count]
        out = []
        for chosen in order:
            slots = empty.copy()
            slots[: chosen.size] = self.boxes[chosen]
            out.append((slots, chosen))
        return out

    def bound_distances(self, points_m: np.ndarray) -> np.ndarray:
        """Rounded-box distances of points to every obstacle, (M, n), m (≤ the exact ones)."""
        return rounded_box_distances(points_m, self.boxes)

    def exact_clearance(
        self, points_m: np.ndarray, enough_m: float = np.inf, skip: np.ndarray | None = None
    ) -> float:
        """Smallest exact signed distance of the points to any obstacle not in ``skip``, m.

        Obstacles whose (cheap, lower-bound) rounded-box clearance already reaches ``enough_m``
        are not evaluated exactly: the result is exact below ``enough_m`` and at least
        ``enough_m`` otherwise — all a feasibility check needs, at a fraction of the cost.
        ``skip`` lists obstacles already guaranteed (those in the solve's slots).
        """
        if len(self.map.obstacles) == 0:
            return np.inf
        points = np.atleast_2d(points_m)
        bounds = self.clearances(points)
        if skip is not None and skip.size:
            bounds[skip] = np.inf
        close = np.flatnonzero(bounds < enough_m)
        if close.size == 0:
            return float(bounds.min())
        key = tuple(close)
        if key not in self._submaps:
            self._submaps[key] = ObstacleMap.from_obstacles([self.map.obstacles[i] for i in key])
        return float(self._submaps[key].signed_distance(points).min())


_SLOTS: dict[int, tuple[ObstacleSlots, ObstacleMap]] = {}


def obstacle_slots_for(obstacle_map: ObstacleMap) -> ObstacleSlots:
    """One :class:`ObstacleSlots` per map object."""
    key = id(obstacle_map)
    if key not in _SLOTS:
        _SLOTS[key] = (ObstacleSlots(obstacle_map), obstacle_map)
    return _SLOTS[key][0]
