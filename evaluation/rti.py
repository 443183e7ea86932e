"""Reflectance Transformation Imaging (RTI): a per-pixel reflectance fit from K frames of a fixed
camera, each lit from a known direction, giving a normal map, an albedo map and relit views.

Pure NumPy (batched weighted least squares: ``numpy.linalg.solve`` on each pixel's normal
equations, chunked over pixels). Three models, all fitted in the OoI's surface frame
``(e_u, e_v, e_w)`` (``light_dome.surface_frame``: ``e_w`` the OoI normal, ``e_u`` horizontal in
its plane, ``e_v`` up the plane) on the light direction ``l = (l_u, l_v, l_w)``:

* **PTM** (Malzbender et al. 2001), 6 coefficients: ``f = a0 l_u² + a1 l_v² + a2 l_u l_v + a3 l_u
  + a4 l_v + a5``; the normal is the direction of its maximum (closed form).
* **HSH** (hemispherical harmonics, Gautron et al. 2004) to order 2, 9 coefficients; the normal
  is the direction of its maximum (coarse grid, then a shrinking local search).
* **Lambert** (photometric stereo, Woodham 1980), 3 coefficients: ``f = b · l`` with
  ``b = ρ n``: exact for a matte surface once shadows are left out, and what the renderer draws.

Measured (``tests/test_rti.py``, docs/lighting_scores.md): Lambert has the least angular error
on synthetic matte surfaces (then HSH, then PTM, whose quadratic cannot follow the cosine
towards grazing lights) and on the rendered mosaic (then PTM, then HSH). PTM and HSH are kept
for glossy surfaces and for relighting.

The albedo is the fitted value at the normal (``ρ`` of a Lambertian surface). Each frame's values
are divided first by the light's irradiance scale at that pixel (``I cosⁿφ / d²`` over the
camera's full scale: :attr:`RtiCapture.irradiance`), so a fit sees ``ρ max(n·l, 0)`` plus
shadows. Shadowed observations (below ``shadow_ratio`` of the first fit's prediction) and lights
below ``min_elevation_rad`` are left out of a second, weighted fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lightcrew.controllers.light_dome import surface_frame

MODELS = ("ptm", "hsh", "lambert")
CHUNK_PX = 40_000
"""Pixels fitted at once (memory: K × chunk × coefficients floats)."""


@dataclass(frozen=True, eq=False)
class RtiCapture:
    """K linear frames of a fixed camera: ``values`` (K, H, W) linear luma of each light alone,
    ``light_dirs`` (K, H, W, 3) or (K, 3) unit world directions from the surface towards the
    light, ``irradiance`` (K, H, W) or (K,) the light's irradiance at normal incidence at each
    pixel in units of the camera's full scale (1 for directional light), ``mask`` (H, W) the
    pixels to fit, ``normal`` (3,) the OoI's normal (the surface frame)."""

    values: np.ndarray
    light_dirs: np.ndarray
    irradiance: np.ndarray
    mask: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True, eq=False)
class RtiFit:
    """A fitted RTI: ``model`` (``"ptm"`` / ``"hsh"``), ``coefficients`` (H, W, C), ``normals``
    (H, W, 3) world unit (NaN off the mask), ``albedo`` (H, W), ``residual_rms`` (H, W) of the
    kept observations, ``kept`` (H, W) observations used per pixel, ``frame`` (3, 3) the surface
    frame (rows e_u, e_v, e_w) and ``mask`` (H, W)."""

    model: str
    coefficients: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    residual_rms: np.ndarray
    kept: np.ndarray
    frame: np.ndarray
    mask: np.ndarray


@dataclass(frozen=True)
class AngularError:
    """Angle between fitted and true normals over the compared pixels, deg."""

    median_deg: float
    p95_deg: float
    pixels: int

    def to_json(self) -> dict[str, float | int]:
        return {"median_deg": self.median_deg, "p95_deg": self.p95_deg, "pixels": self.pixels}


def ptm_basis(local: np.ndarray) -> np.ndarray:
    """PTM basis (..., 6) of local light directions (..., 3)."""
    lu, lv = local[..., 0], local[..., 1]
    return np.stack([lu * lu, lv * lv, lu * lv, lu, lv, np.ones_like(lu)], axis=-1)


