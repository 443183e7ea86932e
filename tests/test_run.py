"""`lightcrew run` end to end: safety, outputs, video, Rerun, light scores, determinism.

One full ci_short flight with a small, short video and the Rerun recording is shared by the
output tests (module fixture; it is scored: three-point lighting on two OoIs); one full
raking.toml flight without video checks the side-light scores of the closed loop; the
determinism test flies ci_short's first 16 s (its first scoring instant is 15.4 s) twice.
"""

from __future__ import annotations

import json
import pickle

import imageio.v3 as iio
import numpy as np
import pandas as pd
import pytest
import rerun as rr

from lightcrew.cli import main
from lightcrew.evaluation.lighting_frames import scoring_times
from lightcrew.evaluation.metrics_json import without_wall_clock
from lightcrew.mission.loader import load_mission, load_mission_and_scene
from lightcrew.paths import scenes_dir
from lightcrew.run.config import RunConfig, VideoConfig
from lightcrew.run.results import to_json
from lightcrew.run.runner import MissionRun, run_mission
from lightcrew.sim.abort import AbortLimits, RunAbortError, check_finite, check_fly_away
from lightcrew.sim.render import RenderBackendError

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
RAKING = scenes_dir() / "mosaic_wall" / "missions" / "raking.toml"
THREE_POINT_FIELDS = (
    "key_fill_ratio",
    "exposure_mean",
    "clipped_pct",
    "uniformity_u0",
    "drone_in_frame_px",
)
VIDEO = VideoConfig(width=160, height=120, fps=1.0, max_frames=12)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    out = tmp_path_factory.mktemp("ci_short")
    result = run_mission(CI_SHORT, RunConfig(out_dir=out, video=VIDEO, rerun=True, progress=False))
    return result, out


@pytest.mark.slow
@pytest.mark.render
def test_ci_short_completes_without_collision_or_view_intrusion(flown):
    result, _ = flown
    m, flight = result.metrics, result.metrics.flight
    assert m.exit_status == "completed", m.exit_reason
    assert m.completed is True and m.sim_time_s == pytest.approx(m.planned_time_s)
    assert flight.collisions == 0
    assert flight.fov_intrusion_s == 0.0, flight.min_frustum_distance_m
    assert flight.min_clearance_m > 0.0 and flight.min_separation_m > 0.0
    assert m.mpc.failures == 0


@pytest.mark.slow
@pytest.mark.render
def test_every_output_exists_and_parses(flown):
    result, out = flown
    text = (out / "metrics.json").read_text()
    m = json.loads(text)
    # The typed metrics the run returns are what it wrote: same keys, order and values, and
    # they survive pickling (lightcrew check --workers sends them between processes).
    assert json.dumps(to_json(result.metrics), indent=2) + "\n" == text
    assert to_json(pickle.loads(pickle.dumps(result.metrics))) == m
    assert [entry["ooi"] for entry in m["lighting"]] == ["christ_statue", "pulpit"]
    for entry in m["lighting"]:
        assert set(entry["light_angle_error_deg"]) == {"key", "fill"}
        assert all(v is not None and v >= 0 for v in entry["light_distance_m"].values())
    for name in ("leader", "key", "fill"):
        table = pd.read_parquet(out / "trajectories" / f"{name}.parquet")
        assert len(table) == pytest.approx(m["sim_time_s"] * 10, abs=2)  # 10 Hz rows
        for column in ("t_s", "x_m", "vx_m_s", "sp_x", "gimbal_yaw_rad", "plan_x_8", "cost_total"):
            assert column in table and table[column].notna().any(), column
        assert np.all(np.diff(table["t_s"]) > 0)
    assert "cost_path" in pd.read_parquet(out / "trajectories" / "leader.parquet")
    assert "cost_formation" in pd.read_parquet(out / "trajectories" / "key.parquet")
    # The flight's numbers agree with the 10 Hz trajectory rows they come from.
    flight = result.metrics.flight
    tables = {
        n: pd.read_parquet(out / "trajectories" / f"{n}.parquet") for n in ("leader", "key", "fill")
    }
    for name, table in tables.items():
        assert flight.min_clearance_by_uav_m[name] == pytest.approx(
            table.clearance_m.min(), abs=1e-6
        )
    assert flight.min_clearance_m == min(flight.min_clearance_by_uav_m.values())
    for role in ("key", "fill"):
        view = tables[role].view_distance_m.min()
        assert flight.min_frustum_distance_m[role] == pytest.approx(view, abs=1e-6)
    leader = tables["leader"]
    mission = load_mission(CI_SHORT)
    expert = mission.path.position_at(leader.t_s.to_numpy())
    error = np.linalg.norm(leader[["x_m", "y_m", "z_m"]].to_numpy() - expert, axis=1)
    assert flight.tracking_rmse_m == pytest.approx(np.sqrt(np.mean(error**2)), abs=1e-6)
    assert 0.0 <= m["sim_time_s"] - leader.t_s.iloc[-1] <= 0.1 + 1e-9  # the last 10 Hz row
    steps = m["sim_time_s"] / mission.mpc.control_period_s
    assert result.metrics.mpc.steps == pytest.approx(steps, abs=1)
    for plot in ("plots/trajectories.png", "plots/cost.png"):
        image = iio.imread(out / plot)
        assert image.shape[0] > 200 and image.std() > 5  # a drawn figure, not blank


