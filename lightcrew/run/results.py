"""What one run gives back, typed: :class:`RunMetrics` and :class:`RunResult`.

:class:`RunMetrics` holds every number of ``metrics.json`` (docs/outputs.md), rounded as
written; :func:`lightcrew.run.outputs.finish_outputs` builds it once at the end of the run, and
:func:`to_json` here is the one place it becomes the metrics.json document (key order included:
downstream tools read the file). :class:`RunResult` carries it with the output folder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lightcrew.evaluation.flight_metrics import FlightSummary, SegmentGeometry
from lightcrew.evaluation.gate_types import SegmentHeld
from lightcrew.evaluation.metrics_json import SCHEMA_VERSION, jsonable

if TYPE_CHECKING:
    from lightcrew.controllers.plans import StepResult
    from lightcrew.evaluation.geom_probes import ContactEvent
    from lightcrew.evaluation.ooi_scores import SegmentLighting
    from lightcrew.run.faults import RunEvent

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
class FlightTiming:
    """Wall time of the flight, s: set-up, the loop, and the loop's tasks
    (:data:`TASK_TIMING_KEYS`), as the runner measured them."""

    setup_s: float
    loop_s: float
    mpc_s: float
    setpoint_link_s: float
    contacts_s: float
    metrics_s: float
    logging_s: float
    rerun_s: float
    dimmer_s: float
    faults_s: float


@dataclass(frozen=True)
class RunTiming(FlightTiming):
    """Wall time of the whole run, s (``timing`` in metrics.json, keys sorted, ms rounding).

    The flight's parts, then: ``rerun_s`` includes closing the recording; physics is
    ``mj_step``'s cost measured after the flight times the number of steps; flight control is
    the rest of the loop; writing covers every output, scoring included; total is the flight
    and the writing. Rendering and encoding only with video, ``lighting_s`` only when scored.
    """

    physics_s: float
    flight_control_s: float
    writing_s: float
    total_s: float
    rendering_s: float | None = None
    rendering_preview_s: float | None = None
    rendering_segmentation_s: float | None = None
    rendering_overview_s: float | None = None
    encoding_s: float | None = None
    lighting_s: float | None = None


@dataclass(frozen=True)
class MpcSummary:
    """The formation MPC over the run: steps, solve and step times (median, 95th percentile,
    largest; None without steps), ms, failed solves, solves by solver status, relaxed solves."""

    steps: int
    solve_ms_median: float | None
    solve_ms_p95: float | None
    step_ms_median: float | None
    step_ms_max: float | None
    failures: int
    by_status: Mapping[str, int]
    relaxed_solves: int

    @classmethod
    def of(cls, steps: Sequence[StepResult], by_status: Mapping[str, int]) -> MpcSummary:
        solve_ms = [r.solver_time_ms for r in steps]
        step_ms = [r.solver_time_ms + r.glue_time_ms for r in steps]
        return cls(
            steps=len(steps),
            solve_ms_median=float(np.median(solve_ms)) if steps else None,
            solve_ms_p95=float(np.percentile(solve_ms, 95)) if steps else None,
            step_ms_median=float(np.median(step_ms)) if steps else None,
            step_ms_max=float(np.max(step_ms)) if steps else None,
            failures=int(sum(r.failures for r in steps)),
            by_status={k: int(v) for k, v in sorted(by_status.items())},
            relaxed_solves=int(sum(s.relaxed_m > 0 for r in steps for s in r.solves)),
        )


@dataclass(frozen=True)
class ListedFault:
    """A fault the mission (or ``--fault``) lists, its parameters with defaults filled."""

    kind: str
    uav: str | None
    t_s: float
    params: Mapping[str, Any]


@dataclass(frozen=True)
class FaultsSummary:
    """The faults listed and how many injections happened."""

    listed: tuple[ListedFault, ...]
    injected: int


@dataclass(frozen=True)
class VideoSummary:
    """Frames written to the preview video, its rate (frames per simulated s) and size, px."""

    frames: int
    fps: float
    width: int
    height: int


@dataclass(frozen=True)
class ScoringSummary:
    """Whether the light was scored, which segments were, from how many recorded frames, the
    rule that picked them and the renderer that drew them (``frames``, ``frame_rule`` and
    ``renderer``: None when not scored)."""

    enabled: bool
    segments_scored: tuple[int, ...] = ()
    frames: int | None = None
    frame_rule: str | None = None
    renderer: str | None = None


@dataclass(frozen=True)
class LightingEntry:
    """One path segment under ``lighting``: the flown geometry, the time each member was out of
    the formation during it (s, by UAV; rounded to ms), and the light scores when it was
    scored."""

    flight: SegmentGeometry
    crew_out_s: Mapping[str, float]
    scores: SegmentLighting | None = None

    @property
    def shot_lost(self) -> bool:
        """A member was out of the formation for part of the segment: safety won over the shot."""
        return bool(self.crew_out_s)

    @property
    def shot_lost_reason(self) -> str | None:
        if not self.crew_out_s:
            return None
        return "out of formation: " + ", ".join(
            f"{uav} {seconds:g} s" for uav, seconds in sorted(self.crew_out_s.items())
        )


@dataclass(frozen=True)
class RunMetrics:
    """The numbers of one run's metrics.json (docs/outputs.md), rounded as written.

    Times in s (``sim_time_s``, ``planned_time_s`` to the µs, ``wall_time_s`` to the ms),
    distances in m; ``realtime_factor`` is None when no wall time passed. ``flight``: the flight
    fields (:class:`~lightcrew.evaluation.flight_metrics.FlightSummary`; their ``lighting`` is
    in ``lighting`` here, with the crew and the scores). ``lighting_held``: the lighting gate
    per segment (:mod:`lightcrew.evaluation.lighting_gate`). ``lighting_dose_by_ooi``: None when not
    scored. ``outputs``: the files written, relative to the output folder, sorted.
    """

    mission: str
    mission_file: str
    scene: str
    seed: int
    exit_status: str
    exit_reason: str
    sim_time_s: float
    planned_time_s: float
    started_utc: str
    wall_time_s: float
    realtime_factor: float | None
    flight: FlightSummary
    lighting: tuple[LightingEntry, ...]
    lighting_held: tuple[SegmentHeld, ...]
    min_origin_clearance_m: float | None
    final_goal_distance_m: float
    r_a_m: float
    r_s_m: float
    mpc: MpcSummary
    safety_filter: Mapping[str, Any] | None
    faults: FaultsSummary
    events: tuple[RunEvent, ...]
    video: VideoSummary | None
    outputs: tuple[str, ...]
    lighting_scoring: ScoringSummary
    lighting_dose_by_ooi: Mapping[str, Mapping[str, float | bool | None]] | None
    timing: RunTiming

    @property
    def completed(self) -> bool:
        return self.exit_status == "completed"

    @property
    def shots_lost(self) -> tuple[SegmentHeld, ...]:
        """The segments whose shot the lighting gate lost (explained by a fault or not)."""
        return tuple(h for h in self.lighting_held if h.shot_lost)


@dataclass(frozen=True)
class RunResult:
    """How a run ended and where its outputs are; ``metrics``: what metrics.json holds."""

    metrics: RunMetrics
    out_dir: Path

    @property
    def exit_status(self) -> str:
        return self.metrics.exit_status

    @property
    def reason(self) -> str:
        return self.metrics.exit_reason

    @property
    def completed(self) -> bool:
        return self.metrics.completed


# ----------------------------------------------------------------------------- to JSON


def to_json(metrics: RunMetrics) -> dict[str, Any]:
    """The metrics.json document of ``metrics``: JSON data, keys in the file's order."""
    m, flight = metrics, metrics.flight
    document: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "mission": m.mission,
        "mission_file": m.mission_file,
        "scene": m.scene,
        "seed": m.seed,
        "exit_status": m.exit_status,
        "exit_reason": m.exit_reason,
        "completed": m.completed,
        "partial": not m.completed,
        "sim_time_s": m.sim_time_s,
        "planned_time_s": m.planned_time_s,
        "started_utc": m.started_utc,
        "wall_time_s": m.wall_time_s,
        "realtime_factor": m.realtime_factor,
        "collisions": flight.collisions,
        "collision_events": [_collision(e) for e in flight.collision_events],
        "min_clearance_m": flight.min_clearance_m,
        "min_clearance_by_uav_m": flight.min_clearance_by_uav_m,
        "min_separation_m": flight.min_separation_m,
        "fov_intrusion_s": flight.fov_intrusion_s,
        "fov_intrusion_frustum_s": flight.fov_intrusion_frustum_s,
        "fov_intrusion_video_s": flight.fov_intrusion_video_s,
        "min_frustum_distance_m": flight.min_frustum_distance_m,
        "tracking_rmse_m": flight.tracking_rmse_m,
        "heading_rmse_deg": flight.heading_rmse_deg,
        "fc_tracking_error_m": _fields(flight.fc_tracking_error_m),
        "lighting": [_lighting(entry) for entry in m.lighting],
        "lighting_held": [held.to_json() for held in m.lighting_held],
        "min_origin_clearance_m": m.min_origin_clearance_m,
        "final_goal_distance_m": m.final_goal_distance_m,
        "r_a_m": m.r_a_m,
        "r_s_m": m.r_s_m,
        "mpc": _fields(m.mpc),
        "safety_filter": m.safety_filter,
        "faults": {
            "listed": [
                {"kind": f.kind, "uav": f.uav, "t_s": f.t_s, "params": _fault_params(f.params)}
                for f in m.faults.listed
            ],
            "injected": m.faults.injected,
        },
        "events": [
            {"t": round(e.t_s, 3), "uav": e.uav, "kind": e.kind, "detail": e.detail}
            for e in m.events
        ],
        "video": None if m.video is None else _fields(m.video),
        "outputs": list(m.outputs),
        "lighting_scoring": _scoring(m.lighting_scoring),
    }
    if m.lighting_dose_by_ooi is not None:
        document["lighting_dose_by_ooi"] = m.lighting_dose_by_ooi
    document["timing"] = {
        f.name: round(value, 3)
        for f in sorted(fields(m.timing), key=lambda f: f.name)
        if (value := getattr(m.timing, f.name)) is not None
    }
    return jsonable(document)


