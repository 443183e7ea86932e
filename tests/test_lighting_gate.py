"""The lighting gate (evaluation/lighting_gate.py and gate_*.py): synthetic flights with known
answers, the sign convention, the filming window, per-sample roles and faults, and a synthetic run
folder."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from lightcrew.controllers.formation import desired_light_position, role_light_distance_m
from lightcrew.controllers.light_dimmer import dimmed_intensities_cd
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.evaluation.gate_folder import (
    _payload_poses_mujoco,
    lighting_gate_from_run_folder,
    payload_poses,
    roles_from_events,
)
from lightcrew.evaluation.gate_measures import (
    modelled_intensities_cd,
    rays_blocked,
    signed_role_angle_rad,
    wrap_rad,
)
from lightcrew.evaluation.gate_mission import (
    GateRecorder,
    gate_segments,
    lighting_gate_for_mission,
    unexplained_losses,
)
from lightcrew.evaluation.gate_types import (
    FaultSpan,
    FlightSeries,
    GateParams,
    GateSegment,
    LightTrack,
    RoleRequest,
    SegmentHeld,
    SpotPhotometry,
    filming_window,
)
from lightcrew.evaluation.lighting_gate import _own_ooi_masks, lighting_gate
from lightcrew.mission.loader import load_mission_and_scene

DATA = Path(__file__).parent / "data"
TARGET = np.array([0.0, 0.0, 2.0])
NORMAL = np.array([0.0, -1.0, 0.0])
CAMERA = np.array([0.0, -5.0, 2.0])  # south of the target, looking north: its right is +x
PHOTOMETRY = SpotPhotometry(2500.0, math.radians(45.0), 9.0, dimming=False)
KEY_LUX, FILL_LUX = 150.0, 75.0
TIME = np.round(np.arange(300) * 0.1, 6)  # 0 .. 29.9 s at 10 Hz
WINDOW = slice(100, 300)  # [10, 30) s: settle 10 s


def segment(**kwargs) -> GateSegment:
    values = dict(
        index=0,
        t_start_s=0.0,
        t_end_s=30.0,
        ooi="statue",
        ooi_body="ooi_statue",
        technique="three_point",
        target_m=TARGET,
        normal=NORMAL,
        light_distance_min_m=1.5,
        light_distance_max_m=8.0,
        roles=(
            RoleRequest("key", math.radians(-45.0), KEY_LUX),
            RoleRequest("fill", math.radians(45.0), FILL_LUX),
        ),
    )
    values.update(kwargs)
    return GateSegment(**values)


def place(role: str, chi_deg: float | None = None, lux: float | None = None) -> np.ndarray:
    """Where the formation puts ``role`` (or a light at role angle ``chi_deg``), aimed from the
    distance that gives the role's lux at 2500 cd."""
    lux = lux or (KEY_LUX if role == "key" else FILL_LUX)
    distance = role_light_distance_m(
        CAMERA, TARGET, NORMAL, role, "three_point", 2500.0, lux, 0.1, 100.0, 1.0
    )
    if chi_deg is None:
        return desired_light_position(CAMERA, TARGET, role, "three_point", distance)
    c, s = math.cos(math.radians(chi_deg)), math.sin(math.radians(chi_deg))
    a = (CAMERA - TARGET)[:2] / np.linalg.norm((CAMERA - TARGET)[:2])
    return TARGET + distance * np.array([c * a[0] - s * a[1], s * a[0] + c * a[1], 0.0])


def track(name: str, positions: np.ndarray) -> LightTrack:
    positions = np.broadcast_to(positions, (len(TIME), 3)).copy()
    return LightTrack(name, positions, TARGET - positions)


def flight(key: np.ndarray, fill: np.ndarray, roles=None) -> FlightSeries:
    camera = np.broadcast_to(CAMERA, (len(TIME), 3))
    return FlightSeries(TIME, camera, (track("key", key), track("fill", fill)), roles)


