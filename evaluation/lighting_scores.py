"""Pure lighting scores: a segment's frames to its measures, the sub-scores and the overall
quality in [0, 1], and the light dose per OoI. Typed values and arrays in, typed values out; no
rendering (definitions: ``docs/lighting_scores.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lightcrew.evaluation import light_metrics as lm
from lightcrew.evaluation.lighting_results import (
    FrameImages,
    FrameMeasures,
    SegmentLighting,
    SegmentMeasures,
)
from lightcrew.evaluation.relief import ReliefScore
from lightcrew.mission.types import Segment

EXPOSURE_TARGET = 0.4
"""Linear mean level the exposure sub-score aims at on the OoI (linear mid-grey is 0.18–0.5)."""

QUALITY_WEIGHTS = {
    "three_point": {
        "exposure": 0.2,
        "key_fill": 0.2,
        "angle": 0.2,
        "uniformity": 0.1,
        "drones": 0.2,
        "dose": 0.1,
    },
    "side_light": {
        "exposure": 0.1,
        "grazing": 0.3,
        "relief": 0.3,
        "drones": 0.2,
        "dose": 0.1,
    },
    # RTI: its frames' exposure, drones and dose here; the fit's own scores (normal-map error,
    # relief) are reported beside them (lightcrew.evaluation.rti_run), not weighted in.
    "rti": {"exposure": 0.3, "drones": 0.4, "dose": 0.3},
}
"""Weights of the sub-scores (each in [0, 1]) in the overall quality; missing ones renormalise."""


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _clip01(value: float) -> float:
    return float(np.clip(value, 0.0, 1.0)) if math.isfinite(value) else 0.0


def segment_measures(
    segment_index: int,
    segment: Segment,
    frames: Sequence[FrameMeasures],
    times_s: tuple[float, ...],
    exposed_s: float,
    relief: ReliefScore | None = None,
    relief_frontal: ReliefScore | None = None,
) -> SegmentMeasures:
    """A segment's measures from its scored ``frames`` (taken at ``times_s``): means over the
    frames (NaN ignored), the light angles of the middle frame, the most drones and lamps in any
    frame, the fewest OoI pixels, and the dose over ``exposed_s`` (s) at the mean illuminance."""
    if not frames:
        raise ValueError("segment_measures needs at least one frame")

    mean = _nanmean
    nan = float("nan")
    grazing = [f.grazing for f in frames]
    illuminance = mean([f.illuminance_mean_lux for f in frames])
    return SegmentMeasures(
        segment_index=segment_index,
        ooi=segment.ooi,
        technique=segment.technique,
        times_s=times_s,
        exposure_mean=mean([f.exposure_mean for f in frames]),
        clipped_pct=mean([f.clipped_pct for f in frames]),
        crushed_pct=mean([f.crushed_pct for f in frames]),
        uniformity_u0=mean([f.uniformity_u0 for f in frames]),
        key_fill_ratio=mean([f.key_fill_ratio for f in frames]),
        key_fill_ratio_requested=segment.key_fill_ratio,
        rim_index=mean([f.rim_index for f in frames]),
        shadow_area_pct=mean([f.shadow_area_pct for f in frames]),
        shadow_contrast=mean([f.shadow_contrast for f in frames]),
        light_angles=frames[len(frames) // 2].angles,
        drone_in_frame_px=int(max(f.drone_px for f in frames)),
        lights_in_frame=int(max(f.lights_in_frame for f in frames)),
        drone_shadow_pct=mean([f.drone_shadow_pct for f in frames]),
        ooi_in_frame_px=int(min(f.ooi_px for f in frames)),
        illuminance_mean_lux=illuminance,
        target_lux=segment.target_lux,
        dose_lux_h=lm.light_dose_lux_h(np.array([illuminance]), exposed_s),
        dose_limit_lux_h=segment.dose_limit_lux_h,
        grazing_angle_deg=mean([g.angle_deg if g else nan for g in grazing]),
        grazing_in_band_pct=mean([g.in_band_pct if g else nan for g in grazing]),
        falloff_near_far=mean([g.falloff_near_far if g else nan for g in grazing]),
        falloff_exponent=mean([g.falloff_exponent if g else nan for g in grazing]),
        relief=relief,
        relief_frontal=relief_frontal,
    )


def sub_scores(segment: Segment, m: SegmentMeasures) -> dict[str, float]:
    """Sub-scores in [0, 1] (``docs/lighting_scores.md``) from a segment's measures ``m``."""
    out: dict[str, float] = {}
    mean = float(m.exposure_mean)
    out["exposure"] = (
        _clip01(1.0 - abs(math.log2(mean / EXPOSURE_TARGET)) / 2.0)
        * (1.0 - _clip01((float(m.clipped_pct) + float(m.crushed_pct)) / 100.0))
        if mean > 0
        else 0.0
    )
    drone_penalty = float(m.drone_in_frame_px) / 500.0 + float(m.lights_in_frame) * 0.5
    out["drones"] = _clip01(1.0 - drone_penalty - float(m.drone_shadow_pct) / 5.0)
    limit = m.dose_limit_lux_h
    dose = float(m.dose_lux_h)
    out["dose"] = 1.0 if limit is None or dose <= float(limit) else float(limit) / dose
    if segment.technique == "three_point":
        ratio = float(m.key_fill_ratio)
        out["key_fill"] = (
            _clip01(1.0 - abs(math.log2(ratio / segment.key_fill_ratio)) / 2.0)
            if ratio > 0 and math.isfinite(ratio)
            else 0.0
        )
        errors = [a.error_deg for a in m.light_angles if a.role in ("key", "fill")]
        out["angle"] = _clip01(1.0 - float(np.mean(errors)) / 45.0) if errors else 0.0
        out["uniformity"] = _clip01(float(m.uniformity_u0) / 0.4)
    elif segment.technique == "side_light":
        band = float(m.grazing_in_band_pct)
        out["grazing"] = band / 100.0 if math.isfinite(band) else 0.0
        score = m.relief
        if score is not None:
            p = 0.0 if math.isnan(score.precision) else score.precision
            out["relief"] = 2 * p * score.recall / (p + score.recall) if p + score.recall else 0.0
    return out


