"""The photometric model against closed-form answers and against the renderer itself."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation import photometric_model as pm
from lightcrew.evaluation.light_metrics import luma
from lightcrew.evaluation.light_renders import REEXPOSE_BELOW, CameraPose, ScoringScene

# A flat grey (albedo 0.5) target, tessellated every 5 mm: the renderer lights per vertex.
GREY_TARGET_XML = """
<mujoco>
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <global offwidth="160" offheight="120"/>
  </visual>
  <worldbody>
    <geom name="target" type="plane" size="0.5 0.5 0.005" rgba="0.5 0.5 0.5 1"/>
    <geom name="blocker" type="box" size="0.05 0.05 0.05" pos="3 3 0.5" rgba="0.5 0.5 0.5 1"/>
  </worldbody>
</mujoco>
"""


def test_point_source_follows_inverse_square_cosine_and_spot() -> None:
    light = pm.Spotlight(np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, -1.0]), 400.0, 45.0, 2.0)
    up = np.array([[0.0, 0.0, 1.0]])
    assert pm.unoccluded_illuminance_lux(light, np.zeros((1, 3)), up)[0] == pytest.approx(100.0)
    # 1 m off axis on the floor: d² = 5, cos θ = cos φ = 2/√5.
    cos = 2 / math.sqrt(5)
    expected = 400.0 * cos**2 * cos / 5.0
    lux = pm.unoccluded_illuminance_lux(light, np.array([[1.0, 0.0, 0.0]]), up)[0]
    assert lux == pytest.approx(expected)
    # Outside the 45° cutoff and behind the surface: dark.
    assert pm.unoccluded_illuminance_lux(light, np.array([[3.0, 0.0, 0.0]]), up)[0] == 0.0
    assert pm.unoccluded_illuminance_lux(light, np.zeros((1, 3)), -up)[0] == 0.0


def test_spotlight_validates_and_normalises() -> None:
    light = pm.Spotlight.aimed_at(np.zeros(3), np.array([0.0, 0.0, -5.0]))
    assert light.direction == pytest.approx([0.0, 0.0, -1.0])
    with pytest.raises(ValueError):
        pm.Spotlight(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError):
        pm.Spotlight(np.zeros(3), np.ones(3), cutoff_deg=95.0)


def test_camera_rays_centre_and_corners() -> None:
    xmat = np.eye(3)  # looks along -z, +y up
    rays = pm.camera_ray_directions(xmat, 90.0, 4, 2)
    assert rays.shape == (2, 4, 3)
    centre = rays.mean(axis=(0, 1))
    assert centre / np.linalg.norm(centre) == pytest.approx([0.0, 0.0, -1.0])
    # Top-left pixel centre: u = -0.75 * 2 (aspect 2), v = +0.5 (tan 45° = 1).
    expected = np.array([-1.5, 0.5, -1.0]) / np.linalg.norm([-1.5, 0.5, -1.0])
    assert rays[0, 0] == pytest.approx(expected)


def test_levels_and_lux_invert_each_other() -> None:
    exposure = pm.Exposure(full_scale_lux=200.0)
    albedo = np.array([0.5, 0.25, 0.01])
    lux = np.array([100.0, 300.0, 50.0])
    level = pm.pixel_level(albedo, lux, exposure)
    assert level[:2] == pytest.approx([0.25, 0.375])
    back = pm.lux_from_levels(level, albedo, exposure)
    assert back[:2] == pytest.approx(lux[:2])
    assert np.isnan(back[2])  # too dark to read


@pytest.fixture(scope="module")
def grey_scene(tmp_path_factory: pytest.TempPathFactory) -> ScoringScene:
    path = Path(tmp_path_factory.mktemp("grey")) / "grey.xml"
    path.write_text(GREY_TARGET_XML)
    scene = ScoringScene(path, 160, 120, max_lights=1)
    yield scene
    scene.close()


@pytest.mark.render
def test_occlusion_by_ray_casting(grey_scene: ScoringScene) -> None:
    sc = grey_scene
    light = pm.Spotlight(np.array([3.0, 3.0, 1.0]), np.array([0.0, 0.0, -1.0]), 100.0, 60.0, 1.0)
    sc.pose(CameraPose.looking_at([0.0, -1.0, 1.0], [0.0, 0.0, 0.0], 60.0), (light,))
    up = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    points = np.array([[3.0, 3.0, 0.0], [3.4, 3.0, 0.0]])  # under the blocker / beside it
    open_lux = pm.unoccluded_illuminance_lux(light, points, up)
    lux = pm.illuminance_at(sc.model, sc.data, light, points, up)
    assert open_lux[0] > 0 and lux[0] == 0.0
    assert lux[1] == pytest.approx(open_lux[1])


@pytest.mark.parametrize(
    ("light_m", "aim_m"),
    [
        ((0.0, 0.0, 0.6), (0.0, 0.0, 0.0)),  # frontal, 0.6 m
        ((0.0, 0.0, 1.2), (0.05, 0.05, 0.0)),  # frontal, 1.2 m
        ((0.6, 0.0, 0.6), (0.0, 0.0, 0.0)),  # 45° incidence
        ((-0.9, 0.3, 0.35), (0.0, 0.0, 0.0)),  # grazing, ~20° to the surface
    ],
)
@pytest.mark.render
def test_render_matches_model_within_5_percent(
    grey_scene: ScoringScene, light_m: tuple[float, ...], aim_m: tuple[float, ...]
) -> None:
    sc = grey_scene
    distance = float(np.linalg.norm(np.subtract(light_m, aim_m)))
    # About full scale on axis at normal incidence: levels of 0.1-0.5 on the grey target.
    intensity = 0.9 * sc.exposure.full_scale_lux * distance**2
    light = pm.Spotlight.aimed_at(np.array(light_m), np.array(aim_m), intensity_cd=intensity)
    camera = CameraPose.looking_at([0.0, -0.6, 0.9], [0.0, 0.0, 0.0], 50.0)
    passes = sc.render_passes(camera, (light,))
    rays = pm.camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
    surface = pm.surface_points_through(sc.model, sc.data, camera.position_m, rays)
    hit = surface.geom_ids == mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "target")
    lux = np.zeros(hit.size)
    lux[hit] = pm.illuminance_at(
        sc.model, sc.data, light, surface.points_m[hit], surface.normals[hit]
    )
    albedo = luma(passes.albedo).reshape(-1)
    # The albedo pass reads the paint (edge pixels are blended with the background by MSAA).
    assert np.median(albedo[hit]) == pytest.approx(0.5, abs=0.005)
    hit &= np.abs(albedo - 0.5) < 0.01
    predicted = pm.pixel_level(albedo, lux, sc.exposure)
    measured = luma(passes.light_alone[0]).reshape(-1)
    readable = hit & (predicted > 0.08) & (predicted < 0.95)
    assert readable.sum() > 500
    error = measured[readable] / predicted[readable] - 1.0
    assert abs(np.median(error)) < 0.02
    assert np.percentile(np.abs(error), 95) < 0.05
    # And the calibration back to lux: E = full_scale * level / albedo.
    recovered = pm.lux_from_levels(measured[readable], albedo[readable], sc.exposure)
    assert np.median(recovered / lux[readable]) == pytest.approx(1.0, abs=0.02)


@pytest.mark.render
def test_a_dimmed_light_is_re_exposed_and_still_matches_the_model(grey_scene: ScoringScene) -> None:
    """A light dimmed to ~6/255 on the grey target (a dimmer's fill far away): the 8-bit frame
    quantises it by more than 5 %, the re-exposed levels match the model within 2 % / 5 %."""
    sc = grey_scene
    light = pm.Spotlight.aimed_at(
        np.array([0.0, 0.0, 1.0]), np.zeros(3), intensity_cd=0.05 * sc.exposure.full_scale_lux
    )
    camera = CameraPose.looking_at([0.0, -0.6, 0.9], [0.0, 0.0, 0.0], 50.0)
    passes = sc.render_passes(camera, (light,))
    assert passes.light_alone[0].max() < REEXPOSE_BELOW  # dim: re-exposed
    rays = pm.camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
    surface = pm.surface_points_through(sc.model, sc.data, camera.position_m, rays)
    hit = surface.geom_ids == mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "target")
    lux = np.zeros(hit.size)
    lux[hit] = pm.illuminance_at(
        sc.model, sc.data, light, surface.points_m[hit], surface.normals[hit]
    )
    albedo = luma(passes.albedo).reshape(-1)
    hit &= np.abs(albedo - 0.5) < 0.01
    predicted = pm.pixel_level(albedo, lux, sc.exposure)
    readable = hit & (predicted > 0.008)  # 2/255 and up
    assert readable.sum() > 500
    for levels, within in ((passes.light_alone_levels[0], True), (passes.light_alone[0], False)):
        error = luma(levels).reshape(-1)[readable] / predicted[readable] - 1.0
        good = abs(np.median(error)) < 0.02 and np.percentile(np.abs(error), 95) < 0.05
        assert bool(good) == within, (np.median(error), np.percentile(np.abs(error), 95))
