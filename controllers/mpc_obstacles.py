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

The searches (:meth:`ObstacleSlots.clearances`, called in every MPC step) run a small C kernel
(:data:`KERNEL_SOURCE`, compiled with gcc at first use and cached by :mod:`lightcrew.native` in
``$LIGHTCREW_CACHE_DIR`` or ``~/.cache/lightcrew/geometry``) through ``ctypes``: about 3 µs for
8 points and 10 µs for 7 × 9 points against 27 obstacles, where NumPy takes 22 and 100 µs. It
equals the NumPy form (:meth:`ObstacleSlots.clearances_numpy`) up to rounding (< 1e-12 m);
without gcc, or with ``LIGHTCREW_GEOMETRY_KERNEL=python``, the NumPy form runs (a warning says so
once).
"""

from __future__ import annotations

import ctypes
import logging

import casadi as ca
import numpy as np

from lightcrew import native
from lightcrew.controllers.obstacle_map import ObstacleMap

LOGGER = logging.getLogger(__name__)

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


KERNEL_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
KERNEL_SUBFOLDER = "geometry"
BOX_STRIDE = 16
"""Doubles per box in the kernel's packed table: the box's three columns of ``W`` as
``W[j, 3i + k]`` for j, k = 0..2 (9), its centre in its own frame ``o`` (3), half extents (3), ρ."""

KERNEL_SOURCE = r"""
#include <math.h>

/* ObstacleSlots.clearances: for each of `sets` point sets of `m` points (x, y, z in m), the
   smallest rounded-box distance of every one of `n` boxes to any point of the set, in `out`
   (sets x n). Box i: 16 doubles at boxes + 16 i (see BOX_STRIDE).

   The operations of the NumPy form, with one exact shortcut: a point outside the box (largest
   excess > 0) is at sqrt(s + 1e-12) with s = sum of squared positive excesses, a point inside at
   sqrt(0 + 1e-12) + largest excess; sqrt and + are correctly rounded, hence monotonic, so the
   smallest distance is sqrt(smallest s + 1e-12) or the inside term, bit for bit — one sqrt per
   box instead of one per point. A NaN excess makes the distance NaN, like numpy.min. */
