"""Per-OoI lighting scores of one mission segment, from offscreen renders at the leader's camera.

Entry point for the runner: :class:`LightScorer` (one per run: it owns the scoring scenes and
their GL contexts) and its :meth:`LightScorer.score_segment`, which takes the segment and the
:class:`~lightcrew.evaluation.lighting_frames.FrameState` at each selected instant
(:func:`~lightcrew.evaluation.lighting_frames.scoring_times`) and returns a
:class:`SegmentLighting` whose :meth:`SegmentLighting.to_json` is the segment's entry under
``lighting`` in ``metrics.json``. Definitions, units and the overall quality score:
``docs/lighting_scores.md``.

Per frame: the render passes of :mod:`lightcrew.evaluation.light_renders`; the OoI mask from the
segmentation render (the OoI body's geoms); the illuminance map
``E = Σ_k full_scale · Y_k / Y_albedo`` from the light-alone renders (lux). Side-light segments
add a zoomed detail frame of the OoI at high resolution with fine shadow maps for the relief
detector (:mod:`lightcrew.evaluation.relief`), and the same detector on a frontal-light detail
frame for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lightcrew.evaluation import light_metrics as lm
from lightcrew.evaluation import relief
from lightcrew.evaluation.light_renders import CameraPose, RenderPasses, ScoringScene
from lightcrew.evaluation.lighting_frames import (
    FrameState,
    achieved_role_angle_deg,
    requested_role_angle_deg,
)
from lightcrew.evaluation.photometric_model import (
    DEFAULT_EXPOSURE,
    Exposure,
    Spotlight,
    SurfacePoints,
    camera_ray_directions,
    lux_from_levels,
    surface_points_through,
    visible_from,
)
from lightcrew.evaluation.relief_truth import ReliefTruth, load_relief_truth
from lightcrew.mission.loader import Mission
from lightcrew.mission.types import Segment
from lightcrew.sim.scene import SceneInfo

GRAZING_BAND_DEG = (5.0, 15.0)
"""Conservation practice for raking light: 5–15° between the light and the surface."""

EXPOSURE_TARGET = 0.4
"""Linear mean level the exposure sub-score aims at on the OoI (linear mid-grey is 0.18–0.5)."""

DRONE_SHADOW_DROP = 0.8
"""An OoI pixel is in a drone's shadow when the drones' shadows take more than 20 % of its light."""

REACHED_LEVEL = 1.0 / 255.0
"""A pixel is reached by a light when its light-alone level (full precision, re-exposed when dim)
exceeds this: a shadowed pixel reads 0 there. 4/255 on 8-bit levels dropped most of a dimmed
fill's pixels on the dark gilt pulpit and biased the key:fill median (2.94 for 1.96 set)."""

U0_CELL_PX = 8
"""U0 is evaluated on a grid of cell means of this many pixels per side (a calculation grid)."""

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
}
"""Weights of the sub-scores (each in [0, 1]) in the overall quality; missing ones renormalise."""


@dataclass(frozen=True)
class ScoringSettings:
    """Image sizes (pixels) of scoring frames and relief detail frames, the relief frames'
    shadow-map size, and whether a frontal-light reference is scored for side-light segments."""

    width: int = 320
    height: int = 240
    relief_width: int = 1280
    relief_height: int = 960
    relief_shadowsize: int = 8192
    frontal_reference: bool = True
    exposure: Exposure = DEFAULT_EXPOSURE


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


