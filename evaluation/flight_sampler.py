"""What a closed-loop run measures at its metrics rate (``RunConfig.metrics_hz``, 10 Hz).

:class:`FlightSampler` owns the probes of the flying fleet (:class:`DistanceProbe` for the
exact clearances and separations, :class:`FrustumProbe` for the camera view), the
:class:`FlightMetrics` it feeds and the :class:`TrajectoryLog` of the run. At each metrics tick
the runner calls :meth:`FlightSampler.measure` (clearances, separation, frustum, tracking and
lighting geometry: one :class:`MetricsSample`) and then :meth:`FlightSampler.log_rows` (one
trajectory row per UAV). Orchestration stays with the runner: the abort checks, the scoring
frames, the Rerun series and the timing of each part. World frame ENU, metres, seconds, radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from lightcrew.controllers.formation import role_angle_rad
from lightcrew.controllers.plans import Plan
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.evaluation.flight_metrics import (
    FlightMetrics,
    MetricsSample,
    SegmentInfo,
    signed_light_angle_rad,
    spot_illuminance_lux,
)
from lightcrew.evaluation.frustum import FrustumProbe
from lightcrew.evaluation.geom_probes import DistanceProbe
from lightcrew.evaluation.trajectory_log import TrajectoryLog, cost_columns, plan_columns
from lightcrew.mission.loader import Mission
from lightcrew.sim.attitude import yaw_of
from lightcrew.sim.estimator import UavState
from lightcrew.sim.fleet import Fleet
from lightcrew.sim.gimbal import gimbal_world_yaw
from lightcrew.sim.scene import SceneInfo
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

Setpoints = Mapping[str, tuple[TrajectorySetpoint, GimbalSetpoint]]
"""The setpoints each UAV (fleet name) flies now; a UAV without a stream is absent."""


def optical_axis(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """Unit optical axis of a MuJoCo camera in the world (cameras look along their -z)."""
    return -data.cam_xmat[camera_id].reshape(3, 3)[:, 2]


@dataclass(frozen=True, eq=False)
class Measured:
    """One metrics tick: the :class:`MetricsSample` added to the flight metrics and the UAVs'
    positions (U, 3), m, fleet order."""

    sample: MetricsSample
    positions_m: np.ndarray

    @property
    def fc_error_m(self) -> np.ndarray:
        return self.sample.fc_error_m


class FlightSampler:
    """The metrics-rate measures of one run of ``mission`` in ``scene`` flown by ``fleet``.

    ``uav_names``: the fleet's UAVs, leader first, in fleet order; ``followers``: the light
    followers' names (their roles). ``sample_period_s``: the metrics period, s.
    """

    def __init__(
        self,
        fleet: Fleet,
        mission: Mission,
        scene: SceneInfo,
        uav_names: Sequence[str],
        followers: Sequence[str],
        sample_period_s: float,
    ) -> None:
        self.fleet = fleet
        self.mission = mission
        self.uav_names = tuple(uav_names)
        self.leader = fleet.uav(self.uav_names[0])
        self.followers = [fleet.uav(n) for n in followers]
        half_h, half_v = half_angles_rad(
            mission.formation.fov_horizontal_deg, mission.formation.aspect_ratio
        )
        self.distances = DistanceProbe(fleet)
        self.frustum = FrustumProbe(fleet, self.leader.camera_id, half_h, half_v, self.followers)
        self.targets = [scene.ooi(s.ooi) for s in mission.segments]
        self.metrics = FlightMetrics(
            uav_names=self.uav_names,
            follower_roles=tuple(followers),
            sample_period_s=sample_period_s,
            segments=tuple(
                SegmentInfo(
                    s.ooi,
                    s.technique,
                    s.t_start_s,
                    s.t_end_s,
                    {
                        r: role_angle_rad(r, s.technique, mission.formation.geometry)
                        for r in followers
                    },
                )
                for s in mission.segments
            ),
        )
        self.log = TrajectoryLog(self.uav_names)

    def measure(
        self, data: mujoco.MjData, t_s: float, segment: int, setpoints: Setpoints
    ) -> Measured:
        """Clearances, separation, the frustum test, tracking and lighting geometry at ``t_s``
        (in ``segment``), added to :attr:`metrics`. Lux uses the lights' intensity as set now
        (``fleet.lights``: the dimmer's last setting)."""
        positions = np.array([data.qpos[u.qpos_adr : u.qpos_adr + 3] for u in self.fleet.uavs])
        errors = np.array(
            [
                np.linalg.norm(p - setpoints[n][0].position_m)
                if n in setpoints and setpoints[n][0].position_m is not None
                else math.nan
                for n, p in zip(self.uav_names, positions, strict=True)
            ]
        )
        target = self.targets[segment].target_m
        normal = self.targets[segment].normal
        cam = self.leader.camera_id
        camera_m = data.cam_xpos[cam].copy()
        axis = optical_axis(data, cam)
        to_target = target - camera_m
        boxes = self.distances.uav_boxes(data)  # once for both probes
        clearance = self.distances.clearances(data, boxes)
        separation = self.distances.separations(data, boxes)
        frustum = self.frustum.distances(data)
        formation = self.mission.formation
        angle, distance, lux = {}, {}, {}
        for uav in self.followers:
            light_m = data.light_xpos[uav.light_id]
            angle[uav.name] = float(signed_light_angle_rad(camera_m, target, light_m))
            distance[uav.name] = float(np.linalg.norm(light_m - target))
            lux[uav.name] = float(
                spot_illuminance_lux(
                    light_m,
                    data.light_xdir[uav.light_id],
                    target,
                    normal,
                    self.fleet.lights.intensity_cd(uav.light_id),
                    formation.exponent,
                    math.radians(formation.cutoff_deg),
                )
            )
        sample = MetricsSample(
            time_s=t_s,
            clearance_m=clearance,
            separation_m=float(np.min(separation)),
            frustum_m=frustum,
            leader_m=positions[0].copy(),
            expert_m=self.mission.path.position_at(t_s),
            camera_yaw_rad=math.atan2(axis[1], axis[0]),
            desired_yaw_rad=math.atan2(to_target[1], to_target[0]),
            fc_error_m=errors,
            segment=segment,
            light_angle_rad=angle,
            light_distance_m=distance,
            illuminance_lux=lux,
        )
        self.metrics.add(sample)
        return Measured(sample, positions)

    def log_rows(
        self,
        data: mujoco.MjData,
        measured: Measured,
        states: Sequence[UavState],
        modes: Sequence[str],
        setpoints: Setpoints,
        plans: Mapping[str, Plan],
        last_solves: Mapping[str, tuple[Mapping[str, float], str]],
    ) -> None:
        """One trajectory row per UAV (docs/outputs.md lists the columns). ``states``: the
        estimates, ``modes``: the flight modes, fleet order; ``plans``: each UAV's current MPC
        plan and ``last_solves`` its latest position solve (cost by term, status), by fleet
        name."""
        sample, positions = measured.sample, measured.positions_m
        t, segment, clearance, frustum = (
            sample.time_s,
            sample.segment,
            sample.clearance_m,
            sample.frustum_m,
        )
        qpos, qvel = data.qpos.tolist(), data.qvel.tolist()  # Python floats: cheaper to index
        for i, (uav, state) in enumerate(zip(self.fleet.uavs, states, strict=True)):
            a = uav.qpos_adr
            v = uav.qvel_adr
            trajectory, gimbal = setpoints.get(uav.name, (None, None))
            row: dict[str, Any] = {
                "t_s": t,
                "x_m": positions[i][0],
                "y_m": positions[i][1],
                "z_m": positions[i][2],
                "qw": qpos[a + 3],
                "qx": qpos[a + 4],
                "qy": qpos[a + 5],
                "qz": qpos[a + 6],
                "yaw_rad": yaw_of(tuple(qpos[a + 3 : a + 7])),
                "vx_m_s": qvel[v],
                "vy_m_s": qvel[v + 1],
                "vz_m_s": qvel[v + 2],
                "gimbal_joint_yaw_rad": qpos[uav.gimbal_yaw_qpos_adr],
                "gimbal_joint_pitch_rad": qpos[uav.gimbal_pitch_qpos_adr],
                "gimbal_yaw_rad": gimbal_world_yaw(
                    state.quaternion, state.gimbal_yaw_rad, state.gimbal_pitch_rad
                ),
                "mode": modes[i],
                "clearance_m": clearance[i],
                "segment": segment,
            }
            if uav.name in frustum:
                row["view_distance_m"] = frustum[uav.name]
            if trajectory is not None:
                for key, vec in (("sp", trajectory.position_m), ("sp_v", trajectory.velocity_m_s)):
                    if vec is not None:
                        row[f"{key}_x"], row[f"{key}_y"], row[f"{key}_z"] = vec
                row["sp_yaw_rad"] = trajectory.yaw_rad
                row["gimbal_sp_yaw_rad"] = gimbal.yaw_rad
                row["gimbal_sp_pitch_rad"] = gimbal.pitch_rad
            if uav.name in plans:
                plan = plans[uav.name]
                row.update(plan_columns(plan.positions_m, plan.start_time_s))
            if uav.name in last_solves:
                row.update(cost_columns(*last_solves[uav.name]))
            self.log.add(uav.name, row)
