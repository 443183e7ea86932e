"""RTI: the per-pixel fits on synthetic images (pure NumPy), the dome, scores per defect class,
the mosaic generator's layouts, then renders of the mosaic with the dome's lights placed
directly (no flight; ``render``)."""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.controllers import light_dome
from lightcrew.evaluation import relief, relief_rti, rti
from lightcrew.evaluation.relief_truth import load_relief_truth
from lightcrew.paths import scenes_dir

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

from scenegen import mosaic_wall  # noqa: E402

WALL_NORMAL = np.array([0.0, -1.0, 0.0])


def dome(elevations=(15.0, 35.0, 55.0, 75.0), count=9) -> np.ndarray:
    azimuths = tuple(np.arange(count) * 360.0 / count)
    return light_dome.ring_directions(elevations, azimuths) @ light_dome.surface_frame(WALL_NORMAL)


def synthetic_capture(rng, noise=0.0, height=40, width=50, max_tilt_deg=6.0):
    """Lambertian surface with random tilts under distant lights from ``dome()``."""
    frame = light_dome.surface_frame(WALL_NORMAL)
    tilt = np.radians(rng.uniform(0, max_tilt_deg, (height, width)))
    azimuth = rng.uniform(0, 2 * np.pi, (height, width))
    local = np.stack(
        [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], -1
    )
    truth = local @ frame
    albedo = rng.uniform(0.3, 0.8, (height, width))
    dirs = dome()
    values = albedo[None] * np.maximum(np.einsum("hwc,kc->khw", truth, dirs), 0)
    values = values + rng.normal(0, noise, values.shape)
    capture = rti.RtiCapture(
        values, dirs, np.ones(len(dirs)), np.ones((height, width), bool), WALL_NORMAL
    )
    return capture, truth, albedo


@pytest.mark.parametrize(
    ("model", "median_deg", "p95_deg"),
    [("lambert", 0.3, 0.8), ("hsh", 1.2, 2.5), ("ptm", 1.6, 3.0)],
)
def test_fits_recover_normals_and_albedo(model: str, median_deg: float, p95_deg: float) -> None:
    capture, truth, albedo = synthetic_capture(np.random.default_rng(0), noise=0.005)
    fit = rti.fit_rti(capture, model)
    error = rti.angular_error(fit.normals, truth, fit.mask)
    assert error.pixels == truth.shape[0] * truth.shape[1]
    assert error.median_deg < median_deg
    assert error.p95_deg < p95_deg
    tolerance = 0.1 if model == "ptm" else 0.02  # PTM's quadratic cannot follow the cosine
    assert np.median(np.abs(fit.albedo / albedo - 1)) < tolerance


def test_lambert_fit_is_exact_and_leaves_shadows_out() -> None:
    rng = np.random.default_rng(1)
    capture, truth, _ = synthetic_capture(rng)
    exact = rti.fit_rti(capture, "lambert")
    assert rti.angular_error(exact.normals, truth, exact.mask).p95_deg < 1e-3
    # Cast shadows: a quarter of the observations of every pixel drop to 10 %.
    values = capture.values.copy()
    shadowed = rng.random(values.shape) < 0.25
    values[shadowed] *= 0.1
    shaded = rti.RtiCapture(
        values, capture.light_dirs, capture.irradiance, capture.mask, WALL_NORMAL
    )
    robust = rti.fit_rti(shaded, "lambert")
    plain = rti.fit_rti(shaded, "lambert", shadow_ratio=0.0)  # keeps every observation
    assert rti.angular_error(robust.normals, truth, robust.mask).median_deg < 0.5
    assert rti.angular_error(plain.normals, truth, plain.mask).median_deg > 2.0
    assert np.median(robust.kept) < len(values)  # the shadowed frames were left out


def test_ptm_maximum_in_closed_form() -> None:
    # f = -(u - 0.1)^2 - (v + 0.05)^2 + 1 peaks at (0.1, -0.05).
    coefficients = np.array([[-1.0, -1.0, 0.0, 0.2, -0.1, 1.0 - 0.0125]])
    peak = rti._maximum("ptm", coefficients)[0]
    assert peak[:2] == pytest.approx([0.1, -0.05])
    assert np.linalg.norm(peak) == pytest.approx(1.0)


