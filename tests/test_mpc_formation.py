"""Formation geometry (§5): role sides and angles, light distance, gimbal aim."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lightcrew.controllers.formation import (
    ViewClearance,
    desired_light_position,
    desired_light_positions_along,
    gimbal_angles_to_target,
    light_distance_m,
    role_angle_rad,
    role_light_distance_m,
)
from lightcrew.controllers.view_pyramid import signed_distance
from lightcrew.photometry import illuminance_lux

CAMERA = np.array([0.0, 0.0, 1.5])
TARGET = np.array([4.0, 0.0, 2.0])  # the camera looks along +x; its right is −y


def _signed_angle_deg(camera, target, light):
    """Angle at the target from the camera direction to the light, + = camera's right."""
    a, b = (camera - target)[:2], (light - target)[:2]
    return math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b))


@pytest.mark.parametrize(
    ("role", "technique", "angle", "side_sign"),
    [("key", "three_point", -45, +1), ("fill", "three_point", 45, -1),
     ("key", "side_light", -90, +1), ("side", "side_light", -90, +1),
     ("fill", "side_light", 90, -1)],
)  # fmt: skip
def test_roles_sit_at_their_angle_on_the_documented_side(role, technique, angle, side_sign):
    light = desired_light_position(CAMERA, TARGET, role, technique, 2.0)
    assert np.linalg.norm(light - TARGET) == pytest.approx(2.0)
    assert light[2] == pytest.approx(TARGET[2])
    assert _signed_angle_deg(CAMERA, TARGET, light) == pytest.approx(angle)
    # Key on the camera's left (+y here), fill on its right (−y): the paper's fill on the right.
    assert np.sign(light[1]) == side_sign
    assert math.degrees(role_angle_rad(role, technique)) == pytest.approx(angle)


def test_back_light_is_behind_and_above_the_target():
    light = desired_light_position(CAMERA, TARGET, "back", "three_point", 2.0)
    assert light[0] > TARGET[0] and light[2] > TARGET[2] + 1.0
    assert np.linalg.norm(light - TARGET) == pytest.approx(2.0)


def test_unknown_role_or_technique_is_rejected():
    with pytest.raises(ValueError, match="technique"):
        role_angle_rad("key", "rembrandt")
    with pytest.raises(ValueError, match="role"):
        role_angle_rad("side", "three_point")


def test_light_distance_delivers_the_requested_illuminance_and_is_clipped():
    d = light_distance_m(2500.0, 300.0, 0.5, 10.0, incidence_cos=0.8)
    assert illuminance_lux(2500.0, d, 0.8) == pytest.approx(300.0)
    assert light_distance_m(2500.0, 300.0, 3.5, 10.0) == 3.5
    assert light_distance_m(2500.0, 1.0, 0.5, 4.0) == 4.0
    # Fill gets target/ratio -> farther; the incidence is the light's angle to the normal.
    normal = np.array([-1.0, 0.0, 0.0])
    key = role_light_distance_m(CAMERA, TARGET, normal, "key", "three_point", 2500, 300, 0.5, 10)
    fill = role_light_distance_m(CAMERA, TARGET, normal, "fill", "three_point", 2500, 300, 0.5, 10)
    assert key == pytest.approx(math.sqrt(2500 * math.cos(math.pi / 4) / 300))
    assert fill == pytest.approx(key * math.sqrt(2.0))
    # Raking light has grazing incidence: as close as the mission allows.
    side = role_light_distance_m(CAMERA, TARGET, normal, "side", "side_light", 2500, 300, 0.8, 10)
    assert side == 0.8


def test_vectorised_positions_match_the_single_point_form():
    cameras = np.array([[0.0, 0.0, 1.5], [1.0, -1.0, 1.0]])
    targets = np.array([[4.0, 0.0, 2.0], [4.0, 2.0, 2.5]])
    normals = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    chi = np.array([math.pi / 4, -math.pi / 2])  # fill (half the lux at ratio 2), side
    out = desired_light_positions_along(cameras, targets, normals, chi, np.zeros(2),
                                        np.array([150.0, 300.0]), np.full(2, 0.5),
                                        np.full(2, 10.0), 2500.0)  # fmt: skip
    for i, (role, technique) in enumerate([("fill", "three_point"), ("side", "side_light")]):
        d = role_light_distance_m(cameras[i], targets[i], normals[i], role, technique,
                                  2500, 300, 0.5, 10)  # fmt: skip
        expected = desired_light_position(cameras[i], targets[i], role, technique, d)
        np.testing.assert_allclose(out[i], expected, atol=1e-12)


def _places(view, lux=150.0, d_max=10.0, camera=CAMERA, target=TARGET):
    normal = np.array([[-1.0, 0.0, 0.0]])
    return desired_light_positions_along(
        camera[None], target[None], normal, np.array([-math.pi / 4]), np.zeros(1),
        np.array([lux]), np.full(1, 1.5), np.full(1, d_max), 2500.0, view=view,
    )[0]  # fmt: skip


