"""Relief under raking light: grazing angle, falloff along the rake, and a relief detector.

The detector never reads the ground truth. It works on the shading ``S = Y / albedo`` of a
side-light-alone render (:func:`lightcrew.evaluation.light_metrics.shading`) and on the
segmentation render, which names the scene geom seen through each pixel (scene geometry, as a
photogrammetrist's tile map would be):

* **Tiles** (an OoI made of many small geoms, e.g. a mosaic): a tile whose median shading
  departs from the median of its 8 nearest tiles by more than ``tilt_threshold`` is *tilted*
  (shading change ≈ cot(grazing) · tilt · in-plane light component across the tilt axis); a tile
  whose *down-light fringe* (the pixels of other tiles just beyond it along the light's travel,
  within ``fringe_px``) is mostly in shadow is *proud* (it casts a shadow of length
  height / tan(grazing) on its neighbours). Several frames (several rake directions) are OR-ed.
* **Smooth relief** (an OoI that is one continuous surface, e.g. a plaster panel): the shading
  is divided by its large-scale trend; blobs of high local contrast are bulges (or dents).

:func:`score_detections` matches detections to ground-truth defects afterwards: a detected tile
is a true positive when its centre lies within half a tile pitch of a defect's centre; a bulge
when its centre lies within the bulge radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from lightcrew.evaluation.light_metrics import luma

TILT_THRESHOLD = 0.08
"""Least relative shading change of a tilted tile against its neighbours (≈1.5° at 14° grazing
along the diagonal; flat tiles stay below 0.06 in the rendered mosaic)."""

FRINGE_SHADOW_FRACTION = 0.5
"""Least share of a tile's down-light fringe in shadow for the tile to count as proud."""

SHADOW_RATIO = 0.5
"""A fringe pixel is in shadow when its shading is below this share of its own tile's median."""

MIN_TILE_PX = 12
"""Tiles seen with fewer pixels (at the frame's edge) are not judged."""


@dataclass(frozen=True, eq=False)
class RakeFrame:
    """One side-lit frame for the detector: the light-alone and albedo renders (H, W, 3),
    geom ids (H, W), the OoI's geom ids, and ``travel_px`` (2,): the light's direction of travel
    across the OoI in image coordinates (x right, y down), unit."""

    light_alone: np.ndarray
    albedo: np.ndarray
    geom_ids: np.ndarray
    ooi_geom_ids: np.ndarray
    travel_px: np.ndarray


@dataclass(frozen=True, eq=False)
class TileFindings:
    """Per-tile detector output over all frames: ``geom_ids`` (K,), ``tilt_deviation`` (K,) the
    largest |relative shading change| over frames, ``fringe_shadow`` (K,) the largest shadowed
    share of the down-light fringe, and the flags ``tilted`` / ``proud`` (K,) bool."""

    geom_ids: np.ndarray
    tilt_deviation: np.ndarray
    fringe_shadow: np.ndarray
    tilted: np.ndarray
    proud: np.ndarray

    @property
    def flagged_geom_ids(self) -> np.ndarray:
        return self.geom_ids[self.tilted | self.proud]


@dataclass(frozen=True)
class ReliefScore:
    """Precision and recall of detections against the ground truth; ``detected`` counts the
    detections, ``truth`` the true defects, ``true_positives`` the matched ones."""

    precision: float
    recall: float
    detected: int
    truth: int
    true_positives: int

    def to_json(self) -> dict[str, float | int]:
        return {
            "precision": self.precision,
            "recall": self.recall,
            "detected": self.detected,
            "truth": self.truth,
            "true_positives": self.true_positives,
        }


