"""The renderer seam: classic and Filament behind one interface, physical units, calibration."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation import photometric_model as pm
from lightcrew.photometry import (
    DEFAULT_FULL_SCALE_LUX,
    DEFAULT_INTENSITY_CD,
    diffuse_from_candela,
)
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
    assert 40.0 < cone.outer_deg < 45.0 and cone.softness > 0.9
    factor = render_filament.filament_spot_factor
    # Over the half-intensity beam (cos^9 >= 0.5: within 22.2 deg) the cone is within 2 %...
    phi = np.linspace(0.0, math.acos(0.5 ** (1 / 9)), 46)
    drawn = factor(phi, cone.outer_deg, cone.softness)
    assert np.max(np.abs(drawn / np.cos(phi) ** 9 - 1.0)) < 0.02
    assert cone.beam_error < 0.02
    # ...and darker than the model beyond it: Filament's ramp cannot follow cos^n out there.
    assert (
        float(factor(math.radians(30.0), cone.outer_deg, cone.softness))
        < math.cos(math.radians(30.0)) ** 9 * 0.9
    )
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
        # The airframe's 5000 cd spot, the camera exposed for each point (issue 15: 5 %).
        assert c.intensity_cd == f.intensity_cd == DEFAULT_INTENSITY_CD
        assert c.full_scale_lux == pytest.approx(f.full_scale_lux)
        assert c.predicted == pytest.approx(0.5, abs=0.01) and c.pixels >= 8
        assert abs(c.error_pct) < 2.0, c  # measured within 0.3 %
        assert abs(f.error_pct) < 2.0, f  # measured within 0.1 %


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


# The same OoI as a scene file for the scoring scene (which adds its spotlights, hulls, camera).
SCORING_XML = OOI_XML.replace(
    """    <light name="spot" type="spot" pos="0 -2 1" dir="0 1 0" attenuation="0 0 1"
           cutoff="45" exponent="9" ambient="0 0 0" specular="0 0 0" castshadow="true"/>
""",
    """    <light name="ambient" directional="true" pos="0 0 5" dir="0 0 -1" diffuse="0 0 0"
           specular="0 0 0" ambient="0.2 0.2 0.2" castshadow="false"/>
""",
).replace(
    '<material name="grey" rgba="0.5 0.5 0.5 1"', '<material name="grey" rgba="0.6 0.45 0.3 1"'
)


def _ooi_levels(kind: str, tmp_path, intensities_cd: tuple[float, ...]) -> list[dict]:
    """Each intensity's spot (2 m in front of the OoI) in a scoring scene drawn by ``kind``:
    the OoI mask, the OoI's lux from the light-alone levels over the albedo (as the light
    scores read it) and its median ratio to the model's lux at each pixel's surface point, the
    model's lux at the centre, and the full, light-alone and albedo passes."""
    from lightcrew.evaluation import light_metrics as lm
    from lightcrew.evaluation.light_renders import CameraPose, ScoringScene

    path = tmp_path / "ooi.xml"
    path.write_text(SCORING_XML)
    camera = CameraPose.looking_at([0.4, -5.0, 1.2], [0.0, 0.0, 1.0], 30.0)
    centre, normal = np.array([[0.0, -0.05, 1.0]]), np.array([[0.0, -1.0, 0.0]])
    out = []
    with ScoringScene(path, 160, 120, max_lights=1, renderer=kind) as sc:
        assert sc.renderer_kind == kind
        ooi = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "ooi")
        for intensity in intensities_cd:
            spot = pm.Spotlight.aimed_at(
                np.array([0.0, -2.05, 1.0]), np.array([0.0, 0.0, 1.0]), intensity_cd=intensity
            )
            passes = sc.render_passes(camera, (spot,))
            mask = passes.geom_ids == ooi
            albedo = lm.luma(passes.albedo)
            lux = pm.lux_from_levels(lm.luma(passes.light_alone_levels[0]), albedo, sc.exposure)
            rays = pm.camera_ray_directions(camera.xmat, camera.fovy_deg, sc.width, sc.height)
            surface = pm.surface_points_through(sc.model, sc.data, camera.position_m, rays)
            points = surface.points_m.reshape(*mask.shape, 3)[mask]
            normals = surface.normals.reshape(*mask.shape, 3)[mask]
            model_lux = pm.unoccluded_illuminance_lux(spot, points, normals)
            out.append(
                {
                    "mask": mask,
                    "full": passes.full,
                    "light_alone": passes.light_alone[0],
                    "albedo": passes.albedo,
                    "lux": float(np.median(lux[mask])),
                    "lux_over_model": float(np.median(lux[mask] / model_lux)),
                    "centre_lux": float(pm.unoccluded_illuminance_lux(spot, centre, normal)[0]),
                }
            )
    return out


