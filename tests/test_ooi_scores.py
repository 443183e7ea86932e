"""Per-OoI lighting scores from renders: frame rule, angles, bad plans, drones, JSON, PNGs."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.controllers.formation import desired_light_position
from lightcrew.evaluation.contact_sheet import write_contact_sheet
from lightcrew.evaluation.light_renders import DronePose
from lightcrew.evaluation.lighting_frames import (
    FrameState,
    achieved_role_angle_deg,
    frame_state_from_data,
    planned_frame_state,
    scoring_times,
)
from lightcrew.evaluation.lighting_plots import write_lighting_plot
from lightcrew.evaluation.lighting_results import (
    FrameImages,
    FrameMeasures,
    Grazing,
    LightAngle,
    SegmentLighting,
)
from lightcrew.evaluation.lighting_run import LightingSampler, score_run_lighting
from lightcrew.evaluation.lighting_scores import (
    dose_by_ooi,
    quality_score,
    score_measures,
    segment_measures,
    sub_scores,
)
from lightcrew.evaluation.ooi_scores import LightScorer
from lightcrew.evaluation.photometric_model import Spotlight
from lightcrew.evaluation.relief import ReliefScore
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.mission.types import Segment
from lightcrew.paths import scenes_dir

THREE_POINT_FIELDS = {
    "key_fill_ratio",
    "exposure_mean",
    "clipped_pct",
    "uniformity_u0",
    "drone_in_frame_px",
}


def segment(t_start: float, t_end: float) -> Segment:
    return Segment(t_start, t_end, "x", "three_point", 100.0, 2.0, 1.5, 8.0)


def test_scoring_times_skip_the_settling_and_spread_evenly() -> None:
    assert scoring_times(segment(0.0, 68.0)) == pytest.approx([39.0])
    assert scoring_times(segment(0.0, 68.0), frames=2) == pytest.approx([24.5, 53.5])
    assert scoring_times(segment(10.0, 20.0)) == pytest.approx([17.0])  # settle = 0.4 * 10 s
    with pytest.raises(ValueError):
        scoring_times(segment(0.0, 1.0), frames=0)


@pytest.mark.parametrize(("role", "chi"), [("key", -45.0), ("fill", 45.0)])
def test_achieved_angle_matches_the_formation_convention(role: str, chi: float) -> None:
    camera = np.array([1.0, -2.0, 1.5])
    target = np.array([0.5, 1.0, 1.7])
    light = desired_light_position(camera, target, role, "three_point", 2.0)
    achieved, elevation = achieved_role_angle_deg(camera, target, light)
    assert achieved == pytest.approx(chi)
    assert elevation == pytest.approx(0.0, abs=1e-9)


@pytest.fixture(scope="module")
def church():
    mission, scene, _ = load_mission_and_scene(
        scenes_dir() / "saint_nicholas/missions/ci_short.toml"
    )
    with LightScorer(mission, scene) as scorer:
        t = float(scoring_times(mission.segments[0])[0])
        yield mission, scene, scorer, planned_frame_state(mission, scene, t)


def beside_camera(state: FrameState, target: np.ndarray) -> FrameState:
    """The deliberately bad plan: both lights beside the camera, 0° from its axis."""
    right = state.camera.xmat[:, 0]
    lights = tuple(
        replace(
            Spotlight.aimed_at(
                state.camera.position_m + side * 0.3 * right, target, role=lamp.role
            ),
            intensity_cd=lamp.intensity_cd,
        )
        for side, lamp in zip((-1.0, 1.0), state.lights, strict=True)
    )
    drones = tuple(DronePose.carrying(lamp) for lamp in lights)
    return FrameState(state.t_s, state.camera, lights, drones)


@pytest.mark.render
def test_mission_plan_scores_better_than_a_light_beside_the_camera(church) -> None:
    mission, scene, scorer, state = church
    target = scene.ooi(mission.segments[0].ooi).target_m
    good = scorer.score_segment(0, [state])
    bad = scorer.score_segment(0, [beside_camera(state, target)])
    assert good.quality > bad.quality + 0.1
    assert good.sub_scores["angle"] == pytest.approx(1.0, abs=0.02)
    assert bad.sub_scores["angle"] < 0.1  # ~45° off the requested angle
    assert max(a.error_deg for a in bad.light_angles) > 40.0
    # Flat frontal light: key and fill, side by side at the camera, give the same light.
    assert bad.key_fill_ratio == pytest.approx(1.0, abs=0.25)


@pytest.mark.render
def test_three_point_json_has_the_issue_fields(church) -> None:
    _, _, scorer, state = church
    result = scorer.score_segment(0, [state])
    entry = result.to_json()
    assert set(entry) >= THREE_POINT_FIELDS
    text = json.dumps(entry, allow_nan=False)  # strict JSON: NaN becomes null
    assert json.loads(text)["technique"] == "three_point"
    assert 0.0 < entry["exposure_mean"] < 1.0
    assert entry["drone_in_frame_px"] == 0 and entry["lights_in_frame"] == 0
    assert 0.0 < entry["uniformity_u0"] <= 1.0
    assert entry["illuminance_mean_lux"] > 10.0


@pytest.mark.render
def test_a_camera_that_misses_its_ooi_scores_no_image_terms(church) -> None:
    """A closed-loop camera can point away from its OoI: 0 OoI pixels, null image scores."""
    _, _, scorer, state = church
    filmed = scorer.score_segment(0, [state]).to_json()
    assert filmed["ooi_in_frame_px"] > 500
    camera = state.camera
    away = replace(camera, forward=-camera.forward)  # turned round: the OoI is behind it
    missed = scorer.score_segment(0, [replace(state, camera=away)]).to_json()
    assert missed["ooi_in_frame_px"] == 0
    assert missed["exposure_mean"] is None and missed["key_fill_ratio"] is None
    assert missed["quality"] < filmed["quality"]


@pytest.mark.render
def test_a_drone_in_front_of_the_camera_is_seen_and_its_shadow_counted(church) -> None:
    mission, scene, scorer, state = church
    target = scene.ooi(mission.segments[0].ooi).target_m
    clean = scorer.score_segment(0, [state])
    in_view = state.camera.position_m + 0.6 * state.camera.forward - np.array([0.0, 0.0, 0.25])
    key = state.lights[0]
    # A hull on the key light's ray, 40 % of the way to the OoI: it shadows the statue.
    shadower = key.position_m + 0.4 * (target - key.position_m)
    drones = (DronePose(in_view), DronePose(shadower))
    crowded = scorer.score_segment(0, [FrameState(state.t_s, state.camera, state.lights, drones)])
    assert crowded.drone_in_frame_px > 500
    assert crowded.drone_shadow_pct > 1.0
    assert clean.drone_shadow_pct == 0.0
    assert crowded.sub_scores["drones"] < clean.sub_scores["drones"]
    assert crowded.quality < clean.quality
    # A light placed in the camera's view counts as a light in the frame.
    lamp = replace(key, position_m=state.camera.position_m + 2.0 * state.camera.forward)
    lit = scorer.score_segment(0, [FrameState(state.t_s, state.camera, (lamp, state.lights[1]))])
    assert lit.lights_in_frame == 1


def test_quality_renormalises_and_penalises_dose() -> None:
    assert quality_score("side_light", {"grazing": 1.0, "drones": 1.0}) == pytest.approx(1.0)
    assert quality_score("three_point", {"exposure": 0.0, "drones": 1.0}) == pytest.approx(0.5)


def frame_measures(
    exposure: float, grazing: Grazing | None = None, **over: object
) -> FrameMeasures:
    """Measures of one frame, without rendering (the pure scoring path)."""
    blank = np.zeros((2, 2))
    base = FrameMeasures(
        exposure_mean=exposure,
        clipped_pct=0.0,
        crushed_pct=0.0,
        uniformity_u0=0.4,
        shadow_area_pct=1.0,
        shadow_contrast=0.5,
        illuminance_mean_lux=100.0,
        key_fill_ratio=2.0,
        rim_index=float("nan"),
        drone_shadow_pct=0.0,
        ooi_px=500,
        angles=(LightAngle("key", -45.0, -45.0, 0.0), LightAngle("fill", 45.0, 45.0, 0.0)),
        drone_px=0,
        lights_in_frame=0,
        images=FrameImages(blank, blank > 0, (), (), blank),
        grazing=grazing,
    )
    return replace(base, **over)


def test_segment_measures_are_means_over_frames_without_nan() -> None:
    seg = Segment(0.0, 36.0, "x", "three_point", 100.0, 2.0, 1.5, 8.0, dose_limit_lux_h=0.5)
    frames = [
        frame_measures(0.2, drone_px=30, ooi_px=400),
        frame_measures(0.4, key_fill_ratio=float("nan"), lights_in_frame=1),
    ]
    m = segment_measures(3, seg, frames, times_s=(10.0, 20.0), exposed_s=36.0)
    assert (m.segment_index, m.ooi, m.technique, m.times_s) == (3, "x", "three_point", (10, 20))
    assert m.exposure_mean == pytest.approx(0.3)
    assert m.key_fill_ratio == 2.0 and math.isnan(m.rim_index)  # NaN frames left out
    assert (m.drone_in_frame_px, m.lights_in_frame, m.ooi_in_frame_px) == (30, 1, 400)
    assert m.dose_lux_h == pytest.approx(1.0) and math.isnan(m.grazing_angle_deg)
    subs = sub_scores(seg, m)
    assert subs["key_fill"] == subs["angle"] == subs["uniformity"] == 1.0
    assert subs["dose"] == pytest.approx(0.5)  # twice the limit
    assert subs["drones"] == pytest.approx(1.0 - 30 / 500 - 0.5)
    scored = score_measures(seg, m)
    assert isinstance(scored, SegmentLighting) and scored.exposure_mean == m.exposure_mean
    assert scored.quality == pytest.approx(quality_score("three_point", subs))
    with pytest.raises(ValueError):
        segment_measures(0, seg, [], (), 1.0)


def test_side_light_sub_scores_take_grazing_and_relief_f1() -> None:
    seg = Segment(0.0, 20.0, "x", "side_light", 100.0, 1.0, 0.3, 2.0)
    frames = [frame_measures(0.4, Grazing(12.0, 80.0, 3.0, 2.0)), frame_measures(0.4)]
    relief_score = ReliefScore(1.0, 0.5, detected=1, truth=2, true_positives=1)
    m = segment_measures(0, seg, frames, (12.0, 16.0), 20.0, relief=relief_score)
    assert (m.grazing_angle_deg, m.grazing_in_band_pct) == (12.0, 80.0)  # the frame that has it
    subs = sub_scores(seg, m)
    assert subs["grazing"] == pytest.approx(0.8)
    assert subs["relief"] == pytest.approx(2 * 0.5 / 1.5)
    assert "key_fill" not in subs and "angle" not in subs
    entry = score_measures(seg, m).to_json()
    assert entry["relief"]["recall"] == 0.5 and entry["relief_frontal"] is None


@pytest.mark.render
def test_contact_sheet_and_summary_plot_are_written(church, tmp_path: Path) -> None:
    _, _, scorer, state = church
    result = scorer.score_segment(0, [state])
    sheet = write_contact_sheet(result, tmp_path / "sheets" / "christ_statue.png")
    plot = write_lighting_plot([result, result], tmp_path / "plots" / "lighting.png")
    for path in (sheet, plot):
        image = imageio.imread(path)
        assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 600
        assert image[..., :3].std() > 5  # not blank
    with pytest.raises(ValueError):
        write_contact_sheet(replace(result, images=None), tmp_path / "x.png")
    with pytest.raises(ValueError):
        write_lighting_plot([], tmp_path / "y.png")
    assert isinstance(result, SegmentLighting) and not math.isnan(result.quality)


@pytest.mark.render
def test_dose_sums_per_ooi_against_the_tightest_limit(church) -> None:
    _, _, scorer, state = church
    result = scorer.score_segment(0, [state])
    # One segment of 22 s at the measured mean illuminance: E * t / 3600 lux·h.
    assert result.dose_lux_h == pytest.approx(result.illuminance_mean_lux * 22.0 / 3600.0)
    limited = replace(result, dose_limit_lux_h=0.5 * result.dose_lux_h)
    doses = dose_by_ooi([result, replace(result, dose_limit_lux_h=10.0), limited])
    entry = doses[result.ooi]
    assert entry["dose_lux_h"] == pytest.approx(3 * result.dose_lux_h)
    assert entry["dose_limit_lux_h"] == pytest.approx(0.5 * result.dose_lux_h)
    assert entry["within_limit"] is False


RUN_LIKE_XML = """
<mujoco>
  <worldbody>
    <body name="leader" pos="0 -3 1.5">
      <camera name="cam" xyaxes="1 0 0 0 0 1" fovy="50"/>
    </body>
    <body name="fill" pos="2 -1 1.5" euler="0 0 90">
      <light name="spot" type="spot" pos="0.1 0 0" dir="1 0 0" diffuse="5 5 5"
             cutoff="40" exponent="7"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_frame_state_from_a_running_model() -> None:
    model = mujoco.MjModel.from_xml_string(RUN_LIKE_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    light_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "spot")
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "fill")
    state = frame_state_from_data(model, data, 4.0, 0, [("fill", light_id, body_id)], 300.0)
    assert state.camera.forward == pytest.approx([0.0, 1.0, 0.0])  # looks north (−z of the camera)
    assert state.camera.fovy_deg == pytest.approx(50.0)
    (light,) = state.lights
    assert light.position_m == pytest.approx([2.0, -0.9, 1.5])  # 0.1 m ahead of a north-facing body
    assert light.direction == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)
    assert (light.intensity_cd, light.cutoff_deg, light.exponent) == pytest.approx((1500, 40, 7))
    assert state.drones[0].yaw_rad == pytest.approx(math.pi / 2)


@pytest.mark.render
def test_sampler_fires_once_per_scoring_instant(church) -> None:
    mission = church[0]
    sampler = LightingSampler(mission)
    (due_s,) = scoring_times(mission.segments[0])
    fired = [t for t in np.arange(0.0, 22.0, 0.1) if sampler.due(0, float(t))]
    assert len(fired) == 1 and fired[0] == pytest.approx(due_s, abs=0.1)


@pytest.mark.render
def test_run_lighting_scores_recorded_segments_and_writes_files(church, tmp_path: Path) -> None:
    mission, scene, _, state = church
    states = {0: [state], 1: []}  # segment 1 never reached (a run cut short)
    lighting = score_run_lighting(mission, scene, states, tmp_path)
    assert list(lighting.entries) == [0]
    assert set(lighting.entries[0]) >= THREE_POINT_FIELDS
    assert set(lighting.outputs) == {"lighting/segment_00_christ_statue.png", "plots/lighting.png"}
    assert all((tmp_path / p).stat().st_size > 1000 for p in lighting.outputs)
    assert lighting.dose_by_ooi["christ_statue"]["within_limit"] is True
