"""A global route over a scene's free space: a grid graph with exact edges, searched with A*.

What it is for (issue 14, item 2; issue 22, item 3): a follower whose place is behind a pier, or
a leader whose expert path is blocked, has no gradient that leads round the obstacle; the route
gives it a reachable intermediate reference. Built once per scene and clearance, then cached.

How (all world frame ENU, metres):

* **Distance field** (:class:`DistanceField`, clearance-independent). The obstacle map's exact
  signed distance (``ObstacleMap``) at the nodes of a regular 3-D grid over a box (the scene's
  interior, ``height_margin_m`` inside its z range), spacing ≤ ``resolution_m`` (0.2 m) on each
  axis, stored as ``min(d, cap_m)`` (cap 3 m), exact below the cap. Each obstacle is evaluated
  only on the block of nodes within the cap of its bounding box (axis-aligned boxes by a
  separable formula, the other shapes through their own one-obstacle ``ObstacleMap``).
* **Graph for one clearance c** (:class:`RouteGraph`). A node is free when its distance ≥ c.
  An edge joins two free nodes of the 26-neighbourhood when the whole segment keeps distance
  ≥ c. The signed distance is 1-Lipschitz, so an edge of length L between node values d_a, d_b
  is clear when (d_a + d_b − L)/2 ≥ c: that certifies ~97 % of the edges from the field alone.
  The rest (near obstacles) are decided exactly, per obstacle near the segment: the segment's
  exact smallest distance in closed form for boxes (any rotation), spheres and capsules; for
  cylinders, ellipsoids and meshes a closed-form lower bound (a box around the shape in its own
  frame, the capsule round a cylinder, the scaled unit ball of an ellipsoid) and, where that is
  too close, Lipschitz bisection on the exact distance (an interval between distances v0, v1 is
  clear when (v0 + v1 − δ)/2 ≥ c, else cut in pieces), failing at a sample closer than c or
  an interval still uncertain below ``CHECK_TOLERANCE_M`` (1 cm: the check may refuse a segment
  whose minimum is up to 5 mm above c, never pass one below). Nothing is sampled at a fixed
  spacing, so a 0.05 m grille cannot be jumped. Components are labelled once, so an unreachable
  goal is answered without a search.
* **Search.** A* on the grid: Euclidean edge lengths; heuristic κ·octile(offset to the goal),
  the exact length of the shortest 26-neighbour path on an isotropic grid, scaled by κ ≤ 1 below
  every edge's length (admissible and consistent, so the grid path is optimal); ties broken
  towards the goal, then by node index. Written in C (:data:`KERNEL_SOURCE`, built by
  :mod:`lightcrew.native` at first use) with a Python fallback that expands the same nodes in the
  same order (``LIGHTCREW_ROUTE_KERNEL=python``). Hand-written because the graph is implicit in
  the grid (scipy.sparse.csgraph would need an explicit edge list of 10–30 million entries per
  clearance, and has no A*: its Dijkstra floods the whole church, ~0.5 s) and a query inside the
  control loop must take milliseconds.
* **Route.** Start and goal are joined to the free nodes within 0.35–1.4 m that they see (exact
  segment check); the grid path is shortcut greedily (from each vertex, the farthest later vertex
  whose straight segment is clear), so every segment of the returned polyline is certified clear.

Resolution: a passage is found when its free neck (an opening W wide leaves W − 2c for body
origins at clearance c) holds a row of nodes: guaranteed for an axis-aligned opening when
W − 2c ≥ spacing, and in practice down to about half of it. 0.2 m resolves a 1.2 m gate up to
c = 0.5 m and a 1.6 m gate up to c = 0.7 m (0.6–0.8 m depending on where the nodes fall);
:meth:`RouteGraph.passage_clearance` therefore reports a lower bound of the widest clearance at
which two points stay connected, within about spacing/2 of the truth, and the opening's width
measured exactly at the narrow place. Deterministic: no randomness anywhere.

One piece (over 400 lines, a reason kept on purpose): the distance field, the edge
certificates, the C search and the passage report share the grid's indexing and caches; split,
each would re-derive the node layout. A split along those lines is the next cleanup.
"""

from __future__ import annotations

import ctypes
import hashlib
import heapq
import itertools
import logging
import math
import os
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lightcrew import native
from lightcrew.controllers.obstacle_map import ObstacleMap

LOGGER = logging.getLogger(__name__)

RESOLUTION_M = 0.2
"""Largest grid spacing, m (each axis gets the spacing ≤ this that fits its extent exactly)."""
FIELD_CAP_M = 3.0
"""Distances are stored exactly up to this value, m; a graph's clearance must stay
``max edge length`` (√3 · spacing) below it."""
CHECK_TOLERANCE_M = 0.01
"""Shortest interval the exact segment check bisects to, m: a segment whose true minimum
distance lies within half of this above the clearance may be refused (never the reverse)."""
HEIGHT_MARGIN_M = 0.3
"""Default inset of the route box from the interior's floor and vault, m (``MPCParams``'s
``height_margin_m``: the MPC keeps body origins that far inside the interior's z range)."""
CACHE_VERSION = 1
CACHE_SUBFOLDER = "route"
MEMORY_CACHE_GRAPHS = 16
MEMORY_CACHE_FIELDS = 4
_CHUNK = 16384
_ATTACH_RADII_CELLS = (1.75, 3.5, 7.0)
_ATTACH_CANDIDATES = 48

DIRECTIONS = np.array([d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)])
"""The 26 neighbour offsets (ix, iy, iz); ``DIRECTIONS[25 - k] == -DIRECTIONS[k]``, bit k of a
node's edge mask is the edge towards ``DIRECTIONS[k]``; k = 13..25 are the positive half."""


# --- errors and results -------------------------------------------------------------------------


class RouteError(ValueError):
    """A route query that cannot be answered as asked (bad input, not an unreachable goal)."""


class PointNotFreeError(RouteError):
    """A route end is outside the route box or closer to an obstacle than the clearance.

    role: ``"start"`` or ``"goal"``; point_m: (3,) the point; distance_m: its signed distance
    to the nearest obstacle (m, < 0 inside); clearance_m: what was asked; inside_box: whether
    it lies in the route box.
    """

    def __init__(
        self, role: str, point_m: np.ndarray, distance_m: float, clearance_m: float,
        inside_box: bool, nearest: str,
    ) -> None:  # fmt: skip
        self.role, self.point_m, self.distance_m = role, np.asarray(point_m), distance_m
        self.clearance_m, self.inside_box, self.nearest = clearance_m, inside_box, nearest
        where = np.array2string(self.point_m, precision=2, separator=", ")
        if not inside_box:
            problem = f"{role} {where} is outside the route box"
        else:
            problem = (
                f"{role} {where} is {distance_m:.3f} m from {nearest}, closer than the "
                f"clearance {clearance_m:.3f} m"
            )
        super().__init__(problem)


@dataclass(frozen=True, eq=False)
class Route:
    """A clear polyline from start to goal, world frame, m.

    points_m: (K, 3), K ≥ 2, first the start, last the goal. Every segment keeps at least
    ``clearance_m`` from every obstacle (exact check), except, for a route asked with
    ``relax_ends``, the first and last legs, which keep the start's and goal's own
    clearance (less 1 cm) when those are below it.
    length_m: polyline length. grid_nodes: nodes of the A* path before shortcutting (0 when the
    straight segment is clear). expanded: nodes A* expanded. search_s: wall time of the query.
    """

    points_m: np.ndarray
    clearance_m: float
    length_m: float
    grid_nodes: int
    expanded: int
    search_s: float

    def point_at(self, distance_m: float) -> np.ndarray:
        """The point ``distance_m`` along the route from its start (clamped to the ends), (3,)."""
        points = self.points_m
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        along = np.concatenate([[0.0], np.cumsum(steps)])
        s = float(np.clip(distance_m, 0.0, along[-1]))
        k = int(np.clip(np.searchsorted(along, s, side="right") - 1, 0, len(steps) - 1))
        if steps[k] == 0.0:
            return points[k + 1].copy()
        return points[k] + (s - along[k]) / steps[k] * (points[k + 1] - points[k])

    def point_ahead(self, position_m: np.ndarray, lookahead_m: float) -> np.ndarray:
        """The point ``lookahead_m`` further along the route than the route point nearest to
        ``position_m`` (a route reused while its UAV flies it), (3,)."""
        p = np.asarray(position_m, dtype=float)
        a, b = self.points_m[:-1], self.points_m[1:]
        segment = b - a
        length2 = np.einsum("ij,ij->i", segment, segment)
        t = np.clip(
            np.einsum("ij,ij->i", p - a, segment) / np.where(length2 > 0, length2, 1.0), 0, 1
        )
        gap = np.linalg.norm(a + t[:, None] * segment - p, axis=1)
        k = int(np.argmin(gap))
        steps = np.sqrt(length2)
        return self.point_at(float(steps[:k].sum() + t[k] * steps[k] + lookahead_m))


