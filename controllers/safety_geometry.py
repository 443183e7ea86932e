"""Exact signed distances and outward normals of one point to the obstacles near it, for the
safety filter (:mod:`lightcrew.controllers.safety_filter`), a few µs per query.

The filter runs 100 times a second per UAV and needs, for the UAV's body origin, every obstacle
closer than its look-ahead with the **exact** signed distance of :class:`ObstacleMap` (outside:
Euclidean distance to the surface; inside: minus the penetration depth) and the unit gradient of
that distance (the outward surface normal at the closest point; :meth:`ObstacleMap.
signed_distance_and_gradient`). ``ObstacleMap`` answers that in NumPy for all obstacles at once
(≈ 1 ms for a church, meshes and the ellipsoid's 40 Newton steps included); this module holds the
same formulas as a small C kernel (:data:`KERNEL_SOURCE`, compiled with gcc at first use and
cached by :mod:`lightcrew.native` in ``$LIGHTCREW_CACHE_DIR`` or ``~/.cache/lightcrew/geometry``)
that first drops every obstacle whose bounding sphere (for a mesh: whose hull planes) lie beyond
the threshold and evaluates the rest exactly: box, sphere, cylinder, capsule, ellipsoid (the
map's safeguarded Newton iteration, step for step) and convex mesh (its hull's planes inside, the
closest hull triangle outside).
It equals the map to rounding (``tests/test_safety_filter.py`` compares them on random points
around every kind). Without gcc, or with ``LIGHTCREW_GEOMETRY_KERNEL=python`` at construction,
:meth:`ObstacleDistances.near` runs the map itself (NumPy, a warning says so once).
"""

from __future__ import annotations

import ctypes
import logging
import math
import os

import numpy as np

from lightcrew import native
from lightcrew.controllers.obstacle_map import ObstacleMap

LOGGER = logging.getLogger(__name__)

STRIDE = 24
"""Doubles per obstacle in the kernel's table: kind code, centre (3), world-from-geom rotation
row-major (9), size (3), bounding radius, mesh halfspace offset and count, mesh triangle offset
and count, padding."""
KIND_CODES = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3, "ellipsoid": 4, "mesh": 5}
ELLIPSOID_ITERATIONS = 40  # as lightcrew.controllers.obstacle_map._ELLIPSOID_ITERATIONS

KERNEL_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