def hsh_basis(local: np.ndarray) -> np.ndarray:
    """Hemispherical harmonics to order 2 (..., 9) of local light directions (..., 3)."""
    t = np.clip(local[..., 2], 0.0, 1.0)
    phi = np.arctan2(local[..., 1], local[..., 0])
    s = np.sqrt(np.maximum(t - t * t, 0.0))
    q = t * t - t
    r = 2.0 * t - 1.0
    c1, s1, c2, s2 = np.cos(phi), np.sin(phi), np.cos(2 * phi), np.sin(2 * phi)
    return np.stack(
        [
            np.full_like(t, 1.0 / math.sqrt(2 * math.pi)),
            math.sqrt(6 / math.pi) * c1 * s,
            math.sqrt(3 / (2 * math.pi)) * r,
            math.sqrt(6 / math.pi) * s1 * s,
            math.sqrt(30 / math.pi) * c2 * q,
            math.sqrt(30 / math.pi) * c1 * r * s,
            math.sqrt(5 / (2 * math.pi)) * (1 - 6 * t + 6 * t * t),
            math.sqrt(30 / math.pi) * s1 * r * s,
            math.sqrt(30 / math.pi) * s2 * q,
        ],
        axis=-1,
    )


def lambert_basis(local: np.ndarray) -> np.ndarray:
    """Photometric-stereo basis (..., 3): the local light direction itself."""
    return np.asarray(local, dtype=float)


_BASIS = {"ptm": ptm_basis, "hsh": hsh_basis, "lambert": lambert_basis}


def _solve(basis: np.ndarray, y: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Weighted least squares per pixel: basis (K, P, C), y and weight (K, P) -> (P, C)."""
    normal_matrix = np.einsum("kpc,kp,kpd->pcd", basis, weight, basis)
    rhs = np.einsum("kpc,kp,kp->pc", basis, weight, y)
    c = basis.shape[-1]
    ridge = 1e-6 * (np.trace(normal_matrix, axis1=1, axis2=2) / c + 1e-12)
    normal_matrix += ridge[:, None, None] * np.eye(c)
    return np.linalg.solve(normal_matrix, rhs[..., None])[..., 0]


def _hemisphere_grid(step_deg: float = 3.0) -> np.ndarray:
    """Unit directions (G, 3) covering the upper hemisphere (z > 0) at about ``step_deg``."""
    points = []
    for elevation in np.arange(90.0, 0.0, -step_deg):
        ring = max(1, round(360.0 * math.cos(math.radians(elevation)) / step_deg))
        azimuth = np.radians(np.arange(ring) * 360.0 / ring)
        el = math.radians(elevation)
        points.append(
            np.stack(
                [
                    math.cos(el) * np.cos(azimuth),
                    math.cos(el) * np.sin(azimuth),
                    np.full(ring, math.sin(el)),
                ],
                axis=-1,
            )
        )
    return np.concatenate(points)


def _to_direction(uv: np.ndarray) -> np.ndarray:
    r2 = np.sum(uv * uv, axis=-1, keepdims=True)
    scale = np.where(r2 > 0.999, np.sqrt(0.999 / np.maximum(r2, 1e-12)), 1.0)
    uv = uv * scale
    return np.concatenate([uv, np.sqrt(1.0 - np.sum(uv * uv, axis=-1, keepdims=True))], axis=-1)


def _maximum(model: str, coefficients: np.ndarray) -> np.ndarray:
    """Local direction (P, 3) where each pixel's fitted function peaks."""
    if model == "lambert":
        b = coefficients.copy()
        b[b[:, 2] <= 1e-9, :] = [0.0, 0.0, 1.0]
        return b / np.linalg.norm(b, axis=1, keepdims=True)
    if model == "ptm":
        a0, a1, a2, a3, a4 = (coefficients[:, k] for k in range(5))
        det = 4 * a0 * a1 - a2 * a2
        ok = (det > 1e-12) & (a0 < 0) & (a1 < 0)
        safe = np.where(ok, det, 1.0)
        u0 = np.where(ok, (a2 * a4 - 2 * a1 * a3) / safe, 0.0)
        v0 = np.where(ok, (a2 * a3 - 2 * a0 * a4) / safe, 0.0)
        return _to_direction(np.stack([u0, v0], axis=-1))
    grid = _hemisphere_grid()
    grid_basis = hsh_basis(grid).T
    uv = np.concatenate(
        [
            grid[np.argmax(coefficients[k : k + 4000] @ grid_basis, axis=1), :2]
            for k in range(0, len(coefficients), 4000)
        ]
    ).reshape(-1, 2)
    offsets = np.stack(np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5)), -1)
    offsets = offsets.reshape(-1, 2)
    step = math.radians(3.0)
    for _ in range(6):
        candidates = _to_direction(uv[:, None, :] + step * offsets[None])
        values = np.einsum("pgc,pc->pg", hsh_basis(candidates), coefficients)
        uv = candidates[np.arange(len(uv)), np.argmax(values, axis=1), :2]
        step /= 2.5
    return _to_direction(uv)