@dataclass(frozen=True, eq=False)
class SegmentLighting:
    """Lighting scores of one segment (means over its scored frames; NaN where undefined).

    Exposure (linear level, %), uniformity U0, key/fill ratio (achieved and requested), rim
    index, shadow area (%) and contrast, light angles, drones and lights visible in the frame
    (pixels, count), the OoI's pixels in the frame (fewest over the frames: 0 = the camera
    missed it, and the image scores are None), drone-cast shadow on the OoI (% of the mask),
    illuminance (lux) and dose (lux·h) with the mission's limit; side light: grazing angle over
    the OoI (median, deg, and % of the OoI within 5–15°), falloff along the rake (near/far
    ratio, exponent), relief scores (raking and frontal). ``quality`` in [0, 1]
    (``docs/lighting_scores.md``).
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
    relief: relief.ReliefScore | None = None
    relief_frontal: relief.ReliefScore | None = None
    quality: float = float("nan")
    sub_scores: dict[str, float] = field(default_factory=dict)
    images: FrameImages | None = field(default=None, repr=False)

    def to_json(self) -> dict[str, object]:
        """The segment's entry under ``lighting`` in metrics.json (floats; NaN becomes None)."""

        def number(value: float | None) -> float | None:
            return None if value is None or not math.isfinite(value) else float(value)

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
        return out


@dataclass(frozen=True, eq=False)
class _FrameScores:
    values: dict[str, float]
    angles: tuple[LightAngle, ...]
    drone_px: int
    lights_in_frame: int
    images: FrameImages


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def _clip01(value: float) -> float:
    return float(np.clip(value, 0.0, 1.0)) if math.isfinite(value) else 0.0


def quality_score(technique: str, sub_scores: dict[str, float]) -> float:
    """Weighted mean of the available sub-scores (QUALITY_WEIGHTS), in [0, 1]."""
    weights = QUALITY_WEIGHTS[technique]
    used = {k: w for k, w in weights.items() if k in sub_scores}
    total = sum(used.values())
    return sum(w * _clip01(sub_scores[k]) for k, w in used.items()) / total if total else 0.0


