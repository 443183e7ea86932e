"""Documented ranges and size caps of mission files (lightcrew/mission/limits.py): every value
that could make a run explode is refused up front with one error naming the field and range."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from lightcrew.errors import MissionError
from lightcrew.mission.limits import MAX_FILE_BYTES, MAX_STRING_CHARS, MAX_WAYPOINTS
from lightcrew.mission.loader import load_mission
from tests.test_mission import TINY_MISSION, edited, write_mission


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("target_lux = 400.0", "target_lux = 1e308", "segment[0].target_lux"),
        ("hold_s = 2.0", "hold_s = 1e300", "hold_s"),
        ("t_s = 40.0", "t_s = 1e9", "path[5].t_s"),
        (
            'followers = ["key", "fill"]',
            'followers = ["key", "fill"]\nintensity_cd = 1e308',
            "formation.intensity_cd",
        ),
    ],
)
def test_a_value_outside_its_physical_range_is_refused(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    with pytest.raises(MissionError) as caught:
        load_mission(write_mission(tmp_path, edited(old, new)))
    message = str(caught.value)
    assert field in message
    assert "physical range" in message
    assert len(message) < 400  # no 300-digit numbers


def test_a_hold_past_the_longest_mission_is_refused(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match=r"hold_s.*3600 s a mission may last"):
        load_mission(write_mission(tmp_path, edited("hold_s = 2.0", "hold_s = 3590.0")))


def test_a_long_name_is_refused(tmp_path: Path) -> None:
    long_name = "x" * (MAX_STRING_CHARS + 1)
    with pytest.raises(MissionError, match=r"mission\.name.*characters long"):
        load_mission(write_mission(tmp_path, edited('name = "tiny"', f'name = "{long_name}"')))


def test_too_many_waypoints_are_refused(tmp_path: Path) -> None:
    blocks = "".join(
        f"[[path]]\nt_s = {0.1 * i:.1f}\nposition_m = [0.0, 0.0, 2.0]\n"
        for i in range(MAX_WAYPOINTS + 1)
    )
    head, _, rest = TINY_MISSION.partition("[[path]]")
    text = head + blocks + "[[segment]]" + rest.partition("[[segment]]")[2]
    started = time.perf_counter()
    with pytest.raises(MissionError, match=r"path.*blocks, above the"):
        load_mission(write_mission(tmp_path, text))
    assert time.perf_counter() - started < 30.0


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "mission.toml"
    os.mkfifo(fifo)
    with pytest.raises(MissionError, match="not a regular file"):
        load_mission(fifo)


def test_a_device_is_refused(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="not a regular file"):
        load_mission(Path("/dev/zero"))


def test_a_huge_file_is_refused_before_reading(tmp_path: Path) -> None:
    path = tmp_path / "mission.toml"
    with path.open("wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(MissionError, match="MB, above the"):
        load_mission(path)


def test_a_byte_order_mark_is_named(tmp_path: Path) -> None:
    path = write_mission(tmp_path, TINY_MISSION)
    path.write_text("\ufeff" + path.read_text(), encoding="utf-8")
    with pytest.raises(MissionError, match="byte-order mark"):
        load_mission(path)
