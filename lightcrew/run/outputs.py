"""End of a run: close the recorders, reduce the metrics, write every output (docs/outputs.md).

The runner hands over a :class:`FlownRun` when the loop stops (what the flight left: its
summaries, tables, events, recorders and timing); :func:`finish_outputs` writes the files,
builds the run's :class:`~lightcrew.run.results.RunMetrics` once and writes it as metrics.json
(:func:`~lightcrew.run.results.to_json`).

Light scoring (renders of the frames recorded in flight, contact sheets, ``plots/lighting.png``)
runs here when ``RunConfig.scoring`` is on; its scores join the flight's ``lighting`` entry of
each segment and its wall time is ``timing.lighting_s``.

Also splits the wall-clock time: the MPC, the setpoint link, metrics, logging, rendering,
encoding and Rerun are timed where they run; physics is ``mj_step``'s cost measured on a copy of
the final state times the number of steps; flight control is the rest of the loop (the
estimator, the flight controllers and the loop itself). With the video rendered in worker
processes (``VideoConfig.render_workers`` > 1) the rendering and encoding times are the
workers' summed over processes, the loop's share is only the recording of the frame states, and
the wait for the frames left after the flight counts in ``writing_s``.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from lightcrew.evaluation.gate_folder import flight_from_run_folder
from lightcrew.evaluation.gate_mission import lighting_gate_for_mission
from lightcrew.evaluation.lighting_run import score_run_lighting
from lightcrew.evaluation.metrics_json import write_metrics
from lightcrew.evaluation.ooi_scores import ScoringSettings
from lightcrew.evaluation.plots import cost_series, plot_costs, plot_trajectories
from lightcrew.evaluation.preflight_geometry import outline
from lightcrew.run.rescue import OutputsNotWrittenError, describe, is_storage_error, save_essentials
from lightcrew.run.results import (
    TASK_TIMING_KEYS,
    FaultsSummary,
    FlightTiming,
    LightingEntry,
    ListedFault,
    MpcSummary,
    RunMetrics,
    RunResult,
    RunTiming,
    ScoringSummary,
    VideoSummary,
    to_json,
)
from lightcrew.run.signals import STOP

if TYPE_CHECKING:
    from lightcrew.controllers.obstacle_map import ObstacleMap
    from lightcrew.evaluation.flight_metrics import FlightSummary
    from lightcrew.evaluation.lighting_frames import FrameState
    from lightcrew.evaluation.rerun_log import RerunLog
    from lightcrew.evaluation.trajectory_log import TrajectoryLog
    from lightcrew.evaluation.video import RunVideo
    from lightcrew.evaluation.video_workers import DeferredVideo
    from lightcrew.mission.loader import Mission
    from lightcrew.run.config import RunConfig
    from lightcrew.run.faults import RunEvent
    from lightcrew.sim.scene import SceneInfo

LOGGER = logging.getLogger(__name__)
PHYSICS_CALIBRATION_STEPS = 500


@dataclass(frozen=True, eq=False)
class FlownRun:
    """What a flight leaves for the end of the run.

    ``exit_status``/``exit_reason``: how it ended; ``started_utc``: when (ISO 8601, s);
    ``wall_s``: the flight's wall time, s; ``sim_time_s`` and ``steps``: simulated time, s, and
    physics steps flown; ``model``/``data``: the fleet's model and the final state (for the
    physics calibration); ``uav_names``: the fleet, leader first; ``flight``, ``log``,
    ``tracking_cost`` (per UAV: (time s, tracking cost) of each position solve), ``mpc``:
    the flight's summaries and tables; ``events``: its timeline, sorted by time;
    ``lighting_states``: the scoring frames recorded per segment index; ``goal_distance_m``:
    the leader's final distance to the path's end, m; ``video``/``rerun``: the recorders, still
    open (None when off).
    """

    mission: Mission
    scene: SceneInfo
    seed: int
    config: RunConfig
    exit_status: str
    exit_reason: str
    started_utc: str
    wall_s: float
    sim_time_s: float
    steps: int
    model: mujoco.MjModel
    data: mujoco.MjData
    uav_names: tuple[str, ...]
    obstacle_map: ObstacleMap
    flight: FlightSummary
    log: TrajectoryLog
    tracking_cost: Mapping[str, Sequence[tuple[float, float]]]
    mpc: MpcSummary
    events: tuple[RunEvent, ...]
    faults_injected: int
    lighting_states: Mapping[int, Sequence[FrameState]]
    goal_distance_m: float
    timing: FlightTiming
    video: RunVideo | DeferredVideo | None = None
    rerun: RerunLog | None = None
    safety_filter: Mapping[str, Any] | None = None


def physics_step_s(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Seconds per ``mj_step`` of ``model`` from a copy of ``data`` (controls held), s."""
    scratch = copy.copy(data)
    started = time.perf_counter()
    for _ in range(PHYSICS_CALIBRATION_STEPS):
        mujoco.mj_step(model, scratch)
    return (time.perf_counter() - started) / PHYSICS_CALIBRATION_STEPS