def test_relight_matches_the_lambert_model_and_outputs_are_written(tmp_path: Path) -> None:
    capture, truth, albedo = synthetic_capture(np.random.default_rng(2), height=24, width=32)
    fit = rti.fit_rti(capture, "lambert")
    light = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
    expected = albedo * np.maximum(truth @ light, 0)
    assert rti.relight(fit, light) == pytest.approx(expected, abs=1e-6)
    assert np.all(rti.relight(fit, -WALL_NORMAL) == 0)  # from behind the wall
    paths = rti.write_rti_outputs(fit, tmp_path)
    normals = np.load(paths["normals_npy"])
    assert normals.shape == (24, 32, 3)
    assert np.allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-5)
    image = imageio.imread(paths["normals_png"])
    assert image.shape == (24, 32, 3) and image[..., 2].min() > 240  # all nearly flat: blue
    assert np.load(paths["albedo_npy"]) == pytest.approx(albedo, abs=1e-5)
    movie = rti.write_relit_preview(fit, tmp_path / "relit.mp4", count=12)
    with imageio.get_reader(movie) as reader:
        frames = [np.asarray(frame) for frame in reader]
    assert len(frames) == 12
    # The light sweeps round: each pixel is brightest when the light comes from where its
    # normal leans (8 frames: azimuth steps of 45 deg).
    sweep = np.array(rti.relit_frames(fit, 8), dtype=float)
    local = truth @ fit.frame.T
    leaning = np.hypot(local[..., 0], local[..., 1]) > math.sin(math.radians(4.0))
    lean = np.degrees(np.arctan2(local[..., 1], local[..., 0]))[leaning]
    brightest = 45.0 * np.argmax(sweep, axis=0)[leaning]
    off = np.abs((brightest - lean + 180.0) % 360.0 - 180.0)
    assert np.median(off) < 30.0
    assert np.mean(off < 45.0) > 0.9


def test_dome_rings_spiral_order_and_schedule() -> None:
    rings = light_dome.ring_directions((15.0, 45.0, 90.0), (0.0, 90.0, 180.0, 270.0))
    assert len(rings) == 9  # the zenith once
    assert np.allclose(np.linalg.norm(rings, axis=1), 1.0)
    elevation = np.degrees(np.arcsin(rings[:, 2]))
    assert sorted(set(np.round(elevation, 6))) == [15.0, 45.0, 90.0]
    # The 45° ring is turned by half a step (stagger): azimuths 45°, 135°, ...
    ring45 = rings[np.isclose(elevation, 45.0)]
    assert np.degrees(np.arctan2(ring45[0, 1], ring45[0, 0])) == pytest.approx(45.0)
    spiral = light_dome.spiral_directions(30, 10.0, 70.0)
    spiral_elevation = np.degrees(np.arcsin(spiral[:, 2]))
    assert len(spiral) == 30 and 10.0 < spiral_elevation.min() < spiral_elevation.max() < 70.0
    target = np.array([-0.9, 2.494, 1.8])
    positions = light_dome.dome_positions(target, WALL_NORMAL, rings, 1.5)
    assert np.linalg.norm(positions - target, axis=1) == pytest.approx(np.full(9, 1.5))
    assert np.all(positions[:, 1] < target[1])  # in front of the wall
    order = light_dome.flight_order(rings)
    assert sorted(order) == list(range(9))
    assert np.all(np.diff(np.round(elevation[order], 6)) >= 0)  # ring by ring, lowest first
    places = light_dome.place_sequence(positions, rings, 10.0, target - [0, 1.5, 0], 0.5, 2.0)
    legs = [np.linalg.norm(b.position_m - a.position_m) for a, b in itertools.pairwise(places)]
    first = np.linalg.norm(places[0].position_m - (target - [0, 1.5, 0]))
    assert light_dome.capture_time_s(places, 10.0) == pytest.approx(
        (first + sum(legs)) / 0.5 + 9 * 2.0
    )
    assert light_dome.place_at(places, places[3].t_arrive_s + 0.1) is places[3].position_m
    inside = light_dome.inside_box(positions, [-2.7, -2.2, 0.3], [2.7, 2.2, 3.6], 0.5)
    assert inside.dtype == bool and not inside.all()  # the wall itself is 0.006 m away
    with pytest.raises(ValueError, match="elevation"):
        light_dome.ring_directions((95.0,), (0.0,))


