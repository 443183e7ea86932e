"""The controllers' map: convex obstacles read from a compiled scene, with exact distance queries.

Every obstacle is one convex geom (box, sphere, cylinder, capsule, ellipsoid or the convex hull
of a mesh) in the right-handed ENU world frame, metres. Distances are signed: outside, the
Euclidean distance to the surface; inside, minus the penetration depth (distance to the
surface). The same formulas are written once over a small backend (numpy arrays or CasADi SX
scalars), so ``casadi_distances`` gives the values of ``distances`` (piecewise smooth: fmax,
fmin, if_else, sqrt).

Which geoms count is fixed by docs/scene_convention.md: group-3 geoms of bodies named
``wall_*``, ``obstacle_*`` or ``ooi_*`` (nested bodies belong to their nearest such ancestor).

One piece (over 400 lines): every shape's distance is written once over a small backend (NumPy
or CasADi), so both forms of a shape stay side by side and agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import casadi
import mujoco
import numpy as np

from lightcrew.sim.scene_convention import (
    CONVEX_GEOM_KINDS,
    obstacle_collision_geoms,
)

KINDS = ("box", "sphere", "cylinder", "capsule", "ellipsoid", "mesh")
# Safeguarded Newton iterations for the ellipsoid (same count in numpy and CasADi, so both agree).
_ELLIPSOID_ITERATIONS = 40


@dataclass(frozen=True, eq=False)
class ConvexObstacle:
    """One convex collision shape in the world frame.

    name: MuJoCo geom name, or ``"<body>#<k>"`` for the k-th unnamed geom of a body.
    body: owning body name (``wall_*``, ``obstacle_*`` or ``ooi_*``).
    kind: ``"box" | "sphere" | "cylinder" | "capsule" | "ellipsoid" | "mesh"``.
    position_m: (3,) geom centre, world frame, m.
    rotation: (3, 3) world-from-geom rotation matrix.
    size_m: (3,) MuJoCo geom size: box half extents; sphere [r]; cylinder / capsule
        [r, half length]; ellipsoid semi-axes; mesh unused. Extra entries are ignored.
    hull_halfspaces: mesh only, (F, 4) rows ``[n_x, n_y, n_z, -offset]`` in the geom frame
        (outward unit normal n; a point q is inside when n·q - offset <= 0 for every row).
    hull_triangles: mesh only, (T, 3, 3) hull triangles (vertices in the geom frame, m),
        for the exact outside distance.
    geom_id: MuJoCo geom id when read from a model, else -1.
    """

    name: str
    body: str
    kind: str
    position_m: np.ndarray
    rotation: np.ndarray
    size_m: np.ndarray
    hull_halfspaces: np.ndarray | None = None
    hull_triangles: np.ndarray | None = None
    geom_id: int = -1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(
                f"obstacle {self.name!r}: unknown kind {self.kind!r}, use one of {KINDS}"
            )
        if self.kind == "mesh" and (self.hull_halfspaces is None or self.hull_triangles is None):
            raise ValueError(
                f"mesh obstacle {self.name!r} needs hull_halfspaces and hull_triangles"
            )


class _NumpyOps:
    max = staticmethod(np.maximum)
    min = staticmethod(np.minimum)
    sqrt = staticmethod(np.sqrt)
    abs = staticmethod(np.abs)
    where = staticmethod(np.where)


class _CasadiOps:
    max = staticmethod(casadi.fmax)
    min = staticmethod(casadi.fmin)
    sqrt = staticmethod(casadi.sqrt)
    abs = staticmethod(casadi.fabs)
    where = staticmethod(casadi.if_else)


# --- signed distances in the geom frame, component form (qx, qy, qz), any backend -------------


def _box_distance(ops, qx, qy, qz, hx, hy, hz):
    ex, ey, ez = ops.abs(qx) - hx, ops.abs(qy) - hy, ops.abs(qz) - hz
    cx, cy, cz = ops.max(ex, 0.0), ops.max(ey, 0.0), ops.max(ez, 0.0)
    outside = ops.sqrt(cx * cx + cy * cy + cz * cz)
    inside = ops.min(ops.max(ex, ops.max(ey, ez)), 0.0)
    return outside + inside


def _sphere_distance(ops, qx, qy, qz, r):
    return ops.sqrt(qx * qx + qy * qy + qz * qz) - r


def _cylinder_distance(ops, qx, qy, qz, r, h):
    er = ops.sqrt(qx * qx + qy * qy) - r
    ez = ops.abs(qz) - h
    cr, cz = ops.max(er, 0.0), ops.max(ez, 0.0)
    return ops.sqrt(cr * cr + cz * cz) + ops.min(ops.max(er, ez), 0.0)


def _capsule_distance(ops, qx, qy, qz, r, h):
    dz = qz - ops.min(ops.max(qz, -h), h)
    return ops.sqrt(qx * qx + qy * qy + dz * dz) - r


def _ellipsoid_root(ops, qx, qy, qz, a, b, c):
    """Parameter t of the closest surface point x_i = a_i² q_i / (t + a_i²), by safeguarded Newton.

    Solves F(t) = Σ (a_i q_i / (t + a_i²))² - 1 = 0 on (-a_min², a_max·|q|], where F decreases.
    """
    a2, b2, c2 = a * a, b * b, c * c
    lo = -ops.min(a2, ops.min(b2, c2)) + 0.0 * qx
    hi = ops.max(a, ops.max(b, c)) * ops.sqrt(qx * qx + qy * qy + qz * qz)
    t = hi
    for _ in range(_ELLIPSOID_ITERATIONS):
        ux, uy, uz = a * qx / (t + a2), b * qy / (t + b2), c * qz / (t + c2)
        f = ux * ux + uy * uy + uz * uz - 1.0
        df = -2.0 * (ux * ux / (t + a2) + uy * uy / (t + b2) + uz * uz / (t + c2))
        lo = ops.where(f > 0.0, t, lo)
        hi = ops.where(f > 0.0, hi, t)
        newton = t - f / ops.where(df < 0.0, df, -1.0)
        midpoint = 0.5 * (lo + hi)
        t = ops.where((newton > lo) * (newton < hi), newton, midpoint)
    return t


def _ellipsoid_closest(ops, qx, qy, qz, a, b, c):
    """Closest surface point (x, y, z) and the sign (+1 outside, -1 inside), geom frame."""
    t = _ellipsoid_root(ops, qx, qy, qz, a, b, c)
    x = a * a * qx / (t + a * a)
    y = b * b * qy / (t + b * b)
    z = c * c * qz / (t + c * c)
    # Near t = -a_min² the formula for the shortest axis is 0/0 (points on the inner medial
    # disc); recover that coordinate from the surface equation instead.
    shortest_x = (a <= b) * (a <= c)
    shortest_y = (1 - shortest_x) * (b <= c)
    shortest_z = (1 - shortest_x) * (1 - shortest_y)
    rest_x = 1.0 - (y / b) ** 2 - (z / c) ** 2
    rest_y = 1.0 - (x / a) ** 2 - (z / c) ** 2
    rest_z = 1.0 - (x / a) ** 2 - (y / b) ** 2
    sx = ops.where(qx < 0.0, -1.0, 1.0)
    sy = ops.where(qy < 0.0, -1.0, 1.0)
    sz = ops.where(qz < 0.0, -1.0, 1.0)
    x = ops.where(shortest_x > 0, sx * a * ops.sqrt(ops.max(rest_x, 0.0)), x)
    y = ops.where(shortest_y > 0, sy * b * ops.sqrt(ops.max(rest_y, 0.0)), y)
    z = ops.where(shortest_z > 0, sz * c * ops.sqrt(ops.max(rest_z, 0.0)), z)
    level = (qx / a) ** 2 + (qy / b) ** 2 + (qz / c) ** 2
    sign = ops.where(level < 1.0, -1.0, 1.0)
    return x, y, z, sign


def _ellipsoid_distance(ops, qx, qy, qz, a, b, c):
    x, y, z, sign = _ellipsoid_closest(ops, qx, qy, qz, a, b, c)
    dx, dy, dz = qx - x, qy - y, qz - z
    return sign * ops.sqrt(dx * dx + dy * dy + dz * dz)


def _triangle_distance(ops, qx, qy, qz, tri):
    """Unsigned distance from q to one triangle ``tri`` ((3, 3) or (3, 3, T) for many)."""
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = tri[0], tri[1], tri[2]
    best = None
    for (px, py, pz), (sx, sy, sz) in (
        ((ax, ay, az), (bx, by, bz)),
        ((bx, by, bz), (cx, cy, cz)),
        ((cx, cy, cz), (ax, ay, az)),
    ):
        ex, ey, ez = sx - px, sy - py, sz - pz
        length2 = ex * ex + ey * ey + ez * ez
        s = ((qx - px) * ex + (qy - py) * ey + (qz - pz) * ez) / length2
        s = ops.min(ops.max(s, 0.0), 1.0)
        dx, dy, dz = qx - px - s * ex, qy - py - s * ey, qz - pz - s * ez
        edge = ops.sqrt(dx * dx + dy * dy + dz * dz)
        best = edge if best is None else ops.min(best, edge)
    # Normal n = (b - a) x (c - a); q projects inside when it is left of all three edges.
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = cx - ax, cy - ay, cz - az
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / norm, ny / norm, nz / norm
    inside = 1.0
    for (px, py, pz), (sx, sy, sz) in (
        ((ax, ay, az), (bx, by, bz)),
        ((bx, by, bz), (cx, cy, cz)),
        ((cx, cy, cz), (ax, ay, az)),
    ):
        ex, ey, ez = sx - px, sy - py, sz - pz
        wx, wy, wz = qx - px, qy - py, qz - pz
        side = (ey * wz - ez * wy) * nx + (ez * wx - ex * wz) * ny + (ex * wy - ey * wx) * nz
        inside = inside * (side >= 0.0)
    plane = ops.abs((qx - ax) * nx + (qy - ay) * ny + (qz - az) * nz)
    return ops.where(inside > 0, ops.min(plane, best), best)


def _hull_plane_distance(ops, qx, qy, qz, halfspaces):
    """max_f (n_f·q - offset_f): the signed distance when inside, a lower bound outside."""
    best = None
    for nx, ny, nz, w in halfspaces:
        value = nx * qx + ny * qy + nz * qz + w
        best = value if best is None else ops.max(best, value)
    return best


def _mesh_distance_numpy(qx, qy, qz, halfspaces, triangles):
    ops = _NumpyOps
    plane = (
        qx[..., None] * halfspaces[:, 0]
        + qy[..., None] * halfspaces[:, 1]
        + qz[..., None] * halfspaces[:, 2]
        + halfspaces[:, 3]
    ).max(axis=-1)
    tri = np.moveaxis(triangles, 0, -1)  # (3 vertices, 3 coords, T)
    surface = _triangle_distance(ops, qx[..., None], qy[..., None], qz[..., None], tri).min(axis=-1)
    return np.where(plane > 0.0, surface, plane)


def _mesh_distance_casadi(qx, qy, qz, halfspaces, triangles):
    ops = _CasadiOps
    plane = _hull_plane_distance(ops, qx, qy, qz, halfspaces)
    surface = None
    for tri in triangles:
        d = _triangle_distance(ops, qx, qy, qz, tri)
        surface = d if surface is None else casadi.fmin(surface, d)
    return casadi.if_else(plane > 0.0, surface, plane)


# --- the map ------------------------------------------------------------------------------------


class ObstacleMap:
    """Convex obstacles with vectorised signed-distance queries (world frame, m)."""

    def __init__(self, obstacles: Sequence[ConvexObstacle]) -> None:
        self.obstacles: tuple[ConvexObstacle, ...] = tuple(obstacles)
        self._groups: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        for kind in KINDS:
            columns = np.array(
                [i for i, o in enumerate(self.obstacles) if o.kind == kind], dtype=int
            )
            if columns.size == 0:
                continue
            chosen = [self.obstacles[i] for i in columns]
            positions = np.array([o.position_m for o in chosen], dtype=float).reshape(-1, 3)
            rotations = np.array([o.rotation for o in chosen], dtype=float).reshape(-1, 3, 3)
            sizes = np.array(
                [np.resize(np.asarray(o.size_m, dtype=float), 3) for o in chosen]
            ).reshape(-1, 3)
            self._groups[kind] = (columns, positions, rotations, sizes)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ObstacleMap:
        """Group-3 geoms of ``wall_*`` / ``obstacle_*`` / ``ooi_*`` bodies, posed at qpos0."""
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        obstacles = []
        unnamed_count: dict[str, int] = {}
        for geom_id, body in obstacle_collision_geoms(model):
            geom_type = int(model.geom_type[geom_id])
            kind = CONVEX_GEOM_KINDS.get(geom_type)
            geom_name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id)
            if not geom_name:
                k = unnamed_count.get(body, 0)
                unnamed_count[body] = k + 1
                geom_name = f"{body}#{k}"
            if kind is None:
                type_name = mujoco.mjtGeom(geom_type).name.removeprefix("mjGEOM_").lower()
                raise ValueError(
                    f"geom {geom_name!r} of body {body!r} is a {type_name}, which is not convex: "
                    "use box, sphere, cylinder, capsule, ellipsoid or mesh in group 3"
                )
            halfspaces = triangles = None
            if kind == "mesh":
                halfspaces, triangles = mesh_hull(model, int(model.geom_dataid[geom_id]))
            obstacles.append(
                ConvexObstacle(
                    name=geom_name,
                    body=body,
                    kind=kind,
                    position_m=data.geom_xpos[geom_id].copy(),
                    rotation=data.geom_xmat[geom_id].reshape(3, 3).copy(),
                    size_m=model.geom_size[geom_id].copy(),
                    hull_halfspaces=halfspaces,
                    hull_triangles=triangles,
                    geom_id=geom_id,
                )
            )
        return cls(obstacles)

    @classmethod
    def from_obstacles(cls, obstacles: Sequence[ConvexObstacle]) -> ObstacleMap:
        """A map of the given obstacles (for tests and synthetic worlds)."""
        return cls(obstacles)

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def names(self) -> tuple[str, ...]:
        """Obstacle (geom) names, in column order of ``distances``."""
        return tuple(o.name for o in self.obstacles)

    def distances(self, points_m: np.ndarray) -> np.ndarray:
        """Signed distance of every point to every obstacle: (M, 3) world points -> (M, n), m."""
        points = _as_points(points_m)
        out = np.full((points.shape[0], len(self.obstacles)), np.inf)
        for kind, (columns, positions, rotations, sizes) in self._groups.items():
            # q[m, j] = R_jᵀ (p_m - c_j): geom-frame coordinates.
            q = np.einsum("jik,mji->mjk", rotations, points[:, None, :] - positions[None])
            qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]
            if kind == "mesh":
                for col_index, column in enumerate(columns):
                    o = self.obstacles[column]
                    out[:, column] = _mesh_distance_numpy(
                        qx[:, col_index], qy[:, col_index], qz[:, col_index],
                        o.hull_halfspaces, o.hull_triangles,
                    )  # fmt: skip
                continue
            out[:, columns] = _primitive_distance(_NumpyOps, kind, qx, qy, qz, sizes.T)
        return out

    def signed_distance(self, points_m: np.ndarray) -> np.ndarray:
        """Distance to the nearest obstacle surface, <0 inside: (M, 3) -> (M,), m (inf if empty)."""
        d = self.distances(points_m)
        return d.min(axis=1) if d.shape[1] else np.full(d.shape[0], np.inf)

    def signed_distance_and_gradient(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (M,) and its unit gradient (M, 3), world frame, of the nearest obstacle.

        The gradient is the outward surface normal at the closest surface point; where the
        distance is not differentiable (medial surfaces) it is one of the one-sided gradients.
        """
        points = _as_points(points_m)
        d = self.distances(points)
        if d.shape[1] == 0:
            return np.full(points.shape[0], np.inf), np.zeros_like(points)
        nearest = d.argmin(axis=1)
        gradient = np.zeros_like(points)
        for column in np.unique(nearest):
            rows = nearest == column
            gradient[rows] = _gradient(self.obstacles[column], points[rows])
        return d[np.arange(points.shape[0]), nearest], gradient

    def casadi_distances(self, p: casadi.SX) -> casadi.SX:
        """Signed distances (n, 1) of a symbolic world point ``p`` (3, 1), as ``distances``."""
        if len(self.obstacles) == 0:
            return casadi.SX(0, 1)
        rows = []
        for o in self.obstacles:
            rel = p - casadi.DM(np.asarray(o.position_m, dtype=float))
            q = casadi.mtimes(casadi.DM(np.asarray(o.rotation, dtype=float).T), rel)
            qx, qy, qz = q[0], q[1], q[2]
            if o.kind == "mesh":
                rows.append(
                    _mesh_distance_casadi(
                        qx, qy, qz, np.asarray(o.hull_halfspaces), np.asarray(o.hull_triangles)
                    )
                )
            else:
                size = tuple(float(s) for s in np.resize(np.asarray(o.size_m, dtype=float), 3))
                rows.append(_primitive_distance(_CasadiOps, o.kind, qx, qy, qz, size))
        return casadi.vertcat(*rows)

    def perturbed(self, rng: np.random.Generator, sigma_m: float) -> ObstacleMap:
        """A copy with every body's obstacles shifted together by N(0, sigma_m²) per axis, m.

        Geoms of one body move by the same offset, so a multi-geom obstacle keeps its shape.
        """
        offsets: dict[str, np.ndarray] = {}
        moved = []
        for o in self.obstacles:
            if o.body not in offsets:
                offsets[o.body] = rng.normal(0.0, sigma_m, size=3)
            moved.append(replace(o, position_m=np.asarray(o.position_m) + offsets[o.body]))
        return ObstacleMap(moved)


