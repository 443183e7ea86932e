"""Triangle meshes built from parametric surfaces, welded, written as OBJ (metres)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Vertices closer than this are welded (shared), so MuJoCo computes smooth per-vertex normals.
WELD_TOLERANCE_M = 1e-6


@dataclass(frozen=True, eq=False)
class Mesh:
    """vertices (N, 3) m; faces (F, 3) vertex indices, counter-clockwise seen from outside;
    texcoords (N, 2) in [0, 1] (u right, v up) or None."""

    vertices: np.ndarray
    faces: np.ndarray
    texcoords: np.ndarray | None = None

    def transformed(self, rotation: np.ndarray | None = None, translation=(0.0, 0.0, 0.0)) -> Mesh:
        """Rotate (3, 3) then translate (3,) every vertex."""
        vertices = self.vertices if rotation is None else self.vertices @ np.asarray(rotation).T
        return Mesh(vertices + np.asarray(translation, dtype=float), self.faces, self.texcoords)

    def scaled(self, factors) -> Mesh:
        return Mesh(self.vertices * np.asarray(factors, dtype=float), self.faces, self.texcoords)

    def welded(self) -> Mesh:
        """Merge coincident vertices and drop the faces that become degenerate."""
        keys = np.round(self.vertices / WELD_TOLERANCE_M).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        faces = inverse.reshape(-1)[self.faces]
        keep = (
            (faces[:, 0] != faces[:, 1])
            & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2])
        )
        texcoords = None if self.texcoords is None else self.texcoords[first]
        return Mesh(self.vertices[first], faces[keep], texcoords)

    def max_edge_m(self) -> float:
        """Longest triangle edge, m (a bound on the vertex spacing)."""
        tri = self.vertices[self.faces]
        edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
        return float(edges.max())


def merge(meshes: Sequence[Mesh]) -> Mesh:
    """One mesh holding all the given ones (welded)."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    vertices = np.concatenate([m.vertices for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)])
    return Mesh(vertices, faces).welded()


def grid_surface(
    point: Callable[[np.ndarray, np.ndarray], np.ndarray],
    nu: int,
    nv: int,
    flip: bool = False,
    texcoords: bool = False,
) -> Mesh:
    """A (nu+1) x (nv+1) vertex grid of ``point(u, v) -> (..., 3)`` over u, v in [0, 1].

    Faces are wound so that du x dv is the outward side (``flip`` reverses it). Closed
    directions (u = 0 and u = 1 giving the same points) are joined by welding.
    """
    u, v = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="ij")
    vertices = np.asarray(point(u, v), dtype=float).reshape(-1, 3)
    index = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    if flip:
        faces = faces[:, ::-1]
    uv = np.column_stack([u.ravel(), v.ravel()]) if texcoords else None
    return Mesh(vertices, faces, uv).welded()


def segments(length_m: float, spacing_m: float, minimum: int = 1) -> int:
    """Number of intervals so that none is longer than ``spacing_m``."""
    return max(minimum, int(np.ceil(length_m / spacing_m)))


def lathe(
    z_m: np.ndarray,
    radius_m: np.ndarray,
    spacing_m: float,
    relief: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    square: float = 0.0,
) -> Mesh:
    """Surface of revolution about +z through the profile points (z, r), closed at r = 0 ends.

    The profile is resampled so that no step exceeds ``spacing_m``; ``relief(theta, z)`` adds
    a radial offset (m) for carved detail (folds, flutes); ``square`` in [0, 1) blends the
    cross-section from a circle towards a square of the same half-width (piers).
    """
    z_m, radius_m = np.asarray(z_m, dtype=float), np.asarray(radius_m, dtype=float)
    steps = np.hypot(np.diff(z_m), np.diff(radius_m))
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    n_profile = segments(arc[-1], spacing_m)
    s = np.linspace(0.0, arc[-1], n_profile + 1)
    z_s, r_s = np.interp(s, arc, z_m), np.interp(s, arc, radius_m)
    n_theta = segments(2 * np.pi * max(radius_m.max(), 1e-3) * (1 + 0.3 * square), spacing_m, 12)

    def point(u, v):
        theta = 2 * np.pi * u
        k = np.clip((v * n_profile).round().astype(int), 0, n_profile)
        r = r_s[k]
        if square:
            # Superellipse |x|^p + |y|^p = r^p, p growing with ``square``.
            p = 2.0 + 18.0 * square
            scale = (np.abs(np.cos(theta)) ** p + np.abs(np.sin(theta)) ** p) ** (-1.0 / p)
            r = r * scale
        if relief is not None:
            r = r + relief(theta, z_s[k]) * (r_s[k] > 1e-9)
        return np.stack([r * np.cos(theta), r * np.sin(theta), z_s[k]], axis=-1)

    # u runs around, v up the profile: du x dv points outward when z rises.
    return grid_surface(point, n_theta, n_profile)


def box(half_extents, spacing_m: float) -> Mesh:
    """A closed box centred at the origin with faces tessellated at ``spacing_m``."""
    hx, hy, hz = (float(h) for h in half_extents)
    half = np.array([hx, hy, hz])
    meshes = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            i, j = (axis + 1) % 3, (axis + 2) % 3

            def point(u, v, axis=axis, sign=sign, i=i, j=j):
                p = np.zeros((*u.shape, 3))
                p[..., axis] = sign * half[axis]
                p[..., i] = (2 * u - 1) * half[i]
                p[..., j] = (2 * v - 1) * half[j]
                return p

            nu, nv = segments(2 * half[i], spacing_m), segments(2 * half[j], spacing_m)
            meshes.append(grid_surface(point, nu, nv, flip=sign < 0))
    return merge(meshes)


def relief_panel(
    width_m: float,
    height_m: float,
    spacing_m: float,
    depth: Callable[[np.ndarray, np.ndarray], np.ndarray],
    texcoords: bool = False,
) -> Mesh:
    """A panel in the x-z plane facing -y, pushed towards -y by ``depth(x, z)`` (m), centred."""

    def point(u, v):
        x, z = (u - 0.5) * width_m, (v - 0.5) * height_m
        return np.stack([x, -depth(x, z), z], axis=-1)

    nu, nv = segments(width_m, spacing_m), segments(height_m, spacing_m)
    return grid_surface(point, nu, nv, texcoords=texcoords)


def rotation_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def write_obj(mesh: Mesh, path: Path) -> None:
    """Write vertices (0.1 mm precision) and 1-based faces as a Wavefront OBJ file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="ascii") as out:
        out.write(f"# generated by tools/generate_scenes.py: {len(mesh.vertices)} vertices\n")
        np.savetxt(out, mesh.vertices, fmt="v %.4f %.4f %.4f")
        if mesh.texcoords is None:
            np.savetxt(out, mesh.faces + 1, fmt="f %d %d %d")
        else:
            np.savetxt(out, mesh.texcoords, fmt="vt %.5f %.5f")
            np.savetxt(out, np.repeat(mesh.faces + 1, 2, axis=1), fmt="f %d/%d %d/%d %d/%d")