def grazing_angle_deg(light_m: np.ndarray, points_m: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Angle between the incoming light and the surface plane at each point (N, 3), deg
    (90° = frontal, 0° = parallel to the surface)."""
    to_light = np.asarray(light_m, dtype=float) - np.atleast_2d(points_m)
    unit = to_light / np.linalg.norm(to_light, axis=-1, keepdims=True)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    return np.degrees(np.arcsin(np.clip(unit @ n, -1.0, 1.0)))


def rake_falloff(
    illuminance_lux: np.ndarray, light_m: np.ndarray, points_m: np.ndarray
) -> tuple[float, float]:
    """Illuminance falloff along the rake over a region: (near/far ratio of the 95th / 5th
    percentile of E ordered by distance to the light, exponent k of a fit E ∝ d^-k)."""
    e = np.asarray(illuminance_lux, dtype=float)
    d = np.linalg.norm(np.atleast_2d(points_m) - np.asarray(light_m, dtype=float), axis=-1)
    ok = np.isfinite(e) & (e > 0)
    if ok.sum() < 10:
        return float("nan"), float("nan")
    e, d = e[ok], d[ok]
    near = e[d <= np.percentile(d, 5)].mean()
    far = e[d >= np.percentile(d, 95)].mean()
    slope = np.polyfit(np.log(d), np.log(e), 1)[0]
    return float(near / far), float(-slope)


def travel_in_image(
    light_m: np.ndarray, target_m: np.ndarray, normal: np.ndarray, camera_xmat: np.ndarray
) -> np.ndarray:
    """Direction the light travels across a surface, in image coordinates (x right, y down):
    the light-to-target direction projected on the surface plane, then on the camera axes."""
    travel = np.asarray(target_m, dtype=float) - np.asarray(light_m, dtype=float)
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    in_plane = travel - (travel @ n) * n
    xmat = np.asarray(camera_xmat, dtype=float).reshape(3, 3)
    image = np.array([in_plane @ xmat[:, 0], -(in_plane @ xmat[:, 1])])
    norm = float(np.linalg.norm(image))
    return image / norm if norm > 0 else np.array([1.0, 0.0])


def _shading(frame: RakeFrame) -> np.ndarray:
    return luma(frame.light_alone) / np.maximum(luma(frame.albedo), 1e-3)


def _tiles_in(frame: RakeFrame) -> tuple[np.ndarray, np.ndarray]:
    """Tile geoms of the OoI seen in the frame and their pixel counts; the substrate (a geom
    covering more than 5 % of the OoI's pixels, e.g. grout) is not a tile."""
    ids = frame.geom_ids[np.isin(frame.geom_ids, frame.ooi_geom_ids)]
    geoms, counts = np.unique(ids, return_counts=True)
    keep = (counts >= MIN_TILE_PX) & (counts < 0.05 * max(ids.size, 1))
    return geoms[keep], counts[keep]


def _robust_sigma(values: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


def _frame_tile_scores(
    frame: RakeFrame, geoms: np.ndarray, fringe_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """(relative shading deviation, fringe shadow share) of each geom in a frame (NaN: unseen)."""
    shading = _shading(frame)
    height, width = shading.shape
    lookup = np.full(int(max(frame.geom_ids.max(), geoms.max())) + 2, -1)
    lookup[geoms] = np.arange(len(geoms))
    labels = np.where(frame.geom_ids >= 0, lookup[np.clip(frame.geom_ids, 0, None)], -1)
    on_tile = labels >= 0
    index = labels[on_tile]
    count = np.bincount(index, minlength=len(geoms))
    seen = count >= MIN_TILE_PX
    medians = np.full(len(geoms), np.nan)
    order = np.argsort(index, kind="stable")
    values = shading[on_tile][order]
    starts = np.concatenate([[0], np.cumsum(count)[:-1]])
    for k in np.flatnonzero(seen):
        medians[k] = np.median(values[starts[k] : starts[k] + count[k]])
    yy, xx = np.nonzero(on_tile)
    centroid = np.stack(
        [
            np.bincount(index, xx, len(geoms)) / np.maximum(count, 1),
            np.bincount(index, yy, len(geoms)) / np.maximum(count, 1),
        ],
        axis=-1,
    )
    deviation = np.full(len(geoms), np.nan)
    visible = np.flatnonzero(seen)
    if len(visible) > 9:
        _, near = cKDTree(centroid[visible]).query(centroid[visible], 9)
        reference = np.median(medians[visible][near[:, 1:]], axis=1)
        deviation[visible] = medians[visible] / np.maximum(reference, 1e-9) - 1.0
    # Down-light fringe: pixels of another tile within fringe_px of this tile along the axes of
    # the light's travel (axis-aligned shifts, so a diagonal shift from a tile's side neighbour
    # does not land in the shadow a proud tile casts on its other neighbour).
    ratio = np.where(on_tile, shading / np.maximum(medians[np.clip(labels, 0, None)], 1e-9), 1.0)
    dark = ratio < SHADOW_RATIO
    shadowed = np.zeros(len(geoms))
    total = np.zeros(len(geoms))
    tx, ty = frame.travel_px
    shifts = [(k * int(np.sign(tx)), 0) for k in range(1, fringe_px + 1) if abs(tx) > 0.3]
    shifts += [(0, k * int(np.sign(ty))) for k in range(1, fringe_px + 1) if abs(ty) > 0.3]
    for dx, dy in shifts:
        source = np.full(labels.shape, -1)
        source[max(dy, 0) : height + min(dy, 0), max(dx, 0) : width + min(dx, 0)] = labels[
            max(-dy, 0) : height + min(-dy, 0), max(-dx, 0) : width + min(-dx, 0)
        ]
        fringe = (source >= 0) & on_tile & (source != labels)
        shadowed += np.bincount(source[fringe], dark[fringe], len(geoms))
        total += np.bincount(source[fringe], minlength=len(geoms))
    fringe_share = np.where(seen & (total > 0), shadowed / np.maximum(total, 1), np.nan)
    return deviation, fringe_share


def detect_tiles(
    frames: list[RakeFrame],
    fringe_px: int = 6,
    tilt_threshold: float = TILT_THRESHOLD,
    fringe_threshold: float = FRINGE_SHADOW_FRACTION,
) -> TileFindings:
    """Tilted and proud tiles of a tiled OoI from one or more side-lit frames (module doc).

    ``fringe_px`` should cover the longest expected shadow (height / tan(grazing)) in pixels.
    The tilt threshold is raised to 8 robust standard deviations of the frame's deviations when
    those are noisier than expected.
    """
    if not frames:
        raise ValueError("need at least one frame")
    geoms = np.unique(np.concatenate([_tiles_in(f)[0] for f in frames]))
    deviation = np.zeros(len(geoms))
    fringe = np.zeros(len(geoms))
    tilted = np.zeros(len(geoms), dtype=bool)
    for frame in frames:
        dev, share = _frame_tile_scores(frame, geoms, fringe_px)
        finite = np.isfinite(dev)
        threshold = max(tilt_threshold, 8.0 * _robust_sigma(dev[finite])) if finite.any() else 1.0
        tilted |= finite & (np.abs(np.nan_to_num(dev)) > threshold)
        deviation = np.fmax(deviation, np.abs(np.nan_to_num(dev)))
        fringe = np.fmax(fringe, np.nan_to_num(share))
    proud = fringe >= fringe_threshold
    return TileFindings(geoms, deviation, fringe, tilted, proud)


def local_contrast(shading_map: np.ndarray, mask: np.ndarray, trend_px: float = 15.0) -> np.ndarray:
    """Relative shading departure from its large-scale trend over ``mask`` (NaN outside): the
    trend is a mask-normalised Gaussian blur of width ``trend_px``."""
    mask = np.asarray(mask, dtype=bool)
    s = np.where(mask, shading_map, 0.0)
    weight = ndimage.gaussian_filter(mask.astype(float), trend_px)
    trend = ndimage.gaussian_filter(s, trend_px) / np.maximum(weight, 1e-9)
    return np.where(mask, s / np.maximum(trend, 1e-9) - 1.0, np.nan)


def detect_bulges(
    frame: RakeFrame,
    trend_px: float = 15.0,
    energy_px: float = 4.0,
    min_energy: float = 0.012,
    min_area_px: int = 150,
    edge_px: int = 20,
) -> list[np.ndarray]:
    """Centres (x, y) in pixels of smooth bulges or dents on a continuous OoI surface.

    The local contrast (:func:`local_contrast`) is denoised, its magnitude blurred over
    ``energy_px`` into an energy map; pixels whose energy exceeds ``min_energy`` and 10 robust
    standard deviations above the median form blobs; a blob of at least ``min_area_px`` pixels is
    one detection (lobes closer than 3 ``energy_px`` are joined first). The ``edge_px`` band
    along the OoI's outline is ignored (the trend is biased there).
    """
    mask = np.isin(frame.geom_ids, frame.ooi_geom_ids)
    inner = ndimage.binary_erosion(mask, iterations=edge_px)
    if not inner.any():
        return []
    contrast = np.nan_to_num(local_contrast(_shading(frame), mask, trend_px))
    energy = ndimage.gaussian_filter(np.abs(ndimage.gaussian_filter(contrast, 1.0)), energy_px)
    values = energy[inner]
    threshold = max(min_energy, float(np.median(values)) + 10.0 * _robust_sigma(values))
    strong = inner & (energy > threshold)
    # A relief shows as a bright and a dark lobe side by side: join lobes closer than a few
    # blur widths into one blob before counting.
    joined = ndimage.binary_dilation(strong, iterations=max(1, round(3 * energy_px)))
    blobs, count = ndimage.label(joined)
    centres = []
    for k in range(1, count + 1):
        ys, xs = np.nonzero((blobs == k) & strong)
        if len(xs) >= min_area_px:
            centres.append(np.array([xs.mean(), ys.mean()]))
    return centres


def score_detections(
    detected_m: np.ndarray, truth_m: np.ndarray, match_radius_m: float
) -> ReliefScore:
    """Precision and recall of detected centres (N, 3) against true centres (M, 3): each true
    defect matches at most one detection within ``match_radius_m`` (greedy, nearest first)."""
    detected, truth, matched_truth = _match(detected_m, truth_m, match_radius_m)
    true_positives = len(matched_truth)
    precision = true_positives / len(detected) if len(detected) else float("nan")
    recall = true_positives / len(truth) if len(truth) else float("nan")
    return ReliefScore(precision, recall, len(detected), len(truth), true_positives)


def score_by_class(
    detected_m: np.ndarray,
    truth_m: np.ndarray,
    classes: tuple[str, ...],
    match_radius_m: float,
) -> dict[str, ReliefScore]:
    """Scores per defect class (e.g. ``protrude``, ``tilt_x``, ``tilt_z``) of one matching of
    all detections against all defects (:func:`score_detections`): each class's recall counts
    its defects found; its precision is the overall precision (a detection names a place, not a
    class). ``"all"`` holds the overall score."""
    detected, truth, matched = _match(detected_m, truth_m, match_radius_m)
    if len(classes) != len(truth):
        raise ValueError(f"{len(classes)} classes for {len(truth)} defects")
    overall = score_detections(detected, truth, match_radius_m)
    scores = {"all": overall}
    for name in sorted(set(classes)):
        members = [j for j, c in enumerate(classes) if c == name]
        found = sum(1 for j in members if j in matched)
        scores[name] = ReliefScore(
            overall.precision, found / len(members), len(detected), len(members), found
        )
    return scores


def _match(
    detected_m: np.ndarray, truth_m: np.ndarray, match_radius_m: float
) -> tuple[np.ndarray, np.ndarray, set[int]]:
    """One-to-one greedy matching, nearest first: (detections, truth, matched truth indices)."""
    detected = np.asarray(detected_m, dtype=float).reshape(-1, 3)
    truth = np.asarray(truth_m, dtype=float).reshape(-1, 3)
    matched_truth: set[int] = set()
    used_detections: set[int] = set()
    if len(detected) and len(truth):
        distance = np.linalg.norm(detected[:, None, :] - truth[None, :, :], axis=-1)
        for flat in np.argsort(distance, axis=None):
            i, j = np.unravel_index(flat, distance.shape)
            if distance[i, j] > match_radius_m:
                break
            if int(j) in matched_truth or int(i) in used_detections:
                continue
            matched_truth.add(int(j))
            used_detections.add(int(i))
    return detected, truth, matched_truth