@dataclass(frozen=True, eq=False)
class Passage:
    """How wide the way between two points is: the widest clearance at which they stay connected.

    start_m, end_m: (3,) the two points. clearance_m: that widest clearance, for body origins
    (bisection on the graph's clearance to ``tolerance_m``; a lower bound, within about
    spacing/2 + tolerance of the truth, see the module docstring). limited_by: ``"passage"``
    (a narrow place between them decides), ``"ends"`` (an end is itself that close to an
    obstacle; bottleneck_m is that end) or ``"limit"`` (still connected at the largest clearance
    asked or resolved by the field; bottleneck_m is the end nearer an obstacle). bottleneck_m:
    (3,) the narrow
    place: where the route at ``clearance_m`` comes closest to an obstacle on its way out of
    the region the start reaches at the next wider probe. obstacles: the nearest obstacle there
    and the nearest one on its other side (a gate's two posts). opening_m: the width of the
    opening through the bottleneck (the sum of the distances to those two), m; None when
    nothing frames it from the other side. spacing_m: the grid's largest spacing.
    """

    start_m: np.ndarray
    end_m: np.ndarray
    clearance_m: float
    limited_by: str
    bottleneck_m: np.ndarray
    obstacles: tuple[str, ...]
    opening_m: float | None
    spacing_m: float
    tolerance_m: float

    def hull_margin_m(self, hull_reach_m: float) -> float:
        """The largest hull clearance that passes: ``clearance_m - hull_reach_m``, m."""
        return self.clearance_m - hull_reach_m

    def describe(self, hull_reach_m: float | None = None) -> str:
        """One line for a validate warning."""
        where = np.array2string(self.bottleneck_m, precision=1, separator=", ")
        names = " and ".join(self.obstacles) or "the route box"
        if self.limited_by == "ends":
            nearest = self.obstacles[0] if self.obstacles else "an obstacle"
            text = (
                f"the way is as wide as its ends allow: the end at {where} is "
                f"{self.clearance_m:.2f} m from {nearest}"
            )
        elif self.limited_by == "limit":
            text = f"the way stays open up to the largest clearance asked, {self.clearance_m:.2f} m"
        else:
            opening = (
                "an opening" if self.opening_m is None else f"a {self.opening_m:.2f} m opening"
            )
            text = (
                f"the way passes {opening} at {where} (by {names}): body origins pass it at "
                f"clearances up to {self.clearance_m:.2f} m"
            )
        if hull_reach_m is not None:
            text += (
                f"; with hull reach {hull_reach_m:.3f} m that leaves "
                f"{self.hull_margin_m(hull_reach_m):.2f} m of hull clearance, so r_a_m must be "
                f"≤ {self.clearance_m:.2f} m to pass"
            )
        return text


# --- obstacles: bounding boxes and capped exact distances ---------------------------------------


def _aabb(obstacle) -> tuple[np.ndarray, np.ndarray]:
    """World-frame axis-aligned bounding box (low, high) of one convex obstacle, m."""
    rotation = np.asarray(obstacle.rotation, dtype=float)
    size = np.resize(np.asarray(obstacle.size_m, dtype=float), 3)
    centre = np.asarray(obstacle.position_m, dtype=float)
    kind = obstacle.kind
    if kind == "box":
        half = np.abs(rotation) @ size
    elif kind == "sphere":
        half = np.full(3, size[0])
    elif kind == "cylinder":
        axis = np.abs(rotation[:, 2])
        half = axis * size[1] + size[0] * np.sqrt(np.maximum(0.0, 1.0 - axis * axis))
    elif kind == "capsule":
        half = np.abs(rotation[:, 2]) * size[1] + size[0]
    elif kind == "ellipsoid":
        half = np.sqrt(((rotation * size) ** 2).sum(axis=1))
    else:  # mesh: its hull's vertices
        vertices = np.asarray(obstacle.hull_triangles, dtype=float).reshape(-1, 3)
        world = vertices @ rotation.T + centre
        return world.min(axis=0), world.max(axis=0)
    # A little slack for the rounding of the rotation (the box must contain the shape).
    slack = 1e-9 * (1.0 + np.abs(centre) + half)
    return centre - half - slack, centre + half + slack


def _is_axis_aligned_box(obstacle) -> bool:
    """A box whose rotation is a signed permutation: its distance is the bounding box's."""
    if obstacle.kind != "box":
        return False
    magnitude = np.abs(np.asarray(obstacle.rotation, dtype=float))
    ones = np.abs(magnitude - 1.0) < 1e-12
    zeros = magnitude < 1e-12
    return bool(np.all(ones | zeros) and np.all(ones.sum(axis=0) == 1))


def _frame_box(obstacle) -> tuple[np.ndarray, np.ndarray]:
    """A box containing the shape in its own geom frame (low, high), m."""
    size = np.resize(np.asarray(obstacle.size_m, dtype=float), 3)
    kind = obstacle.kind
    if kind in ("box", "ellipsoid"):
        half = size
    elif kind == "sphere":
        half = np.full(3, size[0])
    elif kind == "cylinder":
        half = np.array([size[0], size[0], size[1]])
    elif kind == "capsule":
        half = np.array([size[0], size[0], size[1] + size[0]])
    else:
        vertices = np.asarray(obstacle.hull_triangles, dtype=float).reshape(-1, 3)
        return vertices.min(axis=0), vertices.max(axis=0)
    return -half, half


