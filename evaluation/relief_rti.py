"""Relief from an RTI capture: render the capture of an OoI (the camera held, one light placed at
each dome position), fit it (:mod:`lightcrew.evaluation.rti`), find tilted tiles in the normal
map and proud tiles in the low lights' shadows, and score both against the ground truth.

The detector reads no ground truth. Per tile (segmentation render, as in
:mod:`lightcrew.evaluation.relief`):

* **tilted**: the tile's median fitted normal departs from the median of its 8 nearest tiles'
  normals by more than ``max(min_tilt_deg, 6 robust σ)``; the tilt axis is the world axis
  closest to ``n_ref × n_tile``;
* **proud**: the down-light fringe shadow share of :func:`lightcrew.evaluation.relief.
  detect_tiles`, averaged over the frames lit from below ``proud_elevation_deg``, at least
  ``proud_share`` (a flat tile's normal does not change when it stands proud: only its shadow
  shows it, and it casts one from every side).

The true normals are the scene's own: ``mj_multiRay``'s surface normal through each pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from lightcrew.controllers.light_dome import surface_frame
from lightcrew.evaluation import relief, rti
from lightcrew.evaluation.light_metrics import luma
from lightcrew.evaluation.light_renders import CameraPose, ScoringScene
from lightcrew.evaluation.photometric_model import (
    Spotlight,
    camera_ray_directions,
    surface_points_through,
    unoccluded_illuminance_lux,
)
from lightcrew.evaluation.relief_scoring import detail_camera
from lightcrew.evaluation.relief_truth import ReliefTruth
from lightcrew.sim.scene import ObjectOfInterest

MIN_TILT_DEG = 1.0
"""Least normal deviation of a tilted tile from its neighbours (the bundled tilts: 2-5°)."""

PEAK_IRRADIANCE = 0.9
"""Each frame's light is set so that the OoI's most lit pixel gets this share of full scale."""

PROUD_ELEVATION_DEG = 15.0
"""Frames lit from below this elevation (the dome's lowest ring) feed the proud-tile test; a
dome with no frame below it uses its frames within 3° of its lowest."""

PROUD_MEAN_SHARE = 0.45
"""Least mean (over those frames) shadowed share of a tile's down-light fringe for it to count
as proud: a proud tile shadows its fringe from every side, noise does not (mosaic at 480 px,
12° ring: proud tiles 0.5-0.8 but one 1 mm tile at 0.25, flat tiles at most 0.38)."""


@dataclass(frozen=True, eq=False)
class RtiRender:
    """A rendered capture: the :class:`~lightcrew.evaluation.rti.RtiCapture`, the segmentation
    ``geom_ids`` (H, W), the ``albedo`` render (H, W, 3) uint8, the OoI's geoms, the true
    normals (H, W, 3), each frame's light travel in the image (K, 2) and elevation (K,) rad."""

    capture: rti.RtiCapture
    geom_ids: np.ndarray
    albedo: np.ndarray
    ooi_geom_ids: np.ndarray
    true_normals: np.ndarray
    travel_px: np.ndarray
    elevation_rad: np.ndarray


@dataclass(frozen=True, eq=False)
class NormalFindings:
    """Per tile: ``geom_ids`` (T,), ``deviation_deg`` (T,) from its neighbours, ``axis`` (T,)
    the world axis the tilt turns about, and the ``tilted`` / ``proud`` flags (T,) bool."""

    geom_ids: np.ndarray
    deviation_deg: np.ndarray
    axis: np.ndarray
    tilted: np.ndarray
    proud: np.ndarray


def render_capture(
    sc: ScoringScene,
    camera: CameraPose,
    ooi: ObjectOfInterest,
    positions_m: np.ndarray,
    like: Spotlight,
) -> RtiRender:
    """One light-alone frame per dome position (the light aimed at the OoI's target with the
    photometry of ``like``), the albedo and segmentation renders, and the per-pixel light
    directions and irradiance from ray-cast surface points."""
    sc.pose(camera, ())
    albedo = sc.render_albedo()
    geom_ids = sc.render_geom_ids()
    ooi_geoms = sc.body_geom_ids(ooi.body)
    rays = camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
    surface = surface_points_through(sc.model, sc.data, camera.position_m, rays)
    shape = (sc.height, sc.width)
    points = surface.points_m.reshape(*shape, 3)
    mask = np.isin(geom_ids, ooi_geoms) & np.isfinite(points).all(-1)
    safe = np.where(mask[..., None], points, ooi.target_m)
    frame = surface_frame(ooi.normal)
    k = len(positions_m)
    values = np.zeros((k, *shape), dtype=np.float32)
    dirs = np.zeros((k, *shape, 3), dtype=np.float32)
    irradiance = np.zeros((k, *shape), dtype=np.float32)
    travel = np.zeros((k, 2))
    elevation = np.zeros(k)
    for j, position in enumerate(np.asarray(positions_m, dtype=float)):
        # Each frame exposed for its light (an RTI camera's exposure, or the dimmer): the
        # brightest pixel's irradiance at most PEAK_IRRADIANCE of full scale, so that nothing
        # clips (the classic renderer clamps each vertex colour at 1) and 8 bits stay fine.
        to_light = position - safe
        unit = to_light / np.linalg.norm(to_light, axis=-1, keepdims=True)
        probe = Spotlight.aimed_at(
            position,
            ooi.target_m,
            intensity_cd=like.intensity_cd,
            cutoff_deg=like.cutoff_deg,
            exponent=like.exponent,
        )
        lux = unoccluded_illuminance_lux(probe, safe.reshape(-1, 3), unit.reshape(-1, 3))
        peak = float(lux.reshape(shape)[mask].max()) / sc.exposure.full_scale_lux
        light = Spotlight.aimed_at(
            position,
            ooi.target_m,
            intensity_cd=like.intensity_cd * min(1.0, PEAK_IRRADIANCE / max(peak, 1e-9)),
            cutoff_deg=like.cutoff_deg,
            exponent=like.exponent,
            role="rti",
        )
        sc.pose(camera, (light,))
        _, levels = sc.render_light_alone_levels(0)
        values[j] = luma(levels)
        dirs[j] = unit
        scale = light.intensity_cd / like.intensity_cd
        irradiance[j] = scale * lux.reshape(shape) / sc.exposure.full_scale_lux
        travel[j] = relief.travel_in_image(position, ooi.target_m, ooi.normal, camera.xmat)
        offset = (position - ooi.target_m) / np.linalg.norm(position - ooi.target_m)
        elevation[j] = math.asin(float(np.clip(offset @ frame[2], -1, 1)))
    capture = rti.RtiCapture(values, dirs, irradiance, mask, np.asarray(ooi.normal, float))
    true_normals = np.where(mask[..., None], surface.normals.reshape(*shape, 3), np.nan)
    return RtiRender(capture, geom_ids, albedo, ooi_geoms, true_normals, travel, elevation)


def _axis_name(axis: np.ndarray) -> str:
    return "xyz"[int(np.argmax(np.abs(axis)))]


def detect_tiles_rti(
    render: RtiRender,
    fit: rti.RtiFit,
    min_tilt_deg: float = MIN_TILT_DEG,
    proud_elevation_deg: float = PROUD_ELEVATION_DEG,
    fringe_px: int = 3,
    proud_share: float = PROUD_MEAN_SHARE,
) -> NormalFindings:
    """Tilted tiles from the normal map, proud tiles from the low lights' shadows (module doc)."""
    ids = render.geom_ids
    on_ooi = np.isin(ids, render.ooi_geom_ids) & fit.mask & np.isfinite(fit.normals).all(-1)
    geoms, counts = np.unique(ids[on_ooi], return_counts=True)
    keep = (counts >= relief.MIN_TILE_PX) & (counts < 0.05 * max(on_ooi.sum(), 1))
    geoms = geoms[keep]
    normals = np.zeros((len(geoms), 3))
    centroids = np.zeros((len(geoms), 2))
    yy, xx = np.nonzero(on_ooi)
    labels = ids[on_ooi]
    order = np.argsort(labels, kind="stable")
    labels, yy, xx = labels[order], yy[order], xx[order]
    values = fit.normals[on_ooi][order]
    starts = np.searchsorted(labels, geoms)
    ends = np.searchsorted(labels, geoms, side="right")
    for t, (a, b) in enumerate(zip(starts, ends, strict=True)):
        n = np.median(values[a:b], axis=0)
        normals[t] = n / np.linalg.norm(n)
        centroids[t] = [xx[a:b].mean(), yy[a:b].mean()]
    deviation = np.zeros(len(geoms))
    axis = np.full(len(geoms), "", dtype=object)
    if len(geoms) > 9:
        _, near = cKDTree(centroids).query(centroids, 9)
        reference = np.median(normals[near[:, 1:]], axis=1)
        reference /= np.linalg.norm(reference, axis=1, keepdims=True)
        cos = np.clip(np.sum(normals * reference, axis=1), -1.0, 1.0)
        deviation = np.degrees(np.arccos(cos))
        turn = np.cross(reference, normals)
        axis = np.array([_axis_name(v) for v in turn], dtype=object)
    sigma = 1.4826 * float(np.median(np.abs(deviation - np.median(deviation))))
    tilted = deviation > max(min_tilt_deg, float(np.median(deviation)) + 6.0 * sigma)
    # The dome's lowest ring: below proud_elevation_deg, or within 3° of the lowest frame where
    # the room allowed no lower ring (a flown dome keeps r_a off the wall).
    lowest = float(np.min(render.elevation_rad)) if len(render.elevation_rad) else 0.0
    cut = max(math.radians(proud_elevation_deg), lowest + math.radians(3.0))
    low = np.flatnonzero(render.elevation_rad < cut)
    share = np.zeros(len(geoms))
    for j in low:
        frame = relief.RakeFrame(
            light_alone=render.capture.values[j].astype(float),
            albedo=render.albedo,
            geom_ids=ids,
            ooi_geom_ids=render.ooi_geom_ids,
            travel_px=render.travel_px[j],
        )
        findings = relief.detect_tiles([frame], fringe_px=fringe_px)
        lookup = dict(zip(findings.geom_ids.tolist(), findings.fringe_shadow, strict=True))
        share += np.array([lookup.get(int(g), 0.0) for g in geoms]) / len(low)
    proud = share >= proud_share
    return NormalFindings(geoms, deviation, axis, tilted, proud & ~tilted)


def score_rti_relief(
    sc: ScoringScene, findings: NormalFindings, truth: ReliefTruth
) -> dict[str, relief.ReliefScore]:
    """Scores per defect class (:func:`lightcrew.evaluation.relief.score_by_class`) of the
    flagged tiles (their geom centres) against ``truth``."""
    flagged = findings.geom_ids[findings.tilted | findings.proud]
    detected = sc.data.geom_xpos[flagged]
    classes = truth.classes or ("defect",) * len(truth.centres_m)
    return relief.score_by_class(detected, truth.centres_m, classes, truth.match_radius_m)


@dataclass(frozen=True, eq=False)
class RtiResult:
    """One OoI's RTI capture scored: the fit, the normal map's angular error against the
    scene's normals (all OoI pixels, and tile faces only: the substrate's few vertices shade
    coarsely), the relief scores per class, the light dose, and where the outputs went."""

    fit: rti.RtiFit
    angular_error: rti.AngularError
    angular_error_tiles: rti.AngularError
    relief: dict[str, relief.ReliefScore]
    frames: int
    dose_lux_h: float
    outputs: dict[str, str]

    def to_json(self) -> dict[str, object]:
        return {
            "model": self.fit.model,
            "frames": self.frames,
            "angular_error": self.angular_error.to_json(),
            "angular_error_tiles": self.angular_error_tiles.to_json(),
            "relief": {name: score.to_json() for name, score in self.relief.items()},
            "dose_lux_h": self.dose_lux_h,
            "outputs": self.outputs,
        }


def frame_dose_lux_h(render: RtiRender, full_scale_lux: float, hold_s: float) -> float:
    """Light dose of the capture on the OoI: per frame the mean illuminance over the OoI's
    pixels (irradiance × cos incidence on the OoI's plane), times ``hold_s``, summed, lux·h."""
    capture = render.capture
    cos = np.maximum(np.einsum("khwc,c->khw", capture.light_dirs, capture.normal), 0.0)
    lux = full_scale_lux * capture.irradiance * cos
    return float(sum(lux[k][capture.mask].mean() for k in range(len(lux))) * hold_s / 3600.0)


def capture_and_score(
    sc: ScoringScene,
    ooi: ObjectOfInterest,
    truth: ReliefTruth | None,
    positions_m: np.ndarray,
    like: Spotlight,
    camera_distance_m: float = 1.5,
    model: str = "lambert",
    hold_s: float = 2.0,
    out_dir: Path | None = None,
    camera: CameraPose | None = None,
) -> RtiResult:
    """Capture ``ooi`` from ``positions_m`` with ``camera`` (default: square on at
    ``camera_distance_m``), zoomed to fill the frame, fit ``model``, find and score relief
    (tiled OoIs with a truth), and write the normal map, albedo and relit preview into
    ``out_dir`` when given."""
    normal = np.asarray(ooi.normal, dtype=float)
    if camera is None:
        camera = CameraPose.looking_at(
            ooi.target_m + camera_distance_m * normal, ooi.target_m, 40.0
        )
    camera = detail_camera(sc, camera, ooi.body)
    render = render_capture(sc, camera, ooi, positions_m, like)
    fit = rti.fit_rti(render.capture, model)
    ids = render.geom_ids[fit.mask]
    geoms, counts = np.unique(ids, return_counts=True)
    substrate = geoms[counts >= 0.05 * max(len(ids), 1)] if len(geoms) > 20 else geoms[:0]
    faces = fit.mask & ~np.isin(render.geom_ids, substrate)
    scores: dict[str, relief.ReliefScore] = {}
    if truth is not None and truth.kind == "tiles":
        fringe_px = max(2, round(3 * sc.width / 480))
        findings = detect_tiles_rti(render, fit, fringe_px=fringe_px)
        scores = score_rti_relief(sc, findings, truth)
    outputs: dict[str, str] = {}
    if out_dir is not None:
        stem = f"rti_{ooi.name}"
        paths = rti.write_rti_outputs(fit, out_dir, stem)
        paths["relit_mp4"] = rti.write_relit_preview(fit, out_dir / f"{stem}_relit.mp4")
        outputs = {name: str(path) for name, path in paths.items()}
    return RtiResult(
        fit,
        rti.angular_error(fit.normals, render.true_normals, fit.mask),
        rti.angular_error(fit.normals, render.true_normals, faces),
        scores,
        len(positions_m),
        frame_dose_lux_h(render, sc.exposure.full_scale_lux, hold_s),
        outputs,
    )