def _origin_clearance(run: FlownRun) -> float | None:
    """Smallest distance of any UAV's body origin to the obstacle map over the logged rows, m.

    This is what the MPC's hard constraint r_a bounds (plus the flight controller's error).
    """
    points = [
        np.column_stack([f["x_m"], f["y_m"], f["z_m"]])
        for f in (run.log.frame(n) for n in run.uav_names)
        if len(f)
    ]
    if not points:
        return None
    return float(np.min(run.obstacle_map.signed_distance(np.vstack(points))))


def _write_plots(run: FlownRun) -> list:
    frames = {name: run.log.frame(name) for name in run.uav_names}
    leader = frames[run.uav_names[0]]
    if not len(leader):
        return []
    times = leader["t_s"].to_numpy()
    positions = {n: f[["x_m", "y_m", "z_m"]].to_numpy() for n, f in frames.items() if len(f)}
    n = min(len(p) for p in positions.values())
    positions = {k: v[:n] for k, v in positions.items()}
    times = times[:n]
    outlines = []
    for obstacle in run.obstacle_map.obstacles:
        if obstacle.name.startswith("height_limit"):  # the floor/ceiling slabs cover everything
            continue
        try:
            outlines.append(outline(obstacle, (0, 1)))
        except ValueError:
            continue
    folder = run.config.out_dir / "plots"
    title = f"{run.mission.name} (seed {run.seed})"
    return [
        plot_trajectories(
            folder / "trajectories.png",
            times,
            positions,
            run.mission.path.position_at(times),
            leader["gimbal_yaw_rad"].to_numpy()[:n],
            outlines,
            title,
        ),
        plot_costs(
            folder / "cost.png",
            {name: cost_series(frame) for name, frame in frames.items()},
            title,
            _plot_events(run.events),
            [(s.t_start_s, f"→ {s.ooi}") for s in run.mission.segments[1:]],
        ),
    ]


def _plot_events(events: Sequence[RunEvent]) -> list[tuple[float, str]]:
    """(time s, label) of the injections and the crew's detections and reactions."""
    shown = ("fault_", "lost_", "avoiding_lost", "rejoined", "brake", "role_change", "emergency",
             "touchdown")  # fmt: skip
    return [(e.t_s, f"{e.uav or 'world'}: {e.kind}") for e in events
            if e.kind.startswith(shown)]  # fmt: skip


def _deferred(run: FlownRun) -> bool:
    """True when the video was rendered in worker processes (its passes ran outside the loop)."""
    return run.video is not None and hasattr(run.video, "record_s")


def finish_outputs(run: FlownRun) -> RunResult:
    """Close the recorders, write the trajectories, plots, light scores and metrics.json.

    A full disk or a refused write (:func:`~lightcrew.run.rescue.is_storage_error`) saves the
    essentials where it can (:func:`~lightcrew.run.rescue.save_essentials`) and raises
    :class:`~lightcrew.run.rescue.OutputsNotWrittenError` naming where they are (exit 2)."""
    try:
        return _write_outputs(run)
    except OSError as error:
        if not is_storage_error(error):
            raise
        cause = error
    with STOP.shielded():  # short writes: the flight's tables must not be lost too
        saved = save_essentials(
            lambda folder: _write_outputs(_essentials(run, folder, cause)),
            run.config.out_dir,
            run.mission.name,
        )
    folder = None if saved is None else saved[1]
    raise OutputsNotWrittenError(run.config.out_dir, cause, folder, folder == run.config.out_dir)


