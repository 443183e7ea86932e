"""Per-OoI lighting scores of one mission segment, from offscreen renders at the leader's camera.

Entry point for the runner: :class:`LightScorer` (one per run: it owns the scoring scenes and
their GL contexts) and its :meth:`LightScorer.score_segment`, which takes the segment and the
:class:`~lightcrew.evaluation.lighting_frames.FrameState` at each selected instant
(:func:`~lightcrew.evaluation.lighting_frames.scoring_times`) and returns a
:class:`~lightcrew.evaluation.lighting_results.SegmentLighting` whose ``to_json()`` is the
segment's entry under ``lighting`` in ``metrics.json``. Definitions, units and the overall
quality score: ``docs/lighting_scores.md``.

The pipeline, one module a step:

* :mod:`~lightcrew.evaluation.frame_measures`: render each frame and measure the OoI in it;
* :mod:`~lightcrew.evaluation.relief_scoring`: side light on an OoI with ground truth: zoomed
  detail frames, the relief detector and its score (and the same on a frontal reference light);
* :mod:`~lightcrew.evaluation.lighting_scores`: pure: frames to the segment's measures,
  sub-scores, quality, dose per OoI;
* :mod:`~lightcrew.evaluation.lighting_results`: the typed results.
"""

from __future__ import annotations

from dataclasses import dataclass

from lightcrew.evaluation.frame_measures import measure_frame
from lightcrew.evaluation.light_renders import ScoringScene
from lightcrew.evaluation.lighting_frames import FrameState
from lightcrew.evaluation.lighting_results import FrameImages, LightAngle, SegmentLighting
from lightcrew.evaluation.lighting_scores import (
    QUALITY_WEIGHTS,
    dose_by_ooi,
    quality_score,
    score_measures,
    segment_measures,
    sub_scores,
)
from lightcrew.evaluation.photometric_model import DEFAULT_EXPOSURE, Exposure
from lightcrew.evaluation.relief_scoring import frontal_light, score_relief
from lightcrew.evaluation.relief_truth import load_relief_truth
from lightcrew.evaluation.rti_run import rake_state
from lightcrew.mission.loader import Mission
from lightcrew.sim.scene import SceneInfo

__all__ = [  # the scorer, and what this module held before it was split (issue 13)
    "QUALITY_WEIGHTS",
    "FrameImages",
    "LightAngle",
    "LightScorer",
    "ScoringSettings",
    "SegmentLighting",
    "dose_by_ooi",
    "frontal_light",
    "quality_score",
    "sub_scores",
]


@dataclass(frozen=True)
class ScoringSettings:
    """Image sizes (pixels) of scoring frames and relief detail frames, the relief frames'
    shadow-map size, whether a frontal-light reference is scored for side-light segments, and
    the ``renderer`` that draws the light (``"classic"`` or ``"filament"``: ``sim/render.py``)."""

    width: int = 320
    height: int = 240
    relief_width: int = 1280
    relief_height: int = 960
    relief_shadowsize: int = 8192
    frontal_reference: bool = True
    exposure: Exposure = DEFAULT_EXPOSURE
    renderer: str = "classic"


class LightScorer:
    """Scores segments of one mission in one scene; use as a context manager (closes GL).

    Owns the scoring scenes: ``frame_scene`` at the scoring size, and ``relief_scene`` at the
    relief size, made at first use (side light only)."""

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
            renderer=self.settings.renderer,
        )
        self._relief_scene: ScoringScene | None = None
        self._lights = max(lights, *(len(s.light_places) for s in mission.segments))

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
                renderer=s.renderer,
            )
        return self._relief_scene

    def score_segment(
        self, segment_index: int, states: list[FrameState], relief_scoring: bool = True
    ) -> SegmentLighting:
        """Score segment ``segment_index`` of the mission from its selected frames' states."""
        if not states:
            raise ValueError("score_segment needs at least one FrameState")
        segment = self.mission.path.segments[segment_index]
        ooi = self.scene.ooi(segment.ooi)
        frames = [
            measure_frame(self.frame_scene, self.mission, segment, ooi, s, self.settings.exposure)
            for s in states
        ]
        relief_score = relief_frontal = None
        truth = load_relief_truth(self.scene.path, ooi.body)
        if segment.technique == "side_light" and relief_scoring and truth is not None:
            relief_score, relief_frontal = score_relief(
                self.relief_scene,
                ooi,
                rake_state(self.mission, segment, states),  # a schedule: every rake, fused
                truth,
                frontal_reference=self.settings.frontal_reference,
            )
        # The final hover belongs to the last segment (docs/missions.md).
        last = segment_index == len(self.mission.path.segments) - 1
        exposed_s = segment.duration_s + (self.mission.hold_s if last else 0.0)
        measures = segment_measures(
            segment_index,
            segment,
            frames,
            times_s=tuple(s.t_s for s in states),
            exposed_s=exposed_s,
            relief=relief_score,
            relief_frontal=relief_frontal,
        )
        return score_measures(segment, measures, images=frames[len(frames) // 2].images)
