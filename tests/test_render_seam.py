"""The renderer seam: classic and Filament behind one interface, physical units, calibration."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation import photometric_model as pm
from lightcrew.photometry import DEFAULT_FULL_SCALE_LUX, diffuse_from_candela
from lightcrew.sim import render, render_filament
from lightcrew.sim.render_filament import CameraExposure

# A grey OoI (a box, albedo 0.5) on a dark floor, one shadowed spotlight aimed at it from the
# front, a camera beside the light; the same model for both renderers.
OOI_XML = """
<mujoco>
  <visual>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <global offwidth="160" offheight="120"/>
  </visual>
  <asset>
    <material name="grey" rgba="0.5 0.5 0.5 1" specular="0" shininess="0"/>
    <material name="floor" rgba="0.1 0.1 0.1 1" specular="0" shininess="0"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="6 6 0.01" material="floor"/>
    <geom name="ooi" type="box" size="0.3 0.05 0.3" pos="0 0 1" material="grey"/>
    <light name="spot" type="spot" pos="0 -2 1" dir="0 1 0" attenuation="0 0 1"
           cutoff="45" exponent="9" ambient="0 0 0" specular="0 0 0" castshadow="true"/>
    <camera name="view" pos="0.4 -5 1.2" xyaxes="1 0 0 0 0.04 1" fovy="30"/>
  </worldbody>
</mujoco>
"""


def _ooi_scene(distance_m: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(OOI_XML)
    light = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "spot")
    model.light_pos[light] = [0.0, -0.05 - distance_m, 1.0]
    model.light_diffuse[light] = diffuse_from_candela(300.0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_unknown_renderer_and_misplaced_options_are_refused() -> None:
    model = mujoco.MjModel.from_xml_string(OOI_XML)
    with pytest.raises(ValueError, match="classic, filament"):
        render.make_renderer(model, 64, 48, kind="raytracer")
    with pytest.raises(ValueError, match="filament renderer"):
        render.make_renderer(model, 64, 48, kind="classic", exposure=CameraExposure())


def test_filament_fails_loudly_without_vulkan(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> None:
        raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(render_filament, "_CONTEXT", None)
    monkeypatch.setattr(render_filament.ctypes, "CDLL", missing)
    model = mujoco.MjModel.from_xml_string(OOI_XML)
    with pytest.raises(render.RenderBackendError) as caught:
        render.make_renderer(model, 64, 48, kind="filament")
    message = str(caught.value)
    assert "libvulkan.so.1" in message
    for package in ("libvulkan1", "mesa-vulkan-drivers"):
        assert package in message


def test_filament_fails_loudly_without_a_vulkan_driver(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(render_filament, "_CONTEXT", None)
    monkeypatch.setattr(render_filament.ctypes, "CDLL", lambda name: None)
    monkeypatch.setattr(render_filament, "vulkan_icd_files", lambda: [])
    with pytest.raises(render.RenderBackendError, match="mesa-vulkan-drivers"):
        render_filament.check_vulkan()


def test_camera_exposure_ev100_and_full_scale() -> None:
    # Filament's default camera: f/16, 1/125 s, ISO 100 ("sunny 16"), EV100 ~15.
    sunny = CameraExposure(iso=100.0, shutter_s=1 / 125, f_number=16.0)
    assert sunny.ev100 == pytest.approx(render_filament.FILAMENT_DEFAULT_EV100)
    assert sunny.ev100 == pytest.approx(14.97, abs=0.01)
    # The default camera is the classic renderer's 300 lux full scale, an indoor exposure.
    default = render_filament.DEFAULT_CAMERA_EXPOSURE
    assert default.full_scale_lux == pytest.approx(DEFAULT_FULL_SCALE_LUX)
    assert default.iso == 800.0 and default.f_number == 2.8
    assert 1 / 90 < default.shutter_s < 1 / 70
    # One stop: doubling the shutter time halves the full scale.
    longer = CameraExposure(default.iso, 2 * default.shutter_s, default.f_number)
    assert longer.full_scale_lux == pytest.approx(default.full_scale_lux / 2)
    assert CameraExposure(compensation_ev=1.0).full_scale_lux == pytest.approx(
        CameraExposure().full_scale_lux / 2
    )
    with pytest.raises(ValueError):
        CameraExposure(iso=0.0)


def test_auto_exposure_meters_the_ooi_to_the_target_level() -> None:
    camera = render_filament.DEFAULT_CAMERA_EXPOSURE
    metered = camera.metered(mean_level=0.052)  # a dim OoI: 2 x below the meter's grey
    assert metered.shutter_s == pytest.approx(camera.shutter_s * 2, rel=0.01)
    assert metered.iso == camera.iso and metered.f_number == camera.f_number
    # A level read at the metered exposure scales with the shutter time: it lands on target.
    assert 0.052 * metered.shutter_s / camera.shutter_s == pytest.approx(
        render_filament.METER_LEVEL
    )
    # A film camera at 25 fps cannot expose longer than 1/25 s.
    assert camera.metered(mean_level=1e-5).shutter_s == pytest.approx(1 / 25)
    assert camera.metered(mean_level=0.0) == camera


def test_filament_cone_approximates_the_cos_n_spot() -> None:
    cone = render_filament.filament_cone(45.0, 9.0)
    assert 40.0 < cone.outer_deg < 45.0 and cone.softness == pytest.approx(1.0)
    assert cone.beam_error < 0.06  # within the half-intensity beam
    factor = render_filament.filament_spot_factor
    assert float(factor(0.0, cone.outer_deg, cone.softness)) == pytest.approx(1.0)
    assert float(factor(math.radians(50.0), cone.outer_deg, cone.softness)) == 0.0
    # A spot without falloff is a hard cone.
    assert render_filament.filament_cone(30.0, 0.0).outer_deg == 30.0


@pytest.mark.render
@pytest.mark.parametrize("kind", ["classic", "filament"])
def test_both_renderers_draw_the_ooi_and_rank_its_light_like_the_model(kind: str) -> None:
    """A spot at 2 m and at 4 m from the OoI: each renderer draws a non-blank frame, and the
    OoI's linear brightness ranks (and scales) as the photometric model says (1/d^2: 4x)."""
    levels, lux = [], []
    for distance in (2.0, 4.0):
        model, data = _ooi_scene(distance)
        ooi = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ooi")
        with render.make_renderer(model, 160, 120, kind=kind) as renderer:
            assert renderer.kind == kind
            renderer.update_scene(data, camera="view")
            frame = renderer.render()
            linear = renderer.render_linear()
            renderer.enable_segmentation_rendering()
            ids = renderer.render()
            renderer.disable_segmentation_rendering()
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        assert linear.shape == (120, 160) and linear.dtype == np.float32
        mask = (ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids[..., 0] == ooi)
        assert mask.sum() > 500
        assert frame[mask].mean() > 3.0 * frame[~mask].mean() + 5.0  # not blank: the OoI is lit
        levels.append(float(np.median(linear[mask])))
        light = model.light(0)
        spot = pm.Spotlight(
            data.light_xpos[0], data.light_xdir[0], 300.0, float(light.cutoff[0]), 9.0
        )
        centre = np.array([[0.0, -0.05, 1.0]])
        lux.append(
            float(pm.unoccluded_illuminance_lux(spot, centre, np.array([[0.0, -1.0, 0.0]]))[0])
        )
    assert levels[0] > levels[1] > 0
    assert levels[0] / levels[1] == pytest.approx(lux[0] / lux[1], rel=0.1)
    # And the level itself is the model's: albedo 0.5 * E / full scale (the OoI spans ~8 deg
    # off axis at 2 m: the median is near the centre's value).
    assert levels[1] == pytest.approx(0.5 * lux[1] / DEFAULT_FULL_SCALE_LUX, rel=0.1)