KERNEL_SOURCE = r"""
#include <math.h>

/* ObstacleDistances.near: every obstacle whose exact signed distance to `point` (x, y, z, m,
   world frame) is at most `threshold`, as index[k] and out[4k .. 4k+3] = (distance, unit
   outward gradient in the world frame); returns how many. Obstacle i is `table + 24 i`:
   0 kind (0 box, 1 sphere, 2 cylinder, 3 capsule, 4 ellipsoid, 5 mesh), 1-3 centre, 4-12 the
   world-from-geom rotation R row-major, 13-15 size (MuJoCo's), 16 bounding radius about the
   centre, 17/18 offset (doubles into `mesh`) and count of the hull's halfspaces (n_x, n_y,
   n_z, w: n.q + w <= 0 inside), 19/20 offset and count of its triangles (9 doubles each).
   The formulas are those of lightcrew.controllers.obstacle_map, in the same order, including
   its ties (first maximum) and its fallbacks (a zero gradient becomes the geom's +z). */

#define ITERATIONS 40

static double sgn(double v) { return v < 0.0 ? -1.0 : 1.0; }

static void box(double qx, double qy, double qz, const double *s, double *d, double *g)
{
    const double ex = fabs(qx) - s[0], ey = fabs(qy) - s[1], ez = fabs(qz) - s[2];
    if (ex > 0.0 || ey > 0.0 || ez > 0.0) {
        const double cx = ex > 0.0 ? ex : 0.0, cy = ey > 0.0 ? ey : 0.0, cz = ez > 0.0 ? ez : 0.0;
        const double n = sqrt(cx * cx + cy * cy + cz * cz);
        *d = n;
        g[0] = sgn(qx) * cx / n; g[1] = sgn(qy) * cy / n; g[2] = sgn(qz) * cz / n;
    } else {
        int k = 0;
        double top = ex;
        if (ey > top) { k = 1; top = ey; }
        if (ez > top) { k = 2; top = ez; }
        *d = top;
        g[0] = g[1] = g[2] = 0.0;
        g[k] = sgn(k == 0 ? qx : (k == 1 ? qy : qz));
    }
}

static void unit_or_z(double x, double y, double z, double *g)
{
    const double n = sqrt(x * x + y * y + z * z);
    if (n > 0.0) { g[0] = x / n; g[1] = y / n; g[2] = z / n; }
    else { g[0] = 0.0; g[1] = 0.0; g[2] = 1.0; }
}

static void cylinder(double qx, double qy, double qz, const double *s, double *d, double *g)
{
    const double rho = sqrt(qx * qx + qy * qy);
    const double er = rho - s[0], ez = fabs(qz) - s[1];
    double gr, gz;
    if (er > 0.0 || ez > 0.0) {
        const double cr = er > 0.0 ? er : 0.0, cz = ez > 0.0 ? ez : 0.0;
        *d = sqrt(cr * cr + cz * cz);
        gr = cr; gz = sgn(qz) * cz;
    } else {
        *d = er >= ez ? er : ez;
        gr = er >= ez ? 1.0 : 0.0;
        gz = er >= ez ? 0.0 : sgn(qz);
    }
    const double n = sqrt(gr * gr + gz * gz);
    gr /= n; gz /= n;
    const double ux = rho > 0.0 ? qx / rho : 1.0, uy = rho > 0.0 ? qy / rho : 0.0;
    unit_or_z(gr * ux, gr * uy, gz, g);
}

static void ellipsoid(double qx, double qy, double qz, const double *s, double *d, double *g)
{
    const double a = s[0], b = s[1], c = s[2];
    const double a2 = a * a, b2 = b * b, c2 = c * c;
    double m2 = a2 < b2 ? a2 : b2;
    m2 = m2 < c2 ? m2 : c2;
    double big = a > b ? a : b;
    big = big > c ? big : c;
    double lo = -m2 + 0.0 * qx;
    double hi = big * sqrt(qx * qx + qy * qy + qz * qz);
    double t = hi;
    for (int i = 0; i < ITERATIONS; i++) {
        const double ux = a * qx / (t + a2), uy = b * qy / (t + b2), uz = c * qz / (t + c2);
        const double f = ux * ux + uy * uy + uz * uz - 1.0;
        const double df = -2.0 * (ux * ux / (t + a2) + uy * uy / (t + b2) + uz * uz / (t + c2));
        const int pos = f > 0.0;
        lo = pos ? t : lo;
        hi = pos ? hi : t;
        const double newton = t - f / (df < 0.0 ? df : -1.0);
        const double mid = 0.5 * (lo + hi);
        t = (newton > lo && newton < hi) ? newton : mid;
    }
    double x = a2 * qx / (t + a2), y = b2 * qy / (t + b2), z = c2 * qz / (t + c2);
    const int sx = (a <= b) && (a <= c);
    const int sy = !sx && (b <= c);
    const int sz = !sx && !sy;
    const double rx = 1.0 - (y / b) * (y / b) - (z / c) * (z / c);
    const double ry = 1.0 - (x / a) * (x / a) - (z / c) * (z / c);
    const double rz = 1.0 - (x / a) * (x / a) - (y / b) * (y / b);
    if (sx) x = sgn(qx) * a * sqrt(rx > 0.0 ? rx : 0.0);
    if (sy) y = sgn(qy) * b * sqrt(ry > 0.0 ? ry : 0.0);
    if (sz) z = sgn(qz) * c * sqrt(rz > 0.0 ? rz : 0.0);
    const double level = (qx / a) * (qx / a) + (qy / b) * (qy / b) + (qz / c) * (qz / c);
    const double dx = qx - x, dy = qy - y, dz = qz - z;
    *d = (level < 1.0 ? -1.0 : 1.0) * sqrt(dx * dx + dy * dy + dz * dz);
    unit_or_z(x / a2, y / b2, z / c2, g);
}

static void mesh(double qx, double qy, double qz, const double *hs, long nh, const double *tri,
                 long nt, double threshold, double *d, double *g)
{
    double plane = -INFINITY;
    long arg = 0;
    for (long f = 0; f < nh; f++) {
        const double *h = hs + 4 * f;
        const double v = h[0] * qx + h[1] * qy + h[2] * qz + h[3];
        if (v > plane) { plane = v; arg = f; }
    }
    if (!(plane > 0.0) || plane > threshold) {
        /* Inside: the exact distance. Beyond the threshold: a lower bound, enough to drop it. */
        *d = plane;
        unit_or_z(hs[4 * arg], hs[4 * arg + 1], hs[4 * arg + 2], g);
        return;
    }
    double best = INFINITY, bx = 0.0, by = 0.0, bz = 0.0;
    for (long k = 0; k < nt; k++) {
        const double *v = tri + 9 * k;
        double cand[4][3];
        for (int e = 0; e < 3; e++) {
            const double *s0 = v + 3 * e, *s1 = v + 3 * ((e + 1) % 3);
            const double ex = s1[0] - s0[0], ey = s1[1] - s0[1], ez = s1[2] - s0[2];
            double u = ((qx - s0[0]) * ex + (qy - s0[1]) * ey + (qz - s0[2]) * ez)
                       / (ex * ex + ey * ey + ez * ez);
            u = u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u);
            cand[e][0] = s0[0] + u * ex; cand[e][1] = s0[1] + u * ey; cand[e][2] = s0[2] + u * ez;
        }
        const double ux = v[3] - v[0], uy = v[4] - v[1], uz = v[5] - v[2];
        const double wx = v[6] - v[0], wy = v[7] - v[1], wz = v[8] - v[2];
        double nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
        const double nn = sqrt(nx * nx + ny * ny + nz * nz);
        nx /= nn; ny /= nn; nz /= nn;
        const double off = (qx - v[0]) * nx + (qy - v[1]) * ny + (qz - v[2]) * nz;
        const double px = qx - off * nx, py = qy - off * ny, pz = qz - off * nz;
        int inside = 1;
        for (int e = 0; e < 3; e++) {
            const double *s0 = v + 3 * e, *s1 = v + 3 * ((e + 1) % 3);
            const double ex = s1[0] - s0[0], ey = s1[1] - s0[1], ez = s1[2] - s0[2];
            const double rx = px - s0[0], ry = py - s0[1], rz = pz - s0[2];
            const double side = (ey * rz - ez * ry) * nx + (ez * rx - ex * rz) * ny
                                + (ex * ry - ey * rx) * nz;
            inside &= side >= 0.0;
        }
        if (inside) { cand[3][0] = px; cand[3][1] = py; cand[3][2] = pz; }
        else { cand[3][0] = cand[0][0]; cand[3][1] = cand[0][1]; cand[3][2] = cand[0][2]; }
        for (int j = 0; j < 4; j++) {
            const double dx = cand[j][0] - qx, dy = cand[j][1] - qy, dz = cand[j][2] - qz;
            const double dist = sqrt(dx * dx + dy * dy + dz * dz);
            if (dist < best) { best = dist; bx = cand[j][0]; by = cand[j][1]; bz = cand[j][2]; }
        }
    }
    *d = best;
    unit_or_z(qx - bx, qy - by, qz - bz, g);
}

long near_obstacles(const double *point, const double *table, long n, const double *mesh_data,
                    double threshold, long *index, double *out)
{
    const double x = point[0], y = point[1], z = point[2];
    long count = 0;
    for (long i = 0; i < n; i++) {
        const double *o = table + 24 * i;
        const double dx = x - o[1], dy = y - o[2], dz = z - o[3];
        if (sqrt(dx * dx + dy * dy + dz * dz) - o[16] > threshold) continue;
        const double *r = o + 4;
        const double qx = r[0] * dx + r[3] * dy + r[6] * dz;
        const double qy = r[1] * dx + r[4] * dy + r[7] * dz;
        const double qz = r[2] * dx + r[5] * dy + r[8] * dz;
        const double *s = o + 13;
        double d = INFINITY, g[3] = {0.0, 0.0, 1.0};
        switch ((int)o[0]) {
        case 0: box(qx, qy, qz, s, &d, g); break;
        case 1: d = sqrt(qx * qx + qy * qy + qz * qz) - s[0]; unit_or_z(qx, qy, qz, g); break;
        case 2: cylinder(qx, qy, qz, s, &d, g); break;
        case 3: {
            const double cz = qz < -s[1] ? -s[1] : (qz > s[1] ? s[1] : qz);
            d = sqrt(qx * qx + qy * qy + (qz - cz) * (qz - cz)) - s[0];
            unit_or_z(qx, qy, qz - cz, g);
            break;
        }
        case 4: ellipsoid(qx, qy, qz, s, &d, g); break;
        default:
            mesh(qx, qy, qz, mesh_data + (long)o[17], (long)o[18], mesh_data + (long)o[19],
                 (long)o[20], threshold, &d, g);
        }
        if (!(d <= threshold)) continue;
        index[count] = i;
        double *w = out + 4 * count;
        w[0] = d;
        w[1] = r[0] * g[0] + r[1] * g[1] + r[2] * g[2];
        w[2] = r[3] * g[0] + r[4] * g[1] + r[5] * g[2];
        w[3] = r[6] * g[0] + r[7] * g[1] + r[8] * g[2];
        count++;
    }
    return count;
}
"""

