"""Relief under raking light: pure functions on synthetic images, then the mosaic_wall scene."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation import relief
from lightcrew.evaluation.lighting_frames import planned_frame_state, scoring_times
from lightcrew.evaluation.ooi_scores import LightScorer
from lightcrew.evaluation.preflight_geometry import planned_frame
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir

RAKING_MISSION = "mosaic_wall/missions/raking.toml"

PITCH_PX = 10  # tile pitch in the synthetic images: 9 px tile + 1 px grout
GROUT_ID = 0


def tile_image(columns: int = 12, rows: int = 10) -> np.ndarray:
    """Geom ids of a synthetic mosaic: tile (c, r) has id 1 + r * columns + c; grout is 0."""
    ids = np.full((rows * PITCH_PX, columns * PITCH_PX), GROUT_ID)
    for r in range(rows):
        for c in range(columns):
            y, x = r * PITCH_PX, c * PITCH_PX
            ids[y : y + PITCH_PX - 1, x : x + PITCH_PX - 1] = 1 + r * columns + c
    return ids


def frame_from(shading: np.ndarray, ids: np.ndarray, travel=(1.0, 1.0)) -> relief.RakeFrame:
    albedo = np.full((*ids.shape, 3), 0.5)
    lit = albedo * shading[..., None]
    travel_px = np.array(travel) / np.linalg.norm(travel)
    return relief.RakeFrame(lit, albedo, ids, np.unique(ids), travel_px)


def test_grazing_angle_and_falloff_closed_form() -> None:
    normal = np.array([0.0, -1.0, 0.0])
    points = np.zeros((1, 3))
    light = np.array([-math.cos(math.radians(10)), -math.sin(math.radians(10)), 0.0]) * 2.0
    assert relief.grazing_angle_deg(light, points, normal)[0] == pytest.approx(10.0)
    assert relief.grazing_angle_deg(np.array([0.0, -3.0, 0.0]), points, normal)[0] == (
        pytest.approx(90.0)
    )
    d = np.linspace(1.0, 2.0, 200)
    along = np.stack([d, np.zeros_like(d), np.zeros_like(d)], axis=-1)
    near_far, exponent = relief.rake_falloff(100.0 / d**3, np.zeros(3), along)
    assert exponent == pytest.approx(3.0)
    assert near_far == pytest.approx(7.0, rel=0.15)  # (2 / 1)^3 between the 5 % ends


def test_travel_in_image_projects_on_the_wall() -> None:
    # Camera looking north (+y) at a wall with normal -y: right = +x, up = +z.
    xmat = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    light = np.array([-2.0, 1.5, 2.0])  # upper west, in front of the wall
    travel = relief.travel_in_image(light, np.zeros(3), np.array([0.0, -1.0, 0.0]), xmat)
    assert travel == pytest.approx(np.array([1.0, 1.0]) / math.sqrt(2))  # right and down


def test_detect_tiles_finds_a_tilted_and_a_proud_tile() -> None:
    ids = tile_image()
    columns = 12
    shading = np.full(ids.shape, 0.5)
    shading += 0.02 * np.linspace(0, 1, ids.shape[1])[None, :]  # smooth falloff: not a defect
    tilted = 1 + 3 * columns + 4
    shading[ids == tilted] *= 0.8  # 20 % darker: leans away from the light
    proud_r, proud_c = 6, 8
    proud = 1 + proud_r * columns + proud_c
    # Its shadow, 3 px long, falls right and down (the travel) onto its neighbours.
    y, x = proud_r * PITCH_PX, proud_c * PITCH_PX
    shading[y : y + 9, x + 9 : x + 13] *= 0.2
    shading[y + 9 : y + 13, x : x + 9] *= 0.2
    findings = relief.detect_tiles([frame_from(shading, ids)], fringe_px=4)
    assert set(findings.geom_ids[findings.tilted]) == {tilted}
    assert set(findings.geom_ids[findings.proud]) == {proud}
    assert GROUT_ID not in findings.geom_ids  # the substrate is not a tile
    # The same shadow seen with light travelling left-up belongs to the other neighbours.
    flipped = relief.detect_tiles([frame_from(shading, ids, travel=(-1.0, -1.0))], fringe_px=4)
    assert proud not in set(flipped.geom_ids[flipped.proud])


def test_detect_tiles_or_combines_frames() -> None:
    ids = tile_image()
    flat = np.full(ids.shape, 0.5)
    one, two = flat.copy(), flat.copy()
    one[ids == 30] *= 1.25
    two[ids == 50] *= 0.75
    findings = relief.detect_tiles([frame_from(one, ids), frame_from(two, ids)])
    assert set(findings.flagged_geom_ids) == {30, 50}
    assert set(relief.detect_tiles([frame_from(flat, ids)]).flagged_geom_ids) == set()


def test_detect_bulges_finds_one_smooth_bump() -> None:
    h, w = 240, 320
    yy, xx = np.mgrid[:h, :w].astype(float)
    ids = np.ones((h, w), dtype=int)
    ids[:, :5] = -1  # background strip
    base = 0.4 + 0.1 * xx / w  # falloff along the rake
    r = np.hypot(xx - 200, yy - 110)
    radius = 30.0
    # Raking light on a cosine bump: shading ~ 1 + k * slope along x.
    slope_x = np.where(
        r < radius,
        -np.pi / radius * np.sin(np.pi * r / radius) * (xx - 200) / np.maximum(r, 1e-9),
        0.0,
    )
    bump = base * (1.0 + 0.15 * slope_x * radius / np.pi)
    frame = relief.RakeFrame(
        np.repeat(bump[..., None], 3, -1), np.full((h, w, 3), 1.0), ids, np.array([1]), np.ones(2)
    )
    centres = relief.detect_bulges(frame)
    assert len(centres) == 1
    assert centres[0] == pytest.approx([200.0, 110.0], abs=6.0)
    flat = relief.RakeFrame(
        np.repeat(base[..., None], 3, -1), np.full((h, w, 3), 1.0), ids, np.array([1]), np.ones(2)
    )
    assert relief.detect_bulges(flat) == []


def test_score_detections_matches_one_to_one() -> None:
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    detected = np.array([[0.001, 0.0, 0.0], [0.002, 0.0, 0.0], [5.0, 0.0, 0.0]])
    score = relief.score_detections(detected, truth, match_radius_m=0.01)
    assert (score.true_positives, score.detected, score.truth) == (1, 3, 2)
    assert score.precision == pytest.approx(1 / 3)
    assert score.recall == pytest.approx(0.5)
    empty = relief.score_detections(np.zeros((0, 3)), truth, 0.01)
    assert empty.recall == 0.0 and math.isnan(empty.precision)


@pytest.fixture(scope="module")
def raking_results():
    """The plan as flown: the light held at the wall bound r_a (the mission presses it there)."""
    mission, scene, model = load_mission_and_scene(scenes_dir() / RAKING_MISSION)
    walls = ObstacleMap.from_model(model)
    with LightScorer(mission, scene) as scorer:
        return [
            scorer.score_segment(
                i,
                [
                    planned_frame_state(mission, scene, float(t), obstacle_map=walls)
                    for t in scoring_times(seg)
                ],
            )
            for i, seg in enumerate(mission.segments)
        ]


@pytest.mark.render
def test_raking_mission_reveals_the_relief_and_frontal_light_does_not(raking_results) -> None:
    assert [r.ooi for r in raking_results] == ["mosaic", "plaster"]
    true_positives = sum(r.relief.true_positives for r in raking_results)
    detected = sum(r.relief.detected for r in raking_results)
    truth = sum(r.relief.truth for r in raking_results)
    assert truth == 25  # 24 defective tiles and one bulge
    assert true_positives / truth >= 0.9
    assert detected == true_positives  # no false positive
    frontal = sum(r.relief_frontal.true_positives for r in raking_results)
    assert frontal / truth <= 0.5 * true_positives / truth
    for r in raking_results:
        entry = json.loads(json.dumps(r.to_json(), allow_nan=False))
        assert {"precision", "recall", "detected", "truth"} <= set(entry["relief"])
        assert entry["grazing_angle_deg"] == pytest.approx(r.grazing_angle_deg)
        assert r.relief.recall >= 0.9
        assert 5.0 <= r.grazing_angle_deg <= 15.0
        assert r.grazing_in_band_pct > 50.0
        assert r.falloff_near_far > 1.0  # brighter near the light


def test_raking_mission_presses_the_light_against_its_wall_bound() -> None:
    """raking.toml asks the formation for less wall offset than r_a on purpose: the MPC's hard
    bound (r_a, with the barrier up to r_s) then sets the offset, which formation tracking at
    rest does not (an arc-model UAV cannot step sideways). Held anywhere between r_a and r_s,
    with the lamp 0.13 m below the hull, the light grazes each target at 5-15 deg."""
    mission, scene, _ = load_mission_and_scene(scenes_dir() / RAKING_MISSION)
    guard_reach_m = 0.174 * math.sqrt(2) + 0.14  # x500 rotor guard: centre offset + radius
    assert mission.mpc.r_a_m >= guard_reach_m + 0.1  # >= 0.1 m of hull clearance
    assert mission.mpc.r_s_m - mission.mpc.r_a_m <= 0.05 + 1e-9
    wall_y_m = 2.5
    for segment in mission.segments:
        ooi = scene.ooi(segment.ooi)
        (t,) = scoring_times(segment)
        planned = planned_frame(mission, scene, float(t)).lights_m[0]
        assert 0.2 <= wall_y_m - planned[1] < mission.mpc.r_a_m  # pressed against the bound
        for offset_m in (mission.mpc.r_a_m, mission.mpc.r_s_m):
            lamp = np.array([planned[0], wall_y_m - offset_m, planned[2] - 0.13])
            grazing = relief.grazing_angle_deg(lamp, ooi.target_m[None, :], ooi.normal)[0]
            assert 5.0 <= grazing <= 15.0, (segment.ooi, offset_m, grazing)