def test_reachable_dome_keeps_the_wall_clearance_inside_the_room() -> None:
    target = np.array([-0.9, 2.494, 1.8])  # the mosaic's target, chapel interior below
    box_min, box_max = np.array([-2.7, -2.2, 0.3]), np.array([2.7, 2.2, 3.6])
    local = light_dome.ring_directions((12.0, 40.0), tuple(range(0, 360, 60)))
    positions, radii = light_dome.reachable_dome(
        target, WALL_NORMAL, local, (1.5, 3.5), box_min, box_max, 0.55
    )
    reached = np.isfinite(radii)
    high = np.isclose(np.degrees(np.arcsin(local[:, 2])), 40.0)
    assert reached[high].all() and np.allclose(radii[high], 1.5)  # 0.96 m off the wall
    assert radii[~high][reached[~high]].min() >= 0.55 / math.sin(math.radians(12.0)) - 1e-9
    assert 0 < reached[~high].sum() < 6  # the 4 m chapel leaves only some of the 12° ring
    off_wall = (positions[reached] - target) @ WALL_NORMAL
    assert np.all(off_wall >= 0.55 - 1e-9)
    assert light_dome.inside_box(positions[reached], box_min, box_max, 0.0).all()


def test_mirrored_rakes_cover_four_in_plane_directions() -> None:
    target = np.array([-0.9, 2.494, 1.8])
    light = np.array([-2.45, 1.95, 3.4])  # raking.toml's light: upper west, 0.54 m off the wall
    box_min, box_max = np.array([-2.7, -2.2, 0.3]), np.array([2.7, 2.2, 3.6])
    rakes = light_dome.mirrored_rakes(light, target, WALL_NORMAL, box_min, box_max, 0.0)
    assert rakes[0] == pytest.approx(light)
    assert rakes[1] == pytest.approx([0.65, 1.95, 3.4])  # east, as high
    assert rakes[2] == pytest.approx([-2.45, 1.95, 0.3])  # below: clipped at the floor margin
    assert rakes[3] == pytest.approx([0.65, 1.95, 0.3])
    looking_north = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    travel = [relief.travel_in_image(r, target, WALL_NORMAL, looking_north) for r in rakes]
    signs = {(np.sign(t[0]), np.sign(t[1])) for t in travel}
    assert len(signs) == 4  # four rake directions in the surface
    tight = light_dome.mirrored_rakes(light, target, WALL_NORMAL, box_min, box_max, 0.3)
    assert tight[0] == pytest.approx(light)  # the mission's own light stays where it is
    assert tight[2:, 2] == pytest.approx([0.6, 0.6])  # the floor margin lifts the lower ones
    assert tight[:, 1] == pytest.approx(np.full(4, 1.95))  # all as far off the wall


def test_scores_per_class() -> None:
    truth = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], dtype=float)
    classes = ("protrude", "tilt_x", "tilt_x", "tilt_z")
    detected = np.array([[0.01, 0, 0], [1.0, 0, 0], [5.0, 0, 0]])
    scores = relief.score_by_class(detected, truth, classes, 0.05)
    assert scores["all"].true_positives == 2 and scores["all"].precision == pytest.approx(2 / 3)
    assert scores["protrude"].recall == 1.0
    assert scores["tilt_x"].recall == 0.5 and scores["tilt_x"].truth == 2
    assert scores["tilt_z"].recall == 0.0
    with pytest.raises(ValueError):
        relief.score_by_class(detected, truth, classes[:2], 0.05)


PITCH_PX = 10


def synthetic_tiles(columns=12, rows=10):
    ids = np.full((rows * PITCH_PX, columns * PITCH_PX), 0)
    for r in range(rows):
        for c in range(columns):
            y, x = r * PITCH_PX, c * PITCH_PX
            ids[y : y + PITCH_PX - 1, x : x + PITCH_PX - 1] = 1 + r * columns + c
    return ids


