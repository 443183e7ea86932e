"""End of a run: close the recorders, reduce the metrics, write every output (docs/outputs.md).

Light scoring (renders of the frames recorded in flight, contact sheets, ``plots/lighting.png``)
runs here when ``RunConfig.scoring`` is on; its entries are merged into the flight's ``lighting``
list per segment and its wall time is ``timing.lighting_s``.

Also splits the wall-clock time: the MPC, the setpoint link, metrics, logging, rendering,
encoding and Rerun are timed where they run; physics is ``mj_step``'s cost measured on a copy of
the final state times the number of steps; flight control is the rest of the loop (the
estimator, the flight controllers and the loop itself).
"""

from __future__ import annotations

import copy
import math
import time
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from lightcrew.evaluation.lighting_run import RunLighting, score_run_lighting
from lightcrew.evaluation.metrics_json import read_metrics, write_metrics
from lightcrew.evaluation.plots import plot_costs, plot_trajectories
from lightcrew.evaluation.preflight_geometry import outline

if TYPE_CHECKING:
    from lightcrew.run.runner import MissionRun, RunResult

PHYSICS_CALIBRATION_STEPS = 500


def physics_step_s(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    """Seconds per ``mj_step`` of ``model`` from a copy of ``data`` (controls held), s."""
    scratch = copy.copy(data)
    started = time.perf_counter()
    for _ in range(PHYSICS_CALIBRATION_STEPS):
        mujoco.mj_step(model, scratch)
    return (time.perf_counter() - started) / PHYSICS_CALIBRATION_STEPS


def _mpc_summary(run: MissionRun) -> dict[str, Any]:
    steps = run.step_results
    solve_ms = [r.solver_time_ms for r in steps]
    step_ms = [r.solver_time_ms + r.glue_time_ms for r in steps]
    counters = run.mpc.counters
    return {
        "steps": len(steps),
        "solve_ms_median": float(np.median(solve_ms)) if steps else None,
        "solve_ms_p95": float(np.percentile(solve_ms, 95)) if steps else None,
        "step_ms_median": float(np.median(step_ms)) if steps else None,
        "step_ms_max": float(np.max(step_ms)) if steps else None,
        "failures": int(sum(r.failures for r in steps)),
        "by_status": {k: int(v) for k, v in sorted(counters.by_status.items())},
        "relaxed_solves": int(sum(s.relaxed_m > 0 for r in steps for s in r.solves)),
    }


def _origin_clearance(run: MissionRun) -> float | None:
    """Smallest distance of any UAV's body origin to the obstacle map over the logged rows, m.

    This is what the MPC's hard constraint r_a bounds (plus the flight controller's error).
    """
    points = [
        np.column_stack([f["x_m"], f["y_m"], f["z_m"]])
        for f in (run.log.frame(n) for n in run.names.fleet)
        if len(f)
    ]
    if not points:
        return None
    return float(np.min(run.obstacle_map.signed_distance(np.vstack(points))))


def _write_plots(run: MissionRun) -> list:
    frames = {name: run.log.frame(name) for name in run.names.fleet}
    leader = frames[run.names.fleet[0]]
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
        plot_costs(folder / "cost.png", run.tracking_cost, title, _plot_events(run)),
    ]


def _plot_events(run: MissionRun) -> list[tuple[float, str]]:
    """(time s, label) of the injections and the crew's detections and reactions."""
    shown = ("fault_", "lost_", "rejoined", "brake", "role_change", "emergency", "touchdown")
    return [(e.t_s, f"{e.uav or 'world'}: {e.kind}") for e in run.events()
            if e.kind.startswith(shown)]  # fmt: skip


def _scoring_summary(run: MissionRun, lit: RunLighting | None) -> dict[str, Any]:
    """Whether the light was scored, which segments were, and by which frame rule."""
    if lit is None:
        return {"enabled": False, "segments_scored": [], "frame_rule": None}
    return {
        "enabled": True,
        "segments_scored": sorted(lit.entries),
        "frames": sum(len(v) for v in run.lighting.states.values()),
        "frame_rule": lit.frame_rule,
    }


