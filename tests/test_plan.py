"""``lightcrew plan`` (lightcrew/plan/): viewpoints, order, timed routes, segments, errors.

A small room written here (two filmable OoIs, one that no viewpoint can film) keeps the route
graphs and the viewpoint search to seconds; planning tests are ``slow`` (each plan is a few
seconds of CPU), the argument and unit checks are not. No flight: the planned mission is held
to what ``lightcrew validate`` accepts without warnings.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from lightcrew import cli
from lightcrew.errors import InputError
from lightcrew.mission.loader import load_mission
from lightcrew.plan.constraints import CONSTRAINTS, UnfilmableError
from lightcrew.plan.planner import PlanRequest, plan_mission
from lightcrew.plan.tour import leg_times_s, shortest_order
from lightcrew.plan.viewpoints import frame_share, ooi_size_m, preferred_distance_m
from lightcrew.plan.writer import mission_toml, write_plan
from lightcrew.sim.scene import load_scene

ROOM = """<mujoco model="plan_room">
  <visual><headlight active="0"/></visual>
  <custom><numeric name="lightcrew_interior" data="-7 -6 0.3 7 6 5"/></custom>
  <asset>
    <material name="canvas" rgba="0.8 0.7 0.5 1"/>
    <material name="marble" rgba="0.9 0.9 0.9 1"/>
  </asset>
  <default>
    <default class="collision"><geom group="3" contype="1" conaffinity="1"/></default>
    <default class="visual"><geom group="2" contype="0" conaffinity="0"/></default>
  </default>
  <worldbody>
    <light name="ambient" directional="true" diffuse="0 0 0" ambient="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="8 7 0.1"/>
    <body name="wall_east">
      <geom class="collision" type="box" size="0.3 6.6 2.8" pos="7.5 0 2.8"/>
    </body>
    <body name="wall_west">
      <geom class="collision" type="box" size="0.3 6.6 2.8" pos="-7.5 0 2.8"/>
    </body>
    <body name="wall_north">
      <geom class="collision" type="box" size="7.8 0.3 2.8" pos="0 6.5 2.8"/>
    </body>
    <body name="wall_south">
      <geom class="collision" type="box" size="7.8 0.3 2.8" pos="0 -6.5 2.8"/>
    </body>
    <body name="obstacle_pillar">
      <geom class="collision" type="cylinder" size="0.4 2.6" pos="2 -1 2.6"/>
    </body>
    <body name="ooi_statue">
      <geom class="collision" type="capsule" size="0.35 0.6" pos="-6.2 0 1.6"/>
      <geom class="visual" type="capsule" size="0.35 0.6" pos="-6.2 0 1.6" material="marble"/>
      <site name="ooi_statue_target" pos="-5.85 0 1.8" zaxis="1 0 0"/>
    </body>
    <body name="ooi_painting">
      <geom class="collision" type="box" size="1.0 0.05 0.7" pos="0 6.15 2.5"/>
      <geom class="visual" type="box" size="1.0 0.05 0.7" pos="0 6.15 2.5" material="canvas"/>
      <site name="ooi_painting_target" pos="0 6.1 2.5" zaxis="0 -1 0"/>
    </body>
    <body name="ooi_hidden">
      <geom class="collision" type="box" size="0.3 0.3 0.3" pos="6.5 4.5 1.5"/>
      <site name="ooi_hidden_target" pos="6.8 4.5 1.5" zaxis="1 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""
"""A 14 x 12 m room: a marble statue on the west wall, a canvas on the north wall, a pillar,
and ``hidden``, whose filming normal points at the east wall 0.2 m away (no camera fits)."""


