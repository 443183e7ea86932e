"""``lightcrew validate``: summary, exit status and JSON for valid and invalid missions."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.paths import default_mission, scenes_dir

DATA = Path(__file__).parent / "data"
BUNDLED = sorted(scenes_dir().glob("*/missions/*.toml"))


def bad_mission(tmp_path: Path) -> Path:
    """The tiny mission with an OoI the scene lacks."""
    text = (DATA / "tiny_mission.toml").read_text()
    text = text.replace('scene = "tiny_scene/scene.xml"', f'scene = "{DATA / "tiny_scene"}"')
    path = tmp_path / "bad.toml"
    path.write_text(text.replace('ooi = "statue"', 'ooi = "statu"'))
    return path


def test_saint_nicholas_tour_reports_6_oois_and_14_obstacles(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["validate", "--json", str(default_mission())]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is True
    assert result["oois"] == 6
    assert result["obstacles"] == 14
    assert result["errors"] == []
    assert result["scene"] == "saint_nicholas"
    # The tour is infeasible on purpose: its waypoints inside obstacles are warnings.
    assert any("inside obstacle_" in w for w in result["warnings"])
    assert result["path_duration_s"] == 240.0
    assert result["path_length_m"] > 10.0


def test_text_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", str(default_mission())]) == 0
    out = capsys.readouterr().out
    assert "scene: saint_nicholas" in out
    assert "objects of interest: 6" in out
    assert "obstacles: 14" in out
    assert "path: 20 waypoints" in out and "240 s" in out
    assert "segments: 6" in out
    assert out.rstrip().endswith("valid")


@pytest.mark.parametrize("mission", BUNDLED, ids=lambda p: str(p.relative_to(scenes_dir())))
def test_every_bundled_mission_is_valid(mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", "--json", str(mission)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is True and result["oois"] >= 1 and result["obstacles"] >= 4


def test_invalid_mission_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = bad_mission(tmp_path)
    assert cli.main(["validate", "--json", str(path)]) == 2
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is False
    assert result["oois"] == 0 and result["obstacles"] == 0 and result["warnings"] == []
    assert len(result["errors"]) == 1
    assert (
        "segment[0].ooi" in result["errors"][0] and "did you mean 'statue'" in result["errors"][0]
    )


def test_invalid_mission_exits_2_with_one_line_and_no_traceback(tmp_path: Path) -> None:
    path = bad_mission(tmp_path)
    result = subprocess.run(
        [sys.executable, "-m", "lightcrew.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"lightcrew validate: error: {path}: segment[0].ooi: ")
    assert "Fix: use one of: statue, painting" in lines[0]
    assert result.stdout == ""


def test_missing_file_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", "--json", str(tmp_path / "none.toml")]) == 2
    result = json.loads(capsys.readouterr().out)
    assert result["valid"] is False and "file not found" in result["errors"][0]