def run(flown: FlightSeries, obstacles=(), faults=(), **params) -> SegmentHeld:
    (held,) = lighting_gate(
        [segment()],
        flown,
        ObstacleMap.from_obstacles(list(obstacles)),
        PHOTOMETRY,
        GateParams(**params),
        faults,
    )
    return held


def test_lights_at_their_places_are_lit_all_the_time():
    held = run(flight(place("key"), place("fill")))
    assert not held.shot_lost and held.shot_lost_reason is None
    for role in ("key", "fill"):
        r = held.roles[role]
        assert r.lit_fraction == 1.0
        assert abs(r.angle_error_median_deg) < 1e-9 and r.angle_error_p90_deg < 1e-9
        assert r.blocked_s == 0.0
        assert r.illuminance_median_lux == pytest.approx(KEY_LUX if role == "key" else FILL_LUX)
    assert held.roles["key"].distance_median_m == pytest.approx(
        math.sqrt(2500.0 * math.cos(math.radians(45.0)) / KEY_LUX)
    )
    assert held.to_json() == {
        "segment": 0,
        "ooi": "statue",
        "technique": "three_point",
        "roles": {role: held.roles[role].to_json() for role in ("key", "fill")},
        "shot_lost": False,
        "shot_lost_reason": None,
    }
    assert set(held.to_json()["roles"]["key"]) == {
        "lit_fraction",
        "angle_error_median_deg",
        "angle_error_p90_deg",
        "distance_median_m",
        "blocked_s",
    }
    json.dumps(held.to_json())
    assert SegmentHeld.from_json(held.to_json()).to_json() == held.to_json()


def test_a_light_30_degrees_off_loses_the_shot():
    held = run(flight(place("key", chi_deg=-45.0 + 30.0), place("fill")))
    key = held.roles["key"]
    assert key.lit_fraction == 0.0
    assert key.angle_error_median_deg == pytest.approx(30.0)
    assert key.failing["angle"] == 1.0 and key.failing["distance"] == 0.0
    assert held.roles["fill"].lit_fraction == 1.0
    assert held.shot_lost
    assert held.shot_lost_reason.startswith("key: lit 0 % < 80 % (angle +30° off (> ±15°)")
    assert "fill" not in held.shot_lost_reason
    assert unexplained_losses([held]) and unexplained_losses([held.to_json()])


def test_blocked_time_is_the_time_behind_an_obstacle_in_the_window():
    key = place("key")
    box = ConvexObstacle(
        "obstacle_box_geom",
        "obstacle_box",
        "box",
        (key + TARGET) / 2,
        np.eye(3),
        np.array([0.2, 0.2, 0.2]),
    )
    positions = np.tile(key, (len(TIME), 1))
    positions[TIME >= 16.0 - 1e-9, 2] += 1.5  # above the box from t = 16 s on
    held = run(flight(positions, place("fill")), obstacles=[box])
    r = held.roles["key"]
    assert r.blocked_s == pytest.approx(6.0)  # [10, 16) s: the settle time is not counted
    assert r.lit_fraction == pytest.approx(0.7)
    assert r.blocker == "obstacle_box"
    assert r.angle_error_p90_deg < 1e-9  # raising the light does not change its role angle
    assert held.shot_lost
    assert "key: lit 70 % < 80 % (blocked 6.0 s, behind obstacle_box)" in held.shot_lost_reason
    assert held.roles["fill"].blocked_s == 0.0


def test_rays_blocked_does_not_step_over_a_thin_wall_and_ignores_the_target_surface():
    wall = ConvexObstacle(
        "obstacle_w",
        "obstacle_w",
        "box",
        np.array([0.0, -2.0, 2.0]),
        np.eye(3),
        np.array([5.0, 0.002, 5.0]),
    )
    panel = ConvexObstacle(
        "ooi_statue_panel", "ooi_statue", "box", TARGET, np.eye(3), np.array([1.0, 0.1, 1.0])
    )  # the target sits inside it
    world = ObstacleMap.from_obstacles([wall, panel])
    starts = np.array([[0.0, -4.0, 2.0], [3.0, -0.5, 2.0]])
    ignored, near = _own_ooi_masks(world, segment(), 0.05)
    blocked, which = rays_blocked(world, starts, TARGET, ignored, near)
    assert blocked.tolist() == [True, False]
    assert world.obstacles[which[0]].body == "obstacle_w"
    blocked, _ = rays_blocked(world, starts, TARGET)  # without the OoI rule: the panel
    assert blocked.tolist() == [True, True]


