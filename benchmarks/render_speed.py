"""Frame time of the classic and the Filament renderer side by side, and their calibration.

    python benchmarks/render_speed.py --json FILE [--frames 10] [--images docs/images]

One 640x480 frame of ``scenes/saint_nicholas`` as the camera UAV films it on the tour
(``missions/tour.toml`` at ``--time-s``, the expert plan: camera on the path, key and fill
spotlights at their formation positions aimed at the OoI, at the mission's intensity (the
airframe's 5000 cd), both casting shadows; the light UAVs' stand-in hulls drawn), in the scoring
scene (``ScoringScene``, which draws diffuse light only) at the video's shadow-map size (1024).
Each renderer draws ``--frames`` frames after one warm-up frame (the first Filament frame builds
its pipelines: reported apart as ``first_frame_ms``); a frame is ``update_scene`` + ``render``
(the tone-mapped video frame for Filament).

``scoring_frame_ms``: one light-scoring frame of the same state at the scoring size (320x240):
every pass of ``ScoringScene.render_passes`` (full, full without drone shadows, each light
alone, albedo, segmentation) with each renderer drawing the light, median of
``--scoring-frames``.

Also reports the photometric calibration of both renderers' linear readout
(``lightcrew.evaluation.render_calibration``: five points at 5000 cd; ``photometric_error_pct``
is the largest |error| of the five), one point in the field beyond the beam
(``field_point``: 25 deg off axis, where Filament's spot ramp falls below ``cos^9``), and the
machine (CPU, the Vulkan device Filament chose).

``--images DIR`` also writes the same frame from both renderers: ``render_<kind>_three_point.png``
(this frame) and ``render_<kind>_raking.png`` (``mosaic_wall/missions/raking.toml``, the side
light on the mosaic at its first scoring instant).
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

import imageio.v3 as iio
import numpy as np
from machine_info import cpu_model, write_json  # benchmarks/machine_info.py, beside this

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation.light_renders import ScoringScene
from lightcrew.evaluation.lighting_frames import planned_frame_state, scoring_times
from lightcrew.evaluation.render_calibration import (
    CalibrationPoint,
    calibrate,
    off_axis_point,
)
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir
from lightcrew.sim import render_filament
from lightcrew.sim.render import make_renderer

TOUR = "saint_nicholas/missions/tour.toml"
RAKING = "mosaic_wall/missions/raking.toml"
VIDEO_SHADOW_SIZE = 1024
SCORING_SIZE = (320, 240)
FIELD_POINT = CalibrationPoint(
    "25 deg off axis, frontal 1.0 m (beyond the beam)",
    (-0.1, 0.0, 1.0),
    (-0.1, 0.0, 0.0),
    off_axis_point(np.array([-0.1, 0.0, 1.0]), np.array([-0.1, 0.0, 0.0]), 25.0),
)


def _cpu() -> str:
    return cpu_model()


def _gpu() -> str:
    try:
        import subprocess

        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,driver_version", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def _scoring_frame_ms(kind: str, t_s: float, frames: int) -> float:
    """Median wall time of every scoring pass of the tour frame at ``t_s``, drawn by ``kind``,
    ms."""
    mission, scene, _ = load_mission_and_scene(scenes_dir() / TOUR)
    state = planned_frame_state(mission, scene, t_s)
    with ScoringScene(scene.path, *SCORING_SIZE, max_lights=len(state.lights), renderer=kind) as sc:
        sc.render_passes(state.camera, state.lights, state.drones)  # warm-up
        times = []
        for _ in range(frames):
            start = time.perf_counter()
            sc.render_passes(state.camera, state.lights, state.drones)
            times.append(1000.0 * (time.perf_counter() - start))
    return round(statistics.median(times), 1)


def _scene_for(relative: str, t_s: float | None, width: int, height: int, shadowsize: int):
    mission, scene, _ = load_mission_and_scene(scenes_dir() / relative)
    if t_s is None:
        t_s = float(scoring_times(mission.path.segments[0])[0])
    state = planned_frame_state(mission, scene, t_s)
    lights = len(state.lights)
    sc = ScoringScene(scene.path, width, height, max_lights=lights, shadowsize=shadowsize)
    sc.pose(state.camera, state.lights, state.drones)
    # The full frame: every spotlight and the scene's own lights, no albedo light.
    sc.model.light_active[sc.light_ids] = np.arange(len(sc.light_ids)) < lights
    sc.model.light_active[sc.albedo_light_id] = False
    return sc, state


def _time_frames(renderer, sc: ScoringScene, frames: int) -> tuple[float, list[float], np.ndarray]:
    start = time.perf_counter()
    renderer.update_scene(sc.data, camera=sc.camera_id)
    image = renderer.render()
    first_ms = 1000.0 * (time.perf_counter() - start)
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        renderer.update_scene(sc.data, camera=sc.camera_id)
        image = renderer.render()
        times.append(1000.0 * (time.perf_counter() - start))
    return first_ms, times, image


def _summary(first_ms: float, times: list[float]) -> dict[str, float]:
    return {
        "frame_ms_median": round(statistics.median(times), 1),
        "frame_ms_p95": round(float(np.percentile(times, 95)), 1),
        "frame_ms_min": round(min(times), 1),
        "first_frame_ms": round(first_ms, 1),
        "frames": len(times),
    }


def _write_images(out_dir: Path, name: str, images: dict[str, np.ndarray]) -> list[str]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for kind, image in images.items():
        path = out_dir / f"render_{kind}_{name}.png"
        iio.imwrite(path, image)
        written.append(str(path))
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--frames", type=int, default=10)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--time-s", type=float, default=20.0, help="tour time of the frame")
    parser.add_argument("--images", type=Path, default=None, help="write PNGs of both here")
    parser.add_argument("--scoring-frames", type=int, default=3)
    args = parser.parse_args()

    sc, state = _scene_for(TOUR, args.time_s, args.width, args.height, VIDEO_SHADOW_SIZE)
    results: dict[str, object] = {}
    images: dict[str, np.ndarray] = {}
    with sc:
        classic = sc.renderer
        first, times, images["classic"] = _time_frames(classic, sc, args.frames)
        results["classic"] = _summary(first, times)
        start = time.perf_counter()
        filament = make_renderer(sc.model, args.width, args.height, kind="filament")
        setup_ms = 1000.0 * (time.perf_counter() - start)
        with filament:
            first, times, images["filament"] = _time_frames(filament, sc, args.frames)
            results["filament"] = _summary(first, times) | {"setup_ms": round(setup_ms, 1)}
    written = _write_images(args.images, "three_point", images) if args.images else []
    if args.images:
        rake, _ = _scene_for(RAKING, None, args.width, args.height, 4096)
        with rake:
            shots = {}
            rake.renderer.update_scene(rake.data, camera=rake.camera_id)
            shots["classic"] = rake.renderer.render()
            with make_renderer(rake.model, args.width, args.height, kind="filament") as fr:
                fr.update_scene(rake.data, camera=rake.camera_id)
                shots["filament"] = fr.render()
        written += _write_images(args.images, "raking", shots)

    for kind in ("classic", "filament"):
        results[kind]["scoring_frame_ms"] = _scoring_frame_ms(
            kind, args.time_s, args.scoring_frames
        )
    calibration = {kind: calibrate(kind) for kind in ("classic", "filament")}
    field = {kind: calibrate(kind, points=(FIELD_POINT,))[0] for kind in calibration}
    results.update(
        {
            "photometric_error_pct": {
                kind: round(max(abs(r.error_pct) for r in points), 2)
                for kind, points in calibration.items()
            },
            "calibration_points": [
                {
                    "label": c.label,
                    "model_level": round(c.predicted, 4),
                    **{kind: round(calibration[kind][i].error_pct, 2) for kind in calibration},
                }
                for i, c in enumerate(calibration["classic"])
            ],
            "calibration_intensity_cd": calibration["classic"][0].intensity_cd,
            "field_point": {
                "label": FIELD_POINT.label,
                "model_level": round(field["classic"].predicted, 4),
                **{kind: round(r.error_pct, 2) for kind, r in field.items()},
            },
            "filament_cone": vars(render_filament.filament_cone()),
            "width": args.width,
            "height": args.height,
            "lights": len(state.lights),
            "shadow_map_size": VIDEO_SHADOW_SIZE,
            "scene": "saint_nicholas",
            "frame": f"{TOUR} at t = {args.time_s} s (expert plan)",
            "machine": (
                f"{_cpu()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
                f"GPU {_gpu() or 'none'}, Filament on Vulkan device "
                f"'{render_filament.filament_device()}', classic on MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL')}, Python {platform.python_version()}, "
                f"mujoco {version('mujoco')}"
            ),
            "images": written,
        }
    )
    write_json(args.json, results)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
