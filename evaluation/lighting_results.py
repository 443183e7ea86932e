"""Typed results of light scoring: the measures of one frame, of one segment, and the segment's
scores (:class:`SegmentLighting`, whose :meth:`~SegmentLighting.to_json` is the segment's entry
under ``lighting`` in ``metrics.json``). Types only: no rendering, no scoring rule.

Who fills them: :mod:`lightcrew.evaluation.frame_measures` (one frame, from the render passes),
:mod:`lightcrew.evaluation.lighting_scores` (frames to a segment, sub-scores and quality) and
:class:`lightcrew.evaluation.ooi_scores.LightScorer` (the pipeline). Definitions and units:
``docs/lighting_scores.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from lightcrew.evaluation.relief import ReliefScore


@dataclass(frozen=True)
class LightAngle:
    """A light's role angle χ and elevation, achieved vs requested, deg."""

    role: str
    achieved_deg: float
    requested_deg: float
    elevation_deg: float

    @property
    def error_deg(self) -> float:
        return abs((self.achieved_deg - self.requested_deg + 180.0) % 360.0 - 180.0)


@dataclass(frozen=True, eq=False)
class FrameImages:
    """Images kept for the contact sheet: the frame, the OoI mask, each light alone (role order)
    and the illuminance map (lux, NaN off the OoI)."""

    full: np.ndarray
    mask: np.ndarray
    light_alone: tuple[np.ndarray, ...]
    roles: tuple[str, ...]
    lux: np.ndarray


@dataclass(frozen=True)
class Grazing:
    """Side light over the OoI pixels of one frame: the grazing angle (median, deg), the share of
    the OoI within the grazing band (%), and the falloff along the rake (near/far ratio,
    exponent k of E ∝ d^-k)."""

    angle_deg: float
    in_band_pct: float
    falloff_near_far: float
    falloff_exponent: float


@dataclass(frozen=True, eq=False)
class FrameMeasures:
    """What one scored frame measures on its OoI (NaN where undefined): exposure (linear level,
    %), uniformity U0, shadows, illuminance (lux), key/fill ratio, rim index, drone-cast shadow
    (% of the mask), the OoI's pixels, light angles, drone pixels and lamps in the frame,
    ``grazing`` for side light (None when no side light reaches a visible OoI) and the images
    of the contact sheet."""

    exposure_mean: float
    clipped_pct: float
    crushed_pct: float
    uniformity_u0: float
    shadow_area_pct: float
    shadow_contrast: float
    illuminance_mean_lux: float
    key_fill_ratio: float
    rim_index: float
    drone_shadow_pct: float
    ooi_px: int
    angles: tuple[LightAngle, ...]
    drone_px: int
    lights_in_frame: int
    images: FrameImages
    grazing: Grazing | None = None


@dataclass(frozen=True, eq=False)
class SegmentMeasures:
    """What a segment measures (means over its scored frames; NaN where undefined), before it is
    scored.

    Exposure (linear level, %), uniformity U0, key/fill ratio (achieved and requested), rim
    index, shadow area (%) and contrast, light angles, drones and lights visible in the frame
    (pixels, count), the OoI's pixels in the frame (fewest over the frames: 0 = the camera
    missed it, and the image scores are None), drone-cast shadow on the OoI (% of the mask),
    illuminance (lux) and dose (lux·h) with the mission's limit; side light: grazing angle over
    the OoI (median, deg, and % of the OoI within 5–15°), falloff along the rake (near/far
    ratio, exponent), relief scores (raking and frontal).
    """

    segment_index: int
    ooi: str
    technique: str
    times_s: tuple[float, ...]
    exposure_mean: float
    clipped_pct: float
    crushed_pct: float
    uniformity_u0: float
    key_fill_ratio: float
    key_fill_ratio_requested: float
    rim_index: float
    shadow_area_pct: float
    shadow_contrast: float
    light_angles: tuple[LightAngle, ...]
    drone_in_frame_px: int
    lights_in_frame: int
    drone_shadow_pct: float
    illuminance_mean_lux: float
    target_lux: float
    dose_lux_h: float
    dose_limit_lux_h: float | None
    ooi_in_frame_px: int = 0
    grazing_angle_deg: float = float("nan")
    grazing_in_band_pct: float = float("nan")
    falloff_near_far: float = float("nan")
    falloff_exponent: float = float("nan")
    relief: ReliefScore | None = None
    relief_frontal: ReliefScore | None = None


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