def test_the_sign_of_the_angle_error():
    # The world up and the camera-to-target direction define it: + is counter-clockwise seen
    # from above, which for a light on the camera's side of the target is the camera's right.
    right, left = np.array([3.0, 0.0, 2.0]), np.array([-3.0, 0.0, 2.0])
    assert math.degrees(signed_role_angle_rad(CAMERA, TARGET, right)) == pytest.approx(90.0)
    assert math.degrees(signed_role_angle_rad(CAMERA, TARGET, left)) == pytest.approx(-90.0)
    for chi in (-90.0, -45.0, -10.0, 30.0, 45.0, 135.0):
        light = place("key", chi_deg=chi)
        assert math.degrees(signed_role_angle_rad(CAMERA, TARGET, light)) == pytest.approx(chi)
    # The formation's own key (−45°) and fill (+45°): left and right of the camera.
    assert place("key")[0] < 0.0 < place("fill")[0]
    # A key pushed towards the camera's right (from −45° to −25°): +20°.
    held = run(flight(place("key", chi_deg=-25.0), place("fill", chi_deg=45.0 - 20.0)))
    assert held.roles["key"].angle_error_median_deg == pytest.approx(20.0)
    assert held.roles["fill"].angle_error_median_deg == pytest.approx(-20.0)
    assert held.roles["key"].lit_fraction == 0.0 and held.roles["fill"].lit_fraction == 0.0
    assert float(wrap_rad(math.radians(190.0))) == pytest.approx(math.radians(-170.0))


def test_the_filming_window_skips_the_settle_time_and_keeps_half_a_segment():
    assert filming_window(0.0, 30.0, 10.0) == (10.0, 30.0)
    assert filming_window(40.0, 52.0, 10.0) == (46.0, 52.0)  # half of a short segment
    assert filming_window(0.0, 30.0, 0.0) == (0.0, 30.0)
    for duration in (0.5, 3.0, 19.0, 20.0, 100.0):
        start, end = filming_window(5.0, 5.0 + duration, 10.0)
        assert end == 5.0 + duration and end - start >= 0.5 * duration - 1e-12
    with pytest.raises(ValueError):
        filming_window(3.0, 3.0)
    # Off place during the settle time only: lit all the window.
    key = np.tile(place("key"), (len(TIME), 1))
    key[TIME < 10.0 - 1e-9] = place("key", chi_deg=60.0)
    held = run(flight(key, place("fill")))
    assert held.window_s == (10.0, 30.0) and held.samples == 200
    assert held.roles["key"].lit_fraction == 1.0
    # With no settle time the same flight loses the key for a third of the segment.
    assert run(flight(key, place("fill")), settle_s=0.0).roles["key"].lit_fraction == pytest.approx(
        2 / 3
    )


