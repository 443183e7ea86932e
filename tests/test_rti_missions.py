"""RTI and multi-azimuth raking in missions (issue 21): the schedule fields read and refused, the
places (in the room, off the wall, out of the view, timed), the dose refusal at validate, the
MPC's reference and the lighting gate following the schedule, and the bundled missions."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lightcrew.controllers import light_dome
from lightcrew.errors import MissionError
from lightcrew.mission.light_schedule import MIN_RTI_FRAMES, auto_dome, scheduled_dose_lux_h
from lightcrew.mission.loader import load_mission_and_scene, load_mission_table
from lightcrew.paths import scenes_dir

MISSIONS = scenes_dir() / "mosaic_wall" / "missions"
RTI = MISSIONS / "rti.toml"
RAKING = MISSIONS / "raking.toml"


def table_of(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def load_edited(path: Path, edit) -> tuple:
    table = copy.deepcopy(table_of(path))
    edit(table)
    return load_mission_table(table, path)


def refused(path: Path, edit) -> MissionError:
    with pytest.raises(MissionError) as caught:
        load_edited(path, edit)
    return caught.value


def test_scheduled_positions_hold_each_place_and_fly_straight_legs() -> None:
    positions = np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [2.0, 0.0, 3.0]])
    places = light_dome.timed_places(positions, 10.0, 0.5, 2.0)
    assert [p.t_arrive_s for p in places] == pytest.approx([10.0, 16.0, 22.0])
    assert [p.t_leave_s for p in places] == pytest.approx([12.0, 18.0, 24.0])
    at = light_dome.scheduled_positions(places, np.array([0.0, 11.0, 14.0, 17.0, 23.0, 99.0]))
    assert at == pytest.approx(
        np.array([[0, 0, 1], [0, 0, 1], [1, 0, 1], [2, 0, 1], [2, 0, 3], [2, 0, 3]], float)
    )
    assert light_dome.capture_times_s(places) == pytest.approx([11.9, 17.9, 23.9])
    assert light_dome.scheduled_index("rti", ("side",)) == 0
    assert light_dome.scheduled_index("side_light", ("fill", "side")) == 1
    assert light_dome.scheduled_index("side_light", ("fill",)) is None


def test_rake_positions_turn_the_place_about_the_normal_into_the_room() -> None:
    target = np.array([-0.9, 2.494, 1.8])
    normal = np.array([0.0, -1.0, 0.0])
    light = np.array([-2.45, 1.95, 3.4])
    low, high = np.array([-2.7, -2.2, 0.4]), np.array([2.7, 2.2, 3.5])
    rakes = light_dome.rake_positions(light, target, normal, (134.0, 46.0, 314.0), low, high)
    frame = light_dome.surface_frame(normal)
    local = (rakes - target) @ frame.T
    assert local[:, 2] == pytest.approx(np.full(3, 0.544), abs=1e-3)  # as far off the wall
    assert local[0, :2] == pytest.approx([-1.55, 1.6], abs=0.02)  # 134°: the mission's own
    assert local[1, :2] == pytest.approx([1.55, 1.6], abs=0.02)  # mirrored across e_v
    assert rakes[2, 2] == pytest.approx(0.4)  # below: clipped at the floor margin
    assert np.all(rakes >= low - 1e-9) and np.all(rakes <= np.maximum(high, light) + 1e-9)
    dome = auto_dome(20)
    elevation = np.degrees(np.arcsin(dome[:, 2]))
    assert len(dome) == 20 and sorted(set(np.round(elevation, 6))) == [15.0, 35.0, 55.0]


def test_bundled_rti_mission_flies_a_reachable_timed_dome() -> None:
    mission, scene, _ = load_mission_and_scene(RTI)
    (segment,) = mission.segments
    places = [p for p in segment.light_places if p.frame]
    assert segment.technique == "rti" and MIN_RTI_FRAMES <= len(places) <= 16
    assert not segment.light_places[0].frame  # the lead-in into the dome's plane
    ooi = scene.ooi(segment.ooi)
    offsets = np.array([p.position_m for p in places]) - ooi.target_m
    radius = np.linalg.norm(offsets, axis=1)
    assert np.all(radius >= segment.light_distance_min_m - 1e-9)
    assert np.all(radius <= segment.light_distance_max_m + 1e-9)
    assert np.all(offsets @ ooi.normal >= mission.mpc.r_a_m)  # off the wall
    assert scene.contains(np.array([p.position_m for p in places])).all()
    times = [(p.t_arrive_s, p.t_leave_s) for p in places]
    assert all(b - a == pytest.approx(segment.light_hold_s) for a, b in times)
    assert all(times[k][1] <= times[k + 1][0] for k in range(len(times) - 1))
    assert times[0][0] == pytest.approx(segment.t_start_s + segment.settle_s)
    assert times[-1][1] <= segment.t_end_s
    elevation = np.degrees([p.elevation_rad for p in places])
    assert np.all(np.diff(np.round(elevation, 3)) >= 0)  # ring by ring, lowest first
    # The camera holds over the dome: the path does not move.
    span = np.linspace(times[0][0], times[-1][1], 20)
    assert np.ptp(mission.path.position_at(span), axis=0).max() == 0.0


def test_bundled_raking_mission_rakes_from_two_azimuths() -> None:
    mission, scene, _ = load_mission_and_scene(RAKING)
    mosaic, plaster = mission.segments
    assert mosaic.light_azimuths_deg == (134.0, 226.0)
    frames = [p for p in mosaic.light_places if p.frame]
    assert len(frames) == 2 and plaster.light_places == ()
    assert scene.contains(np.array([p.position_m for p in frames])).all()
    azimuths = np.degrees([p.azimuth_rad for p in frames])
    assert azimuths == pytest.approx([134.0, 222.0], abs=2.0)  # below: the floor margin
    assert frames[-1].t_leave_s <= 45.0  # while the camera holds square on
    for place in frames:
        grazing = math.degrees(place.elevation_rad)
        assert 8.0 <= grazing <= 16.0, grazing
        assert 2.5 - place.position_m[1] >= mission.mpc.r_a_m - 1e-9  # the wall's face, y = 2.5

    # The old single rake: the same mission without the azimuths.
    def one_rake(t):
        del t["segment"][0]["light_azimuths_deg"], t["segment"][0]["light_hold_s"]

    single, _, _ = load_edited(RAKING, one_rake)
    assert single.segments[0].light_places == () and single.segments[0].light_hold_s is None
    del single


def seg(**fields):
    return lambda t: t["segment"][0].update(fields)


def without(key):
    return lambda t: t["segment"][0].pop(key)


def too_short(t):
    t["segment"][0]["t_end_s"] = 60.0  # the dome needs ~80 s
    t["path"][2]["t_s"] = 60.0


@pytest.mark.parametrize(
    ("edit", "field", "words"),
    [
        (lambda t: t["formation"].update(followers=["side", "fill"]), "technique", "one light"),
        (seg(rti_count=12), "rti_count", "not both"),
        (without("rti_azimuths_deg"), "rti_azimuths_deg", "missing"),
        (seg(rti_elevations_deg=[0.0]), "rti_elevations_deg", "(0, 90]"),
        (seg(rti_azimuths_deg=[0, 360]), "rti_azimuths_deg", "[0, 360)"),
        (seg(light_hold_s=0.1), "light_hold_s", "outside"),
        (seg(light_azimuths_deg=[0.0]), "light_azimuths_deg", "side_light"),
        (too_short, "t_end_s", "lengthen"),
        (seg(light_distance_max_m=1.3), "rti_elevations_deg", "an RTI fit needs"),
    ],
)
def test_rti_fields_are_refused_with_field_and_fix(edit, field: str, words: str) -> None:
    error = refused(RTI, edit)
    assert f"segment[0].{field}" in str(error) or field in str(error), str(error)
    assert words in str(error), str(error)
    assert str(RTI.name) in str(error)


def test_raking_fields_are_refused_with_field_and_fix() -> None:
    def rti_on_rake(t):
        t["segment"][0]["rti_count"] = 12

    error = refused(RAKING, rti_on_rake)
    assert "segment[0].rti_count" in str(error) and "technique" in str(error)

    def no_room(t):  # 8 places at 10 s each: past the segment's end
        t["segment"][0]["light_azimuths_deg"] = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
        t["segment"][0]["light_hold_s"] = 10.0

    error = refused(RAKING, no_room)
    assert "segment[0].t_end_s" in str(error) and "lengthen the segment" in str(error)


def test_validate_refuses_a_capture_above_the_dose_limit() -> None:
    mission, scene, _ = load_mission_and_scene(RTI)
    segment = mission.segments[0]
    ooi = scene.ooi(segment.ooi)
    lit_s = segment.duration_s + mission.hold_s
    dose = scheduled_dose_lux_h(segment, mission.formation, ooi.target_m, ooi.normal, lit_s)
    lux = np.array(
        [
            mission.formation.intensity_cd
            * max((p.position_m - ooi.target_m) @ ooi.normal, 0)
            / np.linalg.norm(p.position_m - ooi.target_m) ** 3
            for p in segment.light_places
        ]
    )
    lux = np.minimum(lux, segment.target_lux)  # the dimmer caps each place at target_lux
    holds = np.array([p.t_leave_s - p.t_arrive_s for p in segment.light_places])
    assert holds.sum() == pytest.approx(
        segment.light_hold_s * sum(p.frame for p in segment.light_places)
    )
    expected = (lux @ holds + (lit_s - holds.sum()) * lux.max()) / 3600.0
    assert dose == pytest.approx(expected)
    assert 0 < dose < segment.target_lux * lit_s / 3600.0 + 1e-12
    error = refused(RTI, lambda t: t["segment"][0].update(dose_limit_lux_h=0.9 * dose))
    assert "segment[0].dose_limit_lux_h" in str(error) and "fewer places" in str(error)
    load_edited(RTI, lambda t: t["segment"][0].update(dose_limit_lux_h=1.1 * dose))


def test_the_mpc_reference_and_the_gate_follow_the_schedule() -> None:
    from lightcrew.controllers.formation_tables import FormationTables
    from lightcrew.evaluation.gate_mission import gate_segments
    from lightcrew.run.assembly import mission_reference

    mission, scene, _ = load_mission_and_scene(RAKING)
    reference = mission_reference(mission, scene)
    places = mission.segments[0].light_places
    assert reference.segments[0].places == places
    tables = FormationTables(
        reference, mission.formation.followers, mission.formation.geometry,
        mission.formation.intensity_cd, np.zeros(1),
    )  # fmt: skip
    places = tuple(p for p in places if p.frame)
    times = np.array([places[0].t_leave_s, 0.5 * (places[0].t_leave_s + places[1].t_arrive_s),
                      places[1].t_arrive_s + 0.5, 80.0])  # fmt: skip
    # The tables read a leader plan's times and positions only.
    plan = SimpleNamespace(times_s=times, positions_m=np.tile([-0.9, 1.0, 1.8], (len(times), 1)))
    desired = tables.desired_positions_all(plan, np.tile(scene.ooi("mosaic").target_m, (4, 1)))
    expected = light_dome.scheduled_positions(places, times[:3])
    assert desired[0, :3] == pytest.approx(expected)
    # The plaster segment (no schedule) keeps its formation place.
    assert not np.allclose(desired[0, 3], places[-1].position_m)
    gate = gate_segments(mission, scene)
    assert gate[0].roles[0].places == mission.segments[0].light_places
    assert gate[1].roles[0].places == ()
