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

One piece (over 400 lines): the run loop and its periodic tasks (control, setpoint stream,
contacts, faults, dimmer, sampling, frames) share the loop's state; the evaluation, outputs and
assembly it drives live in their own modules.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lightcrew.controllers.light_dimmer import LightDimmer
from lightcrew.controllers.mpc_state import mpc_state
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.plans import StepResult
from lightcrew.controllers.safety_filter import (
    InterventionLog,
    SafetyFilter,
    SafetyFilterParams,
)
from lightcrew.controllers.setpoint_link import SetpointLink
from lightcrew.evaluation.flight_sampler import FlightSampler, optical_axis
from lightcrew.evaluation.geom_probes import ContactMonitor
from lightcrew.evaluation.lighting_frames import frame_state_from_data
from lightcrew.evaluation.lighting_run import LightingSampler
from lightcrew.mission.loader import Mission, load_mission_and_scene
from lightcrew.run.assembly import build_mpc, crew_names, fleet_specs
from lightcrew.run.config import RunConfig
from lightcrew.run.faults import FaultInjector, RunEvent
from lightcrew.run.margin_watch import MarginWatch
from lightcrew.run.outputs import FlownRun, finish_outputs
from lightcrew.run.progress import flight_bar, flight_postfix
from lightcrew.run.results import TASK_TIMING_KEYS, FlightTiming, MpcSummary, RunResult
from lightcrew.run.signals import STOP
from lightcrew.sim.abort import RunAbortError, check_finite, check_fly_away
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.fleet import Fleet
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.render import RenderBackendError, check_gl_backend
from lightcrew.sim.scene import SceneInfo
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

PROGRESS_CHUNK_S = 0.5


def require_scoring_renderer(kind: str = "classic") -> None:
    """Raise RenderBackendError before flying when light scoring cannot render offscreen with
    renderer ``kind`` (Filament also needs the classic one: it draws albedo and segmentation)."""
    try:
        check_gl_backend()
        if kind == "filament":
            from lightcrew.sim.render_filament import check_vulkan

            check_vulkan()
    except RenderBackendError as error:
        raise RenderBackendError(
            f"light scoring renders offscreen: {error}; or run without scores (--no-scoring, "
            "RunConfig(scoring=False))"
        ) from None


