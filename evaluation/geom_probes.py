"""Exact geometric probes of a running fleet, on MuJoCo's own collision geometry.

- :class:`ContactMonitor`: contacts between any UAV geom and anything else (every physics tick).
- :class:`DistanceProbe`: clearance of every UAV's collision geoms to the static scene, and the
  separation between UAVs, by ``mj_geomDistance`` (MuJoCo's narrow phase: exact for primitives,
  GJK/EPA for meshes). Candidate pairs are pruned with world axis-aligned bounding boxes first,
  so only nearby geoms cost an exact query.

World frame ENU, metres. Positions come from ``data.geom_xpos``/``geom_xmat``, which MuJoCo
computes at the start of each ``mj_step`` (one physics step before the integrated state).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lightcrew.sim.fleet import Fleet

DEFAULT_DISTANCE_CAP_M = 5.0
"""Distances above this are reported as this value (they never matter for safety), m."""


@dataclass(frozen=True)
class ContactEvent:
    """A new contact between a UAV geom and another geom at ``time_s``.

    ``uav``: the UAV's name; ``geom``: its geom; ``other``: the other geom's name (or
    ``"<uav>/<geom>"`` for another UAV); ``distance_m``: MuJoCo's contact distance (< 0:
    penetration), m.
    """

    time_s: float
    uav: str
    geom: str
    other: str
    distance_m: float


def _geom_name(model: mujoco.MjModel, geom_id: int) -> str:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id)
    return name if name else f"geom#{geom_id}"


class ContactMonitor:
    """Counts contacts of UAV geoms; a contact pair that persists counts once (one event)."""

    def __init__(self, fleet: Fleet) -> None:
        self.model = fleet.model
        self._owner: dict[int, str] = {}
        for uav in fleet.uavs:
            for geom in uav.geom_ids:
                self._owner[geom] = uav.name
        self._active: set[tuple[int, int]] = set()
        self.events: list[ContactEvent] = []

    @property
    def touching(self) -> bool:
        """True while some UAV contact pair is active (seen at the latest update)."""
        return bool(self._active)

    def update(self, data: mujoco.MjData) -> list[ContactEvent]:
        """Read ``data.contact``; return the contact events that started now."""
        if data.ncon == 0:
            self._active = set()
            return []
        owner = self._owner
        current: set[tuple[int, int]] = set()
        started: list[ContactEvent] = []
        for i in range(data.ncon):
            contact = data.contact[i]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if g1 not in owner and g2 not in owner:
                continue
            pair = (min(g1, g2), max(g1, g2))
            current.add(pair)
            if pair in self._active:
                continue
            mine, other = (g1, g2) if g1 in owner else (g2, g1)
            started.append(
                ContactEvent(
                    time_s=float(data.time),
                    uav=owner[mine],
                    geom=_geom_name(self.model, mine),
                    other=_geom_name(self.model, other),
                    distance_m=float(contact.dist),
                )
            )
        self._active = current
        self.events.extend(started)
        return started


def _world_aabb(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> np.ndarray:
    """World AABBs (G, 2, 3) [min, max] of ``geoms`` from their local boxes ``geom_aabb``."""
    local = model.geom_aabb[geoms]  # (G, 6): centre (3), half-size (3) in the geom frame
    rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
    centre = data.geom_xpos[geoms] + np.einsum("gij,gj->gi", rot, local[:, :3])
    half = np.einsum("gij,gj->gi", np.abs(rot), local[:, 3:])
    return np.stack([centre - half, centre + half], axis=1)


def _aabb_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean gap between AABB a (2, 3) and each of b (G, 2, 3), m (0 if they overlap)."""
    gap = np.maximum(0.0, np.maximum(b[:, 0] - a[1], a[0] - b[:, 1]))
    return np.sqrt(np.sum(gap * gap, axis=1))