@pytest.mark.render
def test_calibration_points_match_the_model() -> None:
    from lightcrew.evaluation.render_calibration import calibrate

    classic = calibrate("classic")
    filament = calibrate("filament")
    assert len(classic) == len(filament) == 5
    for c, f in zip(classic, filament, strict=True):
        assert abs(c.error_pct) < 2.0, c
        if "off axis" in f.label:
            # Filament has no cos^n falloff: its best cone is 5 % bright at 20 deg off axis.
            assert 0.0 < f.error_pct < 7.0, f
        else:
            assert abs(f.error_pct) < 1.0, f


@pytest.mark.render
def test_filament_exposure_scales_the_linear_readout() -> None:
    model, data = _ooi_scene(2.0)
    with render.make_renderer(model, 160, 120, kind="filament") as renderer:
        renderer.update_scene(data, camera="view")
        base = renderer.render_linear()
        renderer.set_exposure(CameraExposure(compensation_ev=1.0))
        renderer.update_scene(data, camera="view")
        brighter = renderer.render_linear()
        video = renderer.render()
    lit = base > 0.05
    assert np.median(brighter[lit] / base[lit]) == pytest.approx(2.0, rel=1e-3)
    assert video.max() > 0


def test_video_config_names_the_renderer() -> None:
    from lightcrew.evaluation.video import VideoConfig

    assert VideoConfig().renderer == "classic"
    assert VideoConfig(renderer="filament").renderer == "filament"
    with pytest.raises(ValueError, match="classic, filament"):
        VideoConfig(renderer="vray")


@pytest.mark.render
def test_run_video_records_with_the_filament_renderer(tmp_path) -> None:
    from lightcrew.evaluation.video import RunVideo, VideoConfig

    model, data = _ooi_scene(2.0)
    ooi = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ooi")
    config = VideoConfig(width=160, height=120, renderer="filament", max_frames=2)
    video = RunVideo(model, 0, [ooi], config, tmp_path)
    try:
        pixels = video.capture(data, ["t = 0 s"], np.array([0.0, -1.0, 1.0]), 0.0)
    finally:
        video.close()
    assert video.renderer.kind == "filament"
    assert pixels > 500  # the "follower" (here the OoI box) counted by the segmentation pass
    assert video.last_frame is not None and video.last_frame.max() > 50
    assert (tmp_path / "preview.mp4").stat().st_size > 0
    assert (tmp_path / "overview.mp4").stat().st_size > 0
