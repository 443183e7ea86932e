"""Fly one mission closed loop: formation MPC → setpoint link → flight controllers → MuJoCo.

Rates (all divide the 500 Hz physics rate; :class:`lightcrew.sim.loop.Simulation` owns the
loop): the MPC every n·Δt (0.5 s in the paper), the setpoint link at the flight controllers'
outer rate (100 Hz), contacts every physics tick, the exact distance and view tests, the
trajectory tables and the Rerun series at ``RunConfig.metrics_hz`` (10 Hz), video frames at
``VideoConfig.fps``. The run ends when the expert path and its hold are flown (``completed``) or
at the first abort (:mod:`lightcrew.sim.abort`); every output is written in both cases.

Light scoring (:mod:`lightcrew.evaluation.lighting_run`, on unless ``RunConfig.scoring`` is off):
while flying, the 10 Hz sample records the camera and lights at each segment's scoring instant
(no rendering in the loop); the end of the run renders and scores them. Scoring needs offscreen
GL: a run with scoring on fails before flying when there is none.

Faults (:mod:`lightcrew.run.faults`, docs/faults.md) are injected at the outer rate;
the crew's detections and reactions, the flight controllers' mode changes and the injections
form the run's event timeline (``events`` in metrics.json). A UAV that lands because of a fault
touches down without a collision being counted (a ``touchdown`` event); MRS's emergency
threshold (``AbortLimits.emergency_error_m``) lands a UAV that is that far from its setpoint.
"""

from __future__ import annotations

import datetime as _dt
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from lightcrew.controllers.formation import role_angle_rad
from lightcrew.controllers.light_dimmer import LightDimmer
from lightcrew.controllers.plans import StepResult, UAVState
from lightcrew.controllers.setpoint_link import SetpointLink
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.evaluation.flight_metrics import (
    FlightMetrics,
    MetricsSample,
    SegmentInfo,
    signed_light_angle_rad,
    spot_illuminance_lux,
)
from lightcrew.evaluation.frustum import FrustumProbe
from lightcrew.evaluation.geom_probes import ContactMonitor, DistanceProbe
from lightcrew.evaluation.lighting_frames import frame_state_from_data
from lightcrew.evaluation.lighting_run import LightingSampler
from lightcrew.evaluation.metrics_json import write_metrics
from lightcrew.evaluation.trajectory_log import TrajectoryLog, cost_columns, plan_columns
from lightcrew.mission.loader import Mission, load_mission_and_scene
from lightcrew.photometry import candela_from_diffuse
from lightcrew.run.assembly import build_mpc, crew_names, fleet_specs, mpc_obstacle_map
from lightcrew.run.config import RunConfig
from lightcrew.run.faults import FaultInjector, RunEvent
from lightcrew.sim.abort import RunAbortError, check_finite, check_fly_away
from lightcrew.sim.attitude import yaw_of
from lightcrew.sim.fleet import Fleet
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.render import RenderBackendError, check_gl_backend
from lightcrew.sim.scene import SceneInfo
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

PROGRESS_CHUNK_S = 0.5
TRAVEL_HEADING_MIN_SPEED_M_S = 0.3
PHYSICS_CALIBRATION_STEPS = 500
TASK_TIMING_KEYS = (
    "mpc_s",
    "setpoint_link_s",
    "contacts_s",
    "metrics_s",
    "logging_s",
    "rerun_s",
    "dimmer_s",
    "faults_s",
)
"""Wall time of the loop's tasks, s (``timing`` in metrics.json; the rest is physics and flight
control)."""


@dataclass(frozen=True)
class RunResult:
    """How a run ended and where its outputs are. ``metrics``: the metrics.json content."""

    exit_status: str
    reason: str
    metrics: dict[str, Any]
    out_dir: Path

    @property
    def completed(self) -> bool:
        return self.exit_status == "completed"


def require_scoring_renderer() -> None:
    """Raise RenderBackendError before flying when light scoring cannot render offscreen."""
    try:
        check_gl_backend()
    except RenderBackendError as error:
        raise RenderBackendError(
            f"light scoring renders offscreen: {error}; or run without scores (--no-scoring, "
            "RunConfig(scoring=False))"
        ) from None