KERNEL_SWITCH = "LIGHTCREW_GEOMETRY_KERNEL"
"""Environment variable: ``python`` asks for the NumPy form (as for the MPC's obstacle search)."""


class _Kernel:
    """``near_obstacles`` from :data:`KERNEL_SOURCE`, built and loaded on first use (once per
    process); None when ``$LIGHTCREW_GEOMETRY_KERNEL`` is ``python`` or the build failed (a
    warning says so once)."""

    def __init__(self) -> None:
        self._function = None
        self._tried = False

    def __call__(self):
        if os.environ.get(KERNEL_SWITCH, "c") == "python":
            return None
        if not self._tried:
            self._tried = True
            try:
                library = native.load_library(
                    "safety_distances", KERNEL_SOURCE, KERNEL_FLAGS, "geometry"
                )
                function = library.near_obstacles
            except (OSError, RuntimeError, AttributeError) as error:
                LOGGER.warning("safety-filter distances in NumPy (slower): %s", error)
            else:
                function.argtypes = [
                    ctypes.c_void_p,
                    ctypes.c_void_p,
                    ctypes.c_long,
                    ctypes.c_void_p,
                    ctypes.c_double,
                    ctypes.c_void_p,
                    ctypes.c_void_p,
                ]
                function.restype = ctypes.c_long
                self._function = function
        return self._function