def finish_outputs(
    run: MissionRun, status: str, reason: str, wall_s: float, started_utc: str
) -> RunResult:
    from lightcrew.run.runner import RunResult

    config, sim, timing = run.config, run.sim, run.timing
    writing_started = time.perf_counter()
    outputs: list[str] = []
    if run.video is not None:
        run.video.close()
        outputs += [str(p.name) for p in (run.video.preview_path, run.video.overview_path) if p]
        timing["rendering_s"] = run.video.render_s
        timing["rendering_preview_s"] = run.video.preview_s
        timing["rendering_segmentation_s"] = run.video.segmentation_s
        timing["rendering_overview_s"] = run.video.overview_s
        timing["encoding_s"] = run.video.encode_s
    if run.rerun is not None:
        started = time.perf_counter()
        run.rerun.log_events(run.events())
        run.rerun.close()
        timing["rerun_s"] += time.perf_counter() - started
        outputs.append("recording.rrd")
    traj_paths = run.log.write(config.out_dir / "trajectories", config.trajectory_format)
    outputs += [str(p.relative_to(config.out_dir)) for p in traj_paths]
    if config.plots:
        outputs += [str(p.relative_to(config.out_dir)) for p in _write_plots(run)]
    lit = None
    if config.scoring:
        lit = score_run_lighting(
            run.mission, run.scene, run.lighting.states, config.out_dir, plots=config.plots
        )
        timing["lighting_s"] = lit.wall_s
        outputs += list(lit.outputs)
    physics_s = physics_step_s(run.model, sim.data) * sim.tick
    from lightcrew.run.runner import TASK_TIMING_KEYS

    in_tasks = sum(timing.get(k, 0.0) for k in (*TASK_TIMING_KEYS, "rendering_s", "encoding_s"))
    timing["physics_s"] = physics_s
    timing["flight_control_s"] = max(timing["loop_s"] - in_tasks - physics_s, 0.0)
    flight = run.metrics.summary()
    events = run.events()
    sim_time = sim.time_s
    params = run.mission.mpc
    metrics: dict[str, Any] = {
        "mission": run.mission.name,
        "mission_file": run.mission.file.name,
        "scene": run.scene.name,
        "seed": run.seed,
        "exit_status": status,
        "exit_reason": reason,
        "completed": status == "completed",
        "partial": status != "completed",
        "sim_time_s": round(sim_time, 6),
        "planned_time_s": round(run.mission.end_time_s, 6),
        "started_utc": started_utc,
        "wall_time_s": round(wall_s, 3),
        "realtime_factor": round(sim_time / wall_s, 3) if wall_s > 0 else None,
        **flight,
        "min_origin_clearance_m": _origin_clearance(run),
        "final_goal_distance_m": round(run.goal_distance_m(), 6),
        "r_a_m": params.r_a_m,
        "r_s_m": params.r_s_m,
        "mpc": _mpc_summary(run),
        "faults": {
            "listed": [
                {"kind": f.kind, "uav": f.uav, "t_s": f.t_s, "params": _jsonable(f.params)}
                for f in run.mission.faults
            ],
            "injected": run.faults.injected,
        },
        "events": [e.as_dict() for e in events],
        "video": None
        if config.video is None
        else {
            "frames": run.video.frames,
            "fps": config.video.fps,
            "width": config.video.width,
            "height": config.video.height,
        },
        "outputs": sorted([*outputs, "metrics.json"]),
    }
    _mark_lost_shots(metrics["lighting"], events, run)
    metrics["lighting_scoring"] = _scoring_summary(run, lit)
    if lit is not None:
        for i, entry in enumerate(metrics["lighting"]):
            entry.update(lit.entries.get(i, {}))
        metrics["lighting_dose_by_ooi"] = lit.dose_by_ooi
    timing["writing_s"] = time.perf_counter() - writing_started
    timing["total_s"] = wall_s + timing["writing_s"]  # flight + every output, scoring included
    metrics["timing"] = {k: round(v, 3) for k, v in sorted(timing.items())}
    written = read_metrics(write_metrics(config.out_dir / "metrics.json", metrics))
    return RunResult(status, reason, written, config.out_dir)


OUT_OF_FORMATION = {"mpc_halted", "lost_plan_timeout", "lost_off_plan", "brake", "emergency_land"}
"""Events after which a member no longer flies its part of the shot."""
BACK_IN_FORMATION = {"mpc_resumed", "rejoined", "mpc_recovered"}


def _jsonable(params) -> dict:
    out = {}
    for key, value in params.items():
        if isinstance(value, float) and not math.isfinite(value):
            value = None if math.isnan(value) else str(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[key] = value
    return out


def _mark_lost_shots(lighting: list[dict], events, run) -> None:
    """``shot_lost`` per segment: a member was out of the formation (halted, lost by the
    others, braking or landing) for part of it; safety won over the shot there."""
    out_intervals: dict[str, list[list[float]]] = {}
    for event in events:
        if event.uav is None:
            continue
        spans = out_intervals.setdefault(event.uav, [])
        if event.kind in OUT_OF_FORMATION and (not spans or spans[-1][1] < math.inf):
            spans.append([event.t_s, math.inf])
        elif event.kind in BACK_IN_FORMATION and spans and spans[-1][1] == math.inf:
            spans[-1][1] = event.t_s
    for entry, segment in zip(lighting, run.mission.segments, strict=False):
        out_s: dict[str, float] = {}
        for uav, spans in out_intervals.items():
            overlap = sum(
                max(0.0, min(end, segment.t_end_s) - max(start, segment.t_start_s))
                for start, end in spans
            )
            if overlap > 0:
                out_s[uav] = round(overlap, 3)
        entry["crew_out_s"] = out_s
        entry["shot_lost"] = bool(out_s)
        if out_s:
            entry["shot_lost_reason"] = "out of formation: " + ", ".join(
                f"{uav} {seconds:g} s" for uav, seconds in sorted(out_s.items())
            )