@dataclass(frozen=True, eq=False)
class SegmentLighting(SegmentMeasures):
    """Lighting scores of one segment: its :class:`SegmentMeasures`, the ``sub_scores`` and the
    overall ``quality`` in [0, 1] (``docs/lighting_scores.md``), and the middle frame's images
    for the contact sheet."""

    quality: float = float("nan")
    sub_scores: dict[str, float] = field(default_factory=dict)
    images: FrameImages | None = field(default=None, repr=False)
    schedule: dict[str, object] | None = None
    """A light schedule's scores (:mod:`lightcrew.evaluation.rti_run`): under ``"rti"`` the
    RTI fit's errors, relief and outputs, or under ``"relief_multi_azimuth"`` the rakes' fused
    relief per defect kind and axis; None without a schedule."""

    @classmethod
    def scored(
        cls,
        measures: SegmentMeasures,
        quality: float,
        sub_scores: dict[str, float],
        images: FrameImages | None,
    ) -> SegmentLighting:
        """``measures`` with their scores and images."""
        kept = {f.name: getattr(measures, f.name) for f in fields(SegmentMeasures)}
        return cls(**kept, quality=quality, sub_scores=sub_scores, images=images)

    def to_json(self) -> dict[str, object]:
        """The segment's entry under ``lighting`` in metrics.json (floats; NaN becomes None)."""
        number = _number
        out: dict[str, object] = {
            "segment": self.segment_index,
            "ooi": self.ooi,
            "technique": self.technique,
            "times_s": list(self.times_s),
            "exposure_mean": number(self.exposure_mean),
            "clipped_pct": number(self.clipped_pct),
            "crushed_pct": number(self.crushed_pct),
            "uniformity_u0": number(self.uniformity_u0),
            "key_fill_ratio": number(self.key_fill_ratio),
            "key_fill_ratio_requested": number(self.key_fill_ratio_requested),
            "rim_index": number(self.rim_index),
            "shadow_area_pct": number(self.shadow_area_pct),
            "shadow_contrast": number(self.shadow_contrast),
            "light_angles": [
                {
                    "role": a.role,
                    "achieved_deg": number(a.achieved_deg),
                    "requested_deg": number(a.requested_deg),
                    "error_deg": number(a.error_deg),
                    "elevation_deg": number(a.elevation_deg),
                }
                for a in self.light_angles
            ],
            "ooi_in_frame_px": int(self.ooi_in_frame_px),
            "drone_in_frame_px": int(self.drone_in_frame_px),
            "lights_in_frame": int(self.lights_in_frame),
            "drone_shadow_pct": number(self.drone_shadow_pct),
            "illuminance_mean_lux": number(self.illuminance_mean_lux),
            "target_lux": number(self.target_lux),
            "dose_lux_h": number(self.dose_lux_h),
            "dose_limit_lux_h": number(self.dose_limit_lux_h),
            "quality": number(self.quality),
            "sub_scores": {k: number(v) for k, v in self.sub_scores.items()},
        }
        if self.technique == "side_light":
            out["grazing_angle_deg"] = number(self.grazing_angle_deg)
            out["grazing_in_band_pct"] = number(self.grazing_in_band_pct)
            out["falloff_near_far"] = number(self.falloff_near_far)
            out["falloff_exponent"] = number(self.falloff_exponent)
            for key, score in (("relief", self.relief), ("relief_frontal", self.relief_frontal)):
                out[key] = (
                    {
                        k: number(v) if isinstance(v, float) else v
                        for k, v in score.to_json().items()
                    }
                    if score
                    else None
                )
        if self.schedule is not None:
            out.update(self.schedule)
        return out