@pytest.mark.slow
@pytest.mark.render
def test_videos_decode_with_the_expected_frames_and_are_not_blank(flown):
    _, out = flown
    for name in ("preview.mp4", "overview.mp4"):
        frames = np.stack(list(iio.imiter(out / name)))
        assert frames.shape == (VIDEO.max_frames, VIDEO.height, VIDEO.width, 3), name
        assert frames.std() > 5.0 and frames.mean() > 3.0, name
        # The scene moves: consecutive frames differ.
        assert np.abs(np.diff(frames.astype(float), axis=0)).mean() > 0.1, name


@pytest.mark.slow
@pytest.mark.render
def test_rerun_file_loads_back_with_the_logged_entities(flown):
    _, out = flown
    entities = {
        str(chunk.entity_path) for chunk in rr.chunk.RrdReader(out / "recording.rrd").stream()
    }
    expected_entities = (
        "/world/uav/leader",
        "/world/trail/key",
        "/world/plan/fill",
        "/camera/image",
        "/metrics/separation_m",
        "/world/scene/wall_east_box",
    )
    for expected in expected_entities:
        assert expected in entities, sorted(entities)[:20]


def _non_blank_png(path) -> None:
    image = iio.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.std() > 5, path


@pytest.mark.slow
@pytest.mark.render
def test_ci_short_scores_three_point_lighting_with_sheets_and_a_plot(flown):
    _, out = flown
    m = json.loads((out / "metrics.json").read_text())
    assert m["lighting_scoring"]["enabled"] is True
    assert m["lighting_scoring"]["segments_scored"] == [0, 1]
    mission = load_mission(CI_SHORT)
    for index, (entry, segment) in enumerate(zip(m["lighting"], mission.segments, strict=True)):
        assert entry["segment"] == index and entry["technique"] == "three_point"
        assert entry["times_s"] == pytest.approx(list(scoring_times(segment)), abs=0.11)
        assert entry["ooi_in_frame_px"] > 500, entry  # the camera films its OoI
        for field in THREE_POINT_FIELDS:
            assert entry[field] is not None, (entry["ooi"], field)
        assert entry["key_fill_ratio"] > 0 and 0 < entry["exposure_mean"] <= 1
        assert 0 <= entry["clipped_pct"] <= 100 and 0 < entry["uniformity_u0"] <= 1
        assert entry["drone_in_frame_px"] == 0  # the check above: no follower in view
        assert entry["key_fill_ratio_requested"] == 2.0
        # The dimmer (controllers/light_dimmer.py) holds the ratio it meters on the OoI's mesh
        # faces;
        # the scored median over pixels differs by what the dimmer does not model (self-shadows,
        # per-vertex shading): 1 % measured, 10 % allowed (docs/lighting_scores.md).
        assert abs(entry["key_fill_ratio"] / 2.0 - 1.0) <= 0.10, entry["key_fill_ratio"]
        assert 0 <= entry["quality"] <= 1
        # The flight's 10 Hz geometry stays next to the scores of the same segment.
        assert set(entry["light_angle_error_deg"]) == {"key", "fill"}
        sheet = f"lighting/segment_{index:02d}_{entry['ooi']}.png"
        assert sheet in m["outputs"]
        _non_blank_png(out / sheet)
    assert "plots/lighting.png" in m["outputs"]
    _non_blank_png(out / "plots" / "lighting.png")
    assert set(m["lighting_dose_by_ooi"]) == {"christ_statue", "pulpit"}
    assert m["timing"]["lighting_s"] > 0
    assert m["timing"]["total_s"] >= m["wall_time_s"] + m["timing"]["lighting_s"] - 0.01


