"""Lighting scores as pure functions on image arrays.

Images are linear (MuJoCo's classic renderer applies no gamma): a float array in [0, 1] or a
uint8 array (divided by 255). Colour images are reduced to luma Y = 0.2126 R + 0.7152 G + 0.0722 B.
Masks are boolean arrays of the image's height and width; a score over an empty mask is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CLIPPED_LEVEL = 254.0 / 255.0
"""Linear level at or above which a pixel counts as clipped (burnt out)."""

CRUSHED_LEVEL = 2.0 / 255.0
"""Linear level at or below which a pixel counts as crushed (lost in black)."""

_LUMA = np.array([0.2126, 0.7152, 0.0722])


def luma(image: np.ndarray) -> np.ndarray:
    """Linear luma in [0, 1] of an (H, W) or (H, W, 3) image, float (H, W)."""
    values = np.asarray(image)
    scaled = values.astype(float) / 255.0 if values.dtype == np.uint8 else values.astype(float)
    if scaled.ndim == 3:
        scaled = scaled[..., :3] @ _LUMA
    if scaled.ndim != 2:
        raise ValueError(f"expected an (H, W) or (H, W, 3) image, got shape {values.shape}")
    return scaled


def _masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != values.shape:
        raise ValueError(f"mask shape {mask.shape} does not match image shape {values.shape}")
    return values[mask]


@dataclass(frozen=True)
class Exposure:
    """Exposure of the masked region: mean linear level and clipped / crushed shares (%)."""

    mean: float
    clipped_pct: float
    crushed_pct: float


def exposure(image: np.ndarray, mask: np.ndarray) -> Exposure:
    """Mean linear luma over ``mask`` and the percentage of clipped and crushed pixels there."""
    values = _masked(luma(image), mask)
    if values.size == 0:
        return Exposure(float("nan"), float("nan"), float("nan"))
    return Exposure(
        mean=float(values.mean()),
        clipped_pct=float(100.0 * np.mean(values >= CLIPPED_LEVEL)),
        crushed_pct=float(100.0 * np.mean(values <= CRUSHED_LEVEL)),
    )


def uniformity_u0(illuminance_lux: np.ndarray, mask: np.ndarray) -> float:
    """Uniformity U0 = E_min / E_mean over ``mask`` (EN 12464-1), unitless in [0, 1]."""
    values = _masked(np.asarray(illuminance_lux, dtype=float), mask)
    if values.size == 0:
        return float("nan")
    mean = values.mean()
    return float(values.min() / mean) if mean > 0 else 0.0


def key_fill_ratio(
    key_only: np.ndarray, fill_only: np.ndarray, mask: np.ndarray, lit_level: float = 4.0 / 255.0
) -> float:
    """Median of key-only / fill-only luma over the masked pixels that both lights reach."""
    key = _masked(luma(key_only), mask)
    fill = _masked(luma(fill_only), mask)
    lit = (key > lit_level) & (fill > lit_level)
    if not lit.any():
        return float("nan")
    return float(np.median(key[lit] / fill[lit]))


def rim_index(back_only: np.ndarray, mask: np.ndarray, band_px: int = 3) -> float:
    """How much a back light outlines the object: mean back-only luma on the mask's edge band
    over the mean on its interior (> 1 means a rim), unitless; NaN without an interior."""
    mask = np.asarray(mask, dtype=bool)
    interior = mask.copy()
    for _ in range(band_px):
        shrunk = interior.copy()
        shrunk[1:, :] &= interior[:-1, :]
        shrunk[:-1, :] &= interior[1:, :]
        shrunk[:, 1:] &= interior[:, :-1]
        shrunk[:, :-1] &= interior[:, 1:]
        interior = shrunk
    band = mask & ~interior
    back = luma(back_only)
    if not interior.any() or not band.any():
        return float("nan")
    inner = back[interior].mean()
    edge = back[band].mean()
    return float(edge / inner) if inner > 0 else float("inf") if edge > 0 else float("nan")


@dataclass(frozen=True)
class Shadows:
    """Shadowed share of the masked region (%) and the shadow contrast 1 − S_shadow / S_lit."""

    area_pct: float
    contrast: float


def shading(image: np.ndarray, albedo: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Shading S = Y / albedo luma: the light falling on each pixel, independent of paint."""
    return luma(image) / np.maximum(luma(albedo), floor)


def shadows(shading_map: np.ndarray, mask: np.ndarray, shadow_fraction: float = 0.35) -> Shadows:
    """Pixels whose shading is below ``shadow_fraction`` of the region's 90th percentile count as
    shadow; contrast compares the median shading of shadow and lit pixels."""
    values = _masked(np.asarray(shading_map, dtype=float), mask)
    if values.size == 0:
        return Shadows(float("nan"), float("nan"))
    reference = np.percentile(values, 90)
    if reference <= 0:
        return Shadows(100.0, 0.0)
    in_shadow = values < shadow_fraction * reference
    if not in_shadow.any() or in_shadow.all():
        return Shadows(float(100.0 * in_shadow.mean()), 0.0)
    contrast = 1.0 - np.median(values[in_shadow]) / np.median(values[~in_shadow])
    return Shadows(float(100.0 * in_shadow.mean()), float(contrast))


def pixels_of(segmentation_ids: np.ndarray, ids: np.ndarray) -> int:
    """Number of pixels whose segmentation id is one of ``ids`` (e.g. the drones' geoms)."""
    return int(np.isin(np.asarray(segmentation_ids), np.asarray(ids)).sum())


def light_dose_lux_h(illuminance_lux: np.ndarray, dt_s: float) -> float:
    """Exposure dose of a sampled illuminance series, lux·hours (rectangle rule)."""
    series = np.asarray(illuminance_lux, dtype=float)
    if dt_s <= 0:
        raise ValueError("dt_s must be > 0")
    return float(series.sum() * dt_s / 3600.0)


def grid_means(values: np.ndarray, mask: np.ndarray, cell_px: int) -> np.ndarray:
    """Means of ``values`` over the ``cell_px`` x ``cell_px`` cells lying wholly inside ``mask``
    (a calculation grid for U0 that one dark pixel cannot dominate), (K,) in row-major order."""
    values = np.asarray(values, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != values.shape or cell_px < 1:
        raise ValueError("mask must match values and cell_px must be >= 1")
    h, w = (values.shape[0] // cell_px) * cell_px, (values.shape[1] // cell_px) * cell_px
    shape = (h // cell_px, cell_px, w // cell_px, cell_px)
    inside = mask[:h, :w].reshape(shape).all(axis=(1, 3))
    sums = np.where(mask, values, 0.0)[:h, :w].reshape(shape).sum(axis=(1, 3))
    return sums[inside] / cell_px**2