def fit_rti(
    capture: RtiCapture,
    model: str = "hsh",
    shadow_ratio: float = 0.7,
    min_elevation_rad: float = math.radians(5.0),
) -> RtiFit:
    """Fit ``model`` per pixel of ``capture.mask`` (module doc); returns the :class:`RtiFit`."""
    if model not in MODELS:
        raise ValueError(f"unknown RTI model {model!r}: use one of {MODELS}")
    values = np.asarray(capture.values, dtype=float)
    k, height, width = values.shape
    basis_of = _BASIS[model]
    n_coefficients = basis_of(np.zeros((1, 3))).shape[-1]
    if k < n_coefficients + 2:
        raise ValueError(f"{model} needs at least {n_coefficients + 2} frames, got {k}")
    frame = surface_frame(capture.normal)
    mask = np.asarray(capture.mask, dtype=bool)
    pixels = np.flatnonzero(mask)
    dirs = np.asarray(capture.light_dirs, dtype=float)
    per_pixel = dirs.ndim == 4
    irradiance = np.asarray(capture.irradiance, dtype=float)
    flat_values = values.reshape(k, -1)
    coefficients = np.full((height * width, n_coefficients), np.nan)
    normals = np.full((height * width, 3), np.nan)
    albedo = np.full(height * width, np.nan)
    rms = np.full(height * width, np.nan)
    kept = np.zeros(height * width, dtype=int)
    for start in range(0, len(pixels), CHUNK_PX):
        idx = pixels[start : start + CHUNK_PX]
        if per_pixel:
            world = dirs.reshape(k, -1, 3)[:, idx]
        else:
            world = np.broadcast_to(dirs[:, None, :], (k, len(idx), 3))
        local = world @ frame.T
        scale = irradiance.reshape(k, -1)[:, idx] if irradiance.ndim == 3 else irradiance[:, None]
        y = flat_values[:, idx] / np.maximum(scale, 1e-12)
        basis = basis_of(local)
        weight = (local[..., 2] > math.sin(min_elevation_rad)).astype(float)
        c = _solve(basis, y, weight)
        predicted = np.einsum("kpc,pc->kp", basis, c)
        weight *= y >= shadow_ratio * predicted
        c = _solve(basis, y, weight)
        residual = y - np.einsum("kpc,pc->kp", basis, c)
        peak = _maximum(model, c)
        coefficients[idx] = c
        normals[idx] = peak @ frame
        albedo[idx] = np.einsum("pc,pc->p", basis_of(peak), c)
        kept[idx] = weight.sum(axis=0).astype(int)
        rms[idx] = np.sqrt(np.sum(weight * residual**2, 0) / np.maximum(weight.sum(0), 1))
    shape = (height, width)
    return RtiFit(
        model,
        coefficients.reshape(*shape, n_coefficients),
        normals.reshape(*shape, 3),
        albedo.reshape(shape),
        rms.reshape(shape),
        kept.reshape(shape),
        frame,
        mask,
    )