@pytest.fixture(scope="module")
def raked(tmp_path_factory):
    """raking.toml flown in full through the command line, without video (scored)."""
    out = tmp_path_factory.mktemp("raking")
    status = main(["run", str(RAKING), "--no-video", "--quiet", "--out", str(out)])
    return status, json.loads((out / "metrics.json").read_text()), out


@pytest.mark.slow
@pytest.mark.render
def test_raking_run_writes_side_light_scores_sheets_and_plot(raked):
    status, m, out = raked
    assert status == 0 and m["completed"], m["exit_reason"]
    assert [e["ooi"] for e in m["lighting"]] == ["mosaic", "plaster"]
    assert m["lighting_scoring"]["segments_scored"] == [0, 1]
    for entry in m["lighting"]:
        assert entry["technique"] == "side_light"
        relief = entry["relief"]
        assert set(relief) >= {"precision", "recall", "detected", "truth"}
        assert relief["truth"] > 0 and relief["detected"] >= 0 and 0 <= relief["recall"] <= 1
        assert entry["relief_frontal"]["truth"] == relief["truth"]
        assert 0.0 < entry["grazing_angle_deg"] < 90.0
        _non_blank_png(out / "lighting" / f"segment_{entry['segment']:02d}_{entry['ooi']}.png")
    _non_blank_png(out / "plots" / "lighting.png")
    assert m["lighting_dose_by_ooi"]["plaster"]["dose_limit_lux_h"] == 50.0


@pytest.mark.slow
@pytest.mark.render
def test_raking_flight_reveals_the_relief_at_a_grazing_angle(raked):
    """The closed-loop flight, not only its plan, meets issue 6: relief recall >= 0.9 with no
    false positive on the mosaic and the plaster, clearly lower under frontal light, the
    light grazing the target at 5-15 deg."""
    _, m, _ = raked
    for entry in m["lighting"]:
        relief = entry["relief"]
        assert relief["recall"] >= 0.9 and relief["precision"] == 1.0, (entry["ooi"], relief)
        assert entry["relief_frontal"]["recall"] <= relief["recall"] - 0.5, entry["ooi"]
    grazing = {entry["ooi"]: entry["grazing_angle_deg"] for entry in m["lighting"]}
    assert 5.0 <= grazing["mosaic"] <= 15.0
    assert 5.0 <= grazing["plaster"] <= 15.0


