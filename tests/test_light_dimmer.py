"""The in-flight dimmer: closed-form gains and intensities, a synthetic scene, a bundled statue."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco is imported elsewhere
from lightcrew.controllers.light_dimmer import (
    LightDimmer,
    dimmed_intensities_cd,
    effective_gains,
    gains_lux_per_cd,
    ooi_surface_samples,
    weighted_median,
)
from lightcrew.evaluation.lighting_frames import frame_state_from_data
from lightcrew.evaluation.photometric_model import unoccluded_illuminance_lux
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir
from lightcrew.sim.lights import SpotLights

DATA = Path(__file__).parent / "data"
MAX_CD = 2500.0
FULL_SCALE_LUX = 300.0
SPECULAR_AT_MAX = 0.3


def test_gain_is_the_renderers_point_source() -> None:
    """On axis at 2 m and 60° incidence: cos θ / d² = 0.5 / 4 lux per candela; off the cone 0."""
    target, normal = np.zeros((1, 3)), np.array([[1.0, 0.0, 0.0]])
    light = np.array([[2.0 * math.cos(math.radians(60)), 2.0 * math.sin(math.radians(60)), 0.0]])
    aim = -light / np.linalg.norm(light)
    args = (np.array([9.0]), np.radians([45.0]), target, normal)
    assert gains_lux_per_cd(light, aim, *args)[0, 0] == pytest.approx(0.125)
    # Aimed 30° off the target: cos(30°)^9 of it; 50° off (beyond the 45° cutoff): nothing.
    for off_deg, factor in ((30.0, math.cos(math.radians(30)) ** 9), (50.0, 0.0)):
        c, s = math.cos(math.radians(off_deg)), math.sin(math.radians(off_deg))
        turned = np.array([[c * aim[0, 0] - s * aim[0, 1], s * aim[0, 0] + c * aim[0, 1], 0.0]])
        assert gains_lux_per_cd(light, turned, *args)[0, 0] == pytest.approx(0.125 * factor)
    # Behind the surface.
    assert gains_lux_per_cd(-light, -aim, *args)[0, 0] == 0.0


def test_intensities_hold_the_ratio_under_the_maximum() -> None:
    planned = [400.0, 200.0]  # key, fill at a requested 2:1
    # Both reachable: E / g each.
    intensity, required = dimmed_intensities_cd(planned, [0.25, 0.125], MAX_CD)
    assert intensity == pytest.approx([1600.0, 1600.0]) and required == pytest.approx(intensity)
    # The key 4 m away needs 6400 cd > 2500: both dimmed by 2500/6400, the ratio holds.
    intensity, required = dimmed_intensities_cd(planned, [1 / 16, 0.125], MAX_CD)
    assert intensity == pytest.approx([2500.0, 625.0])
    assert intensity[0] / 16 / (intensity[1] * 0.125) == pytest.approx(2.0)
    # Each clipped alone: the key at its maximum, the fill as planned (the ratio falls to 0.78).
    alone, _ = dimmed_intensities_cd(planned, [1 / 16, 0.125], MAX_CD, hold_ratio=False)
    assert alone == pytest.approx([2500.0, 1600.0])
    # A light that cannot reach the target keeps its maximum and sets no common factor.
    intensity, required = dimmed_intensities_cd(planned, [0.25, 0.0], MAX_CD)
    assert intensity == pytest.approx([1600.0, MAX_CD]) and math.isinf(required[1])


def test_effective_gains_meter_the_ratio_on_the_samples() -> None:
    assert weighted_median(np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0, 5.0])) == 3.0
    assert math.isnan(weighted_median(np.array([1.0]), np.array([0.0])))
    target = np.array([0.2, 0.1])  # the reference (key) and the fill at the target point
    samples = np.array([[0.2, 0.2, 0.2, 0.0], [0.05, 0.05, 0.4, 0.3]])  # (K, S)
    weights = np.array([1.0, 1.0, 0.5, 9.0])  # the last sample: the key does not reach it
    gains = effective_gains(target, samples, weights, reference=0)
    # Fill / key over the samples both reach: 0.25, 0.25, 2 (weight 0.5) -> median 0.25.
    assert gains == pytest.approx([0.2, 0.05])
    assert effective_gains(target, None, None, 0) == pytest.approx(target)


def _tiny(tmp_path: Path, dimming: bool = True):
    """The tiny test mission and scene, with two spotlights (key, fill) and a camera added."""
    text = (DATA / "tiny_mission.toml").read_text()
    text = text.replace(
        'scene = "tiny_scene/scene.xml"', f'scene = "{DATA / "tiny_scene" / "scene.xml"}"'
    )
    path = tmp_path / "mission.toml"
    path.write_text(text)
    mission, scene, _ = load_mission_and_scene(path)
    # Lights of MAX_CD at most (the tiny mission leaves intensity_cd at its default).
    formation = dataclasses.replace(mission.formation, intensity_cd=MAX_CD, dimming=dimming)
    mission = dataclasses.replace(mission, formation=formation)
    spec = mujoco.MjSpec.from_file(str(scene.path))
    target = scene.ooi("statue").target_m  # normal +x
    # Key 2 m in front on the normal; fill 2 m away at 60° incidence, both aimed at the target.
    c, s = math.cos(math.radians(60)), math.sin(math.radians(60))
    for name, offset in (("key", (2.0, 0.0, 0.0)), ("fill", (2.0 * c, -2.0 * s, 0.0))):
        light = spec.worldbody.add_light(name=name, type=mujoco.mjtLightType.mjLIGHT_SPOT)
        light.pos = (target + offset).tolist()
        light.dir = (-np.array(offset) / 2.0).tolist()
        light.cutoff, light.exponent = 45.0, 9.0
        light.attenuation = [0.0, 0.0, 1.0]
        light.diffuse = [MAX_CD / FULL_SCALE_LUX] * 3
        light.specular = [SPECULAR_AT_MAX] * 3
    # Looking along -x at the statue: columns right (+y), up (+z), backward (+x).
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float).reshape(9))
    spec.worldbody.add_camera(
        name="cam", pos=np.add(target, (3.0, 0.0, 0.0)).tolist(), quat=quat.tolist()
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, n) for n in ("key", "fill")]
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam")
    return mission, scene, model, data, ids, cam


def test_dimmer_sets_each_light_for_its_planned_lux(tmp_path: Path) -> None:
    """400 lux asked, 2:1: the key 2 m frontal needs 400 · 4 = 1600 cd, the fill 2 m at 60°
    200 / (0.5 / 4) = 1600 cd (the statue is boxes and a sphere: metered at the target)."""
    mission, scene, model, data, ids, cam = _tiny(tmp_path)
    assert mission.formation.intensity_cd == MAX_CD and mission.formation.dimming
    dimmer = LightDimmer(SpotLights(model, ids, MAX_CD), mission, scene, ("key", "fill"), cam)
    settings = dimmer.update(data, 5.0)  # segment 0: the statue
    assert [s.intensity_cd for s in settings] == pytest.approx([1600.0, 1600.0])
    assert [s.planned_lux for s in settings] == pytest.approx([400.0, 200.0])
    assert [s.expected_lux for s in settings] == pytest.approx([400.0, 200.0])
    assert not any(s.limited for s in settings)
    assert model.light_diffuse[ids] == pytest.approx(np.full((2, 3), 1600.0 / FULL_SCALE_LUX))
    assert model.light_specular[ids] == pytest.approx(np.full((2, 3), 0.3 * 1600 / MAX_CD))
    assert dimmer.intensity_cd("fill") == pytest.approx(1600.0)
    # The scorer reads the intensity set, and its photometric model gives the planned lux.
    state = frame_state_from_data(model, data, 5.0, cam, [("key", ids[0], 0), ("fill", ids[1], 0)])
    ooi = scene.ooi("statue")
    lux = [
        unoccluded_illuminance_lux(light, ooi.target_m[None], ooi.normal[None])[0]
        for light in state.lights
    ]
    assert [light.intensity_cd for light in state.lights] == pytest.approx([1600.0, 1600.0])
    assert lux == pytest.approx([400.0, 200.0])


def test_dimmer_dims_all_when_the_key_is_too_far(tmp_path: Path) -> None:
    mission, scene, model, data, ids, cam = _tiny(tmp_path)
    target = scene.ooi("statue").target_m
    model.light_pos[ids[0]] = np.add(target, (4.0, 0.0, 0.0))  # 4 m: 400 lux needs 6400 cd
    mujoco.mj_forward(model, data)
    dimmer = LightDimmer(SpotLights(model, ids, MAX_CD), mission, scene, ("key", "fill"), cam)
    key, fill = dimmer.update(data, 5.0)
    assert (key.intensity_cd, fill.intensity_cd) == pytest.approx((2500.0, 625.0))
    assert key.limited and fill.limited and key.required_cd == pytest.approx(6400.0)
    assert key.expected_lux / fill.expected_lux == pytest.approx(2.0)


def test_dimming_off_leaves_the_lights_alone(tmp_path: Path) -> None:
    mission, scene, model, data, ids, cam = _tiny(tmp_path, dimming=False)
    before = model.light_diffuse.copy()
    dimmer = LightDimmer(SpotLights(model, ids, MAX_CD), mission, scene, ("key", "fill"), cam)
    assert dimmer.update(data, 5.0) == ()
    assert np.array_equal(model.light_diffuse, before)


def test_statue_samples_face_outwards_with_the_renderers_normals() -> None:
    _, scene, model = load_mission_and_scene(
        scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    )
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    samples = ooi_surface_samples(model, data, "ooi_christ_statue")
    assert samples is not None and 1000 <= len(samples.points_m) <= 2000
    assert np.linalg.norm(samples.normals, axis=1) == pytest.approx(1.0)
    axis = np.array([-2.6, -6.2])  # the statue's vertical axis (x, y), m
    radial = samples.points_m[:, :2] - axis
    side = np.linalg.norm(radial, axis=1) > 0.2  # off the axis: the sides of column and figure
    outward = np.sum(radial[side] * samples.normals[side, :2], axis=1) > 0
    assert outward.mean() > 0.9
    assert ooi_surface_samples(model, data, "no_such_body") is None
    assert scene.ooi("christ_statue").body == "ooi_christ_statue"