class LightScorer:
    """Scores segments of one mission in one scene; use as a context manager (closes GL)."""

    def __init__(
        self,
        mission: Mission,
        scene: SceneInfo,
        settings: ScoringSettings | None = None,
    ) -> None:
        self.mission = mission
        self.scene = scene
        self.settings = settings or ScoringSettings()
        lights = max(1, len(mission.formation.followers))
        self.frame_scene = ScoringScene(
            scene.path,
            self.settings.width,
            self.settings.height,
            max_lights=lights,
            exposure=self.settings.exposure,
        )
        self._relief_scene: ScoringScene | None = None
        self._lights = lights

    def __enter__(self) -> LightScorer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.frame_scene.close()
        if self._relief_scene is not None:
            self._relief_scene.close()

    @property
    def relief_scene(self) -> ScoringScene:
        if self._relief_scene is None:
            s = self.settings
            self._relief_scene = ScoringScene(
                self.scene.path,
                s.relief_width,
                s.relief_height,
                max_lights=self._lights + 1,  # + the frontal reference light
                exposure=s.exposure,
                shadowsize=s.relief_shadowsize,
            )
        return self._relief_scene

    # -- one frame -------------------------------------------------------------------------

    def _frame(self, segment: Segment, state: FrameState) -> _FrameScores:
        sc = self.frame_scene
        ooi = self.scene.ooi(segment.ooi)
        passes = sc.render_passes(state.camera, state.lights, state.drones)
        mask = np.isin(passes.geom_ids, sc.body_geom_ids(ooi.body))
        albedo = lm.luma(passes.albedo)
        alone = passes.light_alone_levels or passes.light_alone  # full-precision linear levels
        lux_each = [
            np.nan_to_num(lux_from_levels(lm.luma(img), albedo, self.settings.exposure))
            for img in alone
        ]
        lux = np.sum(lux_each, axis=0) if lux_each else np.zeros(mask.shape)
        lux_on = np.where(mask & (albedo >= 0.02), lux, np.nan)
        readable = mask & np.isfinite(lux_on)
        exposure = lm.exposure(passes.full, mask)
        cells = lm.grid_means(np.nan_to_num(lux_on), readable, U0_CELL_PX)
        shadows = lm.shadows(lm.shading(passes.full, passes.albedo), mask)
        roles = tuple(light.role for light in state.lights)
        values = {
            "exposure_mean": exposure.mean,
            "clipped_pct": exposure.clipped_pct,
            "crushed_pct": exposure.crushed_pct,
            "uniformity_u0": lm.uniformity_u0(cells, np.ones(cells.shape, bool)),
            "shadow_area_pct": shadows.area_pct,
            "shadow_contrast": shadows.contrast,
            "illuminance_mean_lux": float(np.nanmean(lux_on)) if readable.any() else float("nan"),
            "key_fill_ratio": float("nan"),
            "rim_index": float("nan"),
            "drone_shadow_pct": self._drone_shadow_pct(passes, mask),
            "ooi_px": float(mask.sum()),
        }
        if "key" in roles and "fill" in roles:
            values["key_fill_ratio"] = lm.key_fill_ratio(
                alone[roles.index("key")], alone[roles.index("fill")], mask, REACHED_LEVEL
            )
        if "back" in roles:
            values["rim_index"] = lm.rim_index(alone[roles.index("back")], mask)
        angles = tuple(
            LightAngle(
                role=light.role,
                achieved_deg=achieved_role_angle_deg(
                    state.camera.position_m, ooi.target_m, light.position_m
                )[0],
                requested_deg=requested_role_angle_deg(light.role, segment.technique, self.mission),
                elevation_deg=achieved_role_angle_deg(
                    state.camera.position_m, ooi.target_m, light.position_m
                )[1],
            )
            for light in state.lights
            if light.role
        )
        if segment.technique == "side_light":
            values.update(self._grazing(passes, mask, lux_on, state.lights, ooi.normal))
        drone_px = lm.pixels_of(passes.geom_ids, sc.drone_geom_ids)
        images = FrameImages(passes.full, mask, passes.light_alone, roles, lux_on)
        return _FrameScores(values, angles, drone_px, self._lights_in_frame(passes), images)

    def _drone_shadow_pct(self, passes: RenderPasses, mask: np.ndarray) -> float:
        if not passes.drones or not mask.any():
            return 0.0
        with_drones = lm.luma(passes.full)
        without = lm.luma(passes.full_without_drone_shadows)
        shadowed = mask & (without > lm.CRUSHED_LEVEL) & (with_drones < DRONE_SHADOW_DROP * without)
        return float(100.0 * shadowed.sum() / mask.sum())

    def _lights_in_frame(self, passes: RenderPasses) -> int:
        """Spotlights whose lamp lies inside the camera's view and is not hidden by the scene."""
        sc = self.frame_scene
        cam = passes.camera
        xmat = cam.xmat
        tan_v = math.tan(math.radians(cam.fovy_deg) / 2)
        tan_h = tan_v * sc.width / sc.height
        count = 0
        for light in passes.lights:
            rel = (light.position_m - cam.position_m) @ xmat  # right, up, backward
            depth = -rel[2]
            if depth <= 0 or abs(rel[0]) > tan_h * depth or abs(rel[1]) > tan_v * depth:
                continue
            if visible_from(sc.model, sc.data, cam.position_m, light.position_m[None, :])[0]:
                count += 1
        return count

    def _surface(self, sc: ScoringScene, camera: CameraPose) -> SurfacePoints:
        directions = camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
        return surface_points_through(sc.model, sc.data, camera.position_m, directions)

    def _grazing(
        self,
        passes: RenderPasses,
        mask: np.ndarray,
        lux_on: np.ndarray,
        lights: tuple[Spotlight, ...],
        normal: np.ndarray,
    ) -> dict[str, float]:
        """Grazing angle and falloff of the brightest side light over the OoI pixels."""
        sides = [k for k, light in enumerate(lights) if light.role in ("side", "key", "fill")]
        if not sides or not mask.any():
            return {}
        surface = self._surface(self.frame_scene, passes.camera)
        points = surface.points_m.reshape(*mask.shape, 3)[mask]
        on = np.isfinite(points).all(axis=1)
        lux = lux_on[mask]
        alone = passes.light_alone_levels or passes.light_alone
        key = max(sides, key=lambda k: float(np.nanmean(lm.luma(alone[k])[mask])))
        angle = relief.grazing_angle_deg(lights[key].position_m, points[on], normal)
        near_far, exponent = relief.rake_falloff(lux[on], lights[key].position_m, points[on])
        low, high = GRAZING_BAND_DEG
        return {
            "grazing_angle_deg": float(np.median(angle)),
            "grazing_in_band_pct": float(100.0 * np.mean((angle >= low) & (angle <= high))),
            "falloff_near_far": near_far,
            "falloff_exponent": exponent,
        }

    # -- relief ----------------------------------------------------------------------------

    def detail_camera(self, camera: CameraPose, ooi_body: str, margin: float = 1.05) -> CameraPose:
        """The camera zoomed so that the OoI's geoms just fill the relief frame."""
        sc = self.relief_scene
        sc.pose(camera, ())
        geoms = sc.body_geom_ids(ooi_body)
        corners = []
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        for g in geoms:
            centre, half = sc.model.geom_aabb[g, :3], sc.model.geom_aabb[g, 3:]
            local = centre + signs * half
            corners.append(sc.data.geom_xpos[g] + local @ sc.data.geom_xmat[g].reshape(3, 3).T)
        rel = (np.concatenate(corners) - camera.position_m) @ camera.xmat
        depth = np.maximum(-rel[:, 2], 1e-6)
        aspect = sc.width / sc.height
        tan_half = margin * max(
            np.max(np.abs(rel[:, 1]) / depth), np.max(np.abs(rel[:, 0]) / depth) / aspect
        )
        return camera.zoomed(2.0 * math.degrees(math.atan(tan_half)))

    def relief_frames(
        self, camera: CameraPose, lights: tuple[Spotlight, ...], ooi_body: str
    ) -> list[relief.RakeFrame]:
        """One detail frame per light (that light alone) for the relief detector."""
        sc = self.relief_scene
        ooi = next(o for o in self.scene.oois if o.body == ooi_body)
        sc.pose(camera, lights)
        albedo = sc.render_albedo()
        geom_ids = sc.render_geom_ids()
        ooi_geoms = sc.body_geom_ids(ooi_body)
        return [
            relief.RakeFrame(
                light_alone=sc.render_light_alone(k),
                albedo=albedo,
                geom_ids=geom_ids,
                ooi_geom_ids=ooi_geoms,
                travel_px=relief.travel_in_image(
                    light.position_m, ooi.target_m, ooi.normal, camera.xmat
                ),
            )
            for k, light in enumerate(lights)
        ]

    def detect_relief(
        self, frames: list[relief.RakeFrame], camera: CameraPose, truth: ReliefTruth
    ) -> relief.ReliefScore:
        """Run the tile or smooth-surface detector and score it against ``truth``."""
        sc = self.relief_scene
        if truth.kind == "tiles":
            findings = relief.detect_tiles(frames, fringe_px=max(3, round(6 * sc.width / 1280)))
            detected = sc.data.geom_xpos[findings.flagged_geom_ids]
        else:
            scale = sc.width / 640
            centres = []
            for frame in frames:
                centres += relief.detect_bulges(
                    frame,
                    trend_px=15 * scale,
                    energy_px=4 * scale,
                    min_area_px=int(150 * scale**2),
                    edge_px=int(20 * scale),
                )
            detected = self._pixels_to_world(camera, centres)
            detected = _merge_close(detected, truth.match_radius_m)
        return relief.score_detections(detected, truth.centres_m, truth.match_radius_m)

    def _pixels_to_world(self, camera: CameraPose, centres: list[np.ndarray]) -> np.ndarray:
        if not centres:
            return np.zeros((0, 3))
        sc = self.relief_scene
        rays = camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
        picked = np.array([rays[round(c[1]), round(c[0])] for c in centres], dtype=float)
        surface = surface_points_through(sc.model, sc.data, camera.position_m, picked)
        return surface.points_m[np.isfinite(surface.points_m).all(axis=1)]

    # -- one segment -----------------------------------------------------------------------

    def score_segment(
        self, segment_index: int, states: list[FrameState], relief_scoring: bool = True
    ) -> SegmentLighting:
        """Score segment ``segment_index`` of the mission from its selected frames' states."""
        if not states:
            raise ValueError("score_segment needs at least one FrameState")
        segment = self.mission.path.segments[segment_index]
        frames = [self._frame(segment, s) for s in states]
        keys = sorted({k for f in frames for k in f.values})
        mean = {k: _nanmean([f.values.get(k, np.nan) for f in frames]) for k in keys}
        angles = frames[len(frames) // 2].angles
        relief_score = relief_frontal = None
        ooi = self.scene.ooi(segment.ooi)
        truth = load_relief_truth(self.scene.path, ooi.body)
        if segment.technique == "side_light" and relief_scoring and truth is not None:
            state = states[len(states) // 2]
            detail = self.detail_camera(state.camera, ooi.body)
            sides = tuple(light for light in state.lights if light.role in ("side", "key", "fill"))
            lights = sides
            frontal = self.settings.frontal_reference and bool(state.lights)
            if frontal:
                lights += (frontal_light(state.camera, ooi.target_m, state.lights[0]),)
            frames_ = self.relief_frames(detail, lights, ooi.body)
            relief_score = self.detect_relief(frames_[: len(sides)], detail, truth)
            if frontal:
                relief_frontal = self.detect_relief(frames_[len(sides) :], detail, truth)
        # The final hover belongs to the last segment (docs/missions.md).
        last = segment_index == len(self.mission.path.segments) - 1
        exposed_s = segment.duration_s + (self.mission.hold_s if last else 0.0)
        dose = lm.light_dose_lux_h(np.array([mean["illuminance_mean_lux"]]), exposed_s)
        limit = segment.dose_limit_lux_h
        result_fields = dict(
            segment_index=segment_index,
            ooi=segment.ooi,
            technique=segment.technique,
            times_s=tuple(s.t_s for s in states),
            exposure_mean=mean["exposure_mean"],
            clipped_pct=mean["clipped_pct"],
            crushed_pct=mean["crushed_pct"],
            uniformity_u0=mean["uniformity_u0"],
            key_fill_ratio=mean["key_fill_ratio"],
            key_fill_ratio_requested=segment.key_fill_ratio,
            rim_index=mean["rim_index"],
            shadow_area_pct=mean["shadow_area_pct"],
            shadow_contrast=mean["shadow_contrast"],
            light_angles=angles,
            drone_in_frame_px=int(max(f.drone_px for f in frames)),
            lights_in_frame=int(max(f.lights_in_frame for f in frames)),
            drone_shadow_pct=mean["drone_shadow_pct"],
            ooi_in_frame_px=int(min(f.values["ooi_px"] for f in frames)),
            illuminance_mean_lux=mean["illuminance_mean_lux"],
            target_lux=segment.target_lux,
            dose_lux_h=dose,
            dose_limit_lux_h=limit,
            grazing_angle_deg=mean.get("grazing_angle_deg", float("nan")),
            grazing_in_band_pct=mean.get("grazing_in_band_pct", float("nan")),
            falloff_near_far=mean.get("falloff_near_far", float("nan")),
            falloff_exponent=mean.get("falloff_exponent", float("nan")),
            relief=relief_score,
            relief_frontal=relief_frontal,
        )
        subs = sub_scores(segment, result_fields)
        return SegmentLighting(
            **result_fields,
            quality=quality_score(segment.technique, subs),
            sub_scores=subs,
            images=frames[len(frames) // 2].images,
        )


def frontal_light(camera: CameraPose, target_m: np.ndarray, like: Spotlight) -> Spotlight:
    """A reference light beside the camera (0.3 m to its right), aimed at the target, with the
    photometry of ``like``: the frontal light relief scores are compared with."""
    right = camera.xmat[:, 0]
    position = camera.position_m + 0.3 * right
    return Spotlight.aimed_at(
        position,
        target_m,
        intensity_cd=like.intensity_cd,
        cutoff_deg=like.cutoff_deg,
        exponent=like.exponent,
        role="frontal",
    )


def _merge_close(points: np.ndarray, radius: float) -> np.ndarray:
    """Merge detections closer than ``radius`` (the same defect seen in several frames)."""
    kept: list[np.ndarray] = []
    for p in points:
        if all(np.linalg.norm(p - q) > radius for q in kept):
            kept.append(p)
    return np.array(kept).reshape(-1, 3)


def sub_scores(segment: Segment, r: dict[str, object]) -> dict[str, float]:
    """Sub-scores in [0, 1] (``docs/lighting_scores.md``) from a segment's scores ``r``."""

    def f(key: str) -> float:
        value = r[key]
        return float(value) if value is not None else float("nan")  # type: ignore[arg-type]

    out: dict[str, float] = {}
    mean = f("exposure_mean")
    out["exposure"] = (
        _clip01(1.0 - abs(math.log2(mean / EXPOSURE_TARGET)) / 2.0)
        * (1.0 - _clip01((f("clipped_pct") + f("crushed_pct")) / 100.0))
        if mean > 0
        else 0.0
    )
    drone_penalty = f("drone_in_frame_px") / 500.0 + f("lights_in_frame") * 0.5
    out["drones"] = _clip01(1.0 - drone_penalty - f("drone_shadow_pct") / 5.0)
    limit = r["dose_limit_lux_h"]
    dose = f("dose_lux_h")
    out["dose"] = 1.0 if limit is None or dose <= float(limit) else float(limit) / dose  # type: ignore[arg-type]
    angles: tuple[LightAngle, ...] = r["light_angles"]  # type: ignore[assignment]
    if segment.technique == "three_point":
        ratio = f("key_fill_ratio")
        out["key_fill"] = (
            _clip01(1.0 - abs(math.log2(ratio / segment.key_fill_ratio)) / 2.0)
            if ratio > 0 and math.isfinite(ratio)
            else 0.0
        )
        errors = [a.error_deg for a in angles if a.role in ("key", "fill")]
        out["angle"] = _clip01(1.0 - float(np.mean(errors)) / 45.0) if errors else 0.0
        out["uniformity"] = _clip01(f("uniformity_u0") / 0.4)
    else:
        band = f("grazing_in_band_pct")
        out["grazing"] = band / 100.0 if math.isfinite(band) else 0.0
        score: relief.ReliefScore | None = r["relief"]  # type: ignore[assignment]
        if score is not None:
            p = 0.0 if math.isnan(score.precision) else score.precision
            out["relief"] = 2 * p * score.recall / (p + score.recall) if p + score.recall else 0.0
    return out


def dose_by_ooi(results: list[SegmentLighting]) -> dict[str, dict[str, float | bool | None]]:
    """Light dose per OoI summed over its scored segments (lux·h) against the mission's limit
    for that OoI (the tightest ``dose_limit_lux_h`` of its segments; None: no limit)."""
    out: dict[str, dict[str, float | bool | None]] = {}
    for r in results:
        entry = out.setdefault(r.ooi, {"dose_lux_h": 0.0, "dose_limit_lux_h": None})
        if math.isfinite(r.dose_lux_h):
            entry["dose_lux_h"] = float(entry["dose_lux_h"]) + r.dose_lux_h  # type: ignore[arg-type]
        if r.dose_limit_lux_h is not None:
            limit = entry["dose_limit_lux_h"]
            entry["dose_limit_lux_h"] = (
                r.dose_limit_lux_h if limit is None else min(float(limit), r.dose_limit_lux_h)  # type: ignore[arg-type]
            )
    for entry in out.values():
        limit = entry["dose_limit_lux_h"]
        entry["within_limit"] = limit is None or float(entry["dose_lux_h"]) <= float(limit)  # type: ignore[arg-type]
    return out