@pytest.fixture(scope="module")
def room(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("room")
    (folder / "scene.xml").write_text(ROOM)
    return folder / "scene.xml"


@pytest.fixture(scope="module")
def planned(room: Path, tmp_path_factory: pytest.TempPathFactory):
    request = PlanRequest(room, oois=("painting", "statue"))
    plan = plan_mission(request)
    out = tmp_path_factory.mktemp("planned") / "room.toml"
    return request, plan, out, write_plan(plan, out)


# --------------------------------------------------------------------------- everyday tier


def test_shortest_order_finds_the_least_total_cost() -> None:
    points = np.array([0.0, 10.0, 1.0, 9.0, 2.0])  # on a line: the tour visits them in order
    cost = np.abs(points[:, None] - points[None])
    order = shortest_order(cost)
    total = sum(cost[a, b] for a, b in itertools.pairwise(order))
    assert total == pytest.approx(10.0)
    assert sorted(order) == list(range(5))
    assert order in ([0, 2, 4, 3, 1], [1, 3, 4, 2, 0])


def test_leg_times_use_the_cruise_share_of_both_speed_limits() -> None:
    from lightcrew.controllers.params import MPCParams
    from lightcrew.plan.defaults import CRUISE_SHARE

    mpc = MPCParams()
    legs = leg_times_s(np.array([[0.0, 0, 1], [3.0, 4, 1], [3.0, 4, 4]]), mpc)
    assert legs[0] == pytest.approx(5.0 / (CRUISE_SHARE * mpc.v_max_m_s))
    assert legs[1] == pytest.approx(3.0 / (CRUISE_SHARE * mpc.w_max_m_s))


def test_viewpoint_distance_frames_the_object(room: Path) -> None:
    from lightcrew.mission.types import Formation
    from lightcrew.plan.defaults import FRAME_SHARE

    scene, model = load_scene(room)
    width, height = ooi_size_m(model, scene.ooi("painting"))
    assert (width, height) == pytest.approx((2.0, 1.4), abs=1e-6)
    formation = Formation(followers=("key", "fill"))
    d = preferred_distance_m((width, height), formation)
    assert frame_share((width, height), d, formation) == pytest.approx(FRAME_SHARE)
    assert d == pytest.approx(max(1.0 / FRAME_SHARE, 0.7 / (FRAME_SHARE * 0.75)))


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--oois", "statue,nope"], "no object of interest 'nope'"),
        (["--technique", "statue=raking"], "unknown technique 'raking'"),
        (["--technique", "painting=side_light"], "'painting' is not among"),
        (["--dwell-s", "nan"], "--dwell-s"),
        (["--v-max", "-1"], "the limits asked are invalid"),
    ],
)
def test_bad_requests_are_one_clear_error(
    room: Path, tmp_path: Path, capsys, argv: list[str], needle: str
) -> None:
    if "painting=side_light" in argv:
        argv = ["--oois", "statue", *argv]
    out = tmp_path / "m.toml"
    assert cli.main(["plan", str(room), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Fix:" in err and "Traceback" not in err
    assert not out.exists()


# --------------------------------------------------------------------------- planning (slow)


@pytest.mark.slow
def test_unfilmable_object_is_one_error_naming_constraint_and_fix(room: Path) -> None:
    with pytest.raises(UnfilmableError) as caught:
        plan_mission(PlanRequest(room, oois=("statue", "hidden")))
    error = caught.value
    assert isinstance(error, InputError)
    assert error.ooi == "hidden" and error.constraint == "interior"
    text = str(error)
    assert "'hidden'" in text and CONSTRAINTS["interior"][0] in text
    assert "Fix:" in text and "--skip-unfilmable" in text


@pytest.mark.slow
def test_skip_unfilmable_plans_the_rest(room: Path, tmp_path: Path) -> None:
    plan = plan_mission(PlanRequest(room, oois=("hidden", "statue"), skip_unfilmable=True))
    assert [shot.segment.ooi for shot in plan.shots] == ["statue"]
    assert [ooi for ooi, _ in plan.skipped] == ["hidden"]
    mission = write_plan(plan, tmp_path / "rest.toml")
    assert mission.oois == ("statue",) and mission.warnings == ()
    assert "Left out (--skip-unfilmable): ooi hidden" in (tmp_path / "rest.toml").read_text()


@pytest.mark.slow
def test_planned_mission_is_valid_without_warnings(planned, capsys) -> None:
    _, _, out, mission = planned
    assert mission.warnings == ()
    assert mission.oois == ("painting", "statue")
    assert cli.main(["validate", str(out)]) == 0
    assert "warnings: 0" in capsys.readouterr().out
    # the canvas gets the sensitive ask, the marble statue the robust one (defaults.MATERIALS)
    lux = {s.ooi: s.target_lux for s in mission.segments}
    assert lux == {"painting": 50.0, "statue": 150.0}
    assert mission.segments[0].dose_limit_lux_h == 20.0


@pytest.mark.slow
def test_segments_tile_the_path_and_film_only_the_settled_dwell(planned) -> None:
    _, plan, _, mission = planned
    segments = mission.segments
    assert segments[0].t_start_s == 0.0
    assert segments[-1].t_end_s == pytest.approx(float(mission.path.times_s[-1]))
    for a, b in itertools.pairwise(segments):
        assert a.t_end_s == b.t_start_s
    for shot, segment in zip(plan.shots, segments, strict=True):
        # the filming window opens after the camera's arrival and never later than half-way
        assert segment.settle_s <= 0.5 * segment.duration_s + 1e-9
        assert segment.t_start_s + segment.settle_s > shot.arrive_s
        camera = mission.path.position_at(segment.t_start_s + segment.settle_s)
        assert np.allclose(camera, shot.viewpoint.camera_m, atol=1e-3)  # written to 1 mm
    move = plan.shots[1].transit
    assert move is not None and move.duration_s >= max(move.leader_s, *move.follower_s)
    # the leader's waypoints never ask for more than v_max / w_max
    steps = np.diff(mission.path.positions_m, axis=0)
    dt = np.diff(mission.path.times_s)
    assert np.all(np.linalg.norm(steps[:, :2], axis=1) / dt <= mission.mpc.v_max_m_s)
    assert np.all(np.abs(steps[:, 2]) / dt <= mission.mpc.w_max_m_s)


@pytest.mark.slow
def test_viewpoints_keep_clearances_and_face_their_objects(planned, room: Path) -> None:
    _, plan, _, mission = planned
    scene, model = load_scene(room)
    from lightcrew.controllers.obstacle_map import ObstacleMap

    obstacles = ObstacleMap.from_model(model)
    for shot in plan.shots:
        ooi = scene.ooi(shot.segment.ooi)
        view = shot.viewpoint
        assert obstacles.signed_distance(view.camera_m[None])[0] >= mission.mpc.r_a_m
        assert (view.camera_m - ooi.target_m) @ ooi.normal > 0
        offset = (view.camera_m - ooi.target_m)[:2]
        bearing = math.degrees(math.acos(offset @ ooi.normal[:2] / np.linalg.norm(offset)))
        assert bearing <= 30.0 + 1e-6  # along its filming normal, at most 30° off it
        light_clear = obstacles.signed_distance(view.lights_m)
        assert np.all(light_clear >= 0.5 * (mission.mpc.r_a_m + mission.mpc.r_s_m))


@pytest.mark.slow
def test_planning_is_deterministic(planned, room: Path) -> None:
    request, plan, out, _ = planned
    again = plan_mission(request)
    assert mission_toml(again, "x") == mission_toml(plan, "x")
    assert mission_toml(plan, "../scene.xml") != mission_toml(plan, "x")
    text = out.read_text()
    assert 'scene = "' in text and "scene.xml" in text
    assert load_mission(out).path.duration_s == pytest.approx(plan.duration_s)


@pytest.mark.slow
def test_cli_plan_writes_the_mission(room: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "cli.toml"
    argv = ["plan", str(room), "--oois", "statue,painting", "--order", "shortest"]
    argv += ["--dwell-s", "15", "--out", str(out)]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "warnings: 0" in printed
    mission = load_mission(out)
    assert set(mission.oois) == {"statue", "painting"}
    assert all(s.duration_s >= 15.0 for s in mission.segments)


# --------------------------------------------------------------------------- --from: repair

EXPERT = """# An expert's mission in the plan room: the statue, then the painting.
[mission]
name = "room by hand"
scene = "{scene}"
hold_s = 5.0

[formation]
followers = ["key", "fill"]
intensity_cd = 2500.0

[limits]
r_a_m = 1.0
r_s_m = 2.0
v_max_m_s = 1.5
{path}
[[segment]]
t_start_s = 0.0
t_end_s = {switch}
ooi = "statue"
technique = "three_point"
target_lux = 150.0

[[segment]]
t_start_s = {switch}
t_end_s = {end}
ooi = "painting"
technique = "three_point"
target_lux = 50.0
settle_s = 20.0
"""


def expert_mission(folder: Path, room: Path, name: str, waypoints, switch: float) -> Path:
    """A hand-written mission in the room: ``waypoints`` [(t_s, (x, y, z) m, comment)]."""
    path = "".join(
        f"\n[[path]]\nt_s = {t:.1f}\nposition_m = {list(p)}  # {note}\n" for t, p, note in waypoints
    )
    text = EXPERT.format(scene=room.as_posix(), path=path, switch=switch, end=waypoints[-1][0])
    file = folder / f"{name}.toml"
    file.write_text(text)
    return file


STATUE_VIEW, PAINTING_VIEW = (-3.0, 0.0, 1.8), (0.0, 3.0, 2.5)


def path_warnings(mission) -> list[str]:
    """The validator's warnings about the leader's path (not the lights')."""
    keys = ("inside", "within r_a_m", "passes through", "asks for", "opening", "window opens")
    return [w for w in mission.warnings if w.startswith(("path[", "the leg", "segment")) and
            any(k in w for k in keys) and "light position" not in w]  # fmt: skip


@pytest.mark.slow
def test_repair_of_a_good_mission_changes_nothing(planned, tmp_path: Path, capsys) -> None:
    from lightcrew.plan.repair import repair_mission
    from lightcrew.plan.repair_text import format_diff, write_repaired

    _, _, out, _ = planned
    repair = repair_mission(out)
    assert repair.changes == ()
    assert "nothing to repair" in format_diff(repair)
    again = out.with_name("again.toml")  # same folder: the scene path stays as written
    write_repaired(repair, again)
    assert again.read_text() == out.read_text()


@pytest.mark.slow
def test_repair_moves_a_waypoint_out_of_the_pillar(room: Path, tmp_path: Path, capsys) -> None:
    from lightcrew.plan.repair import repair_mission
    from lightcrew.plan.repair_text import write_repaired

    bad = expert_mission(
        tmp_path,
        room,
        "pillar",
        [
            (0.0, STATUE_VIEW, "statue"),
            (20.0, STATUE_VIEW, "leave the statue"),
            (35.0, (2.0, -1.0, 2.5), "inside the pillar"),
            (55.0, PAINTING_VIEW, "painting"),
            (90.0, PAINTING_VIEW, "leave the painting"),
        ],
        switch=35.0,
    )
    before = load_mission(bad)
    assert any("path[2]" in w and "inside obstacle_pillar" in w for w in before.warnings)
    repair = repair_mission(bad)
    moved = [c for c in repair.changes if c.field.startswith("path[2] ->")]
    assert len(moved) == 1 and "inside obstacle_pillar" in moved[0].why
    from lightcrew.controllers.obstacle_map import ObstacleMap

    obstacles = ObstacleMap.from_model(load_scene(room)[1])
    k = repair.origin.index(2)
    assert obstacles.signed_distance(repair.positions_m[k][None])[0] >= before.mpc.r_a_m
    # nothing else of the expert's path moved
    for k, origin in enumerate(repair.origin):
        if origin is not None and origin != 2:
            assert np.allclose(repair.positions_m[k], before.path.positions_m[origin])
    out = tmp_path / "fixed" / "pillar.toml"  # another folder: the scene path is rewritten
    mission = write_repaired(repair, out)
    assert path_warnings(mission) == []
    text = out.read_text()
    assert "# repaired:" in text and "inside obstacle_pillar" in text
    assert "# statue" in text  # the expert's own comments stay
    assert cli.main(["validate", str(out)]) == 0
    for a, b in itertools.pairwise(mission.segments):
        assert a.t_end_s == b.t_start_s
    assert mission.segments[-1].t_end_s == pytest.approx(float(mission.path.times_s[-1]))


@pytest.mark.slow
def test_repair_stretches_a_leg_the_crew_cannot_fly(room: Path, tmp_path: Path, capsys) -> None:
    from lightcrew.plan.repair import repair_mission
    from lightcrew.plan.repair_text import write_repaired

    bad = expert_mission(
        tmp_path,
        room,
        "rushed",
        [
            (0.0, STATUE_VIEW, "statue"),
            (20.0, STATUE_VIEW, "leave the statue"),
            (22.0, PAINTING_VIEW, "4.3 m in 2 s"),
            (60.0, PAINTING_VIEW, "leave the painting"),
        ],
        switch=20.0,
    )
    before = load_mission(bad)
    assert any("asks for" in w for w in before.warnings)
    repair = repair_mission(bad)
    mission = write_repaired(repair, tmp_path / "stretched.toml")
    assert path_warnings(mission) == []
    dt = np.diff(mission.path.times_s)
    steps = np.diff(mission.path.positions_m, axis=0)
    assert np.all(np.linalg.norm(steps[:, :2], axis=1) / dt <= mission.mpc.v_max_m_s + 1e-9)
    stretch = float(mission.path.times_s[2]) - 22.0
    assert stretch > 2.0  # the leg now takes its cruise time
    # every later time moved with it: the hold at the painting is as long as the expert's
    assert float(mission.path.times_s[3] - mission.path.times_s[2]) == pytest.approx(38.0)
    assert mission.segments[1].t_end_s == pytest.approx(60.0 + stretch)
    assert mission.segments[0].t_end_s == 20.0  # the switch was before the stretched leg
    assert any(c.field.startswith("path[2] ->") and "asked" in c.why for c in repair.changes)
    # the CLI prints the same diff and writes the same file
    out = tmp_path / "cli.toml"
    assert cli.main(["plan", "--from", str(bad), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "path[2] -> path[2]: t 22 s -> t " in printed and "warnings:" in printed
    assert out.read_text() == (tmp_path / "stretched.toml").read_text()


@pytest.mark.slow
def test_repair_fixes_what_validate_refuses(room: Path, tmp_path: Path) -> None:
    """A start inside the pillar and a waypoint above the vault (errors for the validator)
    move into free space below the height margin; the repaired mission loads."""
    from lightcrew.errors import MissionError
    from lightcrew.plan.repair import repair_mission
    from lightcrew.plan.repair_text import write_repaired

    bad = expert_mission(
        tmp_path,
        room,
        "outside",
        [
            (0.0, (2.0, -1.0, 2.0), "starts inside the pillar"),
            (20.0, STATUE_VIEW, "statue"),
            (35.0, (0.0, 0.0, 7.0), "above the vault"),
            (55.0, PAINTING_VIEW, "painting"),
            (90.0, PAINTING_VIEW, "leave the painting"),
        ],
        switch=35.0,
    )
    with pytest.raises(MissionError, match="outside the building"):
        load_mission(bad)
    repair = repair_mission(bad)
    assert [c.field for c in repair.changes] == ["path[0] -> path[0]", "path[2] -> path[2]"]
    assert "outside the interior box" in repair.changes[1].why
    mission = write_repaired(repair, tmp_path / "inside.toml")
    assert mission.path.positions_m[2][2] <= 5.0 - mission.mpc.height_margin_m + 1e-9
    assert path_warnings(mission) == []


def test_from_refuses_the_options_of_a_new_plan(tmp_path: Path, capsys) -> None:
    argv = ["plan", "--from", str(tmp_path / "m.toml"), "--out", str(tmp_path / "o.toml")]
    assert cli.main([*argv, "--oois", "statue"]) == 2
    assert "--oois: does not apply with --from" in capsys.readouterr().err
    assert cli.main(["plan", "--out", str(tmp_path / "o.toml")]) == 2
    assert "no scene to plan in" in capsys.readouterr().err


def documented_plan_commands() -> list[list[str]]:
    """Every ``lightcrew plan ...`` command line in the README's and docs/missions.md's code
    blocks (a ``$`` prompt and a trailing ``# comment`` stripped)."""
    import shlex

    root = Path(__file__).parents[1]
    commands = []
    for doc in (root / "README.md", root / "docs" / "missions.md"):
        blocks = doc.read_text().split("```")[1::2]
        for block in blocks:
            for line in block.splitlines():
                line = line.strip().removeprefix("$ ")
                if line.startswith("lightcrew plan "):
                    for part in line.split("&&"):
                        words = shlex.split(part, comments=True)
                        if words[:2] == ["lightcrew", "plan"]:
                            commands.append(words[1:])
    return commands


def test_documented_plan_commands_parse() -> None:
    """The README's and docs/missions.md's ``lightcrew plan`` examples are accepted by the
    command line's parser (both ways: plan from objects, repair with --from)."""
    commands = documented_plan_commands()
    assert any("--from" in c for c in commands) and any("--from" not in c for c in commands)
    parser = cli.build_parser()
    for argv in commands:
        args = parser.parse_args(argv)
        assert args.command == "plan" and args.out.suffix == ".toml"
        assert (args.repair_from is None) != (args.scene is None), argv