def _essentials(run: FlownRun, folder: Path, error: OSError) -> FlownRun:
    """``run`` cut to its trajectory tables and metrics.json, written into ``folder``."""
    config = replace(
        run.config, out_dir=folder, scoring=False, plots=False, video=None, rerun=False
    )
    reason = f"{run.exit_reason}; outputs cut to the essentials: {describe(error)}"
    return replace(run, config=config, exit_reason=reason, video=None, rerun=None)


def _write_outputs(run: FlownRun) -> RunResult:
    config = run.config
    writing_started = time.perf_counter()
    outputs: list[str] = []
    video_timing: dict[str, float] = {}
    drain_s = 0.0
    if run.video is not None:
        video = run.video
        video.close()
        drain_s = getattr(video, "drain_s", 0.0)  # the worker backlog, after the flight
        outputs += [str(p.name) for p in (video.preview_path, video.overview_path) if p]
        video_timing = {
            "rendering_s": video.render_s,
            "rendering_preview_s": video.preview_s,
            "rendering_segmentation_s": video.segmentation_s,
            "rendering_overview_s": video.overview_s,
            "encoding_s": video.encode_s,
        }
    rerun_close_s = 0.0
    if run.rerun is not None:
        started = time.perf_counter()
        run.rerun.log_events(run.events)
        run.rerun.close()
        rerun_close_s = time.perf_counter() - started
        outputs.append("recording.rrd")
    traj_paths = run.log.write(config.out_dir / "trajectories", config.trajectory_format)
    outputs += [str(p.relative_to(config.out_dir)) for p in traj_paths]
    # The lighting gate from what was flown (the tables just written, the run's events).
    flown = flight_from_run_folder(config.out_dir, run.mission, events=run.events)
    lighting_held = lighting_gate_for_mission(
        run.mission, run.scene, flown, run.obstacle_map, faults=run.mission.faults
    )
    if config.plots:
        outputs += [str(p.relative_to(config.out_dir)) for p in _write_plots(run)]
    lit = None
    if config.scoring:
        lit = score_run_lighting(
            run.mission,
            run.scene,
            run.lighting_states,
            config.out_dir,
            plots=config.plots,
            settings=ScoringSettings(renderer=config.renderer),
        )
        outputs += list(lit.outputs)
    physics_s = physics_step_s(run.model, run.data) * run.steps
    flight_timing = {**asdict(run.timing), "rerun_s": run.timing.rerun_s + rerun_close_s}
    # Video in workers: the loop only recorded states (and encoded what came back).
    deferred = _deferred(run)
    in_loop = () if deferred else ("rendering_s", "encoding_s")
    in_tasks = sum(
        flight_timing[k] if k in flight_timing else video_timing.get(k, 0.0)
        for k in (*TASK_TIMING_KEYS, *in_loop)
    ) + (run.video.record_s if deferred else 0.0)
    # The scores without the images kept for the contact sheets (written above).
    scored = lit.results if lit is not None else ()
    scores = {r.segment_index: replace(r, images=None) for r in scored}
    lighting = tuple(
        LightingEntry(geometry, crew_out, scores.get(index))
        for index, (geometry, crew_out) in enumerate(
            zip(run.flight.lighting, crew_out_by_segment(run.events, run.mission), strict=False)
        )
    )
    video_summary = None
    if config.video is not None and run.video is not None:
        video_summary = VideoSummary(
            run.video.frames, config.video.fps, config.video.width, config.video.height
        )
    scoring = ScoringSummary(enabled=False)
    if lit is not None:
        scoring = ScoringSummary(
            enabled=True,
            segments_scored=tuple(sorted(scores)),
            frames=sum(len(v) for v in run.lighting_states.values()),
            frame_rule=lit.frame_rule,
            renderer=config.renderer,
        )
    origin_clearance_m = _origin_clearance(run)
    writing_s = time.perf_counter() - writing_started + drain_s
    timing = RunTiming(
        **flight_timing,
        **video_timing,
        lighting_s=None if lit is None else lit.wall_s,
        physics_s=physics_s,
        flight_control_s=max(run.timing.loop_s - in_tasks - physics_s, 0.0),
        writing_s=writing_s,
        total_s=run.wall_s + writing_s,  # flight + every output, scoring included
    )
    params = run.mission.mpc
    metrics = RunMetrics(
        mission=run.mission.name,
        mission_file=run.mission.file.name,
        scene=run.scene.name,
        seed=run.seed,
        exit_status=run.exit_status,
        exit_reason=run.exit_reason,
        sim_time_s=round(run.sim_time_s, 6),
        planned_time_s=round(run.mission.end_time_s, 6),
        started_utc=run.started_utc,
        wall_time_s=round(run.wall_s, 3),
        realtime_factor=round(run.sim_time_s / run.wall_s, 3) if run.wall_s > 0 else None,
        flight=run.flight,
        lighting=lighting,
        lighting_held=lighting_held,
        min_origin_clearance_m=origin_clearance_m,
        final_goal_distance_m=round(run.goal_distance_m, 6),
        r_a_m=params.r_a_m,
        r_s_m=params.r_s_m,
        mpc=run.mpc,
        safety_filter=run.safety_filter,
        faults=FaultsSummary(
            tuple(ListedFault(f.kind, f.uav, f.t_s, dict(f.params)) for f in run.mission.faults),
            run.faults_injected,
        ),
        events=run.events,
        video=video_summary,
        outputs=tuple(sorted([*outputs, "metrics.json"])),
        lighting_scoring=scoring,
        lighting_dose_by_ooi=None if lit is None else lit.dose_by_ooi,
        timing=timing,
    )
    write_metrics(config.out_dir / "metrics.json", to_json(metrics))
    _write_report(config.out_dir)
    return RunResult(metrics, config.out_dir)


