"""What one scoring frame measures on its OoI, from the render passes of a
:class:`~lightcrew.evaluation.light_renders.ScoringScene` (definitions:
``docs/lighting_scores.md``).

The OoI mask comes from the segmentation render (the OoI body's geoms); the illuminance map is
``E = Σ_k full_scale · Y_k / Y_albedo`` from the light-alone renders (lux). Side light adds the
grazing angle and the falloff along the rake over the OoI's surface points (ray casts through
the pixels). The scene is rendered and ray-cast here; what the measures score is
:mod:`lightcrew.evaluation.lighting_scores`.
"""

from __future__ import annotations

import math

import numpy as np

from lightcrew.evaluation import light_metrics as lm
from lightcrew.evaluation import relief
from lightcrew.evaluation.light_renders import RenderPasses, ScoringScene
from lightcrew.evaluation.lighting_frames import (
    FrameState,
    achieved_role_angle_deg,
    requested_role_angle_deg,
)
from lightcrew.evaluation.lighting_results import FrameImages, FrameMeasures, Grazing, LightAngle
from lightcrew.evaluation.photometric_model import (
    Exposure,
    Spotlight,
    camera_ray_directions,
    lux_from_levels,
    surface_points_through,
    visible_from,
)
from lightcrew.mission.loader import Mission
from lightcrew.mission.types import Segment
from lightcrew.sim.scene import ObjectOfInterest

GRAZING_BAND_DEG = (5.0, 15.0)
"""Conservation practice for raking light: 5–15° between the light and the surface."""

DRONE_SHADOW_DROP = 0.8
"""An OoI pixel is in a drone's shadow when the drones' shadows take more than 20 % of its light."""

REACHED_LEVEL = 1.0 / 255.0
"""A pixel is reached by a light when its light-alone level (full precision, re-exposed when dim)
exceeds this: a shadowed pixel reads 0 there. 4/255 on 8-bit levels dropped most of a dimmed
fill's pixels on the dark gilt pulpit and biased the key:fill median (2.94 for 1.96 set)."""

U0_CELL_PX = 8
"""U0 is evaluated on a grid of cell means of this many pixels per side (a calculation grid)."""

SIDE_ROLES = ("side", "key", "fill")
"""Roles of the lights that can rake an OoI (the grazing angle and relief frames use them)."""


def measure_frame(
    sc: ScoringScene,
    mission: Mission,
    segment: Segment,
    ooi: ObjectOfInterest,
    state: FrameState,
    exposure: Exposure,
) -> FrameMeasures:
    """Render ``state`` in ``sc`` and measure the segment's OoI ``ooi`` in it."""
    passes = sc.render_passes(state.camera, state.lights, state.drones)
    mask = np.isin(passes.geom_ids, sc.body_geom_ids(ooi.body))
    albedo = lm.luma(passes.albedo)
    alone = passes.light_alone_levels or passes.light_alone  # full-precision linear levels
    lux_each = [np.nan_to_num(lux_from_levels(lm.luma(img), albedo, exposure)) for img in alone]
    lux = np.sum(lux_each, axis=0) if lux_each else np.zeros(mask.shape)
    lux_on = np.where(mask & (albedo >= 0.02), lux, np.nan)
    readable = mask & np.isfinite(lux_on)
    exposed = lm.exposure(passes.full, mask)
    cells = lm.grid_means(np.nan_to_num(lux_on), readable, U0_CELL_PX)
    shadows = lm.shadows(lm.shading(passes.full, passes.albedo), mask)
    roles = tuple(light.role for light in state.lights)
    key_fill = float("nan")
    if "key" in roles and "fill" in roles:
        key_fill = lm.key_fill_ratio(
            alone[roles.index("key")], alone[roles.index("fill")], mask, REACHED_LEVEL
        )
    rim = lm.rim_index(alone[roles.index("back")], mask) if "back" in roles else float("nan")
    grazing = None
    if segment.technique == "side_light":
        grazing = grazing_of(sc, passes, mask, lux_on, state.lights, ooi.normal)
    return FrameMeasures(
        exposure_mean=exposed.mean,
        clipped_pct=exposed.clipped_pct,
        crushed_pct=exposed.crushed_pct,
        uniformity_u0=lm.uniformity_u0(cells, np.ones(cells.shape, bool)),
        shadow_area_pct=shadows.area_pct,
        shadow_contrast=shadows.contrast,
        illuminance_mean_lux=float(np.nanmean(lux_on)) if readable.any() else float("nan"),
        key_fill_ratio=key_fill,
        rim_index=rim,
        drone_shadow_pct=drone_shadow_pct(passes, mask),
        ooi_px=int(mask.sum()),
        angles=light_angles(mission, segment, ooi, state),
        drone_px=lm.pixels_of(passes.geom_ids, sc.drone_geom_ids),
        lights_in_frame=lights_in_frame(sc, passes),
        images=FrameImages(passes.full, mask, passes.light_alone, roles, lux_on),
        grazing=grazing,
    )


def light_angles(
    mission: Mission, segment: Segment, ooi: ObjectOfInterest, state: FrameState
) -> tuple[LightAngle, ...]:
    """Achieved vs requested role angle and elevation of each light with a role (deg)."""
    angles = []
    for light in state.lights:
        if not light.role:
            continue
        chi, elevation = achieved_role_angle_deg(
            state.camera.position_m, ooi.target_m, light.position_m
        )
        requested = requested_role_angle_deg(light.role, segment.technique, mission)
        angles.append(LightAngle(light.role, chi, requested, elevation))
    return tuple(angles)


def drone_shadow_pct(passes: RenderPasses, mask: np.ndarray) -> float:
    """% of the OoI mask whose light drops by more than 20 % when the hulls cast shadows."""
    if not passes.drones or not mask.any():
        return 0.0
    with_drones = lm.luma(passes.full)
    without = lm.luma(passes.full_without_drone_shadows)
    shadowed = mask & (without > lm.CRUSHED_LEVEL) & (with_drones < DRONE_SHADOW_DROP * without)
    return float(100.0 * shadowed.sum() / mask.sum())


def lights_in_frame(sc: ScoringScene, passes: RenderPasses) -> int:
    """Spotlights whose lamp lies inside the camera's view and is not hidden by the scene."""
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


def grazing_of(
    sc: ScoringScene,
    passes: RenderPasses,
    mask: np.ndarray,
    lux_on: np.ndarray,
    lights: tuple[Spotlight, ...],
    normal: np.ndarray,
) -> Grazing | None:
    """Grazing angle and falloff of the brightest side light over the OoI pixels (None: no side
    light, or the OoI is not in the frame)."""
    sides = [k for k, light in enumerate(lights) if light.role in SIDE_ROLES]
    if not sides or not mask.any():
        return None
    camera = passes.camera
    directions = camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
    surface = surface_points_through(sc.model, sc.data, camera.position_m, directions)
    points = surface.points_m.reshape(*mask.shape, 3)[mask]
    on = np.isfinite(points).all(axis=1)
    lux = lux_on[mask]
    alone = passes.light_alone_levels or passes.light_alone
    key = max(sides, key=lambda k: float(np.nanmean(lm.luma(alone[k])[mask])))
    angle = relief.grazing_angle_deg(lights[key].position_m, points[on], normal)
    near_far, exponent = relief.rake_falloff(lux[on], lights[key].position_m, points[on])
    low, high = GRAZING_BAND_DEG
    return Grazing(
        angle_deg=float(np.median(angle)),
        in_band_pct=float(100.0 * np.mean((angle >= low) & (angle <= high))),
        falloff_near_far=near_far,
        falloff_exponent=exponent,
    )