def test_a_place_in_the_view_barrier_moves_out_along_its_bearing_until_clear():
    view = ViewClearance(math.radians(49.0), math.radians(41.0), clearance_m=1.9)
    plain, moved = _places(None), _places(view)
    look = TARGET - CAMERA
    yaw, pitch = math.atan2(look[1], look[0]), math.atan2(look[2], np.hypot(*look[:2]))
    clearance = [float(signed_distance(p, CAMERA, yaw, pitch, view.half_h_rad, view.half_v_rad))
                 for p in (plain, moved)]  # fmt: skip
    assert clearance[0] < 1.9  # the lux distance (3.4 m) sits in the barrier's reach ...
    assert clearance[1] == pytest.approx(1.9, abs=1e-9)  # ... the moved place just clears it
    # Same bearing from the target (the role angle holds), only farther.
    u0, u1 = (plain - TARGET) / np.linalg.norm(plain - TARGET), moved - TARGET
    np.testing.assert_allclose(u1 / np.linalg.norm(u1), u0, atol=1e-12)
    assert np.linalg.norm(moved - TARGET) > np.linalg.norm(plain - TARGET) + 0.5
    # Never past the segment's farthest distance; a place already clear is left alone.
    capped = _places(view, d_max=4.0)
    assert np.linalg.norm(capped - TARGET) == pytest.approx(4.0)
    near_camera = np.array([2.5, 0.0, 1.5])  # closer in: the lux place is behind its view
    np.testing.assert_allclose(
        _places(view, camera=near_camera), _places(None, camera=near_camera), atol=1e-12
    )


def test_gimbal_aims_at_the_target():
    yaw, pitch = gimbal_angles_to_target(CAMERA, TARGET)
    assert float(yaw) == pytest.approx(0.0)
    assert float(pitch) == pytest.approx(math.atan2(0.5, 4.0))
    yaw, pitch = gimbal_angles_to_target(np.array([[0, 0, 3.0]]), np.array([[0, -2, 1.0]]))
    assert yaw[0] == pytest.approx(-math.pi / 2) and pitch[0] == pytest.approx(-math.pi / 4)


def test_plan_pitch_tilts_at_the_gimbal_rate_bound_at_a_change_of_ooi():
    from lightcrew.controllers.formation_mpc import rate_limited
    from lightcrew.controllers.reference import MissionReference
    from tests.mpc_worlds import make_mpc, segment, state

    np.testing.assert_allclose(rate_limited(np.array([1.0, 1.0, -1.0]), 0.0, 0.4), [0.4, 0.8, 0.4])
    high, low = [50.0, 8.0, 9.0], [50.0, 8.0, -3.0]  # an OoI far above, then one far below
    reference = MissionReference(
        np.array([0.0, 20.0]),
        np.array([[46.0, 0.0, 3.0], [47.0, 0.0, 3.0]]),
        (segment(0.0, 4.0, high, [0, -1, 0]), segment(4.0, 40.0, low, [0, -1, 0])),
    )
    mpc = make_mpc(reference, roles=())
    states = {"leader": state(46.0, 0.0, 3.0, gimbal=math.pi / 2)}
    mpc.reset(0.0, states)
    bound = mpc.params.gimbal_rate_max_rad_s * mpc.params.step_s
    previous = None
    for step in range(16):
        plan = mpc.step(0.5 * step, states).plans["leader"]
        pitch = plan.gimbal_pitch_rad
        assert np.all(np.abs(np.diff(pitch)) <= bound + 1e-12)
        if previous is not None:  # continuous from one plan to the next
            assert abs(pitch[0] - previous[1]) <= bound + 1e-12
        previous = pitch
        states = {"leader": state(*plan.positions_m[0], plan.headings_rad[0],
                                  plan.gimbal_yaw_rad[0])}  # fmt: skip
    # It got there: aimed at the low OoI once the tilt is done.
    target = np.array(low) - plan.positions_m[-1]
    assert pitch[-1] == pytest.approx(math.atan2(target[2], math.hypot(*target[:2])), abs=1e-6)


def test_the_shot_holds_until_its_cut_when_asked():
    from lightcrew.controllers.reference import MissionReference
    from tests.mpc_worlds import segment

    first, second = [5.0, 0.0, 2.0], [0.0, 5.0, 2.0]
    reference = MissionReference(
        np.array([0.0, 20.0]),
        np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0]]),
        (segment(0.0, 10.0, first, [-1, 0, 0]), segment(10.0, 20.0, second, [0, -1, 0])),
    )
    times = 8.0 + 0.5 * np.arange(1, 9)  # a horizon reaching 2 s past the cut at 10 s
    assert list(reference.segment_indices(times)) == [0, 0, 0, 1, 1, 1, 1, 1]  # the paper's
    assert list(reference.segment_indices(times, now_s=8.0)) == [0] * 8  # held until the cut
    assert list(reference.segment_indices(times, now_s=10.0)) == [0, 0, 0, 1, 1, 1, 1, 1]
    np.testing.assert_allclose(reference.ooi_targets(times, now_s=8.0), [first] * 8)