def relight(fit: RtiFit, light_dir: np.ndarray) -> np.ndarray:
    """The fitted surface under a distant light from world direction ``light_dir`` (3,): linear
    values (H, W) for unit irradiance (NaN off the mask; 0 below the surface's horizon)."""
    direction = np.asarray(light_dir, dtype=float) / np.linalg.norm(light_dir)
    local = fit.frame @ direction
    if local[2] <= 0:
        return np.where(fit.mask, 0.0, np.nan)
    basis = _BASIS[fit.model](local[None])[0]
    return np.maximum(fit.coefficients @ basis, 0.0)


def angular_error(normals: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> AngularError:
    """Median and 95th percentile of the angle between two normal maps (H, W, 3) over ``mask``
    where both are finite, deg."""
    a, b = np.asarray(normals, float), np.asarray(truth, float)
    ok = np.asarray(mask, bool) & np.isfinite(a).all(-1) & np.isfinite(b).all(-1)
    if not ok.any():
        return AngularError(float("nan"), float("nan"), 0)
    norms = np.linalg.norm(a[ok], axis=-1) * np.linalg.norm(b[ok], axis=-1)
    cos = np.sum(a[ok] * b[ok], -1) / norms
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return AngularError(float(np.median(angle)), float(np.percentile(angle, 95)), int(ok.sum()))


def normal_map_rgb(fit: RtiFit) -> np.ndarray:
    """The normal map in the surface frame as an image (H, W, 3) uint8: (n + 1) / 2 per axis
    (u red, v green, w blue; flat = (128, 128, 255)); black off the mask."""
    local = np.nan_to_num(fit.normals @ fit.frame.T)
    image = np.clip((local + 1.0) * 127.5, 0, 255).astype(np.uint8)
    image[~fit.mask] = 0
    return image


def write_rti_outputs(fit: RtiFit, folder: Path, stem: str = "rti") -> dict[str, Path]:
    """Write ``<stem>_normals.png`` / ``.npy``, ``<stem>_albedo.png`` / ``.npy`` and
    ``<stem>_coefficients.npy`` into ``folder``; returns them by name."""
    import imageio.v2 as imageio

    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "normals_png": folder / f"{stem}_normals.png",
        "normals_npy": folder / f"{stem}_normals.npy",
        "albedo_png": folder / f"{stem}_albedo.png",
        "albedo_npy": folder / f"{stem}_albedo.npy",
        "coefficients_npy": folder / f"{stem}_coefficients.npy",
    }
    imageio.imwrite(paths["normals_png"], normal_map_rgb(fit))
    albedo = np.nan_to_num(fit.albedo)
    imageio.imwrite(paths["albedo_png"], (np.clip(albedo, 0, 1) * 255).astype(np.uint8))
    np.save(paths["normals_npy"], fit.normals.astype(np.float32))
    np.save(paths["albedo_npy"], fit.albedo.astype(np.float32))
    np.save(paths["coefficients_npy"], fit.coefficients.astype(np.float32))
    return paths


def relit_frames(
    fit: RtiFit, count: int = 48, elevation_rad: float = math.radians(25.0)
) -> list[np.ndarray]:
    """The OoI under a virtual light sweeping once round its normal at ``elevation_rad``:
    ``count`` grey frames (H, W) uint8 (display gamma 2.2, scaled to the brightest frame)."""
    frames = []
    for azimuth in np.linspace(0.0, 2 * math.pi, count, endpoint=False):
        local = np.array(
            [
                math.cos(elevation_rad) * math.cos(azimuth),
                math.cos(elevation_rad) * math.sin(azimuth),
                math.sin(elevation_rad),
            ]
        )
        frames.append(np.nan_to_num(relight(fit, local @ fit.frame)))
    peak = max(float(np.percentile(f[fit.mask], 99.5)) for f in frames) or 1.0
    return [(np.clip(f / peak, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8) for f in frames]


def write_relit_preview(fit: RtiFit, path: Path, count: int = 48, fps: int = 12) -> Path:
    """The relit preview (:func:`relit_frames`) as an H.264 MP4 at ``path``."""
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        pixelformat="yuv420p",
        ffmpeg_log_level="error",
    ) as writer:
        for frame in relit_frames(fit, count):
            even = frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2]
            writer.append_data(np.repeat(even[..., None], 3, axis=-1))
    return path