def optical_axis(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """Unit optical axis of a MuJoCo camera in the world (cameras look along their -z)."""
    return -data.cam_xmat[camera_id].reshape(3, 3)[:, 2]


def gimbal_world_yaw(state) -> float:
    """World heading of a gimbal's optical axis from a UAV state estimate (attitude + joints)."""
    w, x, y, z = state.quaternion
    jy, jp = state.gimbal_yaw_rad, state.gimbal_pitch_rad
    dx, dy, dz = math.cos(jp) * math.cos(jy), math.cos(jp) * math.sin(jy), math.sin(jp)
    wx = (1 - 2 * (y * y + z * z)) * dx + 2 * (x * y - w * z) * dy + 2 * (x * z + w * y) * dz
    wy = 2 * (x * y + w * z) * dx + (1 - 2 * (x * x + z * z)) * dy + 2 * (y * z - w * x) * dz
    return math.atan2(wy, wx)


def mpc_state(state) -> UAVState:
    """The MPC's view of one estimate: position, heading of travel, gimbal yaw, velocity."""
    return UAVState(
        np.array(state.position_m),
        travel_heading(state),
        gimbal_world_yaw(state),
        np.array(state.velocity_m_s),  # plans start from it, within the acceleration limits
    )


def travel_heading(state, min_speed_m_s: float = TRAVEL_HEADING_MIN_SPEED_M_S) -> float:
    """Heading of travel θ of the arc model: the horizontal velocity's direction when moving
    faster than ``min_speed_m_s``, else the body yaw (at rest the two agree by design)."""
    vx, vy, _ = state.velocity_m_s
    if vx * vx + vy * vy > min_speed_m_s * min_speed_m_s:
        return math.atan2(vy, vx)
    return yaw_of(state.quaternion)


class MissionRun:
    """One closed-loop run of ``mission`` in ``scene`` (see the module docstring)."""

    def __init__(self, mission: Mission, scene: SceneInfo, scene_model, config: RunConfig) -> None:
        self.mission = mission
        self.scene = scene
        self.config = config
        self.seed = mission.seed if config.seed is None else config.seed
        if config.scoring:
            require_scoring_renderer()
        self.timing: dict[str, float] = {}
        started = time.perf_counter()
        self.obstacle_map = mpc_obstacle_map(scene_model, scene, mission.mpc.r_a_m)
        self.mpc = build_mpc(
            mission, scene, self.obstacle_map, rng=np.random.default_rng([self.seed, 1])
        )
        self.names = crew_names(mission, self.mpc)
        self.fleet = Fleet.build(
            fleet_specs(mission, scene, self.obstacle_map), scene=mission.scene_path
        )
        self._apply_formation_optics()
        self.sim = Simulation(self.fleet, seed=self.seed)
        self.sim.reset(airborne=True, seed=self.seed)
        self.timing["setup_s"] = time.perf_counter() - started
        self.link = SetpointLink()
        self.model, self.data = self.fleet.model, self.sim.data
        self.leader = self.fleet.uav(self.names.fleet[0])
        self.followers = [self.fleet.uav(n) for n in self.names.followers]
        self.faults = FaultInjector(
            mission.faults,
            mpc=self.mpc,
            obstacle_map=self.obstacle_map,
            controllers=[self.sim.controller(n) for n in self.names.fleet],
            uavs=[self.fleet.uav(n) for n in self.names.fleet],
            fleet_names=self.names.fleet,
            mpc_names=self.names.mpc,
            estimator=self.sim.estimator,
            model=self.model,
            rng=np.random.default_rng([self.seed, 2]),
            to_mpc_state=mpc_state,
        )
        self._offboard_started = False
        self.run_events: list[RunEvent] = []
        """Events the runner itself records (touchdowns, emergencies); see :meth:`events`."""
        half_h, half_v = half_angles_rad(
            mission.formation.fov_horizontal_deg, mission.formation.aspect_ratio
        )
        self.contacts = ContactMonitor(self.fleet)
        self.distances = DistanceProbe(self.fleet)
        self.frustum = FrustumProbe(
            self.fleet, self.leader.camera_id, half_h, half_v, self.followers
        )
        self.targets = [scene.ooi(s.ooi) for s in mission.segments]
        self.metrics = FlightMetrics(
            uav_names=self.names.fleet,
            follower_roles=self.names.followers,
            sample_period_s=1.0 / config.metrics_hz,
            segments=tuple(
                SegmentInfo(
                    s.ooi,
                    s.technique,
                    s.t_start_s,
                    s.t_end_s,
                    {
                        r: role_angle_rad(r, s.technique, mission.formation.geometry)
                        for r in self.names.followers
                    },
                )
                for s in mission.segments
            ),
        )
        self.log = TrajectoryLog(self.names.fleet)
        self.lighting = LightingSampler(mission)
        self.dimmer = LightDimmer(
            self.model,
            mission,
            scene,
            self.names.followers,
            [u.light_id for u in self.followers],
            self.leader.camera_id,
        )
        self._light_handles = [
            (role, uav.light_id, uav.body_id)
            for role, uav in zip(self.names.followers, self.followers, strict=True)
        ]
        self.step_results: list[StepResult] = []
        self.tracking_cost: dict[str, list[tuple[float, float]]] = {n: [] for n in self.names.fleet}
        self._last_solve: dict[str, tuple[dict, str]] = {}
        self._setpoints: dict[str, tuple[TrajectorySetpoint, GimbalSetpoint]] = {}
        self.video = None
        self.rerun = None
        for key in (*TASK_TIMING_KEYS, "loop_s"):
            self.timing[key] = 0.0

    # -- set-up ---------------------------------------------------------------------------------
    def _apply_formation_optics(self) -> None:
        """Spot cone and falloff of the mission, and the camera's field of view."""
        formation, model = self.mission.formation, self.fleet.model
        for uav in self.fleet.uavs:
            if uav.light_id is not None:
                model.light_cutoff[uav.light_id] = formation.cutoff_deg
                model.light_exponent[uav.light_id] = formation.exponent
            if uav.camera_id is not None:
                model.cam_fovy[uav.camera_id] = formation.fov_vertical_deg

    def _open_outputs(self) -> None:
        config = self.config
        if config.video is not None:
            from lightcrew.evaluation.video import RunVideo

            geoms = [g for u in self.followers for g in u.geom_ids]
            self.video = RunVideo(
                self.model, self.leader.camera_id, geoms, config.video, config.out_dir
            )
            self.metrics.video_frame_period_s = 1.0 / config.video.fps
        if config.rerun:
            from lightcrew.evaluation.rerun_log import RerunLog

            self.rerun = RerunLog(
                config.out_dir / "recording.rrd", f"{self.mission.name} seed {self.seed}"
            )
            self.rerun.log_scene(self.model, self.distances.static, self.distances.planes)

    # -- periodic tasks -------------------------------------------------------------------------
    def _control(self, sim: Simulation) -> None:
        started = time.perf_counter()
        states = {
            mpc_name: mpc_state(s) for mpc_name, s in zip(self.names.mpc, sim.states(), strict=True)
        }
        result = self.mpc.step(sim.time_s, states)
        self.step_results.append(result)
        self.link.update(result.plans)
        self.faults.after_control()
        out = self.mpc.halted | set(self.mpc.monitor.lost)
        flown = zip(self.mpc.followers, self.mpc.roles, strict=True)
        roles = [None if name in out else role for name, role in flown]
        if tuple(roles) != self.dimmer.roles:
            self.dimmer.set_roles(roles)
        for solve in result.solves:
            if solve.problem in ("leader_position", "follower_position"):
                fleet_name = self.names.fleet[self.names.mpc.index(solve.uav)]
                self._last_solve[fleet_name] = (solve.cost_by_term, solve.status)
                tracking = solve.cost_by_term.get("path", solve.cost_by_term.get("formation"))
                self.tracking_cost[fleet_name].append((sim.time_s, float(tracking)))
        self.timing["mpc_s"] += time.perf_counter() - started

    def _stream(self, sim: Simulation) -> None:
        started = time.perf_counter()
        t = sim.time_s
        cut = self.faults.cut_streams
        for mpc_name, fleet_name, fc in zip(
            self.names.mpc, self.names.fleet, sim.controllers, strict=True
        ):
            if fleet_name in cut:
                self._setpoints.pop(fleet_name, None)  # no setpoint: no setpoint error either
                continue
            trajectory, gimbal = self.link.setpoints(mpc_name, t)
            fc.submit(trajectory)
            fc.submit_gimbal(gimbal)
            self._setpoints[fleet_name] = (trajectory, gimbal)
        self.faults.after_stream(t, sim.states())
        self.timing["setpoint_link_s"] += time.perf_counter() - started

    def _dim(self, sim: Simulation) -> None:
        started = time.perf_counter()
        self.dimmer.update(sim.model, sim.data, sim.time_s)
        self.timing["dimmer_s"] += time.perf_counter() - started

    def _inject(self, sim: Simulation) -> None:
        """Faults due now, and MRS's emergency landing on a large setpoint error."""
        started = time.perf_counter()
        self._inject_faults(sim)
        self.timing["faults_s"] += time.perf_counter() - started

    def _inject_faults(self, sim: Simulation) -> None:
        states = sim.states()
        if not self.faults.idle:
            self.faults.update(sim.time_s, sim.data, states)
        if self._offboard_started:
            self.faults.watch_modes(sim.time_s)
        limit = self.config.limits.emergency_error_m
        for name, fc, state in zip(self.names.fleet, sim.controllers, states, strict=True):
            setpoint = self._setpoints.get(name)
            if setpoint is None or setpoint[0].position_m is None or fc.mode is not Mode.OFFBOARD:
                continue
            x, y, z = state.position_m
            sx, sy, sz = setpoint[0].position_m
            error = math.sqrt((x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2)
            if error > limit:
                self.run_events.append(
                    RunEvent(sim.time_s, name, "emergency_land",
                             f"{error:.2f} m from its setpoint (> {limit} m)")
                )  # fmt: skip
                fc.request_mode(Mode.LAND, state)
                self.faults.halt(name, sim.time_s, "emergency landing")

    def events(self) -> list[RunEvent]:
        """The run's timeline: injections, crew reactions, flight-controller events, ours."""
        to_fleet = dict(zip(self.names.mpc, self.names.fleet, strict=True))
        events = list(self.faults.events) + list(self.run_events)
        events += [RunEvent(e.t_s, to_fleet.get(e.uav, e.uav), e.kind, e.detail)
                   for e in self.mpc.events]  # fmt: skip
        for name, fc in zip(self.names.fleet, self.sim.controllers, strict=True):
            events += [RunEvent(e.time_s, name, f"fc_{e.kind}", e.detail) for e in fc.events]
        return sorted(events, key=lambda e: e.t_s)

    def _check_contacts(self, sim: Simulation) -> None:
        if sim.data.ncon == 0 and not self.contacts.touching:
            return
        started = time.perf_counter()
        events = self._touchdowns(self.contacts.update(sim.data))
        self.metrics.add_contacts(events)
        self.timing["contacts_s"] += time.perf_counter() - started
        if events and self.config.limits.stop_on_collision:
            e = events[0]
            raise RunAbortError(
                "collision", f"{e.uav}/{e.geom} touched {e.other} at t = {e.time_s:.3f} s"
            )

    def _touchdowns(self, events):
        """Contacts of a UAV landing (or landed) by a fault with the static scene are touchdowns,
        recorded as events, not collisions."""
        if not events or not self.faults.halted:
            return events
        kept = []
        uav_names = {u.name for u in self.fleet.uavs}
        for event in events:
            fc = self.sim.controller(event.uav)
            landing = fc.mode in (Mode.LAND, Mode.DISARMED) and event.uav in self.faults.halted
            other_uav = event.other.split("/", 1)[0] in uav_names
            if landing and not other_uav:
                self.run_events.append(
                    RunEvent(event.time_s, event.uav, "touchdown", f"{event.geom} on {event.other}")
                )
            else:
                kept.append(event)
        return kept

    def _sample(self, sim: Simulation) -> None:
        started = time.perf_counter()
        data, t = sim.data, sim.time_s
        check_finite(data)
        positions = np.array([data.qpos[u.qpos_adr : u.qpos_adr + 3] for u in self.fleet.uavs])
        errors = np.array(
            [
                np.linalg.norm(p - self._setpoints[n][0].position_m)
                if n in self._setpoints and self._setpoints[n][0].position_m is not None
                else math.nan
                for n, p in zip(self.names.fleet, positions, strict=True)
            ]
        )
        segment = self.mission.path.segment_index_at(t)
        if self.config.scoring and self.lighting.due(segment, t):
            self._dim(sim)  # the scored frame sees the intensity set for its own poses
            self.lighting.record(
                segment,
                frame_state_from_data(
                    self.model, data, t, self.leader.camera_id, self._light_handles
                ),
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
                    candela_from_diffuse(float(self.model.light_diffuse[uav.light_id][0])),
                    formation.exponent,
                    math.radians(formation.cutoff_deg),
                )
            )
        sample = MetricsSample(
            time_s=t,
            clearance_m=clearance,
            separation_m=float(np.min(separation)),
            frustum_m=frustum,
            leader_m=positions[0].copy(),
            expert_m=self.mission.path.position_at(t),
            camera_yaw_rad=math.atan2(axis[1], axis[0]),
            desired_yaw_rad=math.atan2(to_target[1], to_target[0]),
            fc_error_m=errors,
            segment=segment,
            light_angle_rad=angle,
            light_distance_m=distance,
            illuminance_lux=lux,
        )
        self.metrics.add(sample)
        self.timing["metrics_s"] += time.perf_counter() - started
        self._log_rows(sim, positions, clearance, segment, frustum)
        if self.rerun is not None:
            rerun_started = time.perf_counter()
            self.rerun.log_step(
                t, self.fleet, data, self.step_results[-1].plans, self.names, sample
            )
            self.timing["rerun_s"] += time.perf_counter() - rerun_started
        check_fly_away(
            self.names.fleet,
            positions,
            errors,
            self.scene.interior_min_m,
            self.scene.interior_max_m,
            self.config.limits,
            t,
        )

    def _log_rows(self, sim, positions, clearance, segment: int, frustum) -> None:
        started = time.perf_counter()
        data = sim.data
        plans = self.step_results[-1].plans if self.step_results else {}
        qpos, qvel = data.qpos.tolist(), data.qvel.tolist()  # Python floats: cheaper to index
        for i, (uav, state) in enumerate(zip(self.fleet.uavs, sim.states(), strict=True)):
            a = uav.qpos_adr
            v = uav.qvel_adr
            trajectory, gimbal = self._setpoints.get(uav.name, (None, None))
            row: dict[str, Any] = {
                "t_s": sim.time_s,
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
                "gimbal_yaw_rad": gimbal_world_yaw(state),
                "mode": sim.controllers[i].mode.value,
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
            mpc_name = self.names.mpc[i]
            if mpc_name in plans:
                plan = plans[mpc_name]
                row.update(plan_columns(plan.positions_m, plan.start_time_s))
            if uav.name in self._last_solve:
                row.update(cost_columns(*self._last_solve[uav.name]))
            self.log.add(uav.name, row)
        self.timing["logging_s"] += time.perf_counter() - started

    def _frame(self, sim: Simulation) -> None:
        video = self.video
        if video is None or video.full:
            return
        t = sim.time_s
        segment = self.mission.path.segment_at(t)
        overlay = [
            f"t = {t:6.1f} s",
            f"OoI: {segment.ooi}",
            f"technique: {segment.technique.replace('_', ' ')}",
        ]
        positions = np.array([sim.data.xpos[u.body_id] for u in self.fleet.uavs])
        axis = optical_axis(sim.data, self.leader.camera_id)
        pixels = video.capture(sim.data, overlay, positions.mean(0), math.atan2(axis[1], axis[0]))
        self.metrics.add_frame(t, self.mission.path.segment_index_at(t), pixels)
        if self.rerun is not None and video.last_frame is not None:
            self.rerun.log_frame(t, video.last_frame)

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> RunResult:
        """Fly, then write every output; returns how it ended."""
        config, sim = self.config, self.sim
        config.out_dir.mkdir(parents=True, exist_ok=True)
        end_s = (
            self.mission.end_time_s
            if config.duration_s is None
            else min(config.duration_s, self.mission.end_time_s)
        )
        end_tick = round(end_s / sim.dt)
        status, reason = "completed", "expert path and hold flown"
        started_utc = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        wall_started = time.perf_counter()
        progress = tqdm(
            total=round(end_s, 1),
            unit="sim s",
            file=sys.stderr,
            disable=not config.progress,
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}{postfix}]",
        )
        loop_started = time.perf_counter()
        try:
            self._open_outputs()
            sim.every(self.mission.mpc.control_period_s, self._control, "mpc")
            sim.every(1.0 / sim.rates.position_loop_hz, self._stream, "setpoint link")
            sim.every(sim.dt, self._check_contacts, "contacts")
            sim.every(1.0 / sim.rates.position_loop_hz, self._inject, "faults")
            sim.every(self.dimmer.period_s, self._dim, "dimmer")
            sim.every(1.0 / config.metrics_hz, self._sample, "metrics")
            if config.video is not None:
                sim.every(1.0 / config.video.fps, self._frame, "video")
            chunk = max(1, round(PROGRESS_CHUNK_S / sim.dt))
            loop_started = time.perf_counter()
            sim.step(1)
            for fc, state in zip(sim.controllers, sim.states(), strict=True):
                if not fc.request_mode(Mode.OFFBOARD, state):
                    raise RuntimeError(f"{fc.name}: the flight controller refused offboard")
            self._offboard_started = True
            while sim.tick < end_tick:
                sim.step(min(chunk, end_tick - sim.tick))
                elapsed = time.perf_counter() - wall_started
                progress.n = round(sim.time_s, 1)
                progress.set_postfix_str(
                    f"RTF {sim.time_s / max(elapsed, 1e-9):.1f}, OoI "
                    f"{self.mission.path.ooi_at(sim.time_s)}",
                    refresh=False,
                )
                progress.refresh()
                if config.timeout_s is not None and elapsed > config.timeout_s:
                    raise RunAbortError(
                        "timeout", f"wall-clock budget {config.timeout_s:g} s spent"
                    )
            if config.duration_s is None:
                self._check_goal()
        except RunAbortError as abort:
            status, reason = abort.status, abort.reason
        except KeyboardInterrupt:
            status, reason = "interrupted", f"Ctrl-C at t = {sim.time_s:.2f} s"
        finally:
            self.timing["loop_s"] = time.perf_counter() - loop_started
            progress.close()
        wall_s = time.perf_counter() - wall_started
        return self._finish(status, reason, wall_s, started_utc)

    def goal_distance_m(self) -> float:
        """Distance of the leader to the expert path's last waypoint now, m."""
        goal = self.mission.path.positions_m[-1]
        leader = self.data.qpos[self.leader.qpos_adr : self.leader.qpos_adr + 3]
        return float(np.linalg.norm(leader - goal))

    def _check_goal(self) -> None:
        """``goal_missed`` when the leader ends far from the expert path's last waypoint."""
        miss = self.goal_distance_m()
        if miss > self.config.limits.goal_tolerance_m:
            raise RunAbortError(
                "goal_missed",
                f"flown to the end, but the leader is {miss:.2f} m from the path's end "
                f"(tolerance {self.config.limits.goal_tolerance_m} m)",
            )

    def _finish(self, status: str, reason: str, wall_s: float, started_utc: str) -> RunResult:
        from lightcrew.run.outputs import finish_outputs

        return finish_outputs(self, status, reason, wall_s, started_utc)


def run_mission(
    mission_path: str | Path, config: RunConfig, faults: Sequence[str] = ()
) -> RunResult:
    """Load ``mission_path`` (MissionError if malformed), add the ``--fault`` texts ``faults``
    (docs/faults.md), fly it and write the outputs."""
    if faults:
        from lightcrew.mission.overrides import load_mission_with_faults

        mission, scene, scene_model = load_mission_with_faults(mission_path, faults)
    else:
        mission, scene, scene_model = load_mission_and_scene(mission_path)
    return MissionRun(mission, scene, scene_model, config).run()


__all__ = ["MissionRun", "RunResult", "run_mission", "write_metrics"]