def _fields(value) -> dict[str, Any]:
    """A flat dataclass as a dict, in field order."""
    return {f.name: getattr(value, f.name) for f in fields(value)}


def _collision(e: ContactEvent) -> dict[str, Any]:
    return {
        "t_s": e.time_s,
        "uav": e.uav,
        "geom": e.geom,
        "other": e.other,
        "distance_m": e.distance_m,
    }


def _lighting(entry: LightingEntry) -> dict[str, Any]:
    out = _fields(entry.flight)
    out["crew_out_s"] = entry.crew_out_s
    out["shot_lost"] = entry.shot_lost
    if entry.shot_lost:
        out["shot_lost_reason"] = entry.shot_lost_reason
    if entry.scores is not None:
        out.update(entry.scores.to_json())
    return out


def _scoring(scoring: ScoringSummary) -> dict[str, Any]:
    if not scoring.enabled:
        return {"enabled": False, "segments_scored": [], "frame_rule": None}
    return {
        "enabled": True,
        "segments_scored": list(scoring.segments_scored),
        "frames": scoring.frames,
        "frame_rule": scoring.frame_rule,
        "renderer": scoring.renderer,
    }


def _fault_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """A fault's parameters as the mission states them: an unbounded value (a duration of
    ``inf``: forever) is the text ``"inf"``, so it does not read as unset (null)."""
    return {
        key: str(value) if isinstance(value, float) and math.isinf(value) else value
        for key, value in params.items()
    }
