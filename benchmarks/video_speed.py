"""Wall time of runs with video: the README's main command (the tour) and the raking mission.

    python benchmarks/video_speed.py --json FILE [--duration S] [--raking-duration S]
        [--render-workers N] [--no-scoring] [--pass-frames K]

Each mission is run as ``lightcrew run`` runs it (``run_mission``: both videos, 640x480 at
10 fps, light scoring on unless ``--no-scoring``, the video rendered in ``--render-workers``
processes, default every core), in a temporary folder. ``--duration S`` flies only the first S
simulated seconds (the tour is 250 s): the JSON says so (``duration_s``, ``prefix``) and adds
``full_wall_s_estimate``, the setup plus the rest scaled linearly by the mission's length (a
rough figure: scoring renders per segment, and segments differ).

Writes ``{"tour": {"wall_s", "frames", "frames_per_s", "render_workers", ...},
"raking": {...}, "passes": {...}, "machine", "wall_s"}``. ``frames_per_s``: video frames
written per wall second of the whole run (setup, flight, rendering, scoring, writing).
``passes`` (``--pass-frames`` K > 0): ms per frame of each pass of a video frame on the tour's
first state, in this process: the preview with shadowed spots (1024² shadow map, 4x MSAA: the
video's), the same without MSAA and with 512² / 2048² shadow maps, the segmentation pass, the
overview and the H.264 encoding of both. The machine is shared: the load average at the start and
end of each part is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/machine_info.py, beside this script

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation.video import ChaseTracker, FramePasses, VideoConfig, VideoFiles
from lightcrew.evaluation.video_workers import default_render_workers
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import default_mission, scenes_dir
from lightcrew.run.config import RunConfig
from lightcrew.run.runner import MissionRun, run_mission

RAKING = "mosaic_wall/missions/raking.toml"


def machine() -> str:
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"load average at start {os.getloadavg()[0]:.2f}"
    )


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def run_one(mission: Path, duration_s: float | None, workers: int, scoring: bool) -> dict:
    """One run as ``lightcrew run`` does it; its wall time and frames."""
    load_start = _load()
    with tempfile.TemporaryDirectory(prefix="video_speed_") as folder:
        config = RunConfig(
            out_dir=Path(folder) / "run",
            video=VideoConfig(render_workers=workers),
            progress=False,
            duration_s=duration_s,
            scoring=scoring,
        )
        started = time.perf_counter()
        result = run_mission(mission, config)
        wall_s = time.perf_counter() - started
    m = result.metrics
    frames = m.video.frames if m.video is not None else 0
    t = m.timing
    per_frame = {
        f"{name}_ms_per_frame": round(1000.0 * value / frames, 1)
        for name, value in (
            ("preview", t.rendering_preview_s),
            ("segmentation", t.rendering_segmentation_s),
            ("overview", t.rendering_overview_s),
            ("encoding", t.encoding_s),
        )
        if frames and value is not None
    }
    figures = {
        "wall_s": round(wall_s, 1),
        "frames": frames,
        "frames_per_s": round(frames / wall_s, 3),
        "render_workers": workers,
        "duration_s": m.sim_time_s,
        "mission_s": m.planned_time_s,
        "prefix": m.sim_time_s < m.planned_time_s - 1e-6,
        "exit_status": m.exit_status,
        "scoring": scoring,
        "setup_s": round(t.setup_s, 1),
        "flight_wall_s": round(m.wall_time_s, 1),
        "after_flight_s": round(t.writing_s, 1),
        "lighting_s": None if t.lighting_s is None else round(t.lighting_s, 1),
        "realtime_factor": m.realtime_factor,
        **per_frame,
        "load_average_start": load_start,
        "load_average_end": _load(),
    }
    if figures["prefix"] and m.sim_time_s > 0:
        scale = m.planned_time_s / m.sim_time_s
        figures["full_wall_s_estimate"] = round(t.setup_s + (wall_s - t.setup_s) * scale, 0)
    return figures


def _ms(samples: list[float]) -> float:
    return round(1000.0 * statistics.median(samples), 1)


def pass_times(frames: int) -> dict:
    """ms per frame of each pass on the tour's first state (see the module docstring)."""
    load_start = _load()
    mission, scene, scene_model = load_mission_and_scene(default_mission())
    run = MissionRun(mission, scene, scene_model, RunConfig(out_dir=Path("."), scoring=False))
    model, data = run.model, run.data
    geoms = [g for u in run.followers for g in u.geom_ids]
    camera = run.leader.camera_id
    centroid = np.mean([data.xpos[u.body_id] for u in run.fleet.uavs], axis=0)
    view = ChaseTracker().next(centroid, 0.0)
    overlay = ["t =    0.0 s", "OoI: test", "technique: three point"]
    out: dict = {"frames": frames}
    default_samples = model.vis.quality.offsamples
    variants = [
        ("preview", 1024, default_samples),
        ("preview_no_msaa", 1024, 0),
        ("preview_shadow_512", 512, default_samples),
        ("preview_shadow_2048", 2048, default_samples),
    ]
    for name, shadow, samples in variants:
        model.vis.quality.offsamples = samples
        passes = FramePasses(
            model, camera, geoms, VideoConfig(shadow_size=shadow), cull_segmentation=False
        )
        try:
            times = {"preview": [], "segmentation": [], "overview": []}
            passes.render(data, overlay, view)  # warm-up
            for _ in range(frames):
                frame = passes.render(data, overlay, view)
                times["preview"].append(frame.preview_s)
                times["segmentation"].append(frame.segmentation_s)
                times["overview"].append(frame.overview_s)
        finally:
            passes.close()
        out[f"{name}_ms"] = _ms(times["preview"])
        if name == "preview_no_msaa":
            out["overview_no_msaa_ms"] = _ms(times["overview"])
        if name == "preview":
            out["segmentation_ms"] = _ms(times["segmentation"])
            out["overview_ms"] = _ms(times["overview"])
            with tempfile.TemporaryDirectory() as folder:
                files = VideoFiles(VideoConfig(), Path(folder))
                for _ in range(frames):
                    files.append(frame)
                files.close()
                out["encoding_ms"] = round(1000.0 * files.encode_s / frames, 1)
    model.vis.quality.offsamples = default_samples
    out["msaa_samples"] = int(default_samples)
    out["load_average_start"] = load_start
    out["load_average_end"] = _load()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=Path, required=True, help="where to write the results")
    parser.add_argument(
        "--duration", type=float, default=None, help="fly only S sim s of the tour (default all)"
    )
    parser.add_argument(
        "--raking-duration", type=float, default=None, help="fly only S sim s of the raking"
    )
    parser.add_argument(
        "--render-workers", type=int, default=None, help="video workers (default: every core)"
    )
    parser.add_argument("--no-scoring", action="store_true", help="runs without light scores")
    parser.add_argument("--pass-frames", type=int, default=5, help="frames per pass (0: skip)")
    parser.add_argument("--skip-raking", action="store_true", help="the tour only")
    args = parser.parse_args()
    started = time.perf_counter()
    workers = default_render_workers() if args.render_workers is None else args.render_workers
    results: dict = {"machine": machine()}
    print(f"machine: {results['machine']}", flush=True)
    runs = [("tour", default_mission(), args.duration)]
    if not args.skip_raking:
        runs.append(("raking", scenes_dir() / RAKING, args.raking_duration))
    for name, mission, duration in runs:
        print(
            f"{name}: {duration or 'whole mission'} sim s, {workers} render workers ...", flush=True
        )
        results[name] = run_one(mission, duration, workers, scoring=not args.no_scoring)
        print(json.dumps(results[name]), flush=True)
    if args.pass_frames > 0:
        results["passes"] = pass_times(args.pass_frames)
        print(json.dumps(results["passes"]), flush=True)
    results["wall_s"] = round(time.perf_counter() - started, 1)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"wall {results['wall_s']} s; wrote {args.json}")


if __name__ == "__main__":
    main()