@pytest.mark.slow
@pytest.mark.render
def test_same_seed_gives_the_same_metrics_and_light_scores(tmp_path):
    runs = []
    for k in range(2):
        config = RunConfig(
            out_dir=tmp_path / f"run{k}", video=None, progress=False, plots=False, duration_s=16.0
        )
        runs.append(run_mission(CI_SHORT, config).metrics)
    first, second = (
        json.loads((tmp_path / f"run{k}" / "metrics.json").read_text()) for k in range(2)
    )
    assert without_wall_clock(first) == without_wall_clock(second)
    assert first["wall_time_s"] > 0 and first["sim_time_s"] == pytest.approx(16.0)
    # The first segment was scored (its instant is 15.4 s), the second not reached.
    assert first["lighting_scoring"]["segments_scored"] == [0]
    assert first["lighting"][0]["key_fill_ratio"] is not None
    assert "key_fill_ratio" not in first["lighting"][1]
    sheets = [(tmp_path / f"run{k}" / "lighting" / "segment_00_christ_statue.png") for k in (0, 1)]
    assert np.array_equal(iio.imread(sheets[0]), iio.imread(sheets[1]))
    a = pd.read_parquet(tmp_path / "run0" / "trajectories" / "key.parquet")
    b = pd.read_parquet(tmp_path / "run1" / "trajectories" / "key.parquet")
    pd.testing.assert_frame_equal(a, b)


@pytest.mark.slow
@pytest.mark.render
def test_ctrl_c_leaves_a_readable_partial_result(tmp_path):
    mission, scene, model = load_mission_and_scene(CI_SHORT)
    run = MissionRun(mission, scene, model, RunConfig(out_dir=tmp_path, video=None, progress=False))

    def press_ctrl_c(sim):
        if sim.time_s >= 1.5:
            raise KeyboardInterrupt

    run.sim.every(0.5, press_ctrl_c, "operator")
    result = run.run()
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert result.exit_status == m["exit_status"] == "interrupted"
    assert m["partial"] is True and m["completed"] is False
    assert m["sim_time_s"] == pytest.approx(1.5, abs=0.01)
    assert len(pd.read_parquet(tmp_path / "trajectories" / "leader.parquet")) >= 15


@pytest.mark.slow
def test_scoring_without_gl_fails_before_flying_and_no_scoring_flies(tmp_path, monkeypatch):
    mission, scene, model = load_mission_and_scene(CI_SHORT)
    monkeypatch.setenv("MUJOCO_GL", "disable")
    with pytest.raises(RenderBackendError, match="--no-scoring"):
        MissionRun(mission, scene, model, RunConfig(out_dir=tmp_path, video=None))
    assert main(["run", str(CI_SHORT), "--no-video", "--out", str(tmp_path / "no_gl")]) == 2
    assert not (tmp_path / "no_gl" / "metrics.json").exists()  # stopped before flying
    # Flight metrics only, still without GL: no renderer is made, even past a scoring instant.
    out = tmp_path / "flight_only"
    args = ["--no-video", "--no-scoring", "--quiet", "--duration", "16", "--out", str(out)]
    status = main(["run", str(CI_SHORT), *args])
    m = json.loads((out / "metrics.json").read_text())
    assert status == 0 and m["lighting_scoring"]["enabled"] is False
    assert "lighting_dose_by_ooi" not in m and "lighting_s" not in m["timing"]
    assert "key_fill_ratio" not in m["lighting"][0] and not (out / "lighting").exists()


def test_abort_checks_name_the_status():
    limits = AbortLimits()
    box = (np.zeros(3), np.full(3, 10.0))
    inside = np.array([[5.0, 5.0, 5.0]])
    check_fly_away(("leader",), inside, np.array([0.1]), *box, limits, 1.0)  # no abort
    with pytest.raises(RunAbortError) as outside:
        check_fly_away(
            ("leader",), np.array([[5.0, 12.0, 5.0]]), np.array([0.1]), *box, limits, 1.0
        )
    assert outside.value.status == "fly_away" and "left the interior" in outside.value.reason
    with pytest.raises(RunAbortError, match="from its setpoint"):
        check_fly_away(("leader",), inside, np.array([3.0]), *box, limits, 1.0)

    class State:
        qpos = np.array([0.0, np.nan])
        qvel = np.zeros(2)
        time = 2.0

    with pytest.raises(RunAbortError) as nan:
        check_finite(State())
    assert nan.value.status == "nan"
