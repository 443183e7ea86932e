"""`lightcrew check` writes each run's folder as a transaction: a rerun replaces an earlier
check's run whole (never mixed), and a folder that is not an earlier run is refused before
anything flies."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lightcrew.cli import main
from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"


def _two_missions(tmp_path: Path) -> list[Path]:
    other = tmp_path / "ci_copy.toml"
    shutil.copy(CI_SHORT, other)
    return [CI_SHORT, other]


@pytest.mark.slow
def test_a_rerun_replaces_each_runs_folder_whole(tmp_path: Path, capsys) -> None:
    out = tmp_path / "check"
    earlier = out / "ci_short-seed0"
    (earlier / "lighting").mkdir(parents=True)
    (earlier / "metrics.json").write_text('{"seed": 0, "sim_time_s": 8.0}')
    (earlier / "lighting" / "old_sheet.png").write_bytes(b"an earlier check's file")
    missions = _two_missions(tmp_path)
    argv = ["check", *map(str, missions), "--duration", "1", "--out", str(out), "--safety-only"]
    assert main(argv) == 0, capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == ["ci_copy-seed0", "ci_short-seed0"]
    assert not (earlier / "lighting").exists()  # the earlier run's files are gone, all of them
    for folder in out.iterdir():
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["sim_time_s"] == pytest.approx(1.0)
        listed = {name.split("/")[0] for name in metrics["outputs"]}
        assert {p.name for p in folder.iterdir()} <= listed | {"report.html"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["check", "ci_copy.toml"]  # no lock


def test_a_folder_that_is_not_an_earlier_run_is_refused_before_flying(
    tmp_path: Path, capsys
) -> None:
    out = tmp_path / "check"
    (out / "ci_copy-seed0").mkdir(parents=True)
    (out / "ci_copy-seed0" / "notes.txt").write_text("mine")
    assert main(["check", *map(str, _two_missions(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds files that are not an earlier run" in err and "Fix: " in err
    assert sorted(p.name for p in out.iterdir()) == ["ci_copy-seed0"]  # nothing flown