class _Obstacles:
    """The map's obstacles with bounding boxes, for distances exact only where they matter.

    Point distances: axis-aligned boxes (most of a church: walls, piers, pews, grilles) in
    closed form, every other shape through its own one-obstacle ``ObstacleMap``, only at the
    points near its bounding box. Segments: the exact smallest distance in closed form for
    boxes (any rotation), spheres and capsules; for cylinders, ellipsoids and meshes a box
    around the shape in its own frame first, then Lipschitz bisection on the exact distance
    where that box is too close.
    """

    def __init__(self, obstacle_map: ObstacleMap) -> None:
        self.map = obstacle_map
        obstacles = obstacle_map.obstacles
        count = len(obstacles)
        boxes = [_aabb(o) for o in obstacles]
        self.low = np.array([b[0] for b in boxes]).reshape(-1, 3)
        self.high = np.array([b[1] for b in boxes]).reshape(-1, 3)
        self.aligned = np.array([_is_axis_aligned_box(o) for o in obstacles], dtype=bool)
        for j in np.flatnonzero(self.aligned):  # the box itself (no slack): exact formulas
            o = obstacles[j]
            half = np.abs(o.rotation) @ np.resize(np.asarray(o.size_m, dtype=float), 3)
            centre = np.asarray(o.position_m, dtype=float)
            self.low[j], self.high[j] = centre - half, centre + half
        self.kinds = tuple(o.kind for o in obstacles)
        self.centre = np.array([o.position_m for o in obstacles], dtype=float).reshape(-1, 3)
        self.rotation = np.array([o.rotation for o in obstacles], dtype=float).reshape(-1, 3, 3)
        self.size = np.array(
            [np.resize(np.asarray(o.size_m, dtype=float), 3) for o in obstacles]
        ).reshape(-1, 3)
        frames = [_frame_box(o) for o in obstacles]
        self.frame_low = np.array([f[0] for f in frames]).reshape(count, 3)
        self.frame_high = np.array([f[1] for f in frames]).reshape(count, 3)
        self._single = {j: ObstacleMap([o]) for j, o in enumerate(obstacles) if not self.aligned[j]}
        self.names = tuple(o.name for o in obstacles)

    def __len__(self) -> int:
        return len(self.names)

    def _near(self, low: np.ndarray, high: np.ndarray, margin) -> list[tuple[int, np.ndarray]]:
        """For each obstacle, the rows whose box [low, high] ((3, M): coordinates first) comes
        within ``margin`` (scalar or (M,)) of the obstacle's box; obstacles with none left out."""
        count = low.shape[1]
        margin = np.asarray(margin, dtype=float)
        if count * len(self) <= 65536:  # one broadcast for small batches
            m = margin[:, None] if margin.ndim else margin
            hit = np.ones((count, len(self)), dtype=bool)
            for i in range(3):
                hit &= low[i][:, None] <= self.high[:, i] + m
                hit &= high[i][:, None] >= self.low[:, i] - m
            return [(j, np.flatnonzero(hit[:, j])) for j in np.flatnonzero(hit.any(axis=0))]
        found = []
        for j in range(len(self)):
            hit = np.ones(count, dtype=bool)
            for i in range(3):
                hit &= low[i] <= self.high[j, i] + margin
                hit &= high[i] >= self.low[j, i] - margin
            rows = np.flatnonzero(hit)
            if rows.size:
                found.append((j, rows))
        return found

    def distances(self, points_m: np.ndarray, radius_m: float) -> np.ndarray:
        """Signed distance of each point (M, 3) to the nearest obstacle, exact where it is below
        ``radius_m``, else a lower bound ≥ ``radius_m``, (M,), m."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        out = np.full(len(points), float(radius_m))
        columns = np.ascontiguousarray(points.T)
        for j, rows in self._near(columns, columns, radius_m):
            p = points[rows]
            if self.aligned[j]:
                excess = np.maximum(self.low[j] - p, p - self.high[j])
                d = np.sqrt(np.sum(np.maximum(excess, 0.0) ** 2, axis=1))
                d += np.minimum(excess.max(axis=1), 0.0)
            else:
                d = self._single[j].distances(p)[:, 0]
            out[rows] = np.minimum(out[rows], d)
        return out

    def _to_frame(self, j: int, points: np.ndarray) -> np.ndarray:
        return (points - self.centre[j]) @ self.rotation[j]

    def segment_distances(self, j: int, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
        """Smallest distance from each segment a → b (P, 3) to obstacle j, and whether it is
        exact (boxes, spheres, capsules) or only a lower bound (the frame box of the others);
        −inf where a segment touches or enters a box."""
        kind = self.kinds[j]
        if self.aligned[j]:
            return _segment_box_distance(a, b, self.low[j], self.high[j]), True
        qa, qb = self._to_frame(j, a), self._to_frame(j, b)
        if kind == "sphere":
            return _point_segment_distance(np.zeros(3), qa, qb) - self.size[j, 0], True
        if kind == "capsule":
            h = self.size[j, 1]
            axis_a = np.broadcast_to([0.0, 0.0, -h], qa.shape)
            axis_b = np.broadcast_to([0.0, 0.0, h], qa.shape)
            d = _segment_segment_distance(qa, qb, axis_a, axis_b)
            return d - self.size[j, 0], True
        box = _segment_box_distance(qa, qb, self.frame_low[j], self.frame_high[j])
        if kind == "cylinder":  # inside the capsule of the same radius and half length
            h = self.size[j, 1]
            axis_a = np.broadcast_to([0.0, 0.0, -h], qa.shape)
            axis_b = np.broadcast_to([0.0, 0.0, h], qa.shape)
            capsule = _segment_segment_distance(qa, qb, axis_a, axis_b) - self.size[j, 0]
            box = np.maximum(box, capsule)
        elif kind == "ellipsoid":
            # Scaled by 1/semi-axes the ellipsoid is the unit ball. Outside, the scaled distance
            # is at most the true one over the smallest semi-axis; inside, the depth is at most
            # the scaled depth times the largest: both give lower bounds of the signed distance.
            semi = self.size[j]
            scaled = _point_segment_distance(np.zeros(3), qa / semi, qb / semi) - 1.0
            box = np.maximum(box, np.where(scaled >= 0.0, semi.min(), semi.max()) * scaled)
        return box, kind == "box"

    def segments_clear(
        self,
        starts: np.ndarray,
        ends: np.ndarray,
        clearance_m,
        tolerance_m: float = CHECK_TOLERANCE_M,
    ) -> np.ndarray:
        """Whether each segment (S, 3) → (S, 3) keeps at least its clearance from every
        obstacle, (S,) bool (see the class docstring); each obstacle only for the segments whose
        bounding box comes within the clearance of the obstacle's."""
        a = np.asarray(starts, dtype=float).reshape(-1, 3)
        b = np.asarray(ends, dtype=float).reshape(-1, 3)
        clearance = np.broadcast_to(np.asarray(clearance_m, dtype=float), (len(a),))
        failed = np.zeros(len(a), dtype=bool)
        low = np.ascontiguousarray(np.minimum(a, b).T)
        high = np.ascontiguousarray(np.maximum(a, b).T)
        for j, rows in self._near(low, high, clearance):
            rows = rows[~failed[rows]]
            if not rows.size:
                continue
            d, exact = self.segment_distances(j, a[rows], b[rows])
            short = d < clearance[rows]
            if exact:
                failed[rows[short]] = True
                continue
            rows = rows[short]  # the frame box is too close: the exact shape decides
            if rows.size:
                single = self._single[j]
                clear = _certify_segments(
                    a[rows], b[rows], clearance[rows], lambda p, s=single: s.distances(p)[:, 0],
                    tolerance_m=tolerance_m,
                )  # fmt: skip
                failed[rows[~clear]] = True
        return ~failed

    def nearest_names(self, point_m: np.ndarray, within_m: float) -> tuple[str, ...]:
        """Names of the obstacles whose exact distance to the point is within ``within_m`` of
        the nearest one's, nearest first."""
        if len(self) == 0:
            return ()
        d = self.map.distances(np.asarray(point_m, dtype=float).reshape(1, 3))[0]
        order = np.argsort(d, kind="stable")
        return tuple(self.names[j] for j in order if d[j] <= d[order[0]] + within_m)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def _point_segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from one point (3,) to each segment a → b (P, 3), (P,), m."""
    u = b - a
    length2 = _dot(u, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(length2 > 0.0, _dot(point - a, u) / length2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * u - point, axis=1)


def _segment_segment_distance(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> np.ndarray:
    """Distance between segments p1 → q1 and p2 → q2 (P, 3 each), (P,), m (Ericson, Real-Time
    Collision Detection §5.1.9, vectorised)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = _dot(d1, d1), _dot(d2, d2), _dot(d2, r)
    c, b = _dot(d1, r), _dot(d1, d2)
    tiny = 1e-18
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = a * e - b * b
        s = np.where(denom > tiny, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        s = np.where(
            t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s)
        )
        t = np.clip(t, 0.0, 1.0)
        # Degenerate segments: a point against a segment.
        point1 = a <= tiny
        s = np.where(point1, 0.0, s)
        t = np.where(point1, np.where(e > tiny, np.clip(f / e, 0.0, 1.0), 0.0), t)
        s = np.where(~point1 & (e <= tiny), np.clip(-c / a, 0.0, 1.0), s)
    return np.linalg.norm(p1 + s[:, None] * d1 - p2 - t[:, None] * d2, axis=1)


