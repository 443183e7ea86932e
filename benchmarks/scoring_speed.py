"""Cost of scoring the light per OoI segment, renders counted, on the expert plan of two missions.

    python benchmarks/scoring_speed.py --json FILE [--repeats 3] [--run-realtime-factor 1.0]

For ``saint_nicholas/missions/ci_short.toml`` (two three-point segments) and
``mosaic_wall/missions/raking.toml`` (two side-light segments with relief detection and the
frontal reference), each segment is scored at its selected frame (one per segment, mid-way
through the settled part: ``lightcrew.evaluation.lighting_frames.scoring_times``). Reports the
median wall time per segment (ms) over ``--repeats`` runs, split into building the scoring
scenes (once per run: compile + GL contexts) and scoring, and the scoring's share of a run's
wall time assuming the closed loop runs at ``--run-realtime-factor`` simulated s per wall s.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from importlib.metadata import version
from pathlib import Path

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation.lighting_frames import planned_frame_state, scoring_times
from lightcrew.evaluation.ooi_scores import LightScorer
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir

MISSIONS = ("saint_nicholas/missions/ci_short.toml", "mosaic_wall/missions/raking.toml")


def time_mission(relative: str, repeats: int, realtime_factor: float) -> dict[str, object]:
    mission, scene, _ = load_mission_and_scene(scenes_dir() / relative)
    setup_s: list[float] = []
    per_segment: dict[int, list[float]] = {i: [] for i in range(len(mission.segments))}
    for _ in range(repeats):
        start = time.perf_counter()
        with LightScorer(mission, scene) as scorer:
            setup_s.append(time.perf_counter() - start)
            for i, segment in enumerate(mission.segments):
                states = [
                    planned_frame_state(mission, scene, float(t)) for t in scoring_times(segment)
                ]
                start = time.perf_counter()
                scorer.score_segment(i, states)
                per_segment[i].append(time.perf_counter() - start)
    segments = [
        {
            "segment": i,
            "ooi": mission.segments[i].ooi,
            "technique": mission.segments[i].technique,
            "frames": 1,
            "ms": round(1000 * statistics.median(times), 1),
            "ms_min": round(1000 * min(times), 1),
            "ms_max": round(1000 * max(times), 1),
        }
        for i, times in per_segment.items()
    ]
    total_s = statistics.median(setup_s) + sum(s["ms"] for s in segments) / 1000  # type: ignore[misc]
    run_wall_s = mission.end_time_s / realtime_factor
    return {
        "mission": relative,
        "mission_s": mission.end_time_s,
        "setup_ms": round(1000 * statistics.median(setup_s), 1),
        "segments": segments,
        "scoring_total_s": round(total_s, 2),
        "share_of_run_pct": round(100 * total_s / (run_wall_s + total_s), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--run-realtime-factor",
        type=float,
        default=1.0,
        help="simulated s per wall s of the closed-loop run the share is computed against",
    )
    args = parser.parse_args()
    results = {
        "missions": [time_mission(m, args.repeats, args.run_realtime_factor) for m in MISSIONS],
        "run_realtime_factor": args.run_realtime_factor,
        "repeats": args.repeats,
        "machine": (
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, mujoco {version('mujoco')}, "
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
        ),
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