def test_distance_and_illuminance_conditions():
    far = place("key") * 1.0
    far[:2] *= 3.0  # same bearing, three times as far: outside [1.5, 8] and a ninth of the lux
    held = run(flight(TARGET + (far - TARGET), place("fill")))
    key = held.roles["key"]
    assert key.lit_fraction == 0.0 and key.failing["distance"] == 1.0
    assert key.failing["illuminance"] == 1.0 and key.failing["angle"] == 0.0
    assert "m from the target, outside [1.5, 8] m" in held.shot_lost_reason
    # A light aimed 30° away from the target gives cos(30°)^9 = 0.27 of its lux: not lit.
    positions = np.tile(place("fill"), (len(TIME), 1))
    to_target = TARGET - positions[0]
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    aim = np.array([c * to_target[0] - s * to_target[1], s * to_target[0] + c * to_target[1], 0])
    fill = LightTrack("fill", positions, np.tile(aim, (len(TIME), 1)))
    flown = FlightSeries(TIME, np.tile(CAMERA, (len(TIME), 1)), (track("key", place("key")), fill))
    held = run(flown)
    assert held.roles["fill"].failing["illuminance"] == 1.0
    assert held.roles["fill"].illuminance_median_lux == pytest.approx(FILL_LUX * c**9, rel=1e-6)
    # The intensity set in flight, where known, is the one used.
    fill = LightTrack("fill", positions, TARGET - positions, np.full(len(TIME), 1000.0))
    flown = FlightSeries(TIME, np.tile(CAMERA, (len(TIME), 1)), (track("key", place("key")), fill))
    assert run(flown, recorded_intensity=True).roles["fill"].lit_fraction == 0.0  # 30 < 37.5
    assert run(flown).roles["fill"].lit_fraction == 1.0  # by default: modelled (fixed 2500 cd)


def test_the_distance_is_measured_as_the_formation_places_the_light():
    raised = GateSegment(
        **{
            **segment().__dict__,
            "roles": (
                RoleRequest("key", math.radians(-45.0), KEY_LUX, height_offset_m=3.0),
                RoleRequest("fill", math.radians(45.0), FILL_LUX),
            ),
        }
    )
    key = place("key") + np.array([0.0, 0.0, 3.0])  # light_height_offset_m = 3 m above its place
    (held,) = lighting_gate(
        [raised], flight(key, place("fill")), ObstacleMap.from_obstacles([]), PHOTOMETRY
    )
    d = math.sqrt(2500.0 * math.cos(math.radians(45.0)) / KEY_LUX)
    assert held.roles["key"].distance_median_m == pytest.approx(d)
    assert held.roles["key"].angle_error_median_deg == pytest.approx(0.0, abs=1e-9)
    # 25 % slack on the bounds: 1.5 m asked, 1.2 m flown is still in place; 1.1 m is not.
    for distance, lit in ((1.2, 1.0), (1.1, 0.0)):
        near = TARGET + distance * (place("key") - TARGET) / np.linalg.norm(place("key") - TARGET)
        held = run(flight(near, place("fill")))
        assert held.roles["key"].lit_fraction == lit


def test_dimming_model_dims_every_light_when_one_cannot_reach():
    photometry = SpotPhotometry(2500.0, math.radians(45.0), 9.0, dimming=True)
    gains = np.array([[150.0 / 2500.0, 75.0 / 2500.0], [150.0 / 10000.0, 75.0 / 2500.0]])
    planned = np.array([[150.0, 75.0], [150.0, 75.0]])
    intensity = modelled_intensities_cd(planned, gains, np.ones((2, 2), bool), photometry)
    assert intensity[0] == pytest.approx([2500.0, 2500.0])
    assert intensity[1] == pytest.approx([2500.0, 625.0])  # the key needs 10000: all at 1/4
    alone = modelled_intensities_cd(planned, gains, np.ones((2, 2), bool), photometry, False)
    assert alone[1] == pytest.approx([2500.0, 2500.0])
    rng = np.random.default_rng(1)  # the dimmer's own rule, sample by sample
    gains = rng.uniform(0.0, 0.1, (40, 3)) * (rng.uniform(size=(40, 3)) > 0.1)
    planned = rng.uniform(10.0, 300.0, (40, 3))
    active = rng.uniform(size=(40, 3)) > 0.2
    for hold in (True, False):
        vectorised = modelled_intensities_cd(planned, gains, active, photometry, hold)
        for t in range(40):
            on = np.flatnonzero(active[t])
            if on.size:
                expected, _ = dimmed_intensities_cd(planned[t, on], gains[t, on], 2500.0, hold)
                assert vectorised[t, on] == pytest.approx(expected)


