"""Mission files: typed loading, every bundled mission, and a table of malformed files."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from lightcrew.controllers.params import MPCParams
from lightcrew.errors import MissionError
from lightcrew.mission.loader import FAULT_KINDS, load_mission, load_mission_and_scene
from lightcrew.paths import scenes_dir

DATA = Path(__file__).parent / "data"
TINY_SCENE = DATA / "tiny_scene" / "scene.xml"
TINY_MISSION = (DATA / "tiny_mission.toml").read_text()
BUNDLED = sorted(scenes_dir().glob("*/missions/*.toml"))
REQUIRED_BUNDLED = (
    "saint_nicholas/missions/tour.toml",
    "saint_nicholas/missions/ci_short.toml",
    "saint_nicholas/missions/side_light.toml",
    "sternberk/missions/nave.toml",
    "mosaic_wall/missions/raking.toml",
)


def write_mission(tmp_path: Path, text: str) -> Path:
    """The tiny mission (edited) in ``tmp_path``, pointing at the tiny scene."""
    text = text.replace('scene = "tiny_scene/scene.xml"', f'scene = "{TINY_SCENE}"')
    path = tmp_path / "mission.toml"
    path.write_text(text)
    return path


def edited(old: str, new: str, count: int = 1) -> str:
    assert TINY_MISSION.count(old) >= count, f"fixture lacks {old!r}"
    return TINY_MISSION.replace(old, new, count)


def test_tiny_mission_loads_into_typed_objects(tmp_path: Path) -> None:
    mission = load_mission(write_mission(tmp_path, TINY_MISSION))
    assert mission.name == "tiny"
    assert mission.seed == 3
    assert mission.hold_s == 2.0
    assert mission.scene_path == TINY_SCENE.resolve()
    assert mission.path.positions_m.shape == (6, 3)
    assert mission.path.times_s.tolist() == [0.0, 5.0, 10.0, 20.0, 30.0, 40.0]
    assert mission.end_time_s == 42.0
    assert mission.oois == ("statue", "painting")
    assert mission.formation.followers == ("key", "fill")
    assert mission.segments[1].key_fill_ratio == 2.0  # the three-point default
    assert mission.segments[1].dose_limit_lux_h == 20.0
    assert mission.segments[0].dose_limit_lux_h is None
    assert mission.mpc == MPCParams()  # no overrides: the paper's defaults
    assert mission.formation.fov_vertical_deg == pytest.approx(73.7398, abs=1e-3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        mission.seed = 4  # type: ignore[misc]
    with pytest.raises(ValueError):
        mission.path.positions_m[0, 0] = 9.0


def test_position_and_ooi_along_the_path(tmp_path: Path) -> None:
    path = load_mission(write_mission(tmp_path, TINY_MISSION)).path
    np.testing.assert_allclose(path.position_at(7.5), [3.55, 2.3, 1.7])
    np.testing.assert_allclose(path.position_at([-1.0, 100.0]), path.positions_m[[0, -1]])
    assert path.position_at(np.linspace(0, 40, 7)).shape == (7, 3)
    assert path.ooi_at(0.0) == "statue"
    assert path.ooi_at(19.99) == "statue"
    assert path.ooi_at(20.0) == "painting"  # a boundary belongs to the later segment
    assert path.ooi_at(41.0) == "painting"  # the hold keeps the last OoI
    length = sum(np.linalg.norm(np.diff(path.positions_m, axis=0), axis=1))
    assert path.length_m == pytest.approx(length)


def test_limits_and_mpc_overrides_build_mpc_params(tmp_path: Path) -> None:
    text = (
        TINY_MISSION
        + "\n[limits]\nr_a_m = 0.8\nv_max_m_s = 1\n\n[mpc]\nhorizon_steps = 10\nalpha = 2\n"
    )
    mpc = load_mission(write_mission(tmp_path, text)).mpc
    assert (mpc.r_a_m, mpc.v_max_m_s, mpc.horizon_steps, mpc.alpha) == (0.8, 1.0, 10, 2.0)
    assert mpc.r_s_m == MPCParams().r_s_m


def test_faults_are_parsed_and_typed(tmp_path: Path) -> None:
    text = TINY_MISSION + (
        '\n[[fault]]\nkind = "follower_stop"\nuav = "fill"\nt_s = 12.0\n'
        '\n[[fault]]\nkind = "gust"\nt_s = 20\n'
        "params = { force_n = [1.0, 0.5, 0.0], duration_s = 2 }\n"
    )
    faults = load_mission(write_mission(tmp_path, text)).faults
    assert [(f.kind, f.uav, f.t_s) for f in faults] == [
        ("follower_stop", "fill", 12.0),
        ("gust", None, 20.0),
    ]
    assert faults[1].params["force_n"] == (1.0, 0.5, 0.0)
    assert faults[0].params["duration_s"] == math.inf  # the default: stopped for good
    with pytest.raises(TypeError):
        faults[1].params["duration_s"] = 3  # type: ignore[index]
    assert len(FAULT_KINDS) == 10


def test_infeasible_waypoint_is_a_warning_not_an_error(tmp_path: Path) -> None:
    # Waypoint 3 inside the pillar (centre 5, 3, radius 0.4): the paper's infeasible path.
    text = edited("position_m = [4.0, 4.2, 1.7]", "position_m = [5.1, 3.0, 1.7]")
    mission = load_mission(write_mission(tmp_path, text))
    inside = [w for w in mission.warnings if w.startswith("path[3]")]
    assert len(inside) == 1 and "inside obstacle_pillar" in inside[0]
    assert any("passes through obstacle_pillar" in w for w in mission.warnings)


def test_a_jump_is_a_warning(tmp_path: Path) -> None:
    text = edited("t_s = 30.0", "t_s = 20.5")
    mission = load_mission(write_mission(tmp_path, text))
    assert any("path[3] -> path[4]" in w and "jump" in w for w in mission.warnings)


def test_load_mission_and_scene_returns_the_checked_scene(tmp_path: Path) -> None:
    mission, scene, model = load_mission_and_scene(write_mission(tmp_path, TINY_MISSION))
    assert scene.path == mission.scene_path
    assert [o.name for o in scene.oois] == ["statue", "painting"]
    assert model.nbody > 1


# (case id, mission text, expected field, expected words in the message)
MALFORMED = [
    (
        "toml-syntax",
        edited("hold_s = 2.0", "hold_s = = 2.0"),
        "line 6, column",
        "TOML syntax error",
    ),
    (
        "toml-unclosed",
        TINY_MISSION + "\n[mpc]\nalpha = [1.0,\n",
        "line",
        "TOML syntax error",
    ),
    (
        "unknown-table",
        TINY_MISSION + "\n[misson]\nname = 'x'\n",
        "misson",
        "did you mean 'mission'",
    ),
    (
        "unknown-key",
        edited("target_lux = 400.0", "target_lx = 400.0"),
        "segment[0].target_lx",
        "did you mean 'target_lux'",
    ),
    ("missing-mission", TINY_MISSION[TINY_MISSION.index("[formation]") :], "mission", "missing"),
    (
        "wrong-type-seed",
        edited("seed = 3", 'seed = "three"'),
        "mission.seed",
        "expected an integer",
    ),
    ("float-seed", edited("seed = 3", "seed = 3.5"), "mission.seed", "expected an integer"),
    (
        "bool-number",
        edited("target_lux = 400.0", "target_lux = true"),
        "segment[0].target_lux",
        "expected a number",
    ),
    ("nan", edited("hold_s = 2.0", "hold_s = nan"), "mission.hold_s", "finite"),
    (
        "inf-position",
        edited("position_m = [1.0, 1.0, 1.5]", "position_m = [inf, 1.0, 1.5]"),
        "path[0].position_m",
        "finite",
    ),
    (
        "short-position",
        edited("position_m = [3.5, 2.0, 1.7]", "position_m = [3.5, 2.0]"),
        "path[1].position_m",
        "three numbers",
    ),
    ("negative-hold", edited("hold_s = 2.0", "hold_s = -1.0"), "mission.hold_s", ">= 0.0"),
    ("times-not-increasing", edited("t_s = 5.0", "t_s = 12.0"), "path[2].t_s", "increase strictly"),
    (
        "one-waypoint",
        TINY_MISSION.split("[[path]]")[0] + "[[path]]\nt_s = 0.0\nposition_m = [1.0, 1.0, 1.5]\n",
        "path",
        "at least two",
    ),
    (
        "unknown-ooi",
        edited('ooi = "statue"', 'ooi = "statu"'),
        "segment[0].ooi",
        "did you mean 'statue'",
    ),
    ("missing-ooi", edited('ooi = "statue"\n', ""), "segment[0].ooi", "missing"),
    (
        "outside-building",
        edited("position_m = [4.0, 4.2, 1.7]", "position_m = [4.0, 4.2, 7.0]"),
        "path[3].position_m",
        "outside the building",
    ),
    (
        "start-in-obstacle",
        edited("position_m = [1.0, 1.0, 1.5]", "position_m = [7.5, 1.5, 0.5]"),
        "path[0].position_m",
        "start inside obstacle_crate",
    ),
    (
        "unknown-technique",
        edited('technique = "three_point"', 'technique = "three_points"'),
        "segment[0].technique",
        "did you mean 'three_point'",
    ),
    ("segment-gap", edited("t_start_s = 20.0", "t_start_s = 22.0"), "segment[1].t_start_s", "gap"),
    (
        "segment-overlap",
        edited("t_start_s = 20.0", "t_start_s = 18.0"),
        "segment[1].t_start_s",
        "overlap",
    ),
    (
        "segment-short",
        edited("t_end_s = 40.0", "t_end_s = 35.0"),
        "segment[1].t_end_s",
        "path ends at 40.0 s",
    ),
    (
        "segment-reversed",
        edited("t_end_s = 20.0", "t_end_s = 0.0"),
        "segment[0].t_end_s",
        "must be after t_start_s",
    ),
    (
        "distance-bounds",
        edited("light_distance_max_m = 6.0", "light_distance_max_m = 1.0"),
        "segment[0].light_distance_max_m",
        "below light_distance_min_m",
    ),
    (
        "ratio-below-one",
        edited("key_fill_ratio = 2.0", "key_fill_ratio = 0.5"),
        "segment[0].key_fill_ratio",
        ">= 1.0",
    ),
    (
        "unknown-role",
        edited('followers = ["key", "fill"]', 'followers = ["key", "fil"]'),
        "formation.followers",
        "did you mean 'fill'",
    ),
    (
        "repeated-role",
        edited('followers = ["key", "fill"]', 'followers = ["key", "key"]'),
        "formation.followers",
        "repeats",
    ),
    (
        "role-not-in-technique",
        edited('followers = ["key", "fill"]', 'followers = ["key", "side"]'),
        "segment[0].technique",
        "no place for the follower role 'side'",
    ),
    (
        "mpc-invalid",
        TINY_MISSION + "\n[limits]\nr_a_m = 3.0\n",
        "limits.r_a_m",
        "r_a_m must be smaller than r_s_m",
    ),
    ("limit-in-mpc", TINY_MISSION + "\n[mpc]\nr_a_m = 0.5\n", "mpc.r_a_m", "belongs in [limits]"),
    ("mpc-unknown", TINY_MISSION + "\n[mpc]\nalpah = 0.5\n", "mpc.alpah", "did you mean 'alpha'"),
    (
        "mpc-int-field",
        TINY_MISSION + "\n[mpc]\nhorizon_steps = 8.5\n",
        "mpc.horizon_steps",
        "expected an integer",
    ),
    (
        "fault-kind",
        TINY_MISSION + '\n[[fault]]\nkind = "motor_los"\nt_s = 1.0\n',
        "fault[0].kind",
        "did you mean 'motor_loss'",
    ),
    (
        "fault-uav",
        TINY_MISSION + '\n[[fault]]\nkind = "land"\nuav = "back"\nt_s = 1.0\n',
        "fault[0].uav",
        "unknown value 'back'",
    ),
    (
        "fault-late",
        TINY_MISSION + '\n[[fault]]\nkind = "land"\nt_s = 100.0\n',
        "fault[0].t_s",
        "after the mission ends",
    ),
    (
        "fault-param",
        TINY_MISSION
        + '\n[[fault]]\nkind = "gust"\nt_s = 1.0\nparams = { force_n = [nan, 0, 0] }\n',
        "fault[0].params.force_n",
        "finite",
    ),
    (
        "fault-param-unknown",
        TINY_MISSION + '\n[[fault]]\nkind = "gust"\nt_s = 1.0\nparams = { forse_n = 1 }\n',
        "fault[0].params.forse_n",
        "did you mean 'force_n'",
    ),
    (
        "fault-needs-uav",
        TINY_MISSION + '\n[[fault]]\nkind = "motor_loss"\nt_s = 1.0\n',
        "fault[0].uav",
        "missing",
    ),
    (
        "fault-stop-leader",
        TINY_MISSION + '\n[[fault]]\nkind = "follower_stop"\nuav = "leader"\nt_s = 1.0\n',
        "fault[0].uav",
        "not the leader",
    ),
    (
        "fault-probability",
        TINY_MISSION
        + '\n[[fault]]\nkind = "plan_drop"\nuav = "key"\nt_s = 1.0\nparams = { probability = 2 }\n',
        "fault[0].params.probability",
        "<= 1.0",
    ),
    (
        "dose-limit",
        edited("dose_limit_lux_h = 20.0", "dose_limit_lux_h = 1.0"),
        "segment[1].dose_limit_lux_h",
        "above its limit",
    ),
    # 3.33 lux·h over the segment, 3.67 with the 2 s hold that keeps the painting lit.
    (
        "dose-limit-with-hold",
        edited("dose_limit_lux_h = 20.0", "dose_limit_lux_h = 3.5"),
        "segment[1].dose_limit_lux_h",
        "above its limit",
    ),
    (
        "no-scene",
        edited('scene = "tiny_scene/scene.xml"', 'scene = "nowhere"'),
        "mission.scene",
        "no scene 'nowhere'",
    ),
]


@pytest.mark.parametrize(
    ("text", "field", "words"), [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED]
)
def test_malformed_mission_gives_one_clear_error(
    tmp_path: Path, text: str, field: str, words: str
) -> None:
    path = write_mission(tmp_path, text)
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    error = caught.value
    assert error.file == str(path)
    assert error.field is not None and error.field.startswith(field), error.field
    assert words in str(error), str(error)
    assert error.fix, "every error says how to fix it"
    assert str(error).startswith(f"{path}: {error.field}: ")


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="file not found"):
        load_mission(tmp_path / "absent.toml")


def test_every_required_mission_is_bundled() -> None:
    found = {str(p.relative_to(scenes_dir())) for p in BUNDLED}
    assert set(REQUIRED_BUNDLED) <= found


@pytest.mark.parametrize("mission_path", BUNDLED, ids=lambda p: str(p.relative_to(scenes_dir())))
def test_every_bundled_mission_validates(mission_path: Path) -> None:
    mission = load_mission(mission_path)
    assert mission.scene_path.is_file()
    steps = np.diff(mission.path.positions_m, axis=0)
    speeds = np.linalg.norm(steps, axis=1) / np.diff(mission.path.times_s)
    # Achievable on average: <= 1 m/s between waypoints, except the deliberate jumps that the
    # loader reports as warnings.
    jumps = sum("a jump" in w for w in mission.warnings)
    assert int(np.sum(speeds > 1.0 + 1e-9)) <= jumps


def test_tour_films_all_six_oois_with_an_infeasible_path() -> None:
    mission, scene, _ = load_mission_and_scene(scenes_dir() / "saint_nicholas/missions/tour.toml")
    assert set(mission.oois) == {o.name for o in scene.oois} and len(scene.oois) == 6
    assert {s.technique for s in mission.segments} == {"three_point"}
    assert any("inside" in w and w.startswith("path[") for w in mission.warnings)
    assert 180.0 <= mission.end_time_s <= 300.0


def test_ci_short_is_short_with_two_oois() -> None:
    mission = load_mission(scenes_dir() / "saint_nicholas/missions/ci_short.toml")
    assert mission.end_time_s < 60.0
    assert len(mission.oois) == 2


@pytest.mark.parametrize(
    "relative", ["saint_nicholas/missions/side_light.toml", "mosaic_wall/missions/raking.toml"]
)
def test_side_light_missions_use_side_lighting(relative: str) -> None:
    mission = load_mission(scenes_dir() / relative)
    assert "side_light" in {s.technique for s in mission.segments}


def test_raking_mission_grazes_its_oois_at_5_to_15_degrees() -> None:
    """The planned light meets each OoI's target at a conservation raking angle (5-15 deg to
    the surface) at the instant each segment is scored (the camera holds square on there; the
    mosaic segment's last 20 s are the transit to the plaster)."""
    from lightcrew.evaluation.lighting_frames import scoring_times
    from lightcrew.evaluation.preflight_geometry import planned_frame
    from lightcrew.evaluation.relief import grazing_angle_deg

    mission, scene, _ = load_mission_and_scene(scenes_dir() / "mosaic_wall/missions/raking.toml")
    for seg in mission.segments:
        ooi = scene.ooi(seg.ooi)
        for t in scoring_times(seg):
            frame = planned_frame(mission, scene, float(t))
            angle = grazing_angle_deg(frame.lights_m[0], ooi.target_m[None], ooi.normal)[0]
            assert 5.0 <= angle <= 15.0, (seg.ooi, float(t), float(angle))


def _lux_warnings(mission) -> list[str]:
    return [w for w in mission.warnings if "lux at the" in w]


def test_validator_lux_uses_the_formation_geometry_with_its_height_offset() -> None:
    """raking.toml holds its light 1.6 m above the target: the validator's illuminance is that
    of the formation's light position (I·sin(grazing)/r²), on target where the camera films
    square on; only the transit waypoints of the mosaic segment (the light swings off the wall)
    are flagged as brighter."""
    from lightcrew.evaluation.relief import grazing_angle_deg
    from lightcrew.mission.checks import planned_light_illuminance

    mission, scene, _ = load_mission_and_scene(scenes_dir() / "mosaic_wall/missions/raking.toml")
    path = mission.path
    square_on_s = {"mosaic": (10.0, 45.0), "plaster": (78.0, 95.0)}  # the camera's holds
    for seg in mission.segments:
        ooi = scene.ooi(seg.ooi)
        first, last = square_on_s[seg.ooi]
        holds = path.position_at(path.times_s[(path.times_s >= first) & (path.times_s <= last)])
        assert len(holds) >= 3
        lights, lux = planned_light_illuminance(holds, ooi, "side", seg, mission.formation)
        assert np.allclose(lights[:, 2] - ooi.target_m[2], 1.6)  # the height offset is applied
        r = np.linalg.norm(lights - ooi.target_m, axis=1)
        grazing = np.radians(
            [grazing_angle_deg(p, ooi.target_m[None], ooi.normal)[0] for p in lights]
        )
        assert np.allclose(lux, mission.formation.intensity_cd * np.sin(grazing) / r**2)
        assert np.all(np.abs(np.log2(lux / seg.target_lux)) <= 0.5), (seg.ooi, lux)
    warnings = _lux_warnings(mission)
    assert not any(w.startswith("segment[1]") for w in warnings), warnings
    assert all("brighter" in w and "t = 60, 68 s" in w for w in warnings), warnings


def test_validator_warns_when_clipped_lights_miss_the_requested_lux(tmp_path: Path) -> None:
    near = load_mission(
        write_mission(tmp_path, edited("light_distance_max_m = 6.0", "light_distance_max_m = 1.6"))
    )
    assert any(
        w.startswith("segment[0]: the planned fill light") and w.endswith("it will be brighter")
        for w in _lux_warnings(near)
    ), near.warnings
    far = load_mission(
        write_mission(tmp_path, edited("light_distance_min_m = 1.5", "light_distance_min_m = 5.5"))
    )
    dimmer = [w for w in _lux_warnings(far) if w.startswith("segment[0]")]
    # Judged where the gate judges the shot: the filming window's opening (t = 10 s, after the
    # settle time) and the segment's end, not the way there.
    assert len(dimmer) == 2 and all(
        "of 2 filming waypoints" in w
        and "it will be dimmer" in w
        and "Fix: raise formation.intensity_cd to about" in w
        for w in dimmer
    )


def test_docs_show_every_field() -> None:
    """docs/missions.md's commented example uses every key the loader accepts, and no other."""
    import tomllib

    from lightcrew.mission import sections as mission_sections

    docs = (Path(__file__).parents[1] / "docs" / "missions.md").read_text()
    example = docs.split("```toml\n", 1)[1].split("```", 1)[0]
    parsed = tomllib.loads(example)
    assert set(parsed) == set(mission_sections.TOP_LEVEL_KEYS)
    assert set(parsed["mission"]) == set(mission_sections.MISSION_KEYS)
    assert set(parsed["path"][0]) == set(mission_sections.WAYPOINT_KEYS)
    assert set(parsed["segment"][0]) == set(mission_sections.SEGMENT_KEYS)
    assert set(parsed["formation"]) == set(mission_sections.FORMATION_KEYS)
    assert set(parsed["fault"][0]) == set(mission_sections.FAULT_KEYS)
    assert set(parsed["limits"]) == set(mission_sections.LIMIT_FIELDS)
    mpc_fields = {f.name for f in dataclasses.fields(MPCParams)} - set(
        mission_sections.LIMIT_FIELDS
    )
    assert set(parsed["mpc"]) == mpc_fields
    # The documented defaults are the real ones.
    assert MPCParams(**parsed["limits"], **parsed["mpc"]) == MPCParams()


def test_validator_warns_when_a_window_opens_before_the_lights_can_be_there(tmp_path: Path) -> None:
    """The tiny mission's lights cross ~6 m between its two OoIs: the default 10 s settle is
    enough, a 0.5 s one is not (the warning names the light, the time and the fix)."""
    settled = load_mission(write_mission(tmp_path, TINY_MISSION))
    assert not [w for w in settled.warnings if "filming window opens" in w]
    hurried = load_mission(
        write_mission(
            tmp_path,
            edited('ooi = "painting"\n', 'ooi = "painting"\nsettle_s = 0.5\n'),
        )
    )
    (warning,) = [w for w in hurried.warnings if "filming window opens" in w]
    assert warning.startswith("segment[1] (painting): its filming window opens 0.5 s after")
    needed = float(warning.split("needs at least ")[1].split(" s")[0])
    assert 2.0 < needed < 10.0
    fix = float(warning.split("Fix: set segment[1].settle_s = ")[1])
    assert needed <= fix < needed + 1.1