@pytest.mark.render
@pytest.mark.parametrize("kind", ["classic", "filament"])
def test_scoring_scene_reads_the_models_lux_with_either_renderer(kind: str, tmp_path) -> None:
    """The light scores' passes through the seam: a non-blank full frame of the OoI, and the
    OoI's illuminance (light-alone levels over albedo, lux) ranks with the spot's intensity as
    the photometric model says, at the model's value pixel by pixel (measured: classic -1.1 %,
    Filament +0.7 %; the median over the OoI is ~9 % below the centre's value, off axis)."""
    dim, bright = _ooi_levels(kind, tmp_path, (300.0, 600.0))  # 75 and 150 lux
    mask = bright["mask"]
    assert mask.sum() > 500
    full = bright["full"]
    assert full.dtype == np.uint8 and full.shape == (120, 160, 3)
    assert full[mask].mean() > 3.0 * full[~mask].mean() + 5.0  # not blank: the OoI is lit
    # Coloured like the albedo (the OoI is warm: red > green > blue) in both renderers.
    red, green, blue = full[mask].reshape(-1, 3).mean(axis=0)
    assert red > green > blue
    assert bright["lux"] > dim["lux"] > 0
    assert bright["lux"] / dim["lux"] == pytest.approx(2.0, rel=0.03)
    assert bright["centre_lux"] == pytest.approx(150.0, rel=0.01)
    for frame in (dim, bright):
        assert frame["lux_over_model"] == pytest.approx(1.0, abs=0.03)


@pytest.mark.render
def test_filament_scoring_passes_add_the_scene_ambient_as_the_classic_renderer_does(
    tmp_path,
) -> None:
    """Filament draws no ambient light: the scoring scene adds the scene light's ambient term
    (``ambient * albedo``, the scene's 0.2), so the full frame minus the spot alone reads the
    ambient on the OoI in both renderers."""
    for kind in ("classic", "filament"):
        (frame,) = _ooi_levels(kind, tmp_path, (600.0,))
        mask = frame["mask"]
        ambient = (frame["full"][mask].astype(float) - frame["light_alone"][mask]) / np.maximum(
            frame["albedo"][mask].astype(float), 1.0
        )
        assert float(np.median(ambient[:, 0])) == pytest.approx(0.2, abs=0.02), kind


@pytest.mark.render
@pytest.mark.slow
def test_light_scores_with_filament_frames_match_the_classic_ones() -> None:
    """ci_short's two segments scored at their planned frames by each renderer: the same OoI
    pixels, and illuminance, key:fill and exposure within a few per cent (measured: Filament
    +5.9 % and +5.2 % lux, each renderer within 3 % of the ray-cast model's mean on its side;
    key:fill +0.6 % and -1.4 %; docs/lighting_scores.md)."""
    from lightcrew.evaluation.lighting_frames import planned_frame_state, scoring_times
    from lightcrew.evaluation.ooi_scores import LightScorer, ScoringSettings
    from lightcrew.mission.loader import load_mission_and_scene
    from lightcrew.paths import scenes_dir

    mission, scene, _ = load_mission_and_scene(
        scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    )
    scores = {}
    for kind in ("classic", "filament"):
        with LightScorer(mission, scene, ScoringSettings(renderer=kind)) as scorer:
            scores[kind] = [
                scorer.score_segment(
                    i, [planned_frame_state(mission, scene, float(scoring_times(seg)[0]))]
                )
                for i, seg in enumerate(mission.path.segments)
            ]
    for c, f in zip(scores["classic"], scores["filament"], strict=True):
        assert c.ooi == f.ooi and c.ooi_in_frame_px == f.ooi_in_frame_px > 1000
        assert f.illuminance_mean_lux == pytest.approx(c.illuminance_mean_lux, rel=0.08)
        assert f.key_fill_ratio == pytest.approx(c.key_fill_ratio, rel=0.1)
        assert f.exposure_mean == pytest.approx(c.exposure_mean, rel=0.1)


@pytest.mark.render
@pytest.mark.slow
def test_run_scores_the_light_with_the_filament_renderer(tmp_path) -> None:
    """A closed-loop run with --renderer filament scores its light from Filament frames
    (ci_short's first 16 s: the first scoring instant is 15.4 s)."""
    import json

    from lightcrew.paths import scenes_dir
    from lightcrew.run.config import RunConfig
    from lightcrew.run.runner import run_mission

    mission = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    config = RunConfig(
        out_dir=tmp_path, video=None, progress=False, duration_s=16.0, renderer="filament"
    )
    run_mission(mission, config)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["lighting_scoring"]["renderer"] == "filament"
    assert metrics["lighting_scoring"]["segments_scored"] == [0]
    first = metrics["lighting"][0]
    assert first["illuminance_mean_lux"] > 20.0 and first["ooi_in_frame_px"] > 500
    assert (tmp_path / "lighting" / "segment_00_christ_statue.png").stat().st_size > 0


def test_run_config_names_the_scoring_renderer() -> None:
    from lightcrew.run.config import RunConfig

    assert RunConfig(out_dir="x").renderer == "classic"
    assert RunConfig(out_dir="x", renderer="filament").renderer == "filament"
    with pytest.raises(ValueError, match="classic, filament"):
        RunConfig(out_dir="x", renderer="vray")


def test_a_filament_run_fails_before_flying_without_vulkan(monkeypatch: pytest.MonkeyPatch) -> None:
    from lightcrew.run.runner import require_scoring_renderer

    monkeypatch.setattr(render_filament.ctypes, "CDLL", _missing_library)
    with pytest.raises(render.RenderBackendError, match="mesa-vulkan-drivers") as caught:
        require_scoring_renderer("filament")
    assert "--no-scoring" in str(caught.value)
    require_scoring_renderer("classic")  # the classic renderer does not need Vulkan


def _missing_library(name: str) -> None:
    raise OSError(f"{name}: cannot open shared object file")