def test_per_sample_roles_and_faults_that_explain_a_loss():
    roles = np.empty((len(TIME), 2), dtype=object)
    roles[:, 0], roles[:, 1] = "key", "fill"
    roles[TIME >= 20.0 - 1e-9, 1] = None  # the fill is out of the formation from 20 s
    flown = flight(place("key"), place("fill"), roles)
    held = run(flown)
    assert held.roles["fill"].lit_fraction == pytest.approx(0.5)
    assert held.roles["fill"].failing["flown"] == pytest.approx(0.5)
    assert held.shot_lost and not held.explained
    assert "fill: lit 50 % < 80 % (no light flies it in 50 %)" in held.shot_lost_reason
    stop = FaultSpan("follower_stop", "fill", 20.0)
    explained = run(flown, faults=[stop])
    assert explained.shot_lost and explained.explained
    assert explained.explained_by == ("follower_stop:fill@20 s",)
    assert explained.shot_lost_reason.endswith("explained by fault follower_stop:fill@20 s")
    assert unexplained_losses([explained]) == []
    assert unexplained_losses([explained.to_json()]) == []
    assert SegmentHeld.from_json(explained.to_json()).explained
    assert not SegmentHeld.from_json(held.to_json()).explained
    # A fault on another light, or one over before the loss, explains nothing.
    assert not run(flown, faults=[FaultSpan("gust", "key", 20.0, 21.0)]).explained
    assert not run(flown, faults=[FaultSpan("gust", "fill", 1.0, 2.0)]).explained
    assert run(flown, faults=[FaultSpan("gust", None, 19.0, 21.0)]).explained


def test_a_follower_that_takes_over_the_key_lights_it():
    roles = np.empty((len(TIME), 2), dtype=object)
    roles[:, 0], roles[:, 1] = None, "key"  # the key is out; the fill flies the key's place
    held = run(flight(place("fill"), place("key"), roles))
    assert held.roles["key"].lit_fraction == 1.0 and held.roles["key"].flown_by == ("fill",)
    assert held.roles["fill"].lit_fraction == 0.0
    assert held.roles["fill"].angle_error_median_deg is None
    lost_key = run(
        flight(place("fill"), place("key"), roles), faults=[FaultSpan("drop_out", "key", 0.0)]
    )
    assert lost_key.explained  # the fill's role is empty because it replaced the lost key


def test_roles_from_events():
    time = np.arange(0.0, 10.0, 1.0)
    events = [
        {"t": 2.0, "uav": "key", "kind": "mpc_halted", "detail": "follower_stop"},
        {"t": 3.0, "uav": "key", "kind": "lost_plan_timeout", "detail": ""},
        {"t": 3.0, "uav": "fill", "kind": "role_change", "detail": "fill → key"},
        {"t": 6.0, "uav": "key", "kind": "mpc_resumed", "detail": ""},
        {"t": 7.0, "uav": "key", "kind": "rejoined", "detail": ""},
        {"t": 7.0, "uav": "fill", "kind": "role_change", "detail": "key → fill"},
        {"t": 1.0, "uav": "leader", "kind": "fc_mode", "detail": "offboard"},
    ]
    roles = roles_from_events(["key", "fill"], time, events)
    assert roles[:, 0].tolist() == ["key", "key", None, None, None, None, None, "key", "key", "key"]
    assert roles[:, 1].tolist() == ["fill"] * 3 + ["key"] * 4 + ["fill"] * 3
    as_objects = [
        SimpleNamespace(t_s=e["t"], **{k: e[k] for k in ("uav", "kind", "detail")}) for e in events
    ]
    assert (roles_from_events(["key", "fill"], time, as_objects) == roles).all()


def test_a_segment_the_run_never_reached_is_lost():
    short = FlightSeries(
        TIME[:50],
        np.tile(CAMERA, (50, 1)),
        (
            LightTrack("key", np.tile(place("key"), (50, 1))),
            LightTrack("fill", np.tile(place("fill"), (50, 1))),
        ),
    )
    held = run(short)
    assert held.shot_lost and held.samples == 0
    assert held.shot_lost_reason.startswith("not flown")
    assert held.to_json()["roles"]["key"]["lit_fraction"] is None