def test_detect_tiles_rti_finds_tilts_with_their_axis_and_a_proud_tile() -> None:
    ids = synthetic_tiles()
    frame = light_dome.surface_frame(WALL_NORMAL)
    normals = np.broadcast_to(WALL_NORMAL, (*ids.shape, 3)).copy()
    a = math.radians(3.0)
    tilt_x, tilt_z, proud = 1 + 3 * 12 + 4, 1 + 7 * 12 + 8, 1 + 5 * 12 + 2
    normals[ids == tilt_x] = [0.0, -math.cos(a), -math.sin(a)]  # about +x: leans down
    normals[ids == tilt_z] = [math.sin(a), -math.cos(a), 0.0]  # about +z
    local = light_dome.ring_directions((12.0, 40.0), (45.0, 135.0, 225.0, 315.0))
    dirs = local @ frame
    values = 0.5 * np.maximum(np.einsum("hwc,kc->khw", normals, dirs), 0)
    travel = np.stack([-local[:, 0], local[:, 1]], axis=-1)  # image x = e_u, y = -e_v
    travel /= np.linalg.norm(travel, axis=1, keepdims=True)
    r, c = divmod(proud - 1, 12)
    for k in range(4):  # the low ring: the proud tile shadows 3 px beyond it along the travel
        sx, sy = np.sign(travel[k])
        ys = slice(r * PITCH_PX, r * PITCH_PX + 9)
        xs = slice(c * PITCH_PX, c * PITCH_PX + 9)
        x0 = c * PITCH_PX + (9 if sx > 0 else -4)
        y0 = r * PITCH_PX + (9 if sy > 0 else -4)
        values[k, ys, x0 : x0 + 4] *= 0.2
        values[k, y0 : y0 + 4, xs] *= 0.2
    mask = ids > 0
    capture = rti.RtiCapture(values, dirs, np.ones(len(dirs)), mask, WALL_NORMAL)
    render = relief_rti.RtiRender(
        capture,
        ids,
        np.full((*ids.shape, 3), 128, np.uint8),
        np.unique(ids),
        normals,
        travel,
        np.radians([12.0] * 4 + [40.0] * 4),
    )
    fit = rti.fit_rti(capture, "lambert")
    findings = relief_rti.detect_tiles_rti(render, fit)
    tilted = dict(
        zip(findings.geom_ids[findings.tilted], findings.axis[findings.tilted], strict=True)
    )
    assert tilted == {tilt_x: "x", tilt_z: "z"}
    assert set(findings.geom_ids[findings.proud]) == {proud}
    assert findings.deviation_deg[findings.geom_ids == tilt_x][0] == pytest.approx(3.0, abs=0.3)


def test_default_layout_is_the_bundled_mosaic_and_layouts_vary(tmp_path: Path) -> None:
    bundled = scenes_dir() / "mosaic_wall"
    defaults = mosaic_wall._defects(
        np.random.default_rng(mosaic_wall.SEED), mosaic_wall.MosaicLayout()
    )
    truth = json.loads((bundled / "ground_truth.json").read_text())["mosaic"]["defects"]
    assert {(d["column"], d["row"]) for d in truth} == set(defaults)
    layout = mosaic_wall.MosaicLayout(
        seed=7, protruding=8, tilted=0, tilted_x=8, tilted_z=8, tilt_deg=(2.0, 3.0)
    )
    cells = mosaic_wall._defects(np.random.default_rng(7), layout)
    classes = [k if k != "tilt" else f"tilt_{axis}" for k, _, axis in cells.values()]
    assert sorted(classes) == ["protrude"] * 8 + ["tilt_x"] * 8 + ["tilt_z"] * 8
    assert all(2.0 <= amount <= 3.0 for kind, amount, _ in cells.values() if kind == "tilt")
    assert set(cells) != set(defaults)
    with pytest.raises(ValueError):
        mosaic_wall.MosaicLayout(tilt_axes=("y",))
    with pytest.raises(ValueError, match="apart"):
        mosaic_wall._defects(
            np.random.default_rng(0), mosaic_wall.MosaicLayout(protruding=550, tilted=0)
        )


@pytest.mark.slow
def test_regenerated_bundled_mosaic_is_identical(tmp_path: Path) -> None:
    mosaic_wall.build(tmp_path)
    bundled = scenes_dir() / "mosaic_wall"
    for name in ("scene.xml", "ground_truth.json", "meshes/plaster_panel.obj"):
        assert (tmp_path / name).read_bytes() == (bundled / name).read_bytes(), name