def mesh_hull(model: mujoco.MjModel, mesh_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of a compiled mesh, geom frame: halfspaces (F, 4), triangles (T, 3, 3)."""
    vert_adr, vert_num = int(model.mesh_vertadr[mesh_id]), int(model.mesh_vertnum[mesh_id])
    vertices = np.asarray(model.mesh_vert[vert_adr : vert_adr + vert_num], dtype=float)
    graph_adr = int(model.mesh_graphadr[mesh_id])
    if graph_adr >= 0:
        graph = model.mesh_graph[graph_adr:]
        num_vert, num_face = int(graph[0]), int(graph[1])
        face_start = 2 + 3 * num_vert + 3 * num_face
        faces = np.asarray(graph[face_start : face_start + 3 * num_face], dtype=int).reshape(-1, 3)
    else:
        from scipy.spatial import ConvexHull  # MuJoCo skipped the hull (mesh unused in collisions)

        faces = ConvexHull(vertices).simplices
    triangles = vertices[faces]
    centroid = vertices.mean(axis=0)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    areas = np.linalg.norm(normals, axis=1)
    keep = areas > 1e-12
    triangles, normals = triangles[keep], normals[keep] / areas[keep, None]
    # Orient every triangle outward (counter-clockwise seen from outside).
    flip = np.einsum("ij,ij->i", normals, triangles[:, 0] - centroid) < 0.0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]
    normals[flip] = -normals[flip]
    offsets = np.einsum("ij,ij->i", normals, triangles[:, 0])
    halfspaces = np.column_stack([normals, -offsets])
    # Merge coplanar triangles' halfspaces (same plane within 1e-9) for the inside test.
    _, unique_rows = np.unique(np.round(halfspaces, 9), axis=0, return_index=True)
    return halfspaces[np.sort(unique_rows)], triangles


def _as_points(points_m: np.ndarray) -> np.ndarray:
    points = np.asarray(points_m, dtype=float)
    if points.ndim == 1 and points.size == 3:
        points = points.reshape(1, 3)
    elif points.size == 0:
        points = points.reshape(0, 3)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (M, 3), got {points.shape}")
    return points


def _primitive_distance(ops, kind, qx, qy, qz, size):
    s0, s1, s2 = size[0], size[1], size[2]
    if kind == "box":
        return _box_distance(ops, qx, qy, qz, s0, s1, s2)
    if kind == "sphere":
        return _sphere_distance(ops, qx, qy, qz, s0)
    if kind == "cylinder":
        return _cylinder_distance(ops, qx, qy, qz, s0, s1)
    if kind == "capsule":
        return _capsule_distance(ops, qx, qy, qz, s0, s1)
    if kind == "ellipsoid":
        return _ellipsoid_distance(ops, qx, qy, qz, s0, s1, s2)
    raise ValueError(f"no primitive distance for kind {kind!r}")


def _gradient(o: ConvexObstacle, points: np.ndarray) -> np.ndarray:
    """Unit world-frame gradient of one obstacle's signed distance at (M, 3) points."""
    R = np.asarray(o.rotation, dtype=float)
    q = (points - np.asarray(o.position_m)) @ R  # geom frame
    size = np.resize(np.asarray(o.size_m, dtype=float), 3)
    if o.kind == "sphere":
        g = q
    elif o.kind == "capsule":
        g = q - np.column_stack([0 * q[:, 0], 0 * q[:, 0], np.clip(q[:, 2], -size[1], size[1])])
    elif o.kind == "box":
        g = _box_like_gradient(q, np.abs(q) - size)
    elif o.kind == "cylinder":
        radial = np.linalg.norm(q[:, :2], axis=1)
        excess = np.column_stack([radial - size[0], np.abs(q[:, 2]) - size[1]])
        g2 = _box_like_gradient(np.column_stack([radial, q[:, 2]]), excess)
        safe = np.where(radial > 0.0, radial, 1.0)
        unit_xy = np.where(radial[:, None] > 0.0, q[:, :2] / safe[:, None], [1.0, 0.0])
        g = np.column_stack([g2[:, 0:1] * unit_xy, g2[:, 1]])
    elif o.kind == "ellipsoid":
        x, y, z, _ = _ellipsoid_closest(_NumpyOps, q[:, 0], q[:, 1], q[:, 2], *size)
        g = np.column_stack([x / size[0] ** 2, y / size[1] ** 2, z / size[2] ** 2])
    else:
        g = _mesh_gradient(o, q)
    norm = np.linalg.norm(g, axis=1, keepdims=True)
    g = np.where(norm > 0.0, g / np.where(norm > 0.0, norm, 1.0), [0.0, 0.0, 1.0])
    return g @ R.T


def _box_like_gradient(q: np.ndarray, excess: np.ndarray) -> np.ndarray:
    """Gradient direction of a box-type SDF given coordinates q and excess |q| - h (any dim)."""
    sign = np.where(q < 0.0, -1.0, 1.0)
    outside = np.maximum(excess, 0.0) * sign
    inside = np.zeros_like(q)
    inside[np.arange(q.shape[0]), excess.argmax(axis=1)] = 1.0
    is_outside = (excess > 0.0).any(axis=1, keepdims=True)
    return np.where(is_outside, outside, inside * sign)


def _mesh_gradient(o: ConvexObstacle, q: np.ndarray) -> np.ndarray:
    halfspaces, triangles = np.asarray(o.hull_halfspaces), np.asarray(o.hull_triangles)
    plane = q @ halfspaces[:, :3].T + halfspaces[:, 3]
    inside_normal = halfspaces[plane.argmax(axis=1), :3]
    closest = _closest_on_triangles(q, triangles)
    return np.where(plane.max(axis=1, keepdims=True) > 0.0, q - closest, inside_normal)


def _closest_on_triangles(q: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Closest point to each q (M, 3) on the union of triangles (T, 3, 3) (Ericson's regions)."""
    a, b, c = triangles[:, 0][None], triangles[:, 1][None], triangles[:, 2][None]
    p = q[:, None, :]
    candidates = []
    for s, e in ((a, b), (b, c), (c, a)):
        edge = e - s
        t = np.clip(np.sum((p - s) * edge, -1) / np.sum(edge * edge, -1), 0.0, 1.0)
        candidates.append(s + t[..., None] * edge)
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    projected = p - np.sum((p - a) * n, -1)[..., None] * n
    inside = np.ones(projected.shape[:2], dtype=bool)
    for s, e in ((a, b), (b, c), (c, a)):
        inside &= np.sum(np.cross(e - s, projected - s) * n, -1) >= 0.0
    candidates.append(np.where(inside[..., None], projected, candidates[0]))
    stacked = np.stack(candidates, axis=2)  # (M, T, 4, 3)
    dist = np.linalg.norm(stacked - p[:, :, None, :], axis=-1).reshape(q.shape[0], -1)
    best = dist.argmin(axis=1)
    return stacked.reshape(q.shape[0], -1, 3)[np.arange(q.shape[0]), best]
