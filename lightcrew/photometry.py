"""Photometry shared by the airframe, the formation geometry and the light scores.

MuJoCo's classic renderer shades each vertex, for a spotlight with ``attenuation="0 0 1"``, as
``pixel/255 = albedo · diffuse · cos(incidence) · cos(off_axis)^exponent / d²`` (linear, additive,
clipped at 1; ``../shared/notes/rendering.md``). A light of ``I`` candela therefore renders exactly
like a physical point source when ``diffuse = I / full_scale_lux``, where ``full_scale_lux`` is the
illuminance at which a white (albedo 1) surface saturates the camera: it plays the camera's
exposure setting.
"""

from __future__ import annotations

import math

import numpy as np

DEFAULT_FULL_SCALE_LUX = 300.0
"""Illuminance that renders a white surface at pixel value 255 (the camera's exposure), lux."""

DEFAULT_INTENSITY_CD = 5000.0
"""On-axis luminous intensity of a light UAV's spotlight, candela: a ~3000 lm LED spot (with the
modelled cos⁹ beam the flux is I·2π/(n + 1) = 3140 lm). It was 2500 cd; at 2500 cd a key light
placed clear of the camera's view (about as far from the object as the camera, or farther) gives
half the 150 lux a conservator asks for, so most shots were dim (docs/mpc.md)."""

DEFAULT_CUTOFF_DEG = 45.0
"""Spot half-angle beyond which MuJoCo draws no light, degrees."""

DEFAULT_EXPONENT = 9.0
"""Spot falloff exponent n of cos(off-axis)^n: cos(45°)^9 ≈ 0.044 softens the cone edge; half
intensity at 22.6° off axis."""


def diffuse_from_candela(
    intensity_cd: float, full_scale_lux: float = DEFAULT_FULL_SCALE_LUX
) -> float:
    """MuJoCo ``light.diffuse`` (per channel) that renders ``intensity_cd`` candela, unitless."""
    if intensity_cd < 0 or full_scale_lux <= 0:
        raise ValueError("intensity_cd must be >= 0 and full_scale_lux > 0")
    return intensity_cd / full_scale_lux


def candela_from_diffuse(diffuse: float, full_scale_lux: float = DEFAULT_FULL_SCALE_LUX) -> float:
    """Inverse of :func:`diffuse_from_candela`, candela."""
    return diffuse * full_scale_lux


def spot_factor(off_axis_rad: np.ndarray | float, exponent: float, cutoff_rad: float) -> np.ndarray:
    """Relative intensity cos(off_axis)^n inside the cone, 0 outside it, unitless."""
    off_axis = np.asarray(off_axis_rad, dtype=float)
    inside = np.abs(off_axis) <= cutoff_rad
    return np.where(inside, np.cos(np.clip(off_axis, -np.pi / 2, np.pi / 2)) ** exponent, 0.0)


def illuminance_lux(
    intensity_cd: float,
    distance_m: np.ndarray | float,
    incidence_cos: np.ndarray | float = 1.0,
    spot: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Illuminance of a point source, E = I · spot · max(cos(incidence), 0) / d², lux."""
    d = np.asarray(distance_m, dtype=float)
    return intensity_cd * np.asarray(spot) * np.maximum(np.asarray(incidence_cos), 0.0) / d**2


def distance_for_illuminance(
    intensity_cd: float, target_lux: float, incidence_cos: float = 1.0
) -> float:
    """Light distance that gives ``target_lux`` on axis, d = sqrt(I · cos(incidence) / E), m."""
    if target_lux <= 0 or intensity_cd <= 0:
        raise ValueError("intensity_cd and target_lux must be > 0")
    return math.sqrt(intensity_cd * max(incidence_cos, 0.0) / target_lux)