class MissionRun:
    """One closed-loop run of ``mission`` in ``scene`` (see the module docstring)."""

    def __init__(self, mission: Mission, scene: SceneInfo, scene_model, config: RunConfig) -> None:
        self.mission = mission
        self.scene = scene
        self.config = config
        self.seed = mission.seed if config.seed is None else config.seed
        if config.scoring:
            require_scoring_renderer(config.renderer)
        self.timing: dict[str, float] = {}
        started = time.perf_counter()
        self.obstacle_map = ObstacleMap.from_model(scene_model)  # height limits: the MPC's own
        self.mpc = build_mpc(
            mission,
            scene,
            self.obstacle_map,
            rng=np.random.default_rng([self.seed, 1]),
            guided=config.guidance,
        )
        self.safety = (
            SafetyFilter(
                self.obstacle_map,
                hull_reach_m=hull_reach_m(),
                params=SafetyFilterParams.for_flight_controller(FlightControllerParams()),
            )
            if config.safety_filter
            else None
        )
        """The 100 Hz safety filter below the MPC (docs/flight.md); None: off."""
        self.safety_log = InterventionLog()
        margins = self.safety.params if self.safety is not None else SafetyFilterParams()
        self.margin_watch = MarginWatch(
            crew_names(mission).fleet, margins.min_clearance_m, margins.team_min_clearance_m
        )
        """``margin_undercut`` events: a flown clearance below the filter's margin."""
        self.crew = self.mpc.crew
        """Who flies in the formation now: the MPC, the faults and the runner read this one."""
        self.names = crew_names(mission)
        self.fleet = Fleet.build(
            fleet_specs(mission, scene, self.obstacle_map), scene=mission.scene_path
        )
        formation = mission.formation
        self.fleet.set_optics(formation.cutoff_deg, formation.exponent, formation.fov_vertical_deg)
        self.sim = Simulation(self.fleet, seed=self.seed)
        self.sim.reset(airborne=True, seed=self.seed)
        self.timing["setup_s"] = time.perf_counter() - started
        self.link = SetpointLink()
        self.model, self.data = self.fleet.model, self.sim.data
        self.leader = self.fleet.uav(self.names.fleet[0])
        self.followers = [self.fleet.uav(n) for n in self.names.followers]
        self.faults = FaultInjector(
            mission.faults,
            crew=self.crew,
            planner=self.mpc,
            link=self.mpc.exchange,
            obstacle_map=self.obstacle_map,
            flight_controllers={n: self.sim.controller(n) for n in self.names.fleet},
            plant=self.fleet,
            estimator=self.sim.estimator,
            rng=np.random.default_rng([self.seed, 2]),
            to_mpc_state=mpc_state,
        )
        self._offboard_started = False
        self.run_events: list[RunEvent] = []
        self._touched_down: set[str] = set()
        """Events the runner itself records (touchdowns, emergencies); see :meth:`events`."""
        self.contacts = ContactMonitor(self.fleet)
        self.sampler = FlightSampler(
            self.fleet,
            mission,
            scene,
            self.names.fleet,
            self.names.followers,
            sample_period_s=1.0 / config.metrics_hz,
        )
        """The metrics-rate measures: flight metrics (``.metrics``), trajectories (``.log``)."""
        self.lighting = LightingSampler(mission)
        self.dimmer = LightDimmer(
            self.fleet.lights, mission, scene, self.names.followers, self.leader.camera_id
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
    def _open_outputs(self) -> None:
        config = self.config
        if config.video is not None:
            from lightcrew.evaluation.video_workers import make_run_video

            geoms = [g for u in self.followers for g in u.geom_ids]
            self.video = make_run_video(  # Rerun logs each frame at its tick: in this process
                self.model,
                self.leader.camera_id,
                geoms,
                config.video,
                config.out_dir,
                in_process=config.rerun,
            )
            self.sampler.metrics.video_frame_period_s = 1.0 / config.video.fps
        if config.rerun:
            from lightcrew.evaluation.rerun_log import RerunLog

            self.rerun = RerunLog(
                config.out_dir / "recording.rrd", f"{self.mission.name} seed {self.seed}"
            )
            distances = self.sampler.distances
            self.rerun.log_scene(self.model, distances.static, distances.planes)

    # -- periodic tasks -------------------------------------------------------------------------
    def _control(self, sim: Simulation) -> None:
        started = time.perf_counter()
        estimates = zip(self.names.fleet, sim.states(), strict=True)
        states = {name: mpc_state(estimate) for name, estimate in estimates}
        result = self.mpc.step(sim.time_s, states)
        self.step_results.append(result)
        self.link.update(result.plans)
        self.faults.after_control()
        roles = self.crew.flown_roles()
        if roles != self.dimmer.roles:
            self.dimmer.set_roles(roles)
        for solve in result.solves:
            if solve.problem in ("leader_position", "follower_position"):
                self._last_solve[solve.uav] = (solve.cost_by_term, solve.status)
                tracking = solve.cost_by_term.get("path", solve.cost_by_term.get("formation"))
                self.tracking_cost[solve.uav].append((sim.time_s, float(tracking)))
        self.timing["mpc_s"] += time.perf_counter() - started

    def _stream(self, sim: Simulation) -> None:
        started = time.perf_counter()
        t = sim.time_s
        cut = self.faults.cut_streams
        states = sim.states() if self.safety is not None else ()
        for index, (name, fc) in enumerate(zip(self.names.fleet, sim.controllers, strict=True)):
            if name in cut:
                self._setpoints.pop(name, None)  # no setpoint: no setpoint error either
                continue
            trajectory, gimbal = self.link.setpoints(name, t)
            if self.safety is not None:
                own = states[index]
                teammates = [
                    (other, state.position_m, state.velocity_m_s)
                    for other, state in zip(self.names.fleet, states, strict=True)
                    if other != name
                ]
                filtered = self.safety.filter(
                    t, name, own.position_m, own.velocity_m_s, trajectory, teammates
                )
                self.safety_log.record(filtered.intervention)
                trajectory = filtered.setpoint
            fc.submit(trajectory)
            fc.submit_gimbal(gimbal)
            self._setpoints[name] = (trajectory, gimbal)
        self.faults.after_stream(t, sim.states())
        self.timing["setpoint_link_s"] += time.perf_counter() - started

    def _dim(self, sim: Simulation) -> None:
        started = time.perf_counter()
        self.dimmer.update(sim.data, sim.time_s)
        self.timing["dimmer_s"] += time.perf_counter() - started

    def _inject(self, sim: Simulation) -> None:
        """Faults due now, and MRS's emergency landing on a large setpoint error."""
        started = time.perf_counter()
        self._inject_faults(sim)
        self.timing["faults_s"] += time.perf_counter() - started

    def _inject_faults(self, sim: Simulation) -> None:
        states = sim.states()
        if not self.faults.idle:
            self.faults.update(sim.time_s, states)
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
        events = list(self.faults.events) + list(self.run_events) + self.margin_watch.events
        events += [RunEvent(e.t_s, e.uav, e.kind, e.detail) for e in self.crew.events]
        events += [
            RunEvent(float(e["t"]), e["uav"], e["kind"], e["detail"])
            for e in self.safety_log.events()
        ]
        for name, fc in zip(self.names.fleet, self.sim.controllers, strict=True):
            events += [RunEvent(e.time_s, name, f"fc_{e.kind}", e.detail) for e in fc.events]
        return sorted(events, key=lambda e: e.t_s)

    def _check_contacts(self, sim: Simulation) -> None:
        if sim.data.ncon == 0 and not self.contacts.touching:
            return
        started = time.perf_counter()
        events = self._touchdowns(self.contacts.update(sim.data))
        self.sampler.metrics.add_contacts(events)
        self.timing["contacts_s"] += time.perf_counter() - started
        if events and self.config.limits.stop_on_collision:
            e = events[0]
            raise RunAbortError(
                "collision", f"{e.uav}/{e.geom} touched {e.other} at t = {e.time_s:.3f} s"
            )

    def _landing(self) -> set[str]:
        """UAVs landing (or landed) because of a fault: out of the crew, in LAND or disarmed."""
        return {
            name
            for name in self.crew.halted
            if self.sim.controller(name).mode in (Mode.LAND, Mode.DISARMED)
        }

    def _touchdowns(self, events):
        """Contacts of a UAV landing (or landed) by a fault with the static scene are touchdowns,
        recorded as events, not collisions: one event per UAV, its first contact (a hard landing
        bounces, and each bounce is a new contact)."""
        if not events or not self.crew.halted:
            return events
        kept = []
        uav_names = {u.name for u in self.fleet.uavs}
        landing = self._landing()
        for event in events:
            other_uav = event.other.split("/", 1)[0] in uav_names
            if event.uav in landing and not other_uav:
                if event.uav not in self._touched_down:
                    self._touched_down.add(event.uav)
                    detail = f"{event.geom} on {event.other}"
                    self.run_events.append(RunEvent(event.time_s, event.uav, "touchdown", detail))
            else:
                kept.append(event)
        return kept

    def _sample(self, sim: Simulation) -> None:
        """The metrics tick: abort checks, the scoring frame when due, the flight measures and
        the trajectory rows (:class:`FlightSampler`), the Rerun series."""
        started = time.perf_counter()
        data, t = sim.data, sim.time_s
        check_finite(data)
        segment = self.mission.path.segment_index_at(t)
        if self.config.scoring and self.lighting.due(segment, t):
            self._dim(sim)  # the scored frame sees the intensity set for its own poses
            self.lighting.record(
                segment,
                frame_state_from_data(
                    self.model, data, t, self.leader.camera_id, self._light_handles
                ),
            )
        measured = self.sampler.measure(data, t, segment, self._setpoints)
        self.margin_watch.update(
            t, measured.sample.clearance_m, measured.sample.separation_m, self._landing()
        )
        self.timing["metrics_s"] += time.perf_counter() - started
        started = time.perf_counter()
        plans = self.step_results[-1].plans if self.step_results else {}
        self.sampler.log_rows(
            data,
            measured,
            sim.states(),
            [fc.mode.value for fc in sim.controllers],
            self._setpoints,
            plans,
            self._last_solve,
        )
        self.timing["logging_s"] += time.perf_counter() - started
        if self.rerun is not None:
            rerun_started = time.perf_counter()
            self.rerun.log_step(
                t, self.fleet, data, self.step_results[-1].plans, self.names, measured.sample
            )
            self.timing["rerun_s"] += time.perf_counter() - rerun_started
        check_fly_away(
            self.names.fleet,
            measured.positions_m,
            measured.fc_error_m,
            self.scene.interior_min_m,
            self.scene.interior_max_m,
            self.config.limits,
            t,
        )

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
        index = self.mission.path.segment_index_at(t)
        heading = math.atan2(axis[1], axis[0])
        pixels = video.capture(sim.data, overlay, positions.mean(0), heading, t, index)
        if pixels is not None:  # None: rendered in workers, counted in _finish
            self.sampler.metrics.add_frame(t, index, pixels)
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
        progress = flight_bar(end_s, enabled=config.progress)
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
                    flight_postfix(
                        sim.time_s / max(elapsed, 1e-9),
                        self.mission.path.ooi_at(sim.time_s),
                        self.video,
                    ),
                    refresh=False,
                )
                progress.refresh()
                if STOP.requested:
                    raise RunAbortError(
                        "interrupted", f"{STOP.describe()} at t = {sim.time_s:.2f} s"
                    )
                if config.timeout_s is not None and elapsed > config.timeout_s:
                    raise RunAbortError(
                        "timeout", f"wall-clock budget {config.timeout_s:g} s spent"
                    )
            if config.duration_s is None or config.duration_s >= self.mission.end_time_s:
                self._check_goal()
            else:  # cut short on request: flown as asked, but the mission is not done
                status = "cut_short"
                reason = (
                    f"--duration {config.duration_s:g} s flown of the mission's "
                    f"{self.mission.end_time_s:g} s"
                )
        except RunAbortError as abort:
            status, reason = abort.status, abort.reason
        except KeyboardInterrupt:  # Ctrl-C without STOP installed, or a second stop signal
            what = f"second {STOP.describe()}" if STOP.insisted else "Ctrl-C"
            status, reason = "interrupted", f"{what} at t = {sim.time_s:.2f} s"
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
        """Hand what the flight left to :func:`finish_outputs`, which writes every output."""
        sim = self.sim
        if self.video is not None:  # frames rendered in workers: the backlog, then the counts
            interrupted = STOP.requested
            finished = self.video.finish_frames(
                stop=lambda: STOP.requested and not interrupted, progress=self.config.progress
            )
            for t, segment, pixels in finished:
                self.sampler.metrics.add_frame(t, segment, pixels)
        flown = FlownRun(
            mission=self.mission,
            scene=self.scene,
            seed=self.seed,
            config=self.config,
            exit_status=status,
            exit_reason=reason,
            started_utc=started_utc,
            wall_s=wall_s,
            sim_time_s=sim.time_s,
            steps=sim.tick,
            model=self.model,
            data=sim.data,
            uav_names=self.names.fleet,
            obstacle_map=self.obstacle_map,
            flight=self.sampler.metrics.summary(),
            log=self.sampler.log,
            tracking_cost=self.tracking_cost,
            mpc=MpcSummary.of(self.step_results, self.mpc.counters.by_status),
            events=tuple(self.events()),
            faults_injected=self.faults.injected,
            lighting_states=self.lighting.states,
            goal_distance_m=self.goal_distance_m(),
            timing=FlightTiming(**self.timing),
            video=self.video,
            rerun=self.rerun,
            safety_filter=(
                None if self.safety is None else self.safety_log.summary(self.names.fleet)
            ),
        )
        if not STOP.insisted:
            try:
                return finish_outputs(flown)
            except KeyboardInterrupt:  # a second stop signal while writing
                pass
        with STOP.shielded():  # stopped at once (lightcrew.run.signals): the essentials only
            return finish_outputs(essential_outputs_only(flown))


def essential_outputs_only(flown: FlownRun) -> FlownRun:
    """``flown`` cut to what keeps a stopped run's folder valid and fast to write (trajectory
    tables, metrics.json marked ``interrupted``): no light scores, plots, videos or Rerun
    recording (files of those already on disk are left, unlisted in metrics.json ``outputs``)."""
    from dataclasses import replace

    config = replace(flown.config, scoring=False, plots=False, video=None, rerun=False)
    reason = f"{flown.exit_reason}; outputs cut to the essentials by a second stop signal"
    return replace(
        flown, config=config, exit_status="interrupted", exit_reason=reason, video=None, rerun=None
    )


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


__all__ = ["MissionRun", "RunResult", "run_mission"]