KERNEL = _Kernel()


Hit = tuple[int, float, float, float, float]
"""(obstacle index, signed distance m, unit outward gradient x, y, z) of one near obstacle."""


def bounding_radius_m(obstacle) -> float:
    """Radius of a ball about the geom centre that contains the obstacle, m."""
    size = np.resize(np.asarray(obstacle.size_m, dtype=float), 3)
    if obstacle.kind == "box":
        return float(np.linalg.norm(size))
    if obstacle.kind == "sphere":
        return float(size[0])
    if obstacle.kind == "cylinder":
        return float(math.hypot(size[0], size[1]))
    if obstacle.kind == "capsule":
        return float(size[0] + size[1])
    if obstacle.kind == "ellipsoid":
        return float(size.max())
    vertices = np.asarray(obstacle.hull_triangles, dtype=float).reshape(-1, 3)
    return float(np.linalg.norm(vertices, axis=1).max())


class ObstacleDistances:
    """The obstacles of one :class:`ObstacleMap` packed for :meth:`near` (built once per map).

    ``use_kernel=None`` takes the compiled kernel when there is one (see the module docstring);
    False forces the NumPy form (the map itself).
    """

    def __init__(self, obstacle_map: ObstacleMap, use_kernel: bool | None = None) -> None:
        self.map = obstacle_map
        self.names: tuple[str, ...] = obstacle_map.names
        obstacles = obstacle_map.obstacles
        n = len(obstacles)
        self.count = n
        table = np.zeros((max(n, 1), STRIDE))
        mesh_parts: list[np.ndarray] = []
        offset = 0
        for i, o in enumerate(obstacles):
            row = table[i]
            row[0] = KIND_CODES[o.kind]
            row[1:4] = np.asarray(o.position_m, dtype=float)
            row[4:13] = np.asarray(o.rotation, dtype=float).reshape(9)
            row[13:16] = np.resize(np.asarray(o.size_m, dtype=float), 3)
            row[16] = bounding_radius_m(o)
            if o.kind == "mesh":
                halfspaces = np.ascontiguousarray(o.hull_halfspaces, dtype=float).reshape(-1)
                triangles = np.ascontiguousarray(o.hull_triangles, dtype=float).reshape(-1)
                row[17], row[18] = offset, halfspaces.size // 4
                offset += halfspaces.size
                row[19], row[20] = offset, triangles.size // 9
                offset += triangles.size
                mesh_parts += [halfspaces, triangles]
        self._table = np.ascontiguousarray(table)
        self._mesh = np.ascontiguousarray(
            np.concatenate(mesh_parts) if mesh_parts else np.zeros(1), dtype=float
        )
        self._point = (ctypes.c_double * 3)()
        self._index = (ctypes.c_long * max(n, 1))()
        self._out = (ctypes.c_double * (4 * max(n, 1)))()
        self._addresses = (
            ctypes.addressof(self._point),
            self._table.ctypes.data,
            n,
            self._mesh.ctypes.data,
            ctypes.addressof(self._index),
            ctypes.addressof(self._out),
        )
        self._kernel = KERNEL() if use_kernel is not False else None
        if use_kernel and self._kernel is None:
            raise RuntimeError("the compiled safety-filter distance kernel is not available")
        self._single: list[ObstacleMap] | None = None

    @property
    def compiled(self) -> bool:
        """Whether :meth:`near` runs the compiled kernel."""
        return self._kernel is not None

    def near(self, x: float, y: float, z: float, threshold_m: float) -> list[Hit]:
        """Obstacles whose signed distance to the point (x, y, z) is at most ``threshold_m``:
        (index, distance m, unit outward gradient), in the map's order."""
        if self.count == 0:
            return []
        kernel = self._kernel
        if kernel is None:
            return self.near_numpy(x, y, z, threshold_m)
        point = self._point
        point[0] = x
        point[1] = y
        point[2] = z
        a_point, a_table, n, a_mesh, a_index, a_out = self._addresses
        k = kernel(a_point, a_table, n, a_mesh, threshold_m, a_index, a_out)
        if k == 0:
            return []
        out = self._out[: 4 * k]
        return list(zip(self._index[:k], out[0::4], out[1::4], out[2::4], out[3::4], strict=True))

    def near_numpy(self, x: float, y: float, z: float, threshold_m: float) -> list[Hit]:
        """:meth:`near` computed by the map itself (NumPy; the kernel's reference)."""
        if self.count == 0:
            return []
        if self._single is None:
            self._single = [ObstacleMap.from_obstacles([o]) for o in self.map.obstacles]
        point = np.array([[x, y, z]], dtype=float)
        distances = self.map.distances(point)[0]
        hits: list[Hit] = []
        for i in np.flatnonzero(distances <= threshold_m):
            _, gradient = self._single[i].signed_distance_and_gradient(point)
            gx, gy, gz = (float(v) for v in gradient[0])
            hits.append((int(i), float(distances[i]), gx, gy, gz))
        return hits