def test_payload_poses_follow_the_airframe():
    p = np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])
    q = np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    lamp, axis = payload_poses("light", p, q, np.array([0.0, math.pi / 2]), np.zeros(2))
    assert lamp[0] == pytest.approx(p[0] + [0.12 + 0.048, 0.0, -0.05 - 0.045])
    assert lamp[1] == pytest.approx(p[0] + [0.12, 0.048, -0.095])
    assert axis[0] == pytest.approx([1.0, 0.0, 0.0]) and axis[1] == pytest.approx([0.0, 1.0, 0.0])
    camera, view = payload_poses("camera", p[:1], q[:1], np.zeros(1), np.array([0.3]))
    assert camera[0] == pytest.approx(
        p[0] + [0.12 + 0.06 * math.cos(0.3), 0.0, -0.095 + 0.06 * math.sin(0.3)]
    )
    assert view[0] == pytest.approx([math.cos(0.3), 0.0, math.sin(0.3)])


def test_vectorised_kinematics_match_mujoco():
    rng = np.random.default_rng(4)
    count = 50
    p = rng.uniform(-5.0, 5.0, (count, 3))
    q = rng.normal(size=(count, 4))
    yaw, pitch = rng.uniform(-4.0, 4.0, count), rng.uniform(-1.5, 0.7, count)
    for variant in ("light", "camera"):
        fast = payload_poses(variant, p, q, yaw, pitch)
        slow = _payload_poses_mujoco(variant, p, q, yaw, pitch)
        assert np.allclose(fast[0], slow[0], atol=1e-12) and np.allclose(fast[1], slow[1])
    p[3] = np.nan
    assert np.isnan(payload_poses("light", p, q, yaw, pitch)[0][3]).all()


# ----------------------------------------------------------------------------- run folder


def _body_for(payload_m: np.ndarray, target_m: np.ndarray, reach_m: float):
    """Body origin, gimbal yaw and pitch that put a payload ``reach_m`` ahead of the pitch joint
    at ``payload_m``, aimed at ``target_m`` (level body facing +x)."""
    d = target_m - payload_m
    yaw, pitch = math.atan2(d[1], d[0]), math.atan2(d[2], math.hypot(d[0], d[1]))
    ahead = np.array([reach_m * math.cos(pitch), 0.0, reach_m * math.sin(pitch) - 0.045])
    c, s = math.cos(yaw), math.sin(yaw)
    offset = np.array([0.12, 0.0, -0.05]) + np.array([c * ahead[0], s * ahead[0], ahead[2]])
    return payload_m - offset, yaw, pitch


def _rows(times, payloads, targets, reach_m, segments):
    rows = []
    for t, payload, target, k in zip(times, payloads, targets, segments, strict=True):
        body, yaw, pitch = _body_for(payload, target, reach_m)
        rows.append(
            {
                "t_s": t,
                "x_m": body[0],
                "y_m": body[1],
                "z_m": body[2],
                "qw": 1.0,
                "qx": 0.0,
                "qy": 0.0,
                "qz": 0.0,
                "yaw_rad": 0.0,
                "gimbal_joint_yaw_rad": yaw,
                "gimbal_joint_pitch_rad": pitch,
                "mode": "offboard",
                "segment": k,
            }
        )
    return pd.DataFrame.from_records(rows)


