"""Flight metrics: pure reductions on arrays with known answers, and the exact MuJoCo probes."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pandas as pd
import pytest

from lightcrew.evaluation.flight_metrics import (
    FlightMetrics,
    MetricsSample,
    SegmentInfo,
    heading_rmse_deg,
    intrusion_time_s,
    signed_light_angle_rad,
    spot_illuminance_lux,
    tracking_rmse_m,
)
from lightcrew.evaluation.frustum import FrustumProbe
from lightcrew.evaluation.geom_probes import ContactMonitor, DistanceProbe
from lightcrew.evaluation.metrics_json import read_metrics, without_wall_clock, write_metrics
from lightcrew.sim.fleet import Fleet, UavSpec

HALF_H = math.radians(45.0)
HALF_V = math.atan(math.tan(HALF_H) * 0.75)


def test_tracking_and_heading_rmse_known_answers():
    actual = np.zeros((4, 3))
    desired = np.array([[3.0, 4.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    assert tracking_rmse_m(actual, desired) == pytest.approx(math.sqrt(25 / 4))
    # 179° and -179° are 2° apart, not 358°.
    assert heading_rmse_deg(np.radians([179.0, 10.0]), np.radians([-179.0, 10.0])) == pytest.approx(
        math.sqrt(4 / 2)
    )
    assert intrusion_time_s(np.array([True, False, True]), 0.1) == pytest.approx(0.2)


def test_light_angle_convention_matches_the_formation_roles():
    target = np.zeros(3)
    camera = np.array([0.0, -4.0, 0.0])  # camera south of the target, looking north
    # The fill (+45°) stands counter-clockwise from the camera direction seen from above.
    fill = 3.0 * np.array([math.sin(math.radians(45)), -math.cos(math.radians(45)), 0.0])
    key = fill * np.array([-1.0, 1.0, 1.0])
    assert math.degrees(signed_light_angle_rad(camera, target, fill)) == pytest.approx(45.0)
    assert math.degrees(signed_light_angle_rad(camera, target, key)) == pytest.approx(-45.0)


def test_spot_illuminance_inverse_square_incidence_and_cone():
    target, normal = np.zeros(3), np.array([0.0, 0.0, 1.0])
    above = np.array([0.0, 0.0, 2.0])
    down = np.array([0.0, 0.0, -1.0])
    on_axis = spot_illuminance_lux(above, down, target, normal, 1000.0, 9.0, math.radians(45))
    assert on_axis == pytest.approx(1000.0 / 4.0)
    # Aimed 30° away from the target: cos(30°)^9 of the on-axis value.
    tilted = np.array([math.sin(math.radians(30)), 0.0, -math.cos(math.radians(30))])
    off = spot_illuminance_lux(above, tilted, target, normal, 1000.0, 9.0, math.radians(45))
    assert off == pytest.approx(250.0 * math.cos(math.radians(30)) ** 9)
    outside = spot_illuminance_lux(
        above, np.array([1.0, 0, 0]), target, normal, 1000.0, 9.0, math.radians(45)
    )
    assert outside == 0.0
    behind = spot_illuminance_lux(-above, -down, target, normal, 1000.0, 9.0, math.radians(45))
    assert behind == 0.0  # lights the back of the surface


def _sample(t, frustum, segment=0, clearance=(2.0, 3.0)):
    return MetricsSample(
        time_s=t,
        clearance_m=np.array(clearance),
        separation_m=4.0,
        frustum_m=frustum,
        leader_m=np.zeros(3),
        expert_m=np.array([0.0, 0.0, 1.0]),
        camera_yaw_rad=0.0,
        desired_yaw_rad=0.0,
        fc_error_m=np.array([0.1, 0.2]),
        segment=segment,
        light_angle_rad={"key": math.radians(-40.0)},
        light_distance_m={"key": 3.0},
        illuminance_lux={"key": 100.0},
    )


def test_summary_counts_intrusions_and_per_segment_lighting():
    metrics = FlightMetrics(
        uav_names=("leader", "key"),
        follower_roles=("key",),
        sample_period_s=0.1,
        segments=(
            SegmentInfo("statue", "three_point", 0.0, 1.0, {"key": math.radians(-45.0)}),
            SegmentInfo("pulpit", "side_light", 1.0, 2.0, {"key": math.radians(-90.0)}),
        ),
    )
    for k, view in enumerate([1.0, -0.1, 0.0, 0.5]):
        metrics.add(_sample(0.1 * k, {"key": view}, clearance=(2.0 - 0.1 * k, 3.0)))
    summary = metrics.summary()
    assert summary.fov_intrusion_s == pytest.approx(0.2)  # -0.1 and 0.0 touch the view
    assert summary.min_clearance_m == pytest.approx(1.7)
    assert summary.min_clearance_by_uav_m == {"leader": pytest.approx(1.7), "key": 3.0}
    assert summary.tracking_rmse_m == pytest.approx(1.0)
    first, second = summary.lighting
    assert first.light_angle_error_deg["key"] == pytest.approx(5.0)
    assert first.followers_in_frame_px is None
    assert second.light_distance_m["key"] is None  # no sample in the second segment
    metrics.video_frame_period_s = 0.5
    metrics.add_frame(0.0, 0, 0)
    metrics.add_frame(0.5, 0, 12)
    metrics.add_frame(1.0, 0, 30)
    summary = metrics.summary()
    assert summary.fov_intrusion_video_s == pytest.approx(1.0)
    assert summary.fov_intrusion_s == pytest.approx(1.0)  # the larger of the two
    assert summary.lighting[0].followers_in_frame_px == 30


def test_tracking_error_leaves_out_a_uav_with_no_setpoint():
    """A light held by a fault has no setpoint (NaN): the figures are over the others."""
    metrics = FlightMetrics(
        uav_names=("leader", "key"),
        follower_roles=("key",),
        sample_period_s=0.1,
        segments=(SegmentInfo("statue", "three_point", 0.0, 1.0, {"key": math.radians(-45.0)}),),
    )
    metrics.add(_sample(0.0, {"key": 1.0}))
    held = _sample(0.1, {"key": 1.0})
    metrics.add(dataclasses.replace(held, fc_error_m=np.array([0.3, math.nan])))
    tracking = metrics.summary().fc_tracking_error_m
    assert tracking.max == pytest.approx(0.3)
    assert tracking.rmse == pytest.approx(math.sqrt((0.01 + 0.04 + 0.09) / 3), abs=1e-6)


@pytest.fixture(scope="module")
def fleet():
    return Fleet.build(
        [UavSpec("leader", "camera", (0.0, 0.0, 2.0)), UavSpec("key", "light", (4.0, 0.0, 2.0))]
    )


def _place(fleet, data, name, position):
    uav = fleet.uav(name)
    data.qpos[uav.qpos_adr : uav.qpos_adr + 3] = position
    mujoco.mj_forward(fleet.model, data)


def test_frustum_probe_sees_a_light_in_front_and_not_beside_or_behind(fleet):
    data = mujoco.MjData(fleet.model)
    fleet.reset(data)
    probe = FrustumProbe(fleet, fleet.uav("leader").camera_id, HALF_H, HALF_V)
    camera_x = float(data.cam_xpos[fleet.uav("leader").camera_id][0])
    _place(fleet, data, "key", (4.0, 0.0, 2.0))  # straight ahead (camera looks along +x)
    assert probe.distances(data)["key"] < -1.0
    # Beside the camera at 90°: 3 m from the 45° side plane's apex line is 3·cos(45°) from the
    # plane, less the hull's reach along the plane normal (a guard: 0.174·√2 + 0.14 m).
    _place(fleet, data, "key", (camera_x, 3.0, 2.0))
    reach = 0.174 * math.sqrt(2.0) + 0.14
    assert probe.distances(data)["key"] == pytest.approx(3.0 * math.cos(HALF_H) - reach, abs=0.01)
    _place(fleet, data, "key", (-3.0, 0.0, 2.0))  # behind
    assert probe.distances(data)["key"] > 2.0
    # Just inside the 45° edge, only the hull pokes in: still an intrusion.
    _place(fleet, data, "key", (4.0, 4.0 + 0.1, 2.0))
    assert probe.distances(data)["key"] <= 0.0


def test_distance_probe_and_contact_monitor_agree_with_the_geometry(fleet):
    data = mujoco.MjData(fleet.model)
    fleet.reset(data)
    probe = DistanceProbe(fleet)
    _place(fleet, data, "key", (1.5, 0.0, 2.0))
    separation = probe.separations(data)[0, 1]
    # Hulls (guards 0.174 + 0.14 m from the centre along the diagonals) leave ~0.9-1.0 m.
    assert 0.7 < separation < 1.2
    clearance = probe.clearances(data)
    # The only static geom is the floor: skids (capsule r 0.012 at -0.188 m) at z = 2.
    assert clearance[0] == pytest.approx(2.0 - 0.188 - 0.012, abs=2e-3)
    monitor = ContactMonitor(fleet)
    _place(fleet, data, "key", (0.3, 0.0, 2.0))  # overlapping hulls
    first = monitor.update(data)
    assert data.ncon > 0 and first and {first[0].uav} <= {"leader", "key"}
    assert monitor.update(data) == []  # a persisting contact counts once
    _place(fleet, data, "key", (4.0, 0.0, 2.0))
    monitor.update(data)
    _place(fleet, data, "key", (0.3, 0.0, 2.0))
    assert len(monitor.update(data)) >= 1 and len(monitor.events) >= 2


def test_metrics_json_is_atomic_validated_and_strips_wall_clock(tmp_path):
    with pytest.raises(ValueError, match="mission"):
        write_metrics(tmp_path / "metrics.json", {"seed": 0})
    assert not (tmp_path / "metrics.json").exists()
    document = {
        "mission": "m",
        "seed": 0,
        "exit_status": "completed",
        "completed": True,
        "sim_time_s": 1.0,
        "wall_time_s": 0.5,
        "realtime_factor": 2.0,
        "collisions": 0,
        "min_clearance_m": float("inf"),
        "min_separation_m": 1.0,
        "fov_intrusion_s": 0.0,
        "tracking_rmse_m": 0.1,
        "heading_rmse_deg": 1.0,
        "mpc": {"solve_ms_median": 1.0, "solve_ms_p95": 2.0, "step_ms_median": 1.5, "failures": 0},
        "lighting": [],
        "timing": {"mpc_s": 0.1},
    }
    path = write_metrics(tmp_path / "metrics.json", document)
    loaded = read_metrics(path)
    assert loaded["min_clearance_m"] is None  # inf is not JSON
    assert list(tmp_path.iterdir()) == [path]  # no temporary left behind
    stripped = without_wall_clock(loaded)
    assert "wall_time_s" not in stripped and "timing" not in stripped
    assert "solve_ms_median" not in stripped["mpc"] and stripped["mpc"]["failures"] == 0


def test_trajectory_tables_round_trip_through_pandas(tmp_path):
    from lightcrew.evaluation.trajectory_log import (
        TrajectoryLog,
        cost_columns,
        plan_columns,
        tracking_cost,
    )

    log = TrajectoryLog(("leader", "key"))
    plan = np.arange(24, dtype=float).reshape(8, 3)
    for k in range(3):
        row = {"t_s": 0.1 * k, "x_m": float(k), **plan_columns(plan, 0.0)}
        log.add("leader", {**row, **cost_columns({"path": 2.0, "team": 0.5}, "ok")})
        log.add("key", {**row, **cost_columns({"formation": 1.0}, "fallback_ipopt")})
    assert tracking_cost(log.rows["leader"][0]) == 2.0
    assert tracking_cost(log.rows["key"][0]) == 1.0
    for fmt, read in (("parquet", pd.read_parquet), ("csv", pd.read_csv)):
        paths = log.write(tmp_path / fmt, fmt)
        assert [p.name for p in paths] == [f"leader.{fmt}", f"key.{fmt}"]
        table = read(paths[0])
        assert list(table["x_m"]) == [0.0, 1.0, 2.0]
        assert table["plan_z_8"].iloc[0] == 23.0 and table["cost_total"].iloc[0] == 2.5
        assert read(paths[1])["solve_status"].iloc[0] == "fallback_ipopt"
    with pytest.raises(ValueError, match="format"):
        log.write(tmp_path, "xlsx")