void clearances(const double *points, long sets, long m, const double *boxes, long n,
                double *out)
{
    const double inside_norm = sqrt(0.0 + 1e-12);
    for (long u = 0; u < sets; u++) {
        const double *set = points + u * m * 3;
        double *row = out + u * n;
        for (long i = 0; i < n; i++) {
            const double *b = boxes + i * 16;
            const double w00 = b[0], w01 = b[1], w02 = b[2];
            const double w10 = b[3], w11 = b[4], w12 = b[5];
            const double w20 = b[6], w21 = b[7], w22 = b[8];
            const double o0 = b[9], o1 = b[10], o2 = b[11];
            const double h0 = b[12], h1 = b[13], h2 = b[14];
            double outside = INFINITY; /* smallest s of the points outside */
            double inside = INFINITY;  /* smallest largest-excess of the points inside */
            int nan = 0;
            for (long k = 0; k < m; k++) {
                const double *p = set + k * 3;
                const double p0 = p[0], p1 = p[1], p2 = p[2];
                const double q0 = p0 * w00 + p1 * w10 + p2 * w20 - o0;
                const double q1 = p0 * w01 + p1 * w11 + p2 * w21 - o1;
                const double q2 = p0 * w02 + p1 * w12 + p2 * w22 - o2;
                const double e0 = fabs(q0) - h0, e1 = fabs(q1) - h1, e2 = fabs(q2) - h2;
                const double c0 = e0 < 0.0 ? 0.0 : e0; /* keeps NaN, like numpy.maximum */
                const double c1 = e1 < 0.0 ? 0.0 : e1;
                const double c2 = e2 < 0.0 ? 0.0 : e2;
                const double s = c0 * c0 + c1 * c1 + c2 * c2;
                double top = e0;
                top = e1 > top ? e1 : top;
                top = e2 > top ? e2 : top;
                const double s_out = top > 0.0 ? s : INFINITY;
                const double top_in = top > 0.0 ? INFINITY : top;
                outside = s_out < outside ? s_out : outside;
                inside = top_in < inside ? top_in : inside;
                nan |= s != s;
            }
            const double far = sqrt(outside + 1e-12);
            const double near = inside_norm + inside;
            const double best = nan ? NAN : (near < far ? near : far);
            row[i] = best - b[15];
        }
    }
}
"""

_POINTER, _LONG = ctypes.c_void_p, ctypes.c_long
_CLEARANCES = native.Kernel(
    "clearances",
    KERNEL_SOURCE,
    KERNEL_FLAGS,
    KERNEL_SUBFOLDER,
    symbol="clearances",
    argtypes=(_POINTER, _LONG, _LONG, _POINTER, _LONG, _POINTER),  # points, sets, m, boxes, n, out
    switch="LIGHTCREW_GEOMETRY_KERNEL",
    fallback="obstacle clearances in NumPy (slower)",
    logger=LOGGER,
)


def clearance_kernel() -> ctypes._CFuncPtr | None:
    """The compiled ``clearances`` (:data:`KERNEL_SOURCE`), built on first use; None for the
    NumPy code (``LIGHTCREW_GEOMETRY_KERNEL=python``, or no compiler: a warning says so once)."""
    return _CLEARANCES()


def _address(array: np.ndarray) -> int:
    """Address of the first element of a writeable, C-contiguous, non-empty array (cheaper
    than ``array.ctypes.data``: 0.2 µs instead of 0.9 µs)."""
    return ctypes.addressof(ctypes.c_char.from_buffer(array))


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


_FAR_SLOT = far_slot()
_FAR_SLOT.flags.writeable = False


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
        # The same constants packed per box for the compiled kernel (BOX_STRIDE doubles each).
        count = len(self.boxes)
        self._packed = np.zeros((max(count, 1), BOX_STRIDE))
        self._packed[:count, 0:9] = (
            self._world_to_boxes.reshape(3, count, 3).transpose(1, 0, 2).reshape(count, 9)
        )
        self._packed[:count, 9:12] = self._box_offsets.reshape(count, 3)
        self._packed[:count, 12:15] = self._half
        self._packed[:count, 15] = self._rounding
        self._packed_address = _address(self._packed)
        self._kernel = clearance_kernel()

    def clearances(self, points_m: np.ndarray) -> np.ndarray:
        """Rounded-box distances (lower bounds of the exact ones) of every obstacle to the
        nearest of ``points_m`` (..., M, 3): (..., n), m (leading axes are batches).

        Uses the compiled kernel where there is one (a few µs), else :meth:`clearances_numpy`.
        """
        points = np.asarray(points_m, dtype=float)
        shape = points.shape
        if self._kernel is None or len(shape) < 2 or shape[-1] != 3 or shape[-2] == 0:
            return self.clearances_numpy(points)  # (and its errors for bad shapes)
        flags = points.flags
        if not (flags.c_contiguous and flags.aligned and flags.writeable):
            points = np.array(points, dtype=float, order="C")
        count = len(self.boxes)
        out = np.empty((*shape[:-2], count))
        if out.size:
            m = shape[-2]
            self._kernel(
                _address(points), points.size // (3 * m), m, self._packed_address, count,
                _address(out),
            )  # fmt: skip
        return out

    def clearances_numpy(self, points_m: np.ndarray) -> np.ndarray:
        """NumPy form of :meth:`clearances` (the reference of the compiled kernel)."""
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
        if count == 0 or len(self.boxes) == 0:
            return [(np.tile(_FAR_SLOT, (count, 1)), np.zeros(0, dtype=int)) for _ in points_m]
        order = np.argsort(self.clearances(points_m), axis=-1)[:, :count]
        slots = np.empty((len(order), count, SLOT_SIZE))  # one array, a row per point set
        slots[:, : order.shape[1]] = self.boxes[order]
        slots[:, order.shape[1] :] = _FAR_SLOT
        return list(zip(slots, order, strict=True))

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