def test_from_run_folder(tmp_path):
    mission, scene, _ = load_mission_and_scene(DATA / "tiny_mission.toml")
    segments = gate_segments(mission, scene)
    assert segments[-1].t_end_s == 42.0  # the last segment keeps filming through the hold
    cameras = (np.array([4.2, 2.0, 1.75]), np.array([7.0, 3.0, 2.0]))
    time = np.round(np.arange(421) * 0.1, 6)
    index = np.array([mission.path.segment_index_at(t) for t in time])
    camera = np.array([cameras[k] for k in index])
    target = np.array([segments[k].target_m for k in index])
    lights = {}
    for role in ("key", "fill"):
        places = []
        for k in range(2):
            s, spec = segments[k], mission.segments[k]
            d = role_light_distance_m(
                cameras[k],
                s.target_m,
                s.normal,
                role,
                s.technique,
                2500.0,
                spec.target_lux,
                spec.light_distance_min_m,
                spec.light_distance_max_m,
                spec.key_fill_ratio,
            )
            places.append(desired_light_position(cameras[k], s.target_m, role, s.technique, d))
        lights[role] = np.array([places[k] for k in index])
    folder = tmp_path / "run"
    (folder / "trajectories").mkdir(parents=True)
    _rows(time, camera, target, 0.06, index).to_parquet(folder / "trajectories/leader.parquet")
    _rows(time, lights["key"], target, 0.048, index).to_parquet(folder / "trajectories/key.parquet")
    _rows(time, lights["fill"], target, 0.048, index).to_csv(
        folder / "trajectories/fill.csv", index=False
    )  # --csv tables read too
    metrics = {
        "events": [{"t": 30.0, "uav": "fill", "kind": "mpc_halted", "detail": "follower_stop"}],
        "faults": {
            "listed": [
                {
                    "kind": "follower_stop",
                    "uav": "fill",
                    "t_s": 30.0,
                    "params": {"duration_s": "inf"},
                }
            ]
        },
    }
    (folder / "metrics.json").write_text(json.dumps(metrics))

    held = lighting_gate_from_run_folder(folder, mission, scene)
    assert [h.ooi for h in held] == ["statue", "painting"]
    statue, painting = held
    assert not statue.shot_lost
    assert statue.roles["key"].lit_fraction == 1.0 and statue.roles["fill"].lit_fraction == 1.0
    assert abs(statue.roles["fill"].angle_error_median_deg) < 1e-6
    assert painting.window_s == (30.0, 42.0)
    assert painting.roles["key"].lit_fraction == 1.0
    assert painting.roles["fill"].lit_fraction == 0.0  # halted at 30 s: flies no role
    assert painting.shot_lost and painting.explained
    assert "explained by fault follower_stop:fill@30 s" in painting.shot_lost_reason

    # The same flight fed from memory gives the same figures.
    recorder = GateRecorder(["key", "fill"])
    for t in range(len(time)):
        roles = ("key", "fill" if time[t] < 30.0 - 1e-9 else None)
        recorder.add(
            time[t],
            camera[t],
            [lights["key"][t], lights["fill"][t]],
            [target[t] - lights["key"][t], target[t] - lights["fill"][t]],
            None,
            roles,
        )
    world = ObstacleMap.from_model(load_mission_and_scene(DATA / "tiny_mission.toml")[2])
    memory = lighting_gate_for_mission(
        mission, scene, recorder.series(), world, faults=metrics["faults"]["listed"]
    )
    for a, b in zip(held, memory, strict=True):
        assert a.to_json() == b.to_json()


def test_a_segments_own_settle_time_opens_its_window_later():
    """A key off its place for the first 15 s (still flying there): lost with the gate's 10 s
    settle, lit when the mission says filming starts at 15 s (capped at half the segment)."""
    key = np.broadcast_to(place("key"), (len(TIME), 3)).copy()
    key[TIME < 15.0] = place("key", chi_deg=-45.0 + 40.0)
    flown = flight(key, place("fill"))
    world = ObstacleMap.from_obstacles([])
    (default,) = lighting_gate([segment()], flown, world, PHOTOMETRY)
    (settled,) = lighting_gate([segment(settle_s=15.0)], flown, world, PHOTOMETRY)
    (capped,) = lighting_gate([segment(settle_s=25.0)], flown, world, PHOTOMETRY)
    assert default.shot_lost and default.roles["key"].lit_fraction == pytest.approx(0.75, abs=0.01)
    assert not settled.shot_lost and settled.roles["key"].lit_fraction == 1.0
    assert capped.window_s == (15.0, 30.0)  # at most half of the segment is skipped
