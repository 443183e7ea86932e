"""Planned follower starts (controllers/start_poses.py): every rule holds, or a clear refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lightcrew.controllers.start_poses import (
    NoStartPositionError,
    StartCamera,
    plan_start_positions,
)
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.controllers.view_pyramid import signed_distance as view_distance

HALF_H, HALF_V = half_angles_rad()
CAMERA = StartCamera(np.array([0.0, 0.0, 2.0]), 0.0, 0.0, HALF_H, HALF_V)
LO, HI = np.array([-10.0, -10.0, 0.5]), np.array([10.0, 10.0, 6.0])


def _free(points: np.ndarray) -> np.ndarray:
    return np.full(len(points), 100.0)


def test_open_room_starts_behind_the_camera_on_each_roles_side() -> None:
    starts = plan_start_positions(CAMERA, ("key", "fill"), (-1.0, 1.0), 2.0, _free, LO, HI)
    assert starts[0][1] < 0 < starts[1][1]  # key on the camera's right, fill on its left
    assert np.all(starts[:, 0] < 0)  # behind the camera
    assert np.linalg.norm(starts[0] - starts[1]) >= 2.0
    assert np.all(view_distance(starts, CAMERA.position_m, 0.0, 0.0, HALF_H, HALF_V) > 0)


def test_a_wall_behind_the_camera_moves_the_starts_but_keeps_every_rule() -> None:
    def wall_behind(points: np.ndarray) -> np.ndarray:
        return points[:, 0] + 1.0  # a wall at x = -1 m: nothing behind it is free

    starts = plan_start_positions(CAMERA, ("key", "fill"), (-1.0, 1.0), 1.0, wall_behind, LO, HI)
    assert np.all(wall_behind(starts) >= 1.0)
    assert np.all(view_distance(starts, CAMERA.position_m, 0.0, 0.0, HALF_H, HALF_V) > 0)


def test_a_boxed_in_camera_is_refused_naming_the_follower() -> None:
    def boxed(points: np.ndarray) -> np.ndarray:
        return 0.5 - np.linalg.norm(points - CAMERA.position_m, axis=1)  # walls 0.5 m around

    with pytest.raises(NoStartPositionError, match=r"'key'.*from obstacles") as caught:
        plan_start_positions(CAMERA, ("key",), (-1.0,), 1.0, boxed, LO, HI)
    assert caught.value.follower == "key"


def test_the_result_is_deterministic() -> None:
    camera = StartCamera(np.array([1.0, 2.0, 3.0]), math.radians(30), -0.2, HALF_H, HALF_V)
    first = plan_start_positions(camera, ("key", "fill"), (-1.0, 1.0), 1.5, _free, LO, HI)
    again = plan_start_positions(camera, ("key", "fill"), (-1.0, 1.0), 1.5, _free, LO, HI)
    assert np.array_equal(first, again)


def test_a_mission_whose_lights_cannot_start_is_refused_at_validate(tmp_path) -> None:
    from lightcrew.errors import MissionError
    from lightcrew.mission.loader import load_mission
    from tests.test_mission import TINY_MISSION, write_mission

    text = TINY_MISSION.replace(
        'followers = ["key", "fill"]',
        'followers = ["key", "fill"]\n\n[limits]\nr_a_m = 3.0\nr_s_m = 6.0\n',
    )
    with pytest.raises(MissionError, match=r"path\[0\]\.position_m.*key light has nowhere"):
        load_mission(write_mission(tmp_path, text))
