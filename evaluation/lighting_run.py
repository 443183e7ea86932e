"""Light scoring inside a closed-loop run: pick the frames while flying, score them at the end.

While the run flies, :class:`LightingSampler` says when a scoring frame of the current segment
falls due (the frame rule of :func:`~lightcrew.evaluation.lighting_frames.scoring_times`; a
segment with a light schedule, an RTI dome or a multi-azimuth rake: the end of each place's
hold, :func:`~lightcrew.controllers.light_dome.capture_times_s`) and
keeps the :class:`~lightcrew.evaluation.lighting_frames.FrameState` taken then (cheap: no
rendering during the flight). At the end, :func:`score_run_lighting` renders and scores each
segment, writes one contact sheet per scored segment (``lighting/segment_<k>_<ooi>.png``) and
``plots/lighting.png``, and returns the per-segment ``metrics.json`` entries.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from lightcrew.controllers.light_dome import capture_times_s
from lightcrew.evaluation.contact_sheet import write_contact_sheet
from lightcrew.evaluation.lighting_frames import DEFAULT_SETTLE_S, FrameState, scoring_times
from lightcrew.evaluation.lighting_plots import write_lighting_plot
from lightcrew.evaluation.lighting_results import SegmentLighting
from lightcrew.evaluation.lighting_scores import dose_by_ooi
from lightcrew.evaluation.ooi_scores import LightScorer, ScoringSettings
from lightcrew.mission.loader import Mission
from lightcrew.sim.scene import SceneInfo


class LightingSampler:
    """The scoring instants of every segment, and the states recorded at them."""

    def __init__(
        self, mission: Mission, frames: int = 1, settle_s: float = DEFAULT_SETTLE_S
    ) -> None:
        self._due = [
            list(capture_times_s(s.light_places))  # a dome or rake: a frame per place
            if s.light_places
            else list(scoring_times(s, frames, settle_s))
            for s in mission.segments
        ]
        self.states: dict[int, list[FrameState]] = {i: [] for i in range(len(self._due))}

    def due(self, segment_index: int, t_s: float) -> bool:
        """True once per scoring instant of ``segment_index`` that ``t_s`` (s) has reached."""
        pending = self._due[segment_index]
        if pending and t_s >= pending[0]:
            pending.pop(0)
            return True
        return False

    def record(self, segment_index: int, state: FrameState) -> None:
        self.states[segment_index].append(state)


@dataclass(frozen=True)
class RunLighting:
    """Scores of a run: ``results`` per scored segment, ``entries`` their metrics.json
    dicts keyed by segment index, ``dose_by_ooi``, the files written (relative to the output
    folder) and the wall time spent (s)."""

    results: tuple[SegmentLighting, ...]
    entries: dict[int, dict[str, object]]
    dose_by_ooi: dict[str, dict[str, float | bool | None]]
    outputs: tuple[str, ...] = ()
    wall_s: float = 0.0
    frame_rule: str = field(
        default=(
            "scoring_times: frames per segment at the middles of equal parts of "
            "[t_start + min(10 s, 0.4 * duration), t_end]"
        )
    )


def score_run_lighting(
    mission: Mission,
    scene: SceneInfo,
    states: dict[int, list[FrameState]],
    out_dir: Path | None = None,
    plots: bool = True,
    settings: ScoringSettings | None = None,
) -> RunLighting:
    """Score every segment with recorded states; write contact sheets and the summary plot
    under ``out_dir`` (nothing is written when it is None)."""
    started = time.perf_counter()
    results: tuple[SegmentLighting, ...] = ()
    if any(states.values()):  # a run stopped before its first scoring instant renders nothing
        with LightScorer(mission, scene, settings) as scorer:
            results = tuple(
                scorer.score_segment(index, segment_states)
                for index, segment_states in sorted(states.items())
                if segment_states
            )
    outputs: list[str] = []
    scheduled = {i: s for i, s in states.items() if mission.segments[i].light_places and s}
    if scheduled and results:  # RTI fits and fused rakes (lightcrew.evaluation.rti_run)
        from lightcrew.evaluation.rti_run import score_schedules

        extra, written = score_schedules(mission, scene, scheduled, out_dir, settings)
        results = tuple(
            replace(r, schedule=extra[r.segment_index]) if r.segment_index in extra else r
            for r in results
        )
        outputs += written
    entries = {r.segment_index: r.to_json() for r in results}
    if out_dir is not None:
        for r in results:
            sheet = out_dir / "lighting" / f"segment_{r.segment_index:02d}_{r.ooi}.png"
            outputs.append(str(write_contact_sheet(r, sheet).relative_to(out_dir)))
        if plots and results:
            plot = write_lighting_plot(list(results), out_dir / "plots" / "lighting.png")
            outputs.append(str(plot.relative_to(out_dir)))
    return RunLighting(
        results=results,
        entries=entries,
        dose_by_ooi=dose_by_ooi(list(results)),
        outputs=tuple(outputs),
        wall_s=time.perf_counter() - started,
    )