def _write_report(out_dir: Path) -> None:
    """report.html from the files just written; a report that fails never costs the run (the
    failure is logged and ``lightcrew report DIR`` rebuilds it)."""
    from lightcrew.evaluation.report import write_run_report

    try:
        write_run_report(out_dir)
    except Exception as error:
        LOGGER.warning(
            "report.html not written (%s); rebuild it with: lightcrew report %s", error, out_dir
        )


OUT_OF_FORMATION = {"mpc_halted", "lost_plan_timeout", "lost_off_plan", "brake", "emergency_land"}
"""Events after which a member no longer flies its part of the shot."""
BACK_IN_FORMATION = {"mpc_resumed", "rejoined", "mpc_recovered"}


def crew_out_by_segment(events: Sequence[RunEvent], mission: Mission) -> list[dict[str, float]]:
    """Per path segment, the time each member was out of the formation during it (halted, lost
    by the others, braking or landing), s by UAV, rounded to ms; only members that were."""
    out_intervals: dict[str, list[list[float]]] = {}
    for event in events:
        if event.uav is None:
            continue
        spans = out_intervals.setdefault(event.uav, [])
        if event.kind in OUT_OF_FORMATION and (not spans or spans[-1][1] < math.inf):
            spans.append([event.t_s, math.inf])
        elif event.kind in BACK_IN_FORMATION and spans and spans[-1][1] == math.inf:
            spans[-1][1] = event.t_s
    out = []
    for segment in mission.segments:
        out_s: dict[str, float] = {}
        for uav, spans in out_intervals.items():
            overlap = sum(
                max(0.0, min(end, segment.t_end_s) - max(start, segment.t_start_s))
                for start, end in spans
            )
            if overlap > 0:
                out_s[uav] = round(overlap, 3)
        out.append(out_s)
    return out