RENDER_SIZE = (480, 320)
TEST_DOME = ((12.0, 40.0), (0.0, 60.0, 120.0, 180.0, 240.0, 300.0))  # 12 frames


def capture_mosaic(scene_path: Path, out_dir: Path | None = None) -> relief_rti.RtiResult:
    from lightcrew.evaluation.light_renders import ScoringScene
    from lightcrew.evaluation.photometric_model import Spotlight
    from lightcrew.sim.scene import load_scene

    info, _ = load_scene(scene_path)
    ooi = next(o for o in info.oois if o.name == "mosaic")
    local = light_dome.ring_directions(*TEST_DOME)
    positions = light_dome.dome_positions(ooi.target_m, ooi.normal, local, 1.5)
    truth = load_relief_truth(info.path, ooi.body)
    with ScoringScene(info.path, *RENDER_SIZE, max_lights=1, shadowsize=4096) as sc:
        like = Spotlight.aimed_at(positions[0], ooi.target_m)
        return relief_rti.capture_and_score(sc, ooi, truth, positions, like, out_dir=out_dir)


def assert_relief_found(result: relief_rti.RtiResult, classes: set[str]) -> None:
    assert set(result.relief) == classes | {"all"}
    assert result.relief["all"].precision == 1.0, result.relief["all"]
    for name in classes:
        assert result.relief[name].recall >= 0.9, (name, result.relief[name])


@pytest.mark.render
def test_rti_of_the_bundled_mosaic(tmp_path: Path) -> None:
    result = capture_mosaic(scenes_dir() / "mosaic_wall" / "scene.xml", tmp_path)
    # Tile faces: the fitted normals within a fraction of a degree of the scene's.
    assert result.angular_error_tiles.median_deg < 0.5
    assert result.angular_error.pixels > 100_000
    assert_relief_found(result, {"protrude", "tilt_x", "tilt_z"})
    assert result.frames == 12 and result.dose_lux_h > 0
    for name in ("normals_png", "albedo_png", "normals_npy", "relit_mp4"):
        assert Path(result.outputs[name]).stat().st_size > 1000, name


@pytest.mark.render
def test_rti_of_a_fresh_mosaic_layout(tmp_path: Path) -> None:
    layout = mosaic_wall.MosaicLayout(seed=7, protruding=8, tilted=0, tilted_x=8, tilted_z=8)
    scene = mosaic_wall.build(tmp_path / "scene", layout)
    result = capture_mosaic(scene)
    assert result.relief["all"].truth == 24
    assert_relief_found(result, {"protrude", "tilt_x", "tilt_z"})


@pytest.mark.render
def test_multi_azimuth_raking_finds_the_tilts_one_rake_misses(tmp_path: Path) -> None:
    """A harder fresh layout (1-2 mm, 2-3°): raking.toml's one light from the upper west misses
    tilts about z; its four mirror images (light_dome.mirrored_rakes), fused, find every tilt."""
    from lightcrew.controllers.obstacle_map import ObstacleMap
    from lightcrew.evaluation import relief_scoring
    from lightcrew.evaluation.light_renders import ScoringScene
    from lightcrew.evaluation.lighting_frames import planned_frame_state, scoring_times
    from lightcrew.evaluation.photometric_model import Spotlight
    from lightcrew.mission.loader import load_mission_and_scene
    from lightcrew.sim.scene import load_scene

    layout = mosaic_wall.MosaicLayout(
        seed=11, protruding=8, tilted=0, tilted_x=8, tilted_z=8, protrusion_mm=(1.0, 2.0),
        tilt_deg=(2.0, 3.0),
    )  # fmt: skip
    info, _ = load_scene(mosaic_wall.build(tmp_path / "scene", layout))
    mission, scene, model = load_mission_and_scene(
        scenes_dir() / "mosaic_wall/missions/raking.toml"
    )
    (t,) = scoring_times(mission.segments[0])
    state = planned_frame_state(
        mission, scene, float(t), obstacle_map=ObstacleMap.from_model(model)
    )
    ooi = next(o for o in info.oois if o.name == "mosaic")
    side = state.lights[0]
    rakes = light_dome.mirrored_rakes(
        side.position_m, ooi.target_m, ooi.normal, info.interior_min_m, info.interior_max_m
    )
    lights = tuple(
        Spotlight.aimed_at(
            p,
            ooi.target_m,
            intensity_cd=side.intensity_cd,
            cutoff_deg=side.cutoff_deg,
            exponent=side.exponent,
            role="side",
        )
        for p in rakes
    )
    truth = load_relief_truth(info.path, ooi.body)
    with ScoringScene(info.path, 1280, 960, max_lights=4, shadowsize=8192) as sc:
        camera = relief_scoring.detail_camera(sc, state.camera, ooi.body)
        frames = relief_scoring.relief_frames(sc, camera, lights, ooi)
        one = relief_scoring.score_relief_by_class(sc, frames[:1], truth)
        four = relief_scoring.score_relief_by_class(sc, frames, truth)
    assert one["tilt_z"].recall < 0.9
    assert four["all"].precision == 1.0 and one["all"].precision == 1.0
    assert four["tilt_x"].recall >= 0.9 and four["tilt_z"].recall >= 0.9
    assert four["all"].true_positives > one["all"].true_positives
    assert four["protrude"].recall >= one["protrude"].recall


