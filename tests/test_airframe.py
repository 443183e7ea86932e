"""The x500-class airframe files: physics constants, rotor layout, payloads, hover keyframe."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from lightcrew.paths import quadrotor_xml
from lightcrew.photometry import (
    DEFAULT_CUTOFF_DEG,
    DEFAULT_EXPONENT,
    DEFAULT_INTENSITY_CD,
    diffuse_from_candela,
)

VARIANTS = ("camera", "light")


def load(variant: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(quadrotor_xml(variant)))


def name(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i)


@pytest.mark.parametrize("variant", VARIANTS)
def test_robot_only_free_body_and_mass(variant: str) -> None:
    model = load(variant)
    assert model.njnt == 3 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert [name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)] == [
        "world",
        "base",
        "gimbal_yaw",
        "gimbal_pitch",
    ]
    assert not any(model.geom_bodyid == 0), "the robot file must not hold scene geometry"
    base = 1
    # x500: 2.0 kg + 4 x 0.016 kg rotors; gimbal and payload 0.2 kg.
    assert model.body_mass[base] == pytest.approx(2.064)
    assert model.body_subtreemass[base] == pytest.approx(2.264)
    assert model.body_inertia[base] == pytest.approx([0.02167, 0.02167, 0.04])
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    com = data.subtree_com[base] - data.xpos[base]
    assert abs(com[0]) < 1e-6 and abs(com[1]) < 1e-6, "the UAV must balance on its thrust axis"


@pytest.mark.parametrize("variant", VARIANTS)
def test_rotors_thrust_sites_yaw_gear_diagonal_spin_lag_saturation(variant: str) -> None:
    model = load(variant)
    motors = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{i}") for i in range(1, 5)
    ]
    assert motors == [0, 1, 2, 3]
    sites = [model.actuator_trnid[m, 0] for m in motors]
    assert all(model.actuator_trntype[m] == mujoco.mjtTrn.mjTRN_SITE for m in motors)
    positions = np.array([model.site_pos[s] for s in sites])
    # PX4 quad-X: 1 front-right, 2 rear-left, 3 front-left, 4 rear-right, 0.174 m from the axes.
    assert np.sign(positions[:, :2]).tolist() == [[1, -1], [-1, 1], [1, 1], [-1, -1]]
    assert np.abs(positions[:, :2]) == pytest.approx(0.174)
    gear = model.actuator_gear[motors]
    assert gear[:, [0, 1, 3, 4]] == pytest.approx(0)
    assert gear[:, 2] == pytest.approx(1)
    k = gear[:, 5]
    assert np.abs(k) == pytest.approx(0.016)
    # Equal-spin rotors are diagonal: 1 and 2 (CCW, reaction torque -z), 3 and 4 (CW).
    assert k[0] == k[1] < 0 < k[2] == k[3]
    assert positions[0, :2] == pytest.approx(-positions[1, :2])
    assert positions[2, :2] == pytest.approx(-positions[3, :2])
    assert (model.actuator_dyntype[motors] == mujoco.mjtDyn.mjDYN_FILTEREXACT).all()
    assert model.actuator_dynprm[motors, 0] == pytest.approx(0.02)
    assert model.actuator_ctrlrange[motors] == pytest.approx(np.tile([0.0, 8.55], (4, 1)))
    assert model.actuator_ctrllimited[motors].all()


def test_motor_lag_is_first_order() -> None:
    model = load("camera")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.act[:] = 0.0
    data.ctrl[:4] = 8.0
    tau = model.actuator_dynprm[0, 0]
    for _ in range(round(tau / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.act[0] == pytest.approx(8.0 * (1 - math.exp(-1)), rel=1e-3)


@pytest.mark.parametrize("variant", VARIANTS)
def test_collision_and_visual_geoms_are_separate(variant: str) -> None:
    model = load(variant)
    collision = [g for g in range(model.ngeom) if model.geom_group[g] == 3]
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == 2]
    assert len(collision) + len(visual) == model.ngeom
    names = {name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in collision}
    assert {
        "hub_collision",
        "skid_left_collision",
        "skid_right_collision",
        "payload_collision",
    } <= names
    assert {f"guard{i}_collision" for i in range(1, 5)} <= names
    assert all(model.geom_contype[g] and model.geom_conaffinity[g] for g in collision)
    assert not any(model.geom_contype[g] or model.geom_conaffinity[g] for g in visual)
    # A light UAV's hull sits in its own spotlight's cone: no UAV geom casts a shadow.
    assert not any(model.geom_castshadow[g] for g in range(model.ngeom))


def test_camera_payload_field_of_view() -> None:
    model = load("camera")
    assert model.ncam == 1 and model.nlight == 0
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "camera")
    assert model.cam_bodyid[cam] == mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_BODY, "gimbal_pitch"
    )
    horizontal = 2 * math.atan(math.tan(math.radians(model.cam_fovy[cam]) / 2) * 4 / 3)
    assert math.degrees(horizontal) == pytest.approx(90.0, abs=1e-3)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    optical_axis = -data.cam_xmat[cam].reshape(3, 3)[:, 2]
    image_up = data.cam_xmat[cam].reshape(3, 3)[:, 1]
    assert optical_axis == pytest.approx([1, 0, 0], abs=1e-9)
    assert image_up == pytest.approx([0, 0, 1], abs=1e-9)


def test_light_payload_spotlight_photometry() -> None:
    model = load("light")
    assert model.nlight == 1 and model.ncam == 0
    light = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_LIGHT, "spot")
    assert model.light_type[light] == mujoco.mjtLightType.mjLIGHT_SPOT
    assert model.light_attenuation[light] == pytest.approx([0, 0, 1])
    assert model.light_cutoff[light] == pytest.approx(DEFAULT_CUTOFF_DEG)
    assert model.light_exponent[light] == pytest.approx(DEFAULT_EXPONENT)
    assert model.light_diffuse[light] == pytest.approx(
        [diffuse_from_candela(DEFAULT_INTENSITY_CD)] * 3, rel=1e-5
    )
    assert model.light_castshadow[light]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.light_xdir[light] == pytest.approx([1, 0, 0], abs=1e-9)
    # The light sits outside its lamp's geometry (ahead of the front face).
    face = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "lamp_face")
    assert data.light_xpos[light][0] > data.geom_xpos[face][0] + model.geom_size[face][1]


@pytest.mark.parametrize("variant", VARIANTS)
def test_gimbal_joints_and_servos(variant: str) -> None:
    model = load(variant)
    yaw = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "gimbal_yaw")
    pitch = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "gimbal_pitch")
    assert model.jnt_axis[yaw] == pytest.approx([0, 0, 1])
    assert model.jnt_axis[pitch] == pytest.approx([0, -1, 0])  # positive raises the axis
    assert not model.jnt_limited[yaw]
    assert model.jnt_range[pitch] == pytest.approx([-math.pi / 2, math.pi / 4], abs=1e-4)
    servos = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
        for n in ("gimbal_yaw", "gimbal_pitch")
    ]
    assert servos == [4, 5]
    assert [model.actuator_trnid[s, 0] for s in servos] == [yaw, pitch]
    assert (model.actuator_biasprm[servos, 2] < 0).all(), "servos need damping"


@pytest.mark.parametrize("variant", VARIANTS)
def test_hover_keyframe_hovers(variant: str) -> None:
    model = load(variant)
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "hover")
    mujoco.mj_resetDataKeyframe(model, data, key)
    weight = model.body_subtreemass[1] * -model.opt.gravity[2]
    assert data.ctrl[:4].sum() == pytest.approx(weight, rel=1e-5)
    assert data.act[:4] == pytest.approx(data.ctrl[:4])
    start = data.qpos[:3].copy()
    for _ in range(500):  # 1 s open loop at constant hover thrust
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qpos[:3] - start) < 1e-3
    assert np.linalg.norm(data.qvel[3:6]) < 1e-3
    assert not any(w.number for w in data.warning)
