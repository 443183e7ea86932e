"""The safety filter in real flight (MuJoCo + the PX4-like flight controller): a plan that runs
through a 0.05 m grille is stopped at the margin; without the filter the hull touches it."""

from __future__ import annotations

import math

import mujoco
import pytest

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.safety_filter import InterventionLog, SafetyFilter
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import TrajectorySetpoint

GRILLE_SCENE = """
<mujoco model="grille">
  <visual><headlight active="0"/></visual>
  <worldbody>
    <light name="ambient" directional="true" diffuse="0 0 0" ambient="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="20 20 0.1"/>
    <body name="obstacle_grille">
      <geom type="box" size="0.025 3 1.5" pos="4 0 1.5" group="3"/>
    </body>
  </worldbody>
</mujoco>
"""


def _fly_at_the_grille(speed_m_s: float, filtered: bool, seconds: float = 7.0) -> tuple:
    """Worst true hull clearance to the grille (mj_geomDistance), reach-sphere clearance, log."""
    fleet = Fleet.build(
        [UavSpec("uav", "light", (0.0, 0.0, 1.5))], scene=mujoco.MjSpec.from_string(GRILLE_SCENE)
    )
    sim = Simulation(fleet)
    sim.reset(airborne=True)
    world = ObstacleMap.from_model(fleet.model)
    safety = SafetyFilter(world, hull_reach_m=hull_reach_m())
    log = InterventionLog()

    def plan(t: float) -> TrajectorySetpoint:
        tau = max(t - 0.002, 0.0)  # a straight plan through the grille at x = 4 m
        ramp = min(tau, 1.0)
        x = speed_m_s * (tau - 0.5) if tau > 1 else 0.5 * speed_m_s * tau * tau
        accel = speed_m_s if tau < 1 else 0.0
        return TrajectorySetpoint(
            position_m=(x, 0.0, 1.5),
            velocity_m_s=(speed_m_s * ramp, 0.0, 0.0),
            acceleration_m_s2=(accel, 0.0, 0.0),
            yaw_rad=0.0,
        )

    def stream(s: Simulation) -> None:
        state = s.state("uav")
        setpoint = plan(s.time_s)
        if filtered:
            result = safety.filter(s.time_s, "uav", state.position_m, state.velocity_m_s, setpoint)
            log.record(result.intervention)
            setpoint = result.setpoint
        s.controller("uav").submit(setpoint)

    sim.every(0.01, stream, "stream")
    sim.step(1)
    assert sim.controller("uav").request_mode(Mode.OFFBOARD, sim.state("uav"))
    uav = fleet.uav("uav")
    grille = world.obstacles[0].geom_id
    worst = [math.inf, math.inf]

    def probe(s: Simulation) -> None:
        data = fleet.data
        hull = min(
            mujoco.mj_geomDistance(fleet.model, data, g, grille, 2.0, None)
            for g in uav.collision_geom_ids
        )
        worst[0] = min(worst[0], hull)
        worst[1] = min(worst[1], safety.clearance_m(tuple(data.xpos[uav.body_id])))

    sim.every(sim.dt, probe, "probe")
    for _ in range(int(seconds / sim.dt)):
        sim.step(1)
    return worst[0], worst[1], log


@pytest.mark.slow
@pytest.mark.parametrize("speed_m_s", [1.0, 1.5])
def test_a_plan_through_a_grille_is_stopped_at_the_margin(speed_m_s: float) -> None:
    hull, sphere, log = _fly_at_the_grille(speed_m_s, filtered=True)
    margin = SafetyFilter(None, hull_reach_m=hull_reach_m()).params.min_clearance_m
    assert sphere >= margin - 0.005  # the documented margin, on the reach sphere
    assert hull >= margin  # the true hull keeps more than the reach sphere's clearance
    assert log.counts["uav"] > 0  # it was the filter that stopped it


@pytest.mark.slow
def test_without_the_filter_the_same_plan_touches_the_grille() -> None:
    hull, _, _ = _fly_at_the_grille(1.5, filtered=False, seconds=5.0)
    assert hull < 0.02