def quality_score(technique: str, sub_scores: dict[str, float]) -> float:
    """Weighted mean of the available sub-scores (QUALITY_WEIGHTS), in [0, 1]."""
    weights = QUALITY_WEIGHTS[technique]
    used = {k: w for k, w in weights.items() if k in sub_scores}
    total = sum(used.values())
    return sum(w * _clip01(sub_scores[k]) for k, w in used.items()) / total if total else 0.0


def score_measures(
    segment: Segment, measures: SegmentMeasures, images: FrameImages | None = None
) -> SegmentLighting:
    """The segment's scores: its ``measures`` with their sub-scores and overall quality."""
    subs = sub_scores(segment, measures)
    return SegmentLighting.scored(
        measures, quality_score(segment.technique, subs), subs, images=images
    )


@dataclass(frozen=True)
class OoiDose:
    """Light dose on one OoI summed over its scored segments (lux·h) and the tightest limit of
    those segments (lux·h; None: no limit)."""

    dose_lux_h: float
    dose_limit_lux_h: float | None

    @property
    def within_limit(self) -> bool:
        limit = self.dose_limit_lux_h
        return limit is None or float(self.dose_lux_h) <= float(limit)

    def to_json(self) -> dict[str, float | bool | None]:
        return {
            "dose_lux_h": self.dose_lux_h,
            "dose_limit_lux_h": self.dose_limit_lux_h,
            "within_limit": self.within_limit,
        }


def doses_by_ooi(results: Sequence[SegmentMeasures]) -> dict[str, OoiDose]:
    """Light dose per OoI (in the order the OoIs first appear in ``results``): NaN doses are
    left out of the sum, the limit is the tightest ``dose_limit_lux_h`` of the OoI's segments."""
    totals: dict[str, float] = {}
    limits: dict[str, float | None] = {}
    for r in results:
        total = totals.setdefault(r.ooi, 0.0)
        limit = limits.setdefault(r.ooi, None)
        if math.isfinite(r.dose_lux_h):
            totals[r.ooi] = float(total) + r.dose_lux_h
        if r.dose_limit_lux_h is not None:
            limits[r.ooi] = (
                r.dose_limit_lux_h if limit is None else min(float(limit), r.dose_limit_lux_h)
            )
    return {ooi: OoiDose(totals[ooi], limits[ooi]) for ooi in totals}


def dose_by_ooi(results: Sequence[SegmentMeasures]) -> dict[str, dict[str, float | bool | None]]:
    """:func:`doses_by_ooi` as it goes to metrics.json (``lighting_dose_by_ooi``): per OoI,
    ``dose_lux_h``, ``dose_limit_lux_h`` and ``within_limit``."""
    return {ooi: dose.to_json() for ooi, dose in doses_by_ooi(results).items()}
