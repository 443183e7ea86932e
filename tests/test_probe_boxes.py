"""Sharing the UAV boxes between the distance probes changes no value."""

from __future__ import annotations

import mujoco
import numpy as np

from lightcrew.evaluation.geom_probes import DistanceProbe, _world_aabb
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import default_mission
from lightcrew.sim.fleet import Fleet, UavSpec


def test_shared_boxes_equal_per_uav_boxes_and_give_the_same_distances() -> None:
    mission = load_mission_and_scene(default_mission())[0]
    specs = [
        UavSpec("leader", "camera", (0.0, 0.0, 2.0)),
        UavSpec("key", "light", (1.2, 0.4, 2.3)),
        UavSpec("fill", "light", (0.5, -1.5, 1.1)),
    ]
    fleet = Fleet.build(specs, scene=mission.scene_path)
    rng = np.random.default_rng(3)
    probe = DistanceProbe(fleet)
    for _ in range(5):  # random tilts and yaws: boxes are not axis-aligned in the body
        for uav in fleet.uavs:
            q = rng.normal(size=4)
            fleet.data.qpos[uav.qpos_adr + 3 : uav.qpos_adr + 7] = q / np.linalg.norm(q)
        mujoco.mj_forward(fleet.model, fleet.data)
        boxes = probe.uav_boxes(fleet.data)
        for uav_boxes, geoms in zip(boxes, probe.uav_geoms, strict=True):
            assert np.array_equal(uav_boxes, _world_aabb(fleet.model, fleet.data, geoms))
        clearances = probe.clearances(fleet.data)
        assert np.array_equal(clearances, probe.clearances(fleet.data, boxes))
        assert np.all(clearances < probe.cap_m)  # the floor and the church are within reach
        separations = probe.separations(fleet.data)
        assert np.array_equal(separations, probe.separations(fleet.data, boxes))
        assert np.all(np.isfinite(separations[~np.eye(3, dtype=bool)]))
