"""The outputs estimated before flying (lightcrew.run.output_size) and the free-space check of
``--out`` built on it (issue 17): too little space is exit 2 before anything flies, naming the
estimate and the free space."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.evaluation.video import VideoConfig
from lightcrew.mission.loader import load_mission
from lightcrew.paths import scenes_dir
from lightcrew.run.config import RunConfig
from lightcrew.run.output_size import estimate_outputs

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"


@pytest.fixture(scope="module")
def mission():
    return load_mission(CI_SHORT)


def _config(**changes) -> RunConfig:
    return RunConfig(out_dir=Path("unused"), scoring=False, **changes)


def test_the_estimate_grows_with_the_time_flown(mission) -> None:
    short = estimate_outputs(_config(duration_s=10.0), mission)
    long = estimate_outputs(_config(duration_s=40.0), mission)
    assert 3.0 < long.videos_bytes / short.videos_bytes < 4.0  # frames: 401 vs 101
    assert long.tables_bytes > 2.0 * short.tables_bytes
    whole = estimate_outputs(_config(duration_s=1e3), mission)  # capped at the mission's end
    assert whole == estimate_outputs(_config(), mission)


def test_the_estimate_grows_with_the_uav_count(mission) -> None:
    three = estimate_outputs(_config(video=None), mission)
    crew = replace(mission.formation, followers=("key", "fill", "back", "side"))
    five = estimate_outputs(_config(video=None), replace(mission, formation=crew))
    assert five.tables_bytes == pytest.approx(three.tables_bytes * 5 / 3)


def test_the_videos_follow_frame_size_count_and_the_overview(mission) -> None:
    base = estimate_outputs(_config(video=VideoConfig(640, 480)), mission).videos_bytes
    large = estimate_outputs(_config(video=VideoConfig(1280, 960)), mission).videos_bytes
    alone = estimate_outputs(_config(video=VideoConfig(overview=False)), mission).videos_bytes
    capped = estimate_outputs(_config(video=VideoConfig(max_frames=10)), mission).videos_bytes
    assert large == 4 * base and alone * 2 == base
    assert capped == base * 10 // 501  # 50 s at 10 fps: 501 frames
    assert estimate_outputs(_config(video=None), mission).videos_bytes == 0


def test_csv_rerun_and_scoring_add_their_share(mission) -> None:
    parquet = estimate_outputs(_config(video=None), mission)
    csv = estimate_outputs(_config(video=None, trajectory_format="csv"), mission)
    rerun = estimate_outputs(_config(rerun=True), mission)
    scored = estimate_outputs(replace(_config(video=None), scoring=True), mission)
    assert csv.tables_bytes > 3 * parquet.tables_bytes
    assert rerun.rerun_bytes > 500 * 640 * 480  # raw camera frames
    assert scored.other_bytes > parquet.other_bytes
    assert "Rerun recording" in rerun.describe() and "videos" in rerun.describe()
    assert "videos" not in parquet.describe()


def test_too_little_space_is_refused_before_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    usage = shutil.disk_usage(tmp_path)
    small = usage._replace(free=5_000_000)
    monkeypatch.setattr("lightcrew.run.out_dir.shutil.disk_usage", lambda path: small)
    out = tmp_path / "run"
    argv = ["run", str(CI_SHORT), "--out", str(out), "--no-scoring", "--quiet"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"--out: '{out}' has 5 MB free, and this run needs about " in err
    assert "its outputs estimated at" in err and "videos" in err and "x1.5 margin" in err
    assert "--no-video" in err  # the fix
    assert not out.exists() and not list(tmp_path.glob(".run.*"))  # nothing flown or left


@pytest.mark.slow
def test_the_estimate_bounds_a_real_run_from_above(tmp_path: Path, mission) -> None:
    out = tmp_path / "run"
    argv = ["run", str(CI_SHORT), "--out", str(out), "--no-video", "--no-scoring", "--quiet"]
    assert cli.main([*argv, "--duration", "5"]) == 0
    written = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    expected = estimate_outputs(_config(video=None, duration_s=5.0), mission)
    assert written < expected.total_bytes < 20 * written
    tables = sum(p.stat().st_size for p in (out / "trajectories").iterdir())
    assert tables < expected.tables_bytes < 5 * tables


@pytest.mark.parametrize("command", ["check", "batch"])
def test_check_and_batch_refuse_too_little_space_before_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys, command: str
) -> None:
    small = shutil.disk_usage(tmp_path)._replace(free=100_000)
    monkeypatch.setattr("lightcrew.run.out_dir.shutil.disk_usage", lambda path: small)
    out = tmp_path / "out"
    if command == "check":  # two runs of ci_short
        argv = ["check", str(CI_SHORT), "--seeds", "2"]
    else:  # the smoke batch: four runs
        argv = ["batch", str(scenes_dir() / "batches" / "smoke.toml"), "--quiet"]
    assert cli.main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--out: '{out}' has 0 MB free, and this run needs about " in err
    assert "its outputs estimated at" in err and "tables" in err
    assert not list(out.rglob("metrics.json"))  # nothing flown
