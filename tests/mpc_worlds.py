"""Shared synthetic world and helpers for the MPC tests (one compile per test session).

Every closed-loop test uses the same obstacle map object and team size, so the compiled
problems are built once per process (and once per machine thanks to the on-disk cache).
Each scenario flies in its own region of the world, far from the others' obstacles.
"""

from __future__ import annotations

import numpy as np

from lightcrew.controllers.formation_mpc import (
    FormationMPC,
    FormationSetup,
    SolverSetup,
    advance_states,
)
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.controllers.params import MPCParams
from lightcrew.controllers.plans import UAVState
from lightcrew.controllers.reference import LightingSegment, MissionReference

TEAM_SLOTS = 2
PILLAR_CENTRE_M = np.array([10.0, 0.0, 3.0])
PILLAR_RADIUS_M = 0.4


def _cylinder(name: str, centre: np.ndarray, radius: float, half_length: float) -> ConvexObstacle:
    return ConvexObstacle(
        name=name,
        body=f"obstacle_{name}",
        kind="cylinder",
        position_m=np.asarray(centre, dtype=float),
        rotation=np.eye(3),
        size_m=np.array([radius, half_length, 0.0]),
        hull_halfspaces=None,
    )


WORLD = ObstacleMap.from_obstacles([_cylinder("pillar", PILLAR_CENTRE_M, PILLAR_RADIUS_M, 3.0)])
"""One pillar on the leader's path (region x ∈ [0, 20]); other scenarios fly at x ≥ 40."""


def segment(t0: float, t1: float, target, normal, technique="three_point", distance_m=3.0):
    """A lighting segment whose light distance is pinned to ``distance_m`` (min = max)."""
    return LightingSegment(
        t0, t1, np.asarray(target, float), np.asarray(normal, float), technique,
        300.0, 2.0, distance_m, distance_m,
    )  # fmt: skip


def make_mpc(reference: MissionReference, roles=("key", "fill"), backend="fast", **params):
    return FormationMPC(
        MPCParams(**params),
        WORLD,
        reference,
        FormationSetup(follower_roles=roles),
        SolverSetup(backend=backend, team_slots=TEAM_SLOTS),
    )


def fly(mpc: FormationMPC, states: dict[str, UAVState], steps: int, t0: float = 0.0):
    """Closed loop with the MPC's own arc model as the plant; returns the step results."""
    results = []
    mpc.reset(t0, states)
    time_s = t0
    for _ in range(steps):
        result = mpc.step(time_s, states)
        results.append(result)
        states = advance_states(result.plans, mpc.params.applied_steps)
        time_s += mpc.params.control_period_s
    return results


def state(x: float, y: float, z: float, heading: float = 0.0, gimbal: float = 0.0) -> UAVState:
    return UAVState(np.array([x, y, z]), heading, gimbal)
