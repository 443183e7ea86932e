"""Relief scoring of a side-light segment: zoomed detail frames of the OoI, the detector of
:mod:`lightcrew.evaluation.relief` on them, and its score against the scene's ground truth
(:mod:`lightcrew.evaluation.relief_truth`).

The detail frames are rendered in their own :class:`~lightcrew.evaluation.light_renders.
ScoringScene` (high resolution, fine shadow maps), one per side light with that light alone, plus
one with a frontal reference light beside the camera: the light relief under raking light is
compared with (``docs/lighting_scores.md``).
"""

from __future__ import annotations

import math

import numpy as np

from lightcrew.evaluation import relief, relief_truth
from lightcrew.evaluation.frame_measures import SIDE_ROLES
from lightcrew.evaluation.light_renders import CameraPose, ScoringScene
from lightcrew.evaluation.lighting_frames import FrameState
from lightcrew.evaluation.photometric_model import (
    Spotlight,
    camera_ray_directions,
    surface_points_through,
)
from lightcrew.evaluation.relief_truth import ReliefTruth
from lightcrew.sim.scene import ObjectOfInterest

FRONTAL_OFFSET_M = 0.3
"""The frontal reference light sits this far to the camera's right."""


def score_relief(
    sc: ScoringScene,
    ooi: ObjectOfInterest,
    state: FrameState,
    truth: ReliefTruth,
    frontal_reference: bool = True,
) -> tuple[relief.ReliefScore, relief.ReliefScore | None]:
    """Relief scores of the side lights of ``state`` on ``ooi`` (detail frames rendered in
    ``sc``), and of a frontal reference light (None when ``frontal_reference`` is off or
    ``state`` has no light)."""
    detail = detail_camera(sc, state.camera, ooi.body)
    sides = tuple(light for light in state.lights if light.role in SIDE_ROLES)
    lights = sides
    frontal = frontal_reference and bool(state.lights)
    if frontal:
        lights += (frontal_light(state.camera, ooi.target_m, state.lights[0]),)
    frames = relief_frames(sc, detail, lights, ooi)
    raking = detect_relief(sc, frames[: len(sides)], detail, truth)
    reference = detect_relief(sc, frames[len(sides) :], detail, truth) if frontal else None
    return raking, reference


def frontal_light(camera: CameraPose, target_m: np.ndarray, like: Spotlight) -> Spotlight:
    """A reference light beside the camera (0.3 m to its right), aimed at the target, with the
    photometry of ``like``: the frontal light relief scores are compared with."""
    right = camera.xmat[:, 0]
    position = camera.position_m + FRONTAL_OFFSET_M * right
    return Spotlight.aimed_at(
        position,
        target_m,
        intensity_cd=like.intensity_cd,
        cutoff_deg=like.cutoff_deg,
        exponent=like.exponent,
        role="frontal",
    )


def detail_camera(
    sc: ScoringScene, camera: CameraPose, ooi_body: str, margin: float = 1.05
) -> CameraPose:
    """The camera zoomed so that the OoI's geoms just fill a frame of ``sc``."""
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
    sc: ScoringScene, camera: CameraPose, lights: tuple[Spotlight, ...], ooi: ObjectOfInterest
) -> list[relief.RakeFrame]:
    """One detail frame per light (that light alone) for the relief detector."""
    sc.pose(camera, lights)
    albedo = sc.render_albedo()
    geom_ids = sc.render_geom_ids()
    ooi_geoms = sc.body_geom_ids(ooi.body)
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
    sc: ScoringScene, frames: list[relief.RakeFrame], camera: CameraPose, truth: ReliefTruth
) -> relief.ReliefScore:
    """Run the tile or smooth-surface detector on ``frames`` (rendered in ``sc`` through
    ``camera``) and score it against ``truth``."""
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
        detected = _pixels_to_world(sc, camera, centres)
        detected = _merge_close(detected, truth.match_radius_m)
    return relief.score_detections(detected, truth.centres_m, truth.match_radius_m)


def _pixels_to_world(sc: ScoringScene, camera: CameraPose, centres: list[np.ndarray]) -> np.ndarray:
    if not centres:
        return np.zeros((0, 3))
    rays = camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
    picked = np.array([rays[round(c[1]), round(c[0])] for c in centres], dtype=float)
    surface = surface_points_through(sc.model, sc.data, camera.position_m, picked)
    return surface.points_m[np.isfinite(surface.points_m).all(axis=1)]


def _merge_close(points: np.ndarray, radius: float) -> np.ndarray:
    """Merge detections closer than ``radius`` (the same defect seen in several frames)."""
    kept: list[np.ndarray] = []
    for p in points:
        if all(np.linalg.norm(p - q) > radius for q in kept):
            kept.append(p)
    return np.array(kept).reshape(-1, 3)


def score_relief_by_class(
    sc: ScoringScene,
    frames: list[relief.RakeFrame],
    truth: relief_truth.ReliefTruth,
) -> dict[str, relief.ReliefScore]:
    """Tile detections fused over ``frames`` (several rake azimuths: a tile flagged in any
    frame is flagged) scored per defect class (:func:`relief.score_by_class`)."""
    findings = relief.detect_tiles(frames, fringe_px=max(3, round(6 * sc.width / 1280)))
    detected = sc.data.geom_xpos[findings.flagged_geom_ids]
    classes = truth.classes or ("defect",) * len(truth.centres_m)
    return relief.score_by_class(detected, truth.centres_m, classes, truth.match_radius_m)