def mission_on(scene_xml: Path, name: str):
    """A bundled mosaic_wall mission loaded against another scene (a generated layout)."""
    import tomllib

    from lightcrew.mission.loader import load_mission_table

    path = scenes_dir() / "mosaic_wall" / "missions" / name
    table = tomllib.loads(path.read_text())
    table["mission"]["scene"] = str(scene_xml)
    return load_mission_table(table, path)


FRESH_LAYOUTS = [
    mosaic_wall.MosaicLayout(seed=3, protruding=8, tilted=0, tilted_x=8, tilted_z=8),
    mosaic_wall.MosaicLayout(seed=5, protruding=6, tilted=0, tilted_x=10, tilted_z=8),
]


@pytest.mark.render
@pytest.mark.parametrize("layout", FRESH_LAYOUTS, ids=lambda lay: f"seed{lay.seed}")
def test_multi_azimuth_raking_mission_on_fresh_layouts(tmp_path: Path, layout) -> None:
    """raking.toml's multi-azimuth places (light_azimuths_deg, as the loader plans them for the
    flight) on freshly generated mosaics: the fused rakes find every tilt with precision 1."""
    from lightcrew.controllers.obstacle_map import ObstacleMap
    from lightcrew.evaluation import relief_scoring
    from lightcrew.evaluation.light_renders import ScoringScene
    from lightcrew.evaluation.lighting_frames import planned_frame_state
    from lightcrew.evaluation.photometric_model import Spotlight

    mission, scene, model = mission_on(mosaic_wall.build(tmp_path / "scene", layout), "raking.toml")
    segment = mission.segments[0]
    places = [p for p in segment.light_places if p.frame]
    assert len(places) == len(segment.light_azimuths_deg) >= 2
    ooi = scene.ooi("mosaic")
    state = planned_frame_state(
        mission, scene, places[0].t_leave_s, obstacle_map=ObstacleMap.from_model(model)
    )
    side = state.lights[0]
    lights = tuple(
        Spotlight.aimed_at(
            p.position_m, ooi.target_m, intensity_cd=side.intensity_cd,
            cutoff_deg=side.cutoff_deg, exponent=side.exponent, role="side",
        )
        for p in places
    )  # fmt: skip
    truth = load_relief_truth(scene.path, ooi.body)
    with ScoringScene(scene.path, 1280, 960, max_lights=len(lights), shadowsize=8192) as sc:
        camera = relief_scoring.detail_camera(sc, state.camera, ooi.body)
        frames = relief_scoring.relief_frames(sc, camera, lights, ooi)
        fused = relief_scoring.score_relief_by_class(sc, frames, truth)
    assert fused["all"].truth == layout.protruding + layout.tilted_x + layout.tilted_z
    assert fused["all"].precision == 1.0, fused["all"]
    for kind in ("tilt_x", "tilt_z"):
        assert fused[kind].recall >= 0.9, (kind, fused[kind])
    # Proud tiles of 1-1.2 mm stay the misses (docs/lighting_scores.md): 5-6 of seed 3's 8
    # (1.0-1.5 mm), by the pixel phase of the camera; the 0.9 is not held for them.
    assert fused["protrude"].recall >= 0.6, fused["protrude"]