def _segment_box_distance(
    a: np.ndarray, b: np.ndarray, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """Exact smallest distance from each segment a → b (P, 3) to the box [low, high], (P,), m;
    −inf where the segment touches or enters the box.

    Along the segment each axis's excess outside the box's slab is piecewise linear in t, with
    breaks where the segment crosses a slab face, so the squared distance is a quadratic on each
    of the (at most 7) pieces between the breaks: its smallest value on each piece is at the
    clipped vertex.
    """
    u = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        crossings = np.concatenate([(low - a) / u, (high - a) / u], axis=1)
    crossings = np.where(np.isfinite(crossings), np.clip(crossings, 0.0, 1.0), 0.0)
    breaks = np.sort(
        np.concatenate([np.zeros((len(a), 1)), np.ones((len(a), 1)), crossings], axis=1), axis=1
    )
    t0, t1 = breaks[:, :-1], breaks[:, 1:]
    middle = a[:, None, :] + (0.5 * (t0 + t1))[..., None] * u[:, None, :]
    below, above = middle < low, middle > high
    alpha = np.where(below, low - a[:, None, :], np.where(above, a[:, None, :] - high, 0.0))
    beta = np.where(below, -u[:, None, :], np.where(above, u[:, None, :], 0.0))
    quadratic = np.sum(beta * beta, axis=-1)
    linear = np.sum(alpha * beta, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(quadratic > 0.0, -linear / quadratic, t0)
    t = np.clip(vertex, t0, t1)
    excess = np.maximum(alpha + beta * t[..., None], 0.0)
    squared = np.sum(excess * excess, axis=-1).min(axis=1)
    return np.where(squared > 0.0, np.sqrt(squared), -np.inf)


def _certify_segments(
    starts: np.ndarray,
    ends: np.ndarray,
    clearance_m,
    exact,
    *,
    tolerance_m: float = CHECK_TOLERANCE_M,
) -> np.ndarray:
    """Whether each segment keeps ``exact``'s distance ≥ its clearance everywhere: (S,) bool.

    Lipschitz certificates: an interval of length δ between distances v0, v1 is clear when
    (v0 + v1 − δ)/2 ≥ c (the signed distance is 1-Lipschitz). An interval that is not is cut
    into m equal pieces, m ≈ δ / (2 (min(v0, v1) − c)) (the step sphere tracing would take,
    2 ≤ m ≤ 32, so each round is one vectorised call however close the segment grazes). A sample
    below c fails the segment, and so does an interval still uncertain once shorter than
    ``tolerance_m`` (a true minimum within tolerance/2 above c may be refused, never the reverse).
    """
    a = np.asarray(starts, dtype=float).reshape(-1, 3)
    span = np.asarray(ends, dtype=float).reshape(-1, 3) - a
    count = len(a)
    clearance = np.broadcast_to(np.asarray(clearance_m, dtype=float), (count,))
    failed = np.zeros(count, dtype=bool)
    if count == 0:
        return ~failed
    length = np.linalg.norm(span, axis=1)
    seg = np.arange(count)
    v = exact(np.vstack([a, a + span]))
    v0, v1 = v[:count], v[count:]
    failed |= (v0 < clearance) | (v1 < clearance)
    t0, t1 = np.zeros(count), np.ones(count)
    while len(seg):
        c = clearance[seg]
        delta = (t1 - t0) * length[seg]
        open_ = (v0 + v1 - delta < 2.0 * c) & ~failed[seg]
        short = open_ & (delta < tolerance_m)
        failed[seg[short]] = True
        open_ &= ~short
        seg, t0, t1, v0, v1 = seg[open_], t0[open_], t1[open_], v0[open_], v1[open_]
        if not len(seg):
            break
        margin = np.maximum(np.minimum(v0, v1) - clearance[seg], 0.5 * tolerance_m)
        pieces = np.clip(np.ceil(delta[open_] / (2.0 * margin)), 2, 32).astype(int)
        # Pieces j = 0 .. m-1 of each interval; inner samples at j = 1 .. m-1.
        owner = np.repeat(np.arange(len(seg)), pieces)
        j = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        width = (t1 - t0)[owner] / pieces[owner]
        left = t0[owner] + j * width
        inner = j > 0
        values = np.empty(len(owner))
        values[inner] = exact(a[seg[owner[inner]]] + left[inner, None] * span[seg[owner[inner]]])
        values[~inner] = v0[owner[~inner]]
        failed[seg[owner[inner][values[inner] < clearance[seg[owner[inner]]]]]] = True
        right_values = np.empty(len(owner))
        right_values[:-1] = values[1:]
        last = np.cumsum(pieces) - 1
        right_values[last] = v1
        right = np.where(np.isin(np.arange(len(owner)), last), t1[owner], left + width)
        seg, t0, t1, v0, v1 = seg[owner], left, right, values, right_values
    return ~failed


# --- the distance field -------------------------------------------------------------------------


def _grid_axes(low: np.ndarray, high: np.ndarray, resolution_m: float):
    counts = np.maximum(np.ceil((high - low) / resolution_m - 1e-9).astype(int) + 1, 2)
    spacing = (high - low) / (counts - 1)
    axes = tuple(low[i] + spacing[i] * np.arange(counts[i]) for i in range(3))
    return counts, spacing, axes


def _field_values(obstacles: _Obstacles, axes, cap_m: float) -> np.ndarray:
    """min(d, cap_m) at every grid node: each obstacle on its block of nodes within cap_m."""
    shape = tuple(len(a) for a in axes)
    low = np.array([a[0] for a in axes])
    spacing = np.array([(a[-1] - a[0]) / (len(a) - 1) for a in axes])
    values = np.full(shape, float(cap_m))
    for j in range(len(obstacles)):
        lo, hi = obstacles.low[j], obstacles.high[j]
        first = np.clip(np.ceil((lo - cap_m - low) / spacing).astype(int), 0, shape)
        stop = np.clip(np.floor((hi + cap_m - low) / spacing).astype(int) + 1, 0, shape)
        if np.any(stop <= first):
            continue
        block = tuple(slice(first[i], stop[i]) for i in range(3))
        xs = [axes[i][first[i] : stop[i]] for i in range(3)]
        excess = [np.maximum(lo[i] - xs[i], xs[i] - hi[i]) for i in range(3)]
        ex, ey, ez = excess[0][:, None, None], excess[1][None, :, None], excess[2][None, None, :]
        outside = np.sqrt(
            np.maximum(ex, 0.0) ** 2 + np.maximum(ey, 0.0) ** 2 + np.maximum(ez, 0.0) ** 2
        )
        target = values[block]
        if obstacles.aligned[j]:
            d = outside + np.minimum(np.maximum(np.maximum(ex, ey), ez), 0.0)
            np.minimum(target, d, out=target)
            continue
        near = np.nonzero(outside < cap_m)
        if near[0].size == 0:
            continue
        points = np.column_stack([xs[0][near[0]], xs[1][near[1]], xs[2][near[2]]])
        single = obstacles._single[j]
        d = np.concatenate(
            [single.distances(points[s : s + _CHUNK])[:, 0] for s in range(0, len(points), _CHUNK)]
        )
        target[near] = np.minimum(target[near], d)
    return values


def _map_digest(obstacle_map: ObstacleMap) -> str:
    """A content hash of the obstacles (kind, pose, size, hull): equal maps hash equal."""
    digest = hashlib.sha256(f"route-v{CACHE_VERSION}".encode())
    for o in obstacle_map.obstacles:
        digest.update(f"{o.name}|{o.kind}|".encode())
        for array in (o.position_m, o.rotation, o.size_m, o.hull_halfspaces, o.hull_triangles):
            if array is not None:
                digest.update(np.ascontiguousarray(array, dtype=float).tobytes())
    return digest.hexdigest()


class DistanceField:
    """``min(d, cap_m)`` on a regular grid over a box, with exact queries and Lipschitz bounds.

    low_m, high_m: (3,) the box corners (nodes lie on its faces). spacing_m: (3,) node spacing,
    each ≤ the resolution asked. values: (nx, ny, nz) array, m. digest: cache key.
    """

    def __init__(
        self,
        obstacle_map: ObstacleMap,
        low_m: np.ndarray,
        high_m: np.ndarray,
        resolution_m: float = RESOLUTION_M,
        cap_m: float = FIELD_CAP_M,
        values: np.ndarray | None = None,
        digest: str | None = None,
    ) -> None:
        low, high = np.asarray(low_m, dtype=float), np.asarray(high_m, dtype=float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(np.isfinite([*low, *high])):
            raise RouteError("the route box needs finite (3,) corners")
        if np.any(high <= low):
            raise RouteError(f"route box min {low.tolist()} is not below max {high.tolist()}")
        if not (np.isfinite(resolution_m) and resolution_m > 0.0):
            raise RouteError(f"resolution_m must be > 0, got {resolution_m}")
        if not (np.isfinite(cap_m) and cap_m > 0.0):
            raise RouteError(f"cap_m must be > 0, got {cap_m}")
        started = time.perf_counter()
        self.map = obstacle_map
        self.obstacles = _Obstacles(obstacle_map)
        self.low_m, self.high_m = low, high
        self.resolution_m, self.cap_m = float(resolution_m), float(cap_m)
        counts, self.spacing_m, self.axes = _grid_axes(low, high, resolution_m)
        self.shape = tuple(int(n) for n in counts)
        self.digest = digest or field_digest(obstacle_map, low, high, resolution_m, cap_m)
        if values is None:
            values = _field_values(self.obstacles, self.axes, self.cap_m)
        elif values.shape != self.shape:
            raise RouteError(f"field values of shape {values.shape}, expected {self.shape}")
        self.values = values
        self.values.flags.writeable = False
        self.build_s = time.perf_counter() - started

    @property
    def node_count(self) -> int:
        return int(np.prod(self.shape))

    def node_points(self, flat: np.ndarray) -> np.ndarray:
        """World coordinates of nodes given by flat (C-order) index, (M, 3), m."""
        ix, iy, iz = np.unravel_index(np.asarray(flat), self.shape)
        return np.column_stack([self.axes[0][ix], self.axes[1][iy], self.axes[2][iz]])

    def exact(self, points_m: np.ndarray, radius_m: float) -> np.ndarray:
        """Signed distances (M,), exact below ``radius_m`` (lower bounds above), m."""
        return self.obstacles.distances(points_m, radius_m)

    def inside(self, points_m: np.ndarray) -> np.ndarray:
        """Whether each point (M, 3) lies in the route box (1e-9 m slack), (M,) bool."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        return np.all((points >= self.low_m - 1e-9) & (points <= self.high_m + 1e-9), axis=1)

    def segments_clear(
        self, starts: np.ndarray, ends: np.ndarray, clearance_m, tolerance_m: float
    ) -> np.ndarray:
        """Whether each segment keeps its clearance from every obstacle (exact), (S,) bool."""
        return self.obstacles.segments_clear(starts, ends, clearance_m, tolerance_m)


def field_digest(obstacle_map, low_m, high_m, resolution_m, cap_m) -> str:
    """The cache key of a field: obstacles, box, resolution and cap."""
    digest = hashlib.sha256(_map_digest(obstacle_map).encode())
    digest.update(np.asarray([*low_m, *high_m, resolution_m, cap_m], dtype=float).tobytes())
    return digest.hexdigest()[:24]


# --- the compiled search ------------------------------------------------------------------------

KERNEL_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
KERNEL_SOURCE = r"""
#include <math.h>
#include <stdint.h>

/* The route graph's search: nodes of an (nx, ny, nz) grid in C order, bit k of bits[u] set when
   the edge u -> u + offsets[k] is clear (offsets and lengths: the 26 neighbour steps). */

/* Components: labels[u] is -1 for a blocked node, -2 for a free one on entry; free nodes get
   0, 1, ... in flat order of each component's first node. Returns the number of components. */
long route_components(long n, const uint32_t *bits, const long *offsets, int32_t *labels,
                      int32_t *queue)
{
    long count = 0;
    for (long root = 0; root < n; root++) {
        if (labels[root] != -2) continue;
        long head = 0, tail = 0;
        labels[root] = (int32_t)count;
        queue[tail++] = (int32_t)root;
        while (head < tail) {
            long u = queue[head++];
            uint32_t b = bits[u];
            while (b) {
                int k = __builtin_ctz(b);
                b &= b - 1;
                long v = u + offsets[k];
                if (labels[v] == -2) {
                    labels[v] = (int32_t)count;
                    queue[tail++] = (int32_t)v;
                }
            }
        }
        count++;
    }
    return count;
}

/* The heuristic: kappa times the octile norm of the offset to the target (the length of the
   shortest 26-neighbour path on an isotropic grid; kappa <= 1 scales it below every edge's
   length, so it is admissible and consistent on the real grid). */
static double octile(double dx, double dy, double dz)
{
    double a = fabs(dx), b = fabs(dy), c = fabs(dz), t;
    if (a < b) { t = a; a = b; b = t; }
    if (b < c) { t = b; b = c; c = t; }
    if (a < b) { t = a; a = b; b = t; }
    return (a - b) + sqrt(2.0) * (b - c) + sqrt(3.0) * c;
}

static double heuristic(long u, long ny, long nz, const double *origin, const double *spacing,
                        const double *target)
{
    long ix = u / (ny * nz), rest = u % (ny * nz);
    long iy = rest / nz, iz = rest % nz;
    double dx = origin[0] + (double)ix * spacing[0] - target[0];
    double dy = origin[1] + (double)iy * spacing[1] - target[1];
    double dz = origin[2] + (double)iz * spacing[2] - target[2];
    return target[3] * octile(dx, dy, dz);
}

/* Heap order: by f, then by h (the node nearer the goal first), then by node index (the Python
   fallback pops in the same order). */
static int before(const double *f, const double *h, int32_t a, int32_t b)
{
    if (f[a] != f[b]) return f[a] < f[b];
    if (h[a] != h[b]) return h[a] < h[b];
    return a < b;
}

static void sift_up(int32_t *heap, int32_t *pos, const double *f, const double *h, long i)
{
    int32_t node = heap[i];
    while (i > 0) {
        long parent = (i - 1) / 2;
        if (!before(f, h, node, heap[parent])) break;
        heap[i] = heap[parent];
        pos[heap[i]] = (int32_t)i;
        i = parent;
    }
    heap[i] = node;
    pos[node] = (int32_t)i;
}

static void sift_down(int32_t *heap, int32_t *pos, const double *f, const double *h, long size,
                      long i)
{
    int32_t node = heap[i];
    for (;;) {
        long child = 2 * i + 1;
        if (child >= size) break;
        if (child + 1 < size && before(f, h, heap[child + 1], heap[child])) child++;
        if (!before(f, h, heap[child], node)) break;
        heap[i] = heap[child];
        pos[heap[i]] = (int32_t)i;
        i = child;
    }
    heap[i] = node;
    pos[node] = (int32_t)i;
}

/* A* from the sources (nodes with start costs) to a virtual goal reached from each goal node at
   its goal cost; target = {x, y, z, kappa} for the heuristic. state (zeroed by the caller):
   1 open, 2 closed, +4 goal node. Writes the node path (goal end first) to `path` and
   result = {cost, expanded}; returns the path's node count, 0 when the goal is unreachable. */
long route_astar(long ny, long nz, const uint32_t *bits, const long *offsets,
                 const double *lengths, const double *origin, const double *spacing,
                 long nsrc, const long *src, const double *src_cost,
                 long ngoal, const long *goal, const double *goal_cost, const double *target,
                 double *g, double *f, double *h, int32_t *parent, uint8_t *state,
                 int32_t *heap, int32_t *pos, int32_t *path, double *result)
{
    long size = 0, expanded = 0, best_node = -1;
    double best = INFINITY;
    for (long i = 0; i < ngoal; i++) state[goal[i]] |= 4;
    for (long i = 0; i < nsrc; i++) {
        long u = src[i];
        int seen = state[u] & 3;
        if (seen && src_cost[i] >= g[u]) continue;
        g[u] = src_cost[i];
        parent[u] = -1;
        h[u] = heuristic(u, ny, nz, origin, spacing, target);
        f[u] = g[u] + h[u];
        if (!seen) {
            state[u] |= 1;
            heap[size] = (int32_t)u;
            sift_up(heap, pos, f, h, size);
            size++;
        } else {
            sift_up(heap, pos, f, h, pos[u]);
        }
    }
    while (size > 0) {
        long u = heap[0];
        if (f[u] >= best) break;
        size--;
        if (size > 0) {
            heap[0] = heap[size];
            pos[heap[0]] = 0;
            sift_down(heap, pos, f, h, size, 0);
        }
        state[u] = (uint8_t)((state[u] & 4) | 2);
        expanded++;
        if (state[u] & 4) {
            for (long i = 0; i < ngoal; i++) {
                if (goal[i] == u && g[u] + goal_cost[i] < best) {
                    best = g[u] + goal_cost[i];
                    best_node = u;
                }
            }
        }
        uint32_t b = bits[u];
        while (b) {
            int k = __builtin_ctz(b);
            b &= b - 1;
            long v = u + offsets[k];
            int seen = state[v] & 3;
            if (seen == 2) continue;
            double candidate = g[u] + lengths[k];
            if (seen == 0) {
                g[v] = candidate;
                parent[v] = (int32_t)u;
                h[v] = heuristic(v, ny, nz, origin, spacing, target);
                f[v] = candidate + h[v];
                state[v] |= 1;
                heap[size] = (int32_t)v;
                sift_up(heap, pos, f, h, size);
                size++;
            } else if (candidate < g[v]) {
                g[v] = candidate;
                parent[v] = (int32_t)u;
                f[v] = candidate + h[v];
                sift_up(heap, pos, f, h, pos[v]);
            }
        }
    }
    result[0] = best;
    result[1] = (double)expanded;
    long count = 0;
    for (long u = best_node; u >= 0; u = parent[u]) path[count++] = (int32_t)u;
    return count;
}
"""

_P = ctypes.c_void_p
_L = ctypes.c_long
_COMPONENTS = native.Kernel(
    "route_graph", KERNEL_SOURCE, KERNEL_FLAGS, "geometry",
    symbol="route_components", argtypes=[_L, _P, _P, _P, _P], restype=_L,
    switch="LIGHTCREW_ROUTE_KERNEL", fallback="route search in Python (slower)", logger=LOGGER,
)  # fmt: skip
_ASTAR = native.Kernel(
    "route_graph", KERNEL_SOURCE, KERNEL_FLAGS, "geometry",
    symbol="route_astar", argtypes=[_L, _L, *[_P] * 5, _L, _P, _P, _L, *[_P] * 12], restype=_L,
    switch="LIGHTCREW_ROUTE_KERNEL", fallback="route search in Python (slower)", logger=LOGGER,
)  # fmt: skip


def search_kernel_ready() -> bool:
    """Build (or load) the compiled search now; False when the Python fallback will run."""
    return _COMPONENTS() is not None and _ASTAR() is not None


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


def _components_python(bits: np.ndarray, offsets: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Fallback of ``route_components`` (same numbering) with scipy.sparse.csgraph."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(bits)
    rows, cols = [], []
    for k in range(13, 26):
        u = np.flatnonzero(bits & np.uint32(1 << k))
        rows.append(u)
        cols.append(u + offsets[k])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    _, raw = connected_components(graph, directed=False)
    labels = np.full(n, -1, dtype=np.int32)
    free_nodes = np.flatnonzero(free)
    if free_nodes.size:
        raw_free = raw[free_nodes]
        _, first = np.unique(raw_free, return_index=True)  # first node of each component
        order = np.argsort(free_nodes[first], kind="stable")
        rank = np.empty(len(order), dtype=np.int32)
        rank[order] = np.arange(len(order), dtype=np.int32)
        lookup = np.full(raw.max() + 1, -1, dtype=np.int32)
        lookup[np.unique(raw_free)] = rank
        labels[free_nodes] = lookup[raw_free]
    return labels


_SQRT2, _SQRT3 = math.sqrt(2.0), math.sqrt(3.0)


def _octile(dx: float, dy: float, dz: float) -> float:
    """The kernel's ``octile``, the same operations in the same order."""
    a, b, c = abs(dx), abs(dy), abs(dz)
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return (a - b) + _SQRT2 * (b - c) + _SQRT3 * c


def _astar_python(graph, sources, source_costs, goals, goal_costs, target):
    """Fallback of ``route_astar``: the same expansions in the same order (heap by (f, h,
    node)), so it returns the same path."""
    ny, nz = graph.field.shape[1], graph.field.shape[2]
    ox, oy, oz = (float(v) for v in graph.field.low_m)
    sx, sy, sz = (float(v) for v in graph.field.spacing_m)
    tx, ty, tz, kappa = (float(v) for v in target)
    offsets = [int(o) for o in graph.offsets]
    lengths = [float(v) for v in graph.lengths]
    bits = graph.bits

    def heuristic(u: int) -> float:
        ix, rest = divmod(u, ny * nz)
        iy, iz = divmod(rest, nz)
        dx = ox + float(ix) * sx - tx
        dy = oy + float(iy) * sy - ty
        dz = oz + float(iz) * sz - tz
        return kappa * _octile(dx, dy, dz)

    goal_cost: dict[int, float] = {}
    for u, c in zip(goals, goal_costs, strict=True):
        goal_cost[int(u)] = min(goal_cost.get(int(u), math.inf), float(c))
    g: dict[int, float] = {}
    f: dict[int, float] = {}
    h: dict[int, float] = {}
    parent: dict[int, int] = {}
    closed: set[int] = set()
    heap: list[tuple[float, float, int]] = []
    for u, c in zip(sources, source_costs, strict=True):
        u, c = int(u), float(c)
        if u in g and c >= g[u]:
            continue
        g[u], parent[u] = c, -1
        h[u] = heuristic(u)
        f[u] = c + h[u]
        heapq.heappush(heap, (f[u], h[u], u))
    best, best_node, expanded = math.inf, -1, 0
    while heap:
        fu, _, u = heap[0]
        if u in closed or fu != f[u]:
            heapq.heappop(heap)
            continue
        if fu >= best:
            break
        heapq.heappop(heap)
        closed.add(u)
        expanded += 1
        if u in goal_cost and g[u] + goal_cost[u] < best:
            best, best_node = g[u] + goal_cost[u], u
        b = int(bits[u])
        while b:
            k = (b & -b).bit_length() - 1
            b &= b - 1
            v = u + offsets[k]
            if v in closed:
                continue
            candidate = g[u] + lengths[k]
            if v not in g or candidate < g[v]:
                g[v], parent[v] = candidate, u
                if v not in h:
                    h[v] = heuristic(v)
                f[v] = candidate + h[v]
                heapq.heappush(heap, (f[v], h[v], v))
    path = []
    u = best_node
    while u >= 0:
        path.append(u)
        u = parent[u]
    return np.array(path, dtype=np.int64), best, expanded


# --- the graph ----------------------------------------------------------------------------------


class RouteGraph:
    """The free space of a distance field at one clearance, as a graph with exact edges.

    Build it with :func:`route_graph` or :func:`scene_route_graph` (cached), or directly from a
    :class:`DistanceField`. ``clearance_m``: the smallest distance every node, edge and returned
    segment keeps from every obstacle (a body origin's, e.g. the MPC's r_s or r_a), m.
    """

    def __init__(
        self,
        field: DistanceField,
        clearance_m: float,
        tolerance_m: float = CHECK_TOLERANCE_M,
        bits: np.ndarray | None = None,
    ) -> None:
        if not (np.isfinite(clearance_m) and clearance_m >= 0.0):
            raise RouteError(f"clearance_m must be finite and ≥ 0, got {clearance_m}")
        longest = float(np.linalg.norm(field.spacing_m))
        if clearance_m > field.cap_m - longest:
            raise RouteError(
                f"clearance {clearance_m:.3f} m is above what the field resolves "
                f"(cap {field.cap_m:.2f} m less the longest edge {longest:.3f} m): "
                "build the field with a larger cap_m"
            )
        started = time.perf_counter()
        self.field, self.clearance_m, self.tolerance_m = field, float(clearance_m), tolerance_m
        ny, nz = field.shape[1], field.shape[2]
        self.offsets = (DIRECTIONS @ np.array([ny * nz, nz, 1])).astype(np.int64)
        self.lengths = np.linalg.norm(DIRECTIONS * field.spacing_m, axis=1)
        # The heuristic's scale: the octile norm times kappa stays below every edge's length.
        steps = DIRECTIONS * field.spacing_m
        self.kappa = float(min(1.0, *(self.lengths / [_octile(*step) for step in steps])))
        values = field.values
        self.free = values >= self.clearance_m
        self.edges_checked = 0
        if bits is None:
            bits = self._edge_bits()
        self.bits = np.ascontiguousarray(bits, dtype=np.uint32).ravel()
        self.labels = self._components()
        self.component_count = int(self.labels.max(initial=-1)) + 1
        self._workspace: tuple[np.ndarray, ...] | None = None
        self._lock = threading.Lock()
        self.build_s = time.perf_counter() - started

    # -- build --

    def _edge_bits(self) -> np.ndarray:
        field, c = self.field, self.clearance_m
        values, free, shape = field.values, self.free, field.shape
        bits = np.zeros(shape, dtype=np.uint32)
        pending_a, pending_k = [], []
        for k in range(13, 26):
            step = DIRECTIONS[k]
            here = tuple(slice(max(0, -s), shape[i] - max(0, s)) for i, s in enumerate(step))
            there = tuple(slice(max(0, s), shape[i] - max(0, -s)) for i, s in enumerate(step))
            both = free[here] & free[there]
            certified = both & (values[here] + values[there] - self.lengths[k] >= 2.0 * c)
            bits[here] |= certified.astype(np.uint32) << np.uint32(k)
            bits[there] |= certified.astype(np.uint32) << np.uint32(25 - k)
            uncertain = np.nonzero(both & ~certified)
            if uncertain[0].size:
                corner = np.array([sl.start for sl in here])
                index = np.column_stack(uncertain) + corner
                pending_a.append(np.ravel_multi_index(index.T, shape))
                pending_k.append(np.full(len(index), k))
        if pending_a:
            a = np.concatenate(pending_a)
            k = np.concatenate(pending_k)
            b = a + self.offsets[k]
            clear = field.segments_clear(
                field.node_points(a), field.node_points(b), c, self.tolerance_m
            )
            self.edges_checked = len(a)
            flat_bits = bits.reshape(-1)
            np.bitwise_or.at(flat_bits, a[clear], (np.uint32(1) << k[clear].astype(np.uint32)))
            np.bitwise_or.at(
                flat_bits, b[clear], (np.uint32(1) << (25 - k[clear]).astype(np.uint32))
            )
        return bits

    def _components(self) -> np.ndarray:
        free = self.free.ravel()
        kernel = _COMPONENTS()
        if kernel is None:
            return _components_python(self.bits, self.offsets, free)
        labels = np.where(free, -2, -1).astype(np.int32)
        queue = np.empty(len(labels), dtype=np.int32)
        offsets = np.ascontiguousarray(self.offsets, dtype=np.int64)
        kernel(len(labels), _ptr(self.bits), _ptr(offsets), _ptr(labels), _ptr(queue))
        return labels

    # -- queries --

    @property
    def node_count(self) -> int:
        return self.field.node_count

    @property
    def free_count(self) -> int:
        return int(np.count_nonzero(self.free))

    def distance(self, points_m: np.ndarray) -> np.ndarray:
        """Exact signed distance of each point (M, 3) to the nearest obstacle (below the
        field's cap; a lower bound above it), (M,), m."""
        return self.field.exact(points_m, self.field.cap_m)

    def is_free(self, points_m: np.ndarray, clearance_m: float | None = None) -> np.ndarray:
        """Whether each point (M, 3) lies in the route box at ≥ the clearance, (M,) bool."""
        c = self.clearance_m if clearance_m is None else float(clearance_m)
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        return self.field.inside(points) & (self.field.exact(points, c + 1.0) >= c)

    def line_is_clear(
        self, a_m: np.ndarray, b_m: np.ndarray, clearance_m: float | None = None
    ) -> bool:
        """Whether the segment a → b keeps at least the clearance (default: the graph's) from
        every obstacle (exact, conservative by ≤ tolerance/2). The route box is not checked."""
        c = self.clearance_m if clearance_m is None else float(clearance_m)
        a = np.asarray(a_m, dtype=float).reshape(1, 3)
        b = np.asarray(b_m, dtype=float).reshape(1, 3)
        return bool(self.field.segments_clear(a, b, c, tolerance_m=self.tolerance_m)[0])

    def lines_are_clear(self, a_m: np.ndarray, b_m: np.ndarray, clearance_m=None) -> np.ndarray:
        """:meth:`line_is_clear` for (S, 3) segment ends, one call, (S,) bool."""
        c = self.clearance_m if clearance_m is None else clearance_m
        return self.field.segments_clear(a_m, b_m, c, tolerance_m=self.tolerance_m)

    def _end_clearance(self, role: str, point: np.ndarray, relax: bool) -> float:
        """The clearance the legs at this end keep; PointNotFreeError when the end is not free."""
        inside = bool(self.field.inside(point)[0])
        distance = float(self.field.exact(point, self.clearance_m + 1.0)[0])
        c = self.clearance_m
        if inside and distance >= c:
            return c
        if inside and relax and distance > self.tolerance_m:
            return distance - self.tolerance_m
        nearest = self.field.obstacles.nearest_names(point, 0.0)
        raise PointNotFreeError(
            role, point[0], distance, c, inside, nearest[0] if nearest else "no obstacle"
        )

    def _attach(self, point: np.ndarray, leg_clearance: float) -> tuple[np.ndarray, np.ndarray]:
        """Free nodes near ``point`` that it sees with ``leg_clearance``, and their distances."""
        field = self.field
        spacing = field.spacing_m
        centre = (point[0] - field.low_m) / spacing
        flat_free = self.free.ravel()
        seen = np.zeros(0, dtype=np.int64)  # nodes a smaller radius already tried
        for radius_cells in _ATTACH_RADII_CELLS:
            first = np.clip(np.floor(centre - radius_cells).astype(int), 0, None)
            stop = np.minimum(np.ceil(centre + radius_cells).astype(int) + 1, field.shape)
            if np.any(stop <= first):
                continue
            grids = np.meshgrid(*(np.arange(first[i], stop[i]) for i in range(3)), indexing="ij")
            index = np.column_stack([g.ravel() for g in grids])
            flat = np.ravel_multi_index(index.T, field.shape)
            keep = flat_free[flat] & ~np.isin(flat, seen)
            index, flat = index[keep], flat[keep]
            if not flat.size:
                continue
            nodes = field.low_m + index * spacing
            gap = np.linalg.norm(nodes - point[0], axis=1)
            inside = gap <= radius_cells * float(spacing.max())
            nodes, flat, gap = nodes[inside], flat[inside], gap[inside]
            order = np.lexsort((flat, gap))[:_ATTACH_CANDIDATES]
            nodes, flat, gap = nodes[order], flat[order], gap[order]
            seen = np.concatenate([seen, flat])
            clear = field.segments_clear(
                np.repeat(point, len(nodes), axis=0), nodes, leg_clearance,
                tolerance_m=self.tolerance_m,
            )  # fmt: skip
            if clear.any():
                return flat[clear], gap[clear]
        return np.zeros(0, dtype=np.int64), np.zeros(0)

    def _search(self, sources, source_costs, goals, goal_costs, target):
        kernel = _ASTAR()
        if kernel is None:
            return _astar_python(self, sources, source_costs, goals, goal_costs, target)
        with self._lock:
            return self._search_compiled(kernel, sources, source_costs, goals, goal_costs, target)

    def _search_compiled(self, kernel, sources, source_costs, goals, goal_costs, target):
        n = self.node_count
        if self._workspace is None:  # kept: fresh pages cost more than the search itself
            self._workspace = (
                np.empty(n), np.empty(n), np.empty(n),
                *(np.empty(n, dtype=np.int32) for _ in range(4)), np.zeros(n, dtype=np.uint8),
            )  # fmt: skip
        g, f, h, parent, heap, pos, path, state = self._workspace
        state.fill(0)
        src = np.ascontiguousarray(sources, dtype=np.int64)
        src_cost = np.ascontiguousarray(source_costs, dtype=float)
        dst = np.ascontiguousarray(goals, dtype=np.int64)
        dst_cost = np.ascontiguousarray(goal_costs, dtype=float)
        offsets = np.ascontiguousarray(self.offsets, dtype=np.int64)
        lengths = np.ascontiguousarray(self.lengths, dtype=float)
        origin = np.ascontiguousarray(self.field.low_m, dtype=float)
        spacing = np.ascontiguousarray(self.field.spacing_m, dtype=float)
        goal_point = np.ascontiguousarray(target, dtype=float)
        result = np.zeros(2)
        count = kernel(
            self.field.shape[1], self.field.shape[2], _ptr(self.bits), _ptr(offsets),
            _ptr(lengths), _ptr(origin), _ptr(spacing), len(src), _ptr(src), _ptr(src_cost),
            len(dst), _ptr(dst), _ptr(dst_cost), _ptr(goal_point), _ptr(g), _ptr(f), _ptr(h),
            _ptr(parent), _ptr(state), _ptr(heap), _ptr(pos), _ptr(path), _ptr(result),
        )  # fmt: skip
        return path[:count].astype(np.int64), float(result[0]), int(result[1])

    def release_workspace(self) -> None:
        """Free the search's work arrays (about 41 bytes per node; rebuilt by the next route)."""
        with self._lock:
            self._workspace = None

    def connected(self, a_m: np.ndarray, b_m: np.ndarray) -> bool:
        """Whether a route joins the two points (both free, or PointNotFreeError)."""
        a = _as_point(a_m, "start")
        b = _as_point(b_m, "goal")
        self._end_clearance("start", a, False)
        self._end_clearance("goal", b, False)
        if self.line_is_clear(a[0], b[0]):
            return True
        start_nodes, _ = self._attach(a, self.clearance_m)
        goal_nodes, _ = self._attach(b, self.clearance_m)
        common = np.intersect1d(self.labels[start_nodes], self.labels[goal_nodes])
        return bool(common.size)

    def route(self, start_m: np.ndarray, goal_m: np.ndarray, *, relax_ends: bool = False):
        """The shortcut A* route from start to goal, a :class:`Route`; None when unreachable.

        Both ends must lie in the route box at ≥ the clearance (else PointNotFreeError), unless
        ``relax_ends``: then an end inside the margin (closer than the clearance, not touching)
        is accepted and its leg keeps that end's own distance less the tolerance — a UAV already
        inside the margin is never led closer. Every other segment keeps the full clearance.
        """
        started = time.perf_counter()
        start = _as_point(start_m, "start")
        goal = _as_point(goal_m, "goal")
        c = self.clearance_m
        c_start = self._end_clearance("start", start, relax_ends)
        c_goal = self._end_clearance("goal", goal, relax_ends)
        if self.field.segments_clear(
            start, goal, min(c_start, c_goal), tolerance_m=self.tolerance_m
        )[0]:
            points = np.vstack([start, goal])
            return Route(points, c, _length(points), 0, 0, time.perf_counter() - started)
        grid = self._grid_path(start, goal, c_start, c_goal)
        if grid is None:
            return None
        path, expanded = grid
        points = self._shortcut(path)
        return Route(
            points, c, _length(points), len(path) - 2, expanded, time.perf_counter() - started
        )

    def _grid_path(self, start, goal, c_start=None, c_goal=None):
        """A* between two (1, 3) points: ((K, 3) polyline start, nodes..., goal; nodes
        expanded), or None when no graph path joins them; the legs to the graph keep
        ``c_start`` / ``c_goal`` (default: the clearance)."""
        c_start = self.clearance_m if c_start is None else c_start
        c_goal = self.clearance_m if c_goal is None else c_goal
        start_nodes, start_costs = self._attach(start, c_start)
        goal_nodes, _ = self._attach(goal, c_goal)
        if not start_nodes.size or not goal_nodes.size:
            return None
        common = np.intersect1d(self.labels[start_nodes], self.labels[goal_nodes])
        if not common.size:
            return None
        keep_s = np.isin(self.labels[start_nodes], common)
        goal_nodes = goal_nodes[np.isin(self.labels[goal_nodes], common)]
        target = np.array([*goal[0], self.kappa])
        # The virtual goal's legs cost what the heuristic says (kappa times the octile norm),
        # so the heuristic stays consistent; the legs themselves are straight segments.
        legs = self.field.node_points(goal_nodes) - goal[0]
        goal_costs = np.array([self.kappa * _octile(*leg) for leg in legs])
        path, _, expanded = self._search(
            start_nodes[keep_s], start_costs[keep_s], goal_nodes, goal_costs, target
        )
        if not path.size:
            return None
        return np.vstack([start, self.field.node_points(path[::-1]), goal]), expanded

    def _shortcut(self, points: np.ndarray) -> np.ndarray:
        """Greedy shortcutting: from each kept vertex, the farthest later vertex it sees with
        the full clearance; the next vertex otherwise (a graph edge or an attachment leg)."""
        kept = [0]
        last = len(points) - 1
        i = 0
        while i < last:
            candidates = np.arange(i + 2, last + 1)
            j = i + 1
            if candidates.size:
                clear = self.lines_are_clear(
                    np.repeat(points[i : i + 1], len(candidates), axis=0), points[candidates]
                )
                if clear.any():
                    j = int(candidates[np.flatnonzero(clear)[-1]])
            kept.append(j)
            i = j
        return points[kept]

    def intermediate_reference(
        self, position_m: np.ndarray, goal_m: np.ndarray, lookahead_m: float
    ) -> np.ndarray | None:
        """The point ``lookahead_m`` along the route from ``position_m`` to ``goal_m`` (the goal
        when it is nearer), (3,): a reachable intermediate reference for an MPC whose straight
        line to its goal is blocked. Ends inside the margin are accepted (``relax_ends``).
        None when the goal is unreachable."""
        route = self.route(position_m, goal_m, relax_ends=True)
        return None if route is None else route.point_at(lookahead_m)

    def passage_clearance(
        self,
        a_m: np.ndarray,
        b_m: np.ndarray,
        *,
        low_m: float = 0.05,
        high_m: float | None = None,
        tolerance_m: float = 0.01,
        _probes: dict[float, RouteGraph] | None = None,
    ) -> Passage | None:
        """The widest clearance at which a and b stay connected, by bisection on the graph's
        clearance in [low_m, high_m] to ``tolerance_m`` (each probe a graph on this field, not
        cached: about one graph build per halving); None when they are not connected even at
        ``low_m``. ``high_m`` defaults to the largest clearance the field resolves; the ends'
        own distances cap it (``limited_by`` says which bound was met). The narrow place is where
        the route at that clearance leaves the region a reaches at the next wider probe."""
        a = _as_point(a_m, "start")
        b = _as_point(b_m, "goal")
        field = self.field
        probes = {} if _probes is None else _probes
        probes.setdefault(self.clearance_m, self)
        top = field.cap_m - float(np.linalg.norm(field.spacing_m)) - 1e-9
        ends = float(np.min(field.exact(np.vstack([a, b]), field.cap_m)))
        high = min(top if high_m is None else float(high_m), ends, top)
        if not (field.inside(a)[0] and field.inside(b)[0]) or high < low_m:
            return None

        def probe(c: float) -> RouteGraph:
            if c not in probes:
                probes[c] = RouteGraph(field, c, self.tolerance_m)
            return probes[c]

        def joined(c: float) -> bool:
            try:
                return probe(c).connected(a[0], b[0])
            except PointNotFreeError:
                return False

        lo, hi = low_m, high
        if low_m <= self.clearance_m <= high:  # this graph is a free first probe
            if joined(self.clearance_m):
                lo = self.clearance_m
            else:
                hi = self.clearance_m
        if hi == high and joined(high):
            lo, hi, limited_by = high, None, ("ends" if high == ends else "limit")
        else:
            limited_by = "passage"
            if lo == low_m and not joined(low_m):
                return None
            while hi - lo > tolerance_m:
                mid = 0.5 * (lo + hi)
                if joined(mid):
                    lo = mid
                else:
                    hi = mid
        if limited_by != "passage":  # the end nearer an obstacle
            bottleneck = a[0] if field.exact(a, field.cap_m)[0] <= ends + 1e-12 else b[0]
        else:
            path = probe(lo)._grid_path(a, b)
            wider = probe(hi)
            bottleneck = a[0] if path is None else self._narrow_place(path[0], wider, a, b)
        obstacles, width = self._opening(bottleneck)
        return Passage(
            a[0], b[0], lo, limited_by, bottleneck, obstacles, width,
            float(np.max(field.spacing_m)), tolerance_m,
        )  # fmt: skip

    def _narrow_place(
        self, path: np.ndarray, wider: RouteGraph | None, a: np.ndarray, b: np.ndarray
    ) -> np.ndarray:
        """Where a grid path (start, nodes..., goal) passes the narrow place: on the stretch
        from the last node in a region the start reaches at the wider clearance to the first
        after it in one the goal reaches (the whole path without a wider probe), the point
        closest to an obstacle."""
        field = self.field
        first, last = 0, len(path) - 1
        if wider is not None and len(path) > 2:
            index = np.round((path[1:-1] - field.low_m) / field.spacing_m).astype(int)
            labels = wider.labels[np.ravel_multi_index(index.T, field.shape)]
            reach_a = wider.labels[wider._attach(a, wider.clearance_m)[0]]
            reach_b = wider.labels[wider._attach(b, wider.clearance_m)[0]]
            in_a = np.flatnonzero(np.isin(labels, reach_a))
            if in_a.size:
                first = int(in_a[-1]) + 1  # node k is path[k + 1]
            in_b = np.flatnonzero(np.isin(labels, reach_b) & (np.arange(len(labels)) >= first - 1))
            if in_b.size:
                last = int(in_b[0]) + 1
        samples = _samples(path[first : last + 1], float(np.min(field.spacing_m)) / 4.0)
        return samples[int(np.argmin(field.exact(samples, field.cap_m)))]

    def _opening(self, point: np.ndarray) -> tuple[tuple[str, ...], float | None]:
        """The obstacles framing a narrow place and its width through ``point``: the nearest
        obstacle and the nearest one on the other side (gradients more than 90° apart);
        width = the sum of their distances (None when there is no other side)."""
        field = self.field
        if not len(field.obstacles):
            return (), None
        distances = field.map.distances(point.reshape(1, 3))[0]
        order = np.argsort(distances, kind="stable")[:8]
        normals = []
        for j in order:
            _, gradient = ObstacleMap([field.map.obstacles[j]]).signed_distance_and_gradient(
                point.reshape(1, 3)
            )
            normals.append(gradient[0])
        nearest = int(order[0])
        for k in range(1, len(order)):
            if float(normals[k] @ normals[0]) < 0.0:
                other = int(order[k])
                width = float(distances[nearest] + distances[other])
                return (field.obstacles.names[nearest], field.obstacles.names[other]), width
        return (field.obstacles.names[nearest],), None

    def narrowest_passages(
        self, points_m: np.ndarray, *, low_m: float = 0.05, tolerance_m: float = 0.01
    ) -> tuple[Passage | None, ...]:
        """:meth:`passage_clearance` between each pair of consecutive points (e.g. a mission's
        waypoints), for validate's warnings: one entry per leg, None where the leg is cut at
        ``low_m``. The legs share their probe graphs."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        probes: dict[float, RouteGraph] = {}
        return tuple(
            self.passage_clearance(
                points[i], points[i + 1], low_m=low_m, tolerance_m=tolerance_m, _probes=probes
            )
            for i in range(len(points) - 1)
        )


def _as_point(point_m, role: str) -> np.ndarray:
    point = np.asarray(point_m, dtype=float)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise RouteError(f"{role} must be a finite (3,) point, got {point_m!r}")
    return point.reshape(1, 3)


def _length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _samples(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points along a polyline at most ``spacing_m`` apart, ends included."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing_m))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


# --- module-level helpers and caches ------------------------------------------------------------

_FIELDS: OrderedDict[str, DistanceField] = OrderedDict()
_GRAPHS: OrderedDict[tuple[str, float, float], RouteGraph] = OrderedDict()
_MAP_OBSTACLES: OrderedDict[int, tuple[_Obstacles, ObstacleMap]] = OrderedDict()


def line_is_clear(
    obstacle_map: ObstacleMap,
    a_m: np.ndarray,
    b_m: np.ndarray,
    clearance_m: float,
    tolerance_m: float = CHECK_TOLERANCE_M,
) -> bool:
    """Whether the segment a → b keeps ≥ ``clearance_m`` from every obstacle of the map (exact,
    conservative by ≤ tolerance/2; no grid needed: a RouteGraph's own method is faster)."""
    key = id(obstacle_map)
    if key not in _MAP_OBSTACLES or _MAP_OBSTACLES[key][1] is not obstacle_map:
        _MAP_OBSTACLES[key] = (_Obstacles(obstacle_map), obstacle_map)
        while len(_MAP_OBSTACLES) > MEMORY_CACHE_FIELDS:
            _MAP_OBSTACLES.popitem(last=False)
    _MAP_OBSTACLES.move_to_end(key)
    a = _as_point(a_m, "a")
    b = _as_point(b_m, "b")
    return bool(_MAP_OBSTACLES[key][0].segments_clear(a, b, float(clearance_m), tolerance_m)[0])


def cache_folder() -> Path:
    """Where fields and graphs are kept on disk: ``$LIGHTCREW_CACHE_DIR`` or
    ``~/.cache/lightcrew/route``."""
    return native.cache_dir(CACHE_SUBFOLDER)


def _disk_load(name: str) -> dict[str, np.ndarray] | None:
    try:
        path = cache_folder() / name
        if not path.exists():
            return None
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, KeyError) as error:  # no folder, or a damaged file: rebuild
        LOGGER.warning("route cache %s unreadable (%s); rebuilding", name, error)
        return None


def _disk_save(name: str, **arrays: np.ndarray) -> None:
    partial = None
    try:
        folder = cache_folder()
        with tempfile.NamedTemporaryFile(dir=folder, suffix=".npz", delete=False) as handle:
            partial = Path(handle.name)
            np.savez_compressed(handle, **arrays)
        os.replace(partial, folder / name)  # atomic: readers never see half a file
    except OSError as error:
        LOGGER.warning("route cache %s not written (%s)", name, error)
        if partial is not None:
            partial.unlink(missing_ok=True)


def distance_field(
    obstacle_map: ObstacleMap,
    low_m: np.ndarray,
    high_m: np.ndarray,
    *,
    resolution_m: float = RESOLUTION_M,
    cap_m: float = FIELD_CAP_M,
    disk_cache: bool = True,
) -> DistanceField:
    """The field of this map over this box, from the memory cache, the disk cache or built."""
    low, high = np.asarray(low_m, dtype=float), np.asarray(high_m, dtype=float)
    digest = field_digest(obstacle_map, low, high, resolution_m, cap_m)
    if digest in _FIELDS:
        _FIELDS.move_to_end(digest)
        return _FIELDS[digest]
    name = f"route_field_{digest}.npz"
    stored = _disk_load(name) if disk_cache else None
    counts, _, _ = _grid_axes(low, high, resolution_m)
    values = None
    if stored is not None and stored.get("values", np.zeros(0)).shape == tuple(counts):
        values = stored["values"]
    field = DistanceField(obstacle_map, low, high, resolution_m, cap_m, values, digest)
    if values is None and disk_cache:
        _disk_save(name, values=np.asarray(field.values))
    _FIELDS[digest] = field
    while len(_FIELDS) > MEMORY_CACHE_FIELDS:
        _FIELDS.popitem(last=False)
    return field


def route_graph(
    obstacle_map: ObstacleMap,
    low_m: np.ndarray,
    high_m: np.ndarray,
    clearance_m: float,
    *,
    resolution_m: float = RESOLUTION_M,
    cap_m: float = FIELD_CAP_M,
    tolerance_m: float = CHECK_TOLERANCE_M,
    disk_cache: bool = True,
) -> RouteGraph:
    """The route graph of this map, box and clearance: built once, then cached in memory (the
    last :data:`MEMORY_CACHE_GRAPHS`) and on disk (:func:`cache_folder`)."""
    field = distance_field(
        obstacle_map, low_m, high_m, resolution_m=resolution_m, cap_m=cap_m,
        disk_cache=disk_cache,
    )  # fmt: skip
    key = (field.digest, float(clearance_m), float(tolerance_m))
    if key in _GRAPHS:
        _GRAPHS.move_to_end(key)
        return _GRAPHS[key]
    name = f"route_graph_{field.digest}_{float(clearance_m)!r}_{float(tolerance_m)!r}.npz"
    stored = _disk_load(name) if disk_cache else None
    bits = None
    if stored is not None and stored.get("bits", np.zeros(0)).size == field.node_count:
        bits = stored["bits"].reshape(field.shape)
    graph = RouteGraph(field, clearance_m, tolerance_m, bits)
    if bits is None and disk_cache:
        _disk_save(name, bits=graph.bits)
    _GRAPHS[key] = graph
    while len(_GRAPHS) > MEMORY_CACHE_GRAPHS:
        _GRAPHS.popitem(last=False)
    return graph


def scene_route_graph(
    scene, obstacle_map: ObstacleMap, clearance_m: float, *,
    height_margin_m: float = HEIGHT_MARGIN_M, **options,
) -> RouteGraph:  # fmt: skip
    """:func:`route_graph` over a scene's interior box (``SceneInfo.interior_min_m`` /
    ``interior_max_m``), ``height_margin_m`` inside its floor and vault (the MPC's height
    limits); ``options`` as for :func:`route_graph`."""
    low = np.asarray(scene.interior_min_m, dtype=float).copy()
    high = np.asarray(scene.interior_max_m, dtype=float).copy()
    low[2] += height_margin_m
    high[2] -= height_margin_m
    return route_graph(obstacle_map, low, high, clearance_m, **options)


def clear_caches() -> None:
    """Forget the in-memory fields and graphs (the disk cache stays)."""
    _FIELDS.clear()
    _GRAPHS.clear()
    _MAP_OBSTACLES.clear()
