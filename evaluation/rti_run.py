"""The light schedules of a flown run scored: each RTI segment's frames fitted into a normal
map and an albedo map, and each multi-azimuth rake's frames fused for relief.

Called by :func:`~lightcrew.evaluation.lighting_run.score_run_lighting` for the segments whose
``light_places`` the loader filled (:mod:`lightcrew.mission.light_schedule`), with the
:class:`~lightcrew.evaluation.lighting_frames.FrameState` recorded at the end of each place's
hold. The frames are rendered from the flown poses: each light where it was (the lamp, not its
place), aimed as it was flown; the camera of the first frame (the camera holds; the drift of
the flown camera over the capture is reported, ``camera_drift_m``, not rendered: an RTI fit
needs registered frames, which a real capture gets by registration).

* ``rti`` (metrics.json, the segment's ``lighting`` entry): the fit (Lambert photometric
  stereo, :mod:`lightcrew.evaluation.rti`), the normal map's angular error against the scene's
  normals (all OoI pixels and tile faces: median, p95 deg), relief recall/precision per defect
  kind and axis (:mod:`lightcrew.evaluation.relief_rti`), the light dose of the frames, the
  capture's time, each frame's light offset from its place, and the files written under
  ``lighting/rti_segment_<k>_<ooi>/``.
* ``relief_multi_azimuth``: the rakes' detections fused (a tile flagged in any frame) and scored
  per defect kind and axis (tiles), or the bulge detector's fused detections (smooth OoIs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lightcrew.controllers.light_dome import scheduled_index
from lightcrew.evaluation import relief_rti
from lightcrew.evaluation.light_renders import ScoringScene
from lightcrew.evaluation.lighting_frames import FrameState
from lightcrew.evaluation.relief_scoring import (
    detail_camera,
    detect_relief,
    relief_frames,
    score_relief_by_class,
)
from lightcrew.evaluation.relief_truth import load_relief_truth
from lightcrew.mission.loader import Mission
from lightcrew.sim.scene import SceneInfo

RTI_SIZE = (960, 640)
"""Width, height of the RTI frames, px (docs/lighting_scores.md: the measured resolution)."""
RTI_SHADOWSIZE = 4096
RTI_MODEL = "lambert"


def _score_json(score) -> dict[str, object]:
    return {
        k: (None if isinstance(v, float) and not np.isfinite(v) else v)
        for k, v in score.to_json().items()
    }


def _rti(
    mission: Mission,
    scene: SceneInfo,
    index: int,
    states: list[FrameState],
    out_dir: Path | None,
    renderer: str = "classic",
) -> tuple[dict[str, object], list[str]]:
    segment = mission.segments[index]
    ooi = scene.ooi(segment.ooi)
    truth = load_relief_truth(scene.path, ooi.body)
    places = [p for p in segment.light_places if p.frame][: len(states)]
    lights = [s.lights[0] for s in states]
    positions = np.array([light.position_m for light in lights])
    offsets = [
        float(np.linalg.norm(p - q.position_m)) for p, q in zip(positions, places, strict=True)
    ]
    cameras = np.array([s.camera.position_m for s in states])
    drift = float(np.max(np.linalg.norm(cameras - cameras[0], axis=1)))
    folder = None
    if out_dir is not None:
        folder = out_dir / "lighting" / f"rti_segment_{index:02d}_{ooi.name}"
    hold = places[0].t_leave_s - places[0].t_arrive_s
    with ScoringScene(
        scene.path, *RTI_SIZE, max_lights=1, shadowsize=RTI_SHADOWSIZE, renderer=renderer
    ) as sc:
        result = relief_rti.capture_and_score(
            sc,
            ooi,
            truth,
            positions,
            lights[0],
            model=RTI_MODEL,
            hold_s=hold,
            out_dir=folder,
            camera=states[0].camera,
        )
    entry = result.to_json()
    written = []
    if out_dir is not None:
        entry["outputs"] = {k: str(Path(v).relative_to(out_dir)) for k, v in result.outputs.items()}
        written = sorted(entry["outputs"].values())  # type: ignore[union-attr]
    entry["relief"] = {k: _score_json(v) for k, v in result.relief.items()}
    entry.update(
        places_planned=sum(p.frame for p in segment.light_places),
        capture_s=round(places[-1].t_leave_s - segment.t_start_s, 3),
        camera_drift_m=round(drift, 4),
        light_offset_m={"median": round(float(np.median(offsets)), 4),
                        "max": round(float(np.max(offsets)), 4)},
    )  # fmt: skip
    return {"rti": entry}, written


def rake_state(mission: Mission, segment, states: list[FrameState]) -> FrameState:
    """The state a side-light segment's relief is scored on: the middle frame's, and for a
    multi-azimuth rake the middle frame's camera with the raking light of every frame (one
    light per azimuth, each as flown; the other lights of the middle frame)."""
    middle = states[len(states) // 2]
    followers = mission.formation.followers
    index = scheduled_index(segment.technique, followers) if segment.light_places else None
    if index is None:
        return middle
    role = followers[index]
    rakes = tuple(light for s in states for light in s.lights if light.role == role)
    others = tuple(light for light in middle.lights if light.role != role)
    return FrameState(middle.t_s, middle.camera, rakes + others, middle.drones)


def _rakes(
    mission: Mission, scene: SceneInfo, index: int, states: list[FrameState], settings
) -> dict[str, object]:
    segment = mission.segments[index]
    ooi = scene.ooi(segment.ooi)
    truth = load_relief_truth(scene.path, ooi.body)
    if truth is None:
        return {}
    role = mission.formation.followers[
        scheduled_index(segment.technique, mission.formation.followers) or 0
    ]
    lights = tuple(light for s in states for light in s.lights if light.role == role)
    middle = states[len(states) // 2]
    width = settings.relief_width if settings is not None else 1280
    height = settings.relief_height if settings is not None else 960
    shadowsize = settings.relief_shadowsize if settings is not None else 8192
    renderer = settings.renderer if settings is not None else "classic"
    with ScoringScene(
        scene.path,
        width,
        height,
        max_lights=max(1, len(lights)),
        shadowsize=shadowsize,
        renderer=renderer,
    ) as sc:
        camera = detail_camera(sc, middle.camera, ooi.body)
        frames = relief_frames(sc, camera, lights, ooi)
        if truth.kind == "tiles":
            scores = score_relief_by_class(sc, frames, truth)
        else:
            scores = {"all": detect_relief(sc, frames, camera, truth)}
    return {
        "relief_multi_azimuth": {
            "rakes": len(lights),
            "azimuths_deg": list(segment.light_azimuths_deg),
            **{k: _score_json(v) for k, v in scores.items()},
        }
    }


def score_schedules(
    mission: Mission,
    scene: SceneInfo,
    states: dict[int, list[FrameState]],
    out_dir: Path | None,
    settings=None,
) -> tuple[dict[int, dict[str, object]], list[str]]:
    """The schedule entries of each scheduled segment with recorded states (module doc), keyed
    by segment index, and the files written (relative to ``out_dir``)."""
    entries: dict[int, dict[str, object]] = {}
    written: list[str] = []
    for index, segment_states in sorted(states.items()):
        segment = mission.segments[index]
        if not segment.light_places or not segment_states:
            continue
        if segment.technique == "rti":
            renderer = settings.renderer if settings is not None else "classic"
            entry, files = _rti(mission, scene, index, segment_states, out_dir, renderer)
            written += files
        else:
            entry = _rakes(mission, scene, index, segment_states, settings)
        entries[index] = entry
    return entries, written