def _aabb_gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean gap between each AABB of a (A, 2, 3) and each of b (B, 2, 3), (A, B), m (0 where
    they overlap)."""
    gap = np.maximum(0.0, np.maximum(b[None, :, 0] - a[:, None, 1], a[:, None, 0] - b[None, :, 1]))
    return np.sqrt(np.sum(gap * gap, axis=2))


def _closest(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    gaps: np.ndarray,
    geoms_a: list[int],
    geoms_b: list[int],
    best: float,
) -> float:
    """Smallest exact distance between a geom of ``geoms_a`` and one of ``geoms_b``, or ``best``
    if none is nearer. ``gaps`` (A, B) are their box gaps, lower bounds of the true distances:
    pairs are queried nearest box first, and only while their gap is below the best so far."""
    candidates = np.flatnonzero(gaps < best)
    if not candidates.size:
        return best
    columns = gaps.shape[1]
    flat_gaps = gaps.ravel().tolist()
    distance = mujoco.mj_geomDistance
    for flat in candidates[np.argsort(gaps.flat[candidates], kind="stable")].tolist():
        if flat_gaps[flat] >= best:
            break
        a, b = divmod(flat, columns)
        best = min(best, distance(model, data, geoms_a[a], geoms_b[b], best, None))
    return best


class DistanceProbe:
    """Clearance of each UAV to the static scene and the separation between UAVs, exact.

    "Static scene": every geom that is not part of a UAV and can collide (``contype`` or
    ``conaffinity`` non-zero). UAV geoms: their collision geoms. Values above ``cap_m`` are
    reported as ``cap_m``. Planes (the floor) are always queried.
    """

    def __init__(self, fleet: Fleet, cap_m: float = DEFAULT_DISTANCE_CAP_M) -> None:
        model = fleet.model
        self.model = model
        self.cap_m = float(cap_m)
        self.names = tuple(u.name for u in fleet.uavs)
        self.uav_geoms = [np.array(u.collision_geom_ids, dtype=int) for u in fleet.uavs]
        self._uav_geom_lists = [[int(g) for g in geoms] for geoms in self.uav_geoms]
        self._all_uav_geoms = np.concatenate(self.uav_geoms) if self.uav_geoms else np.zeros(0, int)
        self._uav_splits = np.cumsum([len(g) for g in self.uav_geoms])[:-1]
        in_uav = {g for u in fleet.uavs for g in u.geom_ids}
        static = [
            g
            for g in range(model.ngeom)
            if g not in in_uav and (model.geom_contype[g] or model.geom_conaffinity[g])
        ]
        plane = int(mujoco.mjtGeom.mjGEOM_PLANE)
        self.planes = np.array([g for g in static if model.geom_type[g] == plane], dtype=int)
        self.static = np.array([g for g in static if model.geom_type[g] != plane], dtype=int)
        self._plane_list = [int(g) for g in self.planes]
        self._static_list = [int(g) for g in self.static]
        self._static_aabb: np.ndarray | None = None

    def _static_boxes(self, data: mujoco.MjData) -> np.ndarray:
        if self._static_aabb is None:  # the scene does not move: computed once
            self._static_aabb = _world_aabb(self.model, data, self.static)
        return self._static_aabb

    def uav_boxes(self, data: mujoco.MjData) -> list[np.ndarray]:
        """World AABBs of each UAV's collision geoms now, one (G, 2, 3) array per UAV: pass them
        to :meth:`clearances` and :meth:`separations` of the same ``data`` to compute them once."""
        boxes = _world_aabb(self.model, data, self._all_uav_geoms)
        return np.split(boxes, self._uav_splits)

    def clearances(self, data: mujoco.MjData, boxes: list[np.ndarray] | None = None) -> np.ndarray:
        """Per UAV: smallest distance of its collision geoms to the static scene, (U,), m.

        ``boxes``: :meth:`uav_boxes` of this ``data`` (computed here when None).
        """
        model, cap = self.model, self.cap_m
        static_boxes = self._static_boxes(data)
        static = self._static_list
        distance = mujoco.mj_geomDistance
        if boxes is None:
            boxes = self.uav_boxes(data)
        out = np.full(len(self.uav_geoms), cap)
        for u, geoms in enumerate(self._uav_geom_lists):
            uav_boxes = boxes[u]
            best = cap
            for plane in self._plane_list:
                for g in geoms:
                    best = min(best, distance(model, data, g, plane, best, None))
            hull = np.stack([uav_boxes[:, 0].min(0), uav_boxes[:, 1].max(0)])
            gaps = _aabb_gap(hull, static_boxes)
            gap_list = gaps.tolist()
            # Nearest boxes first; a box gap is a lower bound of the true distance.
            for index in np.argsort(gaps, kind="stable").tolist():
                if gap_list[index] >= best:
                    break
                geom_gaps = _aabb_gap(static_boxes[index], uav_boxes).tolist()
                other = static[index]
                for g, gap in zip(geoms, geom_gaps, strict=True):
                    if gap < best:
                        best = min(best, distance(model, data, g, other, best, None))
            out[u] = best
        return out

    def separations(self, data: mujoco.MjData, boxes: list[np.ndarray] | None = None) -> np.ndarray:
        """Distance between the collision geoms of each UAV pair, (U, U), m (inf on diagonal).

        ``boxes``: :meth:`uav_boxes` of this ``data`` (computed here when None).
        """
        model, cap = self.model, self.cap_m
        count = len(self.uav_geoms)
        out = np.full((count, count), np.inf)
        geoms = self._uav_geom_lists
        if boxes is None:
            boxes = self.uav_boxes(data)
        for i in range(count):
            for j in range(i + 1, count):
                gaps = _aabb_gaps(boxes[i], boxes[j])
                out[i, j] = out[j, i] = _closest(model, data, gaps, geoms[i], geoms[j], cap)
        return out