@pytest.mark.slow  # ~30 s of CPU, 75 s wall under load (960x640, 13 frames)
@pytest.mark.render
@pytest.mark.parametrize("layout", FRESH_LAYOUTS[:1], ids=lambda lay: f"seed{lay.seed}")
def test_rti_mission_dome_on_a_fresh_layout(tmp_path: Path, layout) -> None:
    """rti.toml's flyable dome (planned places, lights placed there, the mission's camera) on a
    freshly generated mosaic, at the flown run's resolution: every tilt with its axis, nothing
    sound flagged. Proud tiles need the low light the chapel cannot give a flown light (its
    lowest ring is 22°, r_a 0.55 m off the wall): found in part (docs/lighting_scores.md)."""
    from lightcrew.evaluation.light_renders import CameraPose, ScoringScene
    from lightcrew.evaluation.photometric_model import Spotlight
    from lightcrew.evaluation.rti_run import RTI_SHADOWSIZE, RTI_SIZE

    mission, scene, _ = mission_on(mosaic_wall.build(tmp_path / "scene", layout), "rti.toml")
    segment = mission.segments[0]
    places = [p for p in segment.light_places if p.frame]
    positions = np.array([p.position_m for p in places])
    ooi = scene.ooi("mosaic")
    truth = load_relief_truth(scene.path, ooi.body)
    camera = CameraPose.looking_at(
        mission.path.position_at(places[0].t_arrive_s),
        ooi.target_m,
        mission.formation.fov_vertical_deg,
    )
    with ScoringScene(scene.path, *RTI_SIZE, max_lights=1, shadowsize=RTI_SHADOWSIZE) as sc:
        like = Spotlight.aimed_at(
            positions[0], ooi.target_m, intensity_cd=mission.formation.intensity_cd
        )
        result = relief_rti.capture_and_score(sc, ooi, truth, positions, like, camera=camera)
    assert result.angular_error_tiles.median_deg < 0.5
    assert result.relief["all"].precision == 1.0, result.relief["all"]
    for kind in ("tilt_x", "tilt_z"):
        assert result.relief[kind].recall >= 0.9, (kind, result.relief[kind])
    assert result.relief["protrude"].recall >= 0.25, result.relief["protrude"]


@pytest.mark.slow
@pytest.mark.render
def test_rti_mission_flown_writes_its_maps_and_scores(tmp_path: Path) -> None:
    """rti.toml flown in closed loop through the command line (no video): the light holds its
    dome places (the lighting gate), one frame per place, the normal map, albedo and relit
    preview written, and the fit scored against the scene's normals."""
    from lightcrew.cli import main

    out = tmp_path / "run"
    mission = scenes_dir() / "mosaic_wall" / "missions" / "rti.toml"
    assert main(["run", str(mission), "--no-video", "--quiet", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collisions"] == 0 and metrics["fov_intrusion_s"] == 0.0
    (held,) = metrics["lighting_held"]
    assert not held["shot_lost"], held
    (entry,) = metrics["lighting"]
    capture = entry["rti"]
    assert capture["frames"] == capture["places_planned"] == len(entry["times_s"]) >= 8
    assert capture["light_offset_m"]["max"] < 0.5  # each frame's lamp near its place
    assert capture["camera_drift_m"] < 0.05
    assert capture["angular_error_tiles"]["median_deg"] < 0.5
    assert capture["relief"]["all"]["precision"] == 1.0
    for kind in ("tilt_x", "tilt_z"):
        assert capture["relief"][kind]["recall"] >= 0.9, (kind, capture["relief"][kind])
    for name in ("normals_png", "normals_npy", "albedo_png", "albedo_npy", "relit_mp4"):
        assert (out / capture["outputs"][name]).stat().st_size > 1000, name
    normals = np.load(out / capture["outputs"]["normals_npy"])
    assert normals.shape[2] == 3 and np.nanmedian(normals[..., 1]) < -0.99  # facing -y
