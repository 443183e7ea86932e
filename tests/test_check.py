"""`lightcrew check`: the verdict of each run, the table, the exit status and bad input."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from lightcrew.cli import main
from lightcrew.commands.check import COLUMNS, format_table, verdict
from lightcrew.evaluation.gate_types import RoleHeld, SegmentHeld


def _metrics(
    completed=True, exit_status="completed", collisions=0, fov_intrusion_s=0.0, lighting_held=()
):
    """The fields of a RunMetrics the verdict reads."""
    flight = SimpleNamespace(collisions=collisions, fov_intrusion_s=fov_intrusion_s)
    return SimpleNamespace(
        completed=completed, exit_status=exit_status, flight=flight, lighting_held=lighting_held
    )


def _held(lost: bool, reason: str | None, explained: bool = False) -> SegmentHeld:
    role = RoleHeld("key", 0.2 if lost else 0.95, 30.0, 35.0, 6.0, 12.0 if lost else 0.0)
    return SegmentHeld(0, "statue", "three_point", {"key": role}, lost, reason, explained=explained)


def test_verdict_fails_on_collision_intrusion_or_abort():
    assert verdict(_metrics()) == "ok"
    assert verdict(_metrics(collisions=2)) == "collision"
    assert verdict(_metrics(fov_intrusion_s=0.1)) == "view intrusion"
    assert verdict(_metrics(completed=False, exit_status="timeout")) == "timeout"
    # An abort by collision is reported once, not twice.
    assert verdict(_metrics(completed=False, exit_status="collision", collisions=1)) == "collision"


def test_verdict_fails_on_a_lost_shot_unless_a_fault_explains_it_or_safety_only():
    lost = _held(True, "key: lit 20 % < 80 % (blocked 12.0 s, behind obstacle_pier)")
    explained = _held(
        True, "key: lit 20 % < 80 %, explained by fault follower_stop:key@10 s", explained=True
    )
    assert verdict(_metrics(lighting_held=(lost,))) == "shot lost"
    assert verdict(_metrics(lighting_held=(lost,)), safety_only=True) == "ok"
    assert verdict(_metrics(lighting_held=(explained,))) == "ok"
    assert verdict(_metrics(lighting_held=(_held(False, None),))) == "ok"


def test_table_has_one_aligned_row_per_run():
    middle = len(COLUMNS) - 4  # between mission, seed, status and the verdict
    rows = [
        ["ci_short", "0", "completed", *["1.0"] * middle, "ok"],
        ["tour", "1", "collision", *["22.5"] * middle, "collision"],
    ]
    lines = format_table(rows).splitlines()
    assert len(lines) == 3 and lines[0].split()[0] == COLUMNS[0]
    assert len({line.index("completed") if "completed" in line else None for line in lines}) >= 1
    assert lines[1].index("0") == lines[2].index("1")  # the seed column lines up


def test_check_rejects_bad_seeds(capsys):
    assert main(["check", "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err


@pytest.mark.slow
def test_check_exits_non_zero_when_a_run_does_not_complete(tmp_path, capsys):
    # A 10 ms wall-clock budget cannot fly ci_short: the run times out and check fails.
    from lightcrew.paths import scenes_dir

    mission = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    status = main(["check", str(mission), "--timeout", "0.01", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 1
    assert "timeout" in out and "FAILED" in out
    assert (tmp_path / "ci_short-seed0" / "metrics.json").is_file()


@pytest.mark.slow
def test_check_passes_a_clean_short_flight(tmp_path, capsys):
    from lightcrew.paths import scenes_dir

    mission = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    status = main(["check", str(mission), "--duration", "4", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 0, out
    assert "check: passed" in out
    row = next(line for line in out.splitlines() if line.startswith("ci_short  0"))
    assert row.split()[-1] == "ok"
    assert row.split()[COLUMNS.index("quality")] == "-"  # not scored by default
    metrics = json.loads((tmp_path / "ci_short-seed0" / "metrics.json").read_text())
    assert metrics["lighting_scoring"]["enabled"] is False


@pytest.mark.slow
@pytest.mark.render
def test_check_score_adds_the_light_quality_without_changing_the_verdict(tmp_path, capsys):
    from lightcrew.paths import scenes_dir

    mission = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    args = ["--duration", "16", "--score", "--out", str(tmp_path)]
    status = main(["check", str(mission), *args])
    out = capsys.readouterr().out
    assert status == 0, out
    metrics = json.loads((tmp_path / "ci_short-seed0" / "metrics.json").read_text())
    assert metrics["lighting_scoring"]["segments_scored"] == [0]
    row = next(line for line in out.splitlines() if line.startswith("ci_short  0"))
    quality = metrics["lighting"][0]["quality"]
    assert row.split()[COLUMNS.index("quality")] == f"{quality:.2f}"
    assert (tmp_path / "ci_short-seed0" / "lighting" / "segment_00_christ_statue.png").is_file()
