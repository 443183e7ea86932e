"""Fleet composition (attach N airframes into a scene, ids resolved once) and the loop owner."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from lightcrew.photometry import DEFAULT_INTENSITY_CD, diffuse_from_candela
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.fleet import ACTUATOR_NAMES, Fleet, UavSpec, empty_scene
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Rates, Simulation
from lightcrew.sim.scene import load_scene
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

SPECS = (
    UavSpec("leader", "camera", (0.0, 0.0, 2.0)),
    UavSpec("key", "light", (3.0, 0.0, 2.0), yaw_rad=1.0, light_intensity_cd=1200.0),
    UavSpec("fill", "light", (-3.0, 1.0, 2.5)),
)

SCENE_XML = """
<mujoco model="test_church">
  <option timestep="0.01" integrator="RK4"/>
  <visual><headlight active="0"/></visual>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1"/>
    <body name="obstacle_pillar" pos="0 5 2">
      <geom class="collision" type="cylinder" size="0.5 2"/>
    </body>
  </worldbody>
  <default><default class="collision"><geom group="3"/></default></default>
  <keyframe><key name="scene_key" qpos=""/></keyframe>
</mujoco>
"""


@pytest.fixture(scope="module")
def fleet() -> Fleet:
    return Fleet.build(SPECS)


def test_prefixed_names_and_resolved_ids(fleet: Fleet) -> None:
    model = fleet.model
    assert [u.name for u in fleet.uavs] == ["leader", "key", "fill"]
    for u in fleet.uavs:
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, u.body_id) == f"{u.name}/base"
        assert model.jnt_type[model.body_jntadr[u.body_id]] == mujoco.mjtJoint.mjJNT_FREE
        names = [
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, u.actuator_adr + i)
            for i in range(6)
        ]
        assert names == [f"{u.name}/{n}" for n in ACTUATOR_NAMES]
        assert all(
            model.geom_bodyid[g] in (u.body_id, u.body_id + 1, u.body_id + 2) for g in u.geom_ids
        )
        assert len(u.collision_geom_ids) == 8
        assert (
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, u.payload_body_id)
            == f"{u.name}/gimbal_pitch"
        )
    assert fleet.uav("leader").camera_id is not None and fleet.uav("leader").light_id is None
    assert fleet.uav("key").light_id is not None and fleet.uav("key").camera_id is None
    assert len({u.qpos_adr for u in fleet.uavs}) == 3
    assert fleet.actuator_slice == slice(0, 18)
    with pytest.raises(KeyError, match="leader"):
        fleet.uav("nobody")


def test_default_scene_is_the_bundled_empty_hall(fleet: Fleet) -> None:
    info, scene = load_scene("empty")
    assert info.path == empty_scene().resolve()
    assert not info.walls and not info.obstacles and not info.oois
    assert fleet.model.ngeom == scene.ngeom + sum(len(u.geom_ids) for u in fleet.uavs)
    assert mujoco.mj_name2id(fleet.model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0


def test_start_pose_lights_and_physics_settings(fleet: Fleet) -> None:
    model = fleet.model
    data = fleet.data
    fleet.reset()
    for u in fleet.uavs:
        assert data.xpos[u.body_id] == pytest.approx(u.spec.position_m)
        yaw = math.atan2(data.xmat[u.body_id][3], data.xmat[u.body_id][0])
        assert yaw == pytest.approx(u.spec.yaw_rad)
    key, fill = fleet.uav("key"), fleet.uav("fill")
    assert model.light_diffuse[key.light_id] == pytest.approx([diffuse_from_candela(1200.0)] * 3)
    assert model.light_diffuse[fill.light_id] == pytest.approx(
        [diffuse_from_candela(DEFAULT_INTENSITY_CD)] * 3
    )
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nkey == 0, "the airframe's and the scene's keyframes do not fit the fleet"
    assert data.ncon == 0


def test_the_fleet_writes_optics_lights_thrust_and_forces() -> None:
    """After the build every write to the model goes through the fleet (its own fleet here: the
    module fixture stays untouched)."""
    fleet = Fleet.build(SPECS)
    model, key, fill = fleet.model, fleet.uav("key"), fleet.uav("fill")
    fleet.set_optics(30.0, 12.0, 50.0)
    assert model.light_cutoff[[key.light_id, fill.light_id]] == pytest.approx([30.0, 30.0])
    assert model.light_exponent[[key.light_id, fill.light_id]] == pytest.approx([12.0, 12.0])
    assert model.cam_fovy[fleet.uav("leader").camera_id] == pytest.approx(50.0)
    # Intensities in candela; the specular scales with the share of each light's maximum.
    specular = model.light_specular[fill.light_id].copy()
    half = 0.5 * DEFAULT_INTENSITY_CD  # the fill's maximum is the default
    fleet.lights.set_intensity_cd([fill.light_id, key.light_id], np.array([half, 600.0]))
    assert fleet.lights.intensity_cd(fill.light_id) == pytest.approx(half)
    assert fleet.lights.intensity_cd(key.light_id) == pytest.approx(600.0)
    assert model.light_specular[fill.light_id] == pytest.approx(specular * 0.5)
    gain = model.actuator_gainprm[key.actuator_adr + 1, 0]
    fleet.scale_rotor_thrust("key", 2, 0.7)
    assert model.actuator_gainprm[key.actuator_adr + 1, 0] == pytest.approx(0.7 * gain)
    with pytest.raises(ValueError, match="motor"):
        fleet.scale_rotor_thrust("key", 5, 0.7)
    force = np.array([0.0, 4.0, 0.0])
    fleet.add_force("fill", force)
    assert fleet.data.xfrc_applied[fill.body_id, :3] == pytest.approx(force)
    fleet.add_force("fill", -force)
    assert not fleet.data.xfrc_applied.any()


def test_airframe_constants_from_the_model(fleet: Fleet) -> None:
    a = fleet.uav("leader").airframe
    assert a.mass_kg == pytest.approx(2.264)
    assert a.rotor_thrust_max_n == pytest.approx(8.55)
    assert a.motor_time_constant_s == pytest.approx(0.02)
    assert a.hover_thrust == pytest.approx(2.264 * 9.81 / 34.2)
    # Composite inertia about the centre of mass: the hull's plus the gimbal's.
    assert a.inertia_kg_m2[0] == pytest.approx(0.0233, abs=5e-4)
    assert a.inertia_kg_m2[2] == pytest.approx(0.0433, abs=5e-4)
    effectiveness = np.linalg.inv(np.array(a.mixer))
    assert effectiveness[0] == pytest.approx([1, 1, 1, 1])
    assert effectiveness[3] == pytest.approx([-0.016, -0.016, 0.016, 0.016])
    for other in fleet.uavs[1:]:
        assert other.airframe.mass_kg == pytest.approx(a.mass_kg)


def test_scene_file_keeps_its_elements(tmp_path) -> None:
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE_XML)
    fleet = Fleet.build(SPECS[:2], scene=scene)
    model = fleet.model
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "obstacle_pillar") > 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    # The fleet's physics rate and integrator win over the scene's.
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nkey == 0
    with pytest.raises(FileNotFoundError):
        Fleet.build(SPECS, scene=tmp_path / "missing.xml")


def test_bad_fleets_are_refused() -> None:
    with pytest.raises(ValueError, match="unique"):
        Fleet.build([UavSpec("a", "camera"), UavSpec("a", "light")])
    with pytest.raises(ValueError, match="at least one"):
        Fleet.build([])
    with pytest.raises(ValueError, match="identifier"):
        UavSpec("a/b", "camera")
    with pytest.raises(ValueError, match="variant"):
        UavSpec("a", "sensor")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="position_m"):
        UavSpec("a", "camera", (0.0, math.nan, 1.0))


def test_seven_uavs_stay_stable_under_noisy_commands() -> None:
    """The Menagerie check: 1 s of random rotor commands around hover, no MuJoCo warning."""
    specs = [
        UavSpec(f"u{i}", "camera" if i == 0 else "light", (3.0 * i, 0.0, 3.0)) for i in range(7)
    ]
    fleet = Fleet.build(specs)
    data = mujoco.MjData(fleet.model)
    fleet.reset(data)
    rng = np.random.default_rng(0)
    hover = fleet.uavs[0].airframe.hover_thrust * 8.55
    for _ in range(500):
        for u in fleet.uavs:
            data.ctrl[u.actuator_adr : u.actuator_adr + 4] = hover + rng.normal(0, 0.2, 4)
            data.ctrl[u.actuator_adr + 4 : u.actuator_adr + 6] = rng.normal(0, 0.5, 2)
        mujoco.mj_step(fleet.model, data)
    assert np.isfinite(data.qpos).all()
    assert not any(w.number for w in data.warning)


# ------------------------------------------------------------------------------- the loop owner


def test_rates_must_be_integer_multiples() -> None:
    Rates(500, 500, 100)
    Rates(1000, 250, 50)
    with pytest.raises(ValueError, match="not an integer"):
        Rates(500, 300, 100)
    with pytest.raises(ValueError, match="not an integer"):
        Rates(500, 500, 120)
    with pytest.raises(ValueError, match="> 0"):
        Rates(500, 500, 0)


def test_simulation_validates_its_inputs(fleet: Fleet) -> None:
    with pytest.raises(ValueError, match="timestep"):
        Simulation(fleet, Rates(1000, 500, 100))
    with pytest.raises(ValueError, match="unknown UAVs"):
        Simulation(fleet, fc_params={"ghost": FlightControllerParams()})
    sim = Simulation(fleet)
    with pytest.raises(ValueError, match="not an integer"):
        sim.every(0.003, lambda s: None, "odd")
    with pytest.raises(ValueError, match="> 0"):
        sim.every(0.0, lambda s: None)


def test_loops_run_at_their_declared_rates() -> None:
    fleet = Fleet.build(SPECS[:1])
    sim = Simulation(fleet, Rates(500, 250, 50))
    sim.reset()
    fc = sim.controllers[0]
    calls = {"outer": 0, "inner": 0}
    outer, inner = fc._outer, fc._inner  # count the controller's own loop calls

    def count_outer(state):
        calls["outer"] += 1
        return outer(state)

    def count_inner(state):
        calls["inner"] += 1
        return inner(state)

    fc._outer, fc._inner = count_outer, count_inner
    ticks = []
    sim.every(0.1, lambda s: ticks.append(s.tick), "10 Hz")
    sim.run(1.0)
    assert sim.tick == 500 and sim.time_s == pytest.approx(1.0)
    assert calls == {"outer": 50, "inner": 250}
    assert ticks == list(range(0, 500, 50))


def test_stream_setpoints_hook_runs_at_the_outer_rate() -> None:
    sim = Simulation(Fleet.build(SPECS))
    sim.reset()
    sim.step(3)  # the hook must still line up with the outer loop
    calls = []

    def source(name: str, time_s: float):
        calls.append((name, round(time_s, 6)))
        if name == "fill":
            return None, None
        return TrajectorySetpoint(position_m=(0.0, 0.0, 2.0)), GimbalSetpoint(pitch_rad=-0.2)

    task = sim.stream_setpoints(source, ["leader", "fill"])
    sim.run(0.05)
    assert task.every_ticks == 5 and task.first_tick == 5
    assert calls[:4] == [("leader", 0.01), ("fill", 0.01), ("leader", 0.02), ("fill", 0.02)]
    leader, fill = sim.controller("leader"), sim.controller("fill")
    assert leader.setpoint_age_s < 0.011 and leader.gimbal.setpoint.pitch_rad == -0.2
    assert fill.setpoint_age_s == math.inf
    assert leader.request_mode(Mode.OFFBOARD, sim.state("leader"))
    assert not fill.request_mode(Mode.OFFBOARD, sim.state("fill"))


def test_commands_are_held_between_inner_ticks() -> None:
    sim = Simulation(Fleet.build(SPECS[:1]), Rates(500, 250, 50))
    sim.reset()
    history = []
    sim.every(0.002, lambda s: history.append(s.data.ctrl[:4].copy()))
    sim.run(0.1)
    # Tasks run before the controllers: ctrl seen at tick k was written at tick k - 1, and the
    # rate loop writes on even ticks only.
    changes = [k for k in range(1, len(history)) if not np.array_equal(history[k], history[k - 1])]
    assert changes and all((k - 1) % 2 == 0 for k in changes)
