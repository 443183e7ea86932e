"""Cost of an RTI capture of the mosaic wall: the flown capture (a closed-loop run of an RTI
mission: its flight time and its render, fit and scoring time), and the dome rendered with the
lights placed directly (the planned flight time, the render time and the fit per model).

    python benchmarks/rti_capture.py --json FILE --flown [--mission MISSION.toml]
    python benchmarks/rti_capture.py --json FILE [--width 480 --height 320]
        [--elevations 12,40 --azimuths 6] [--models lambert,ptm,hsh] [--layout-seed 7]

``--flown`` flies ``--mission`` (default: scenes/mosaic_wall/missions/rti.toml; no video)
with its light scores and reports, per RTI segment,
the capture's time (segment start to the last frame), the sim time and wall time of the whole
flight, the wall time of the light scoring (the RTI frames' render, fit and scores, with the
segment's other scores), and what the capture measured (metrics.json's ``rti`` entry).

For each OoI of ``scenes/mosaic_wall`` (and, with ``--layout-seed``, the mosaic of a freshly
generated layout with 8 protruding tiles, 8 tilted about x and 8 about z) the light dome
(``controllers/light_dome.py``: rings at the given elevations, ``--azimuths`` per ring, staggered,
``--radius`` from the target) is flown in plan: straight legs at ``--speed`` plus ``--hold`` per
frame (``place_sequence``: the capture's flight time; not a closed-loop flight), and counted
against the interior box and the wall clearance ``--r-a`` a flown light needs. Then the frames
are rendered with the light placed at each position, fitted per model, and scored: angular error
of the normal map against the scene's normals, relief recall/precision per defect class, dose.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.controllers import light_dome
from lightcrew.evaluation import relief_rti
from lightcrew.evaluation.light_renders import ScoringScene
from lightcrew.evaluation.photometric_model import Spotlight
from lightcrew.evaluation.relief_truth import load_relief_truth
from lightcrew.paths import scenes_dir
from lightcrew.sim.scene import load_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

from machine_info import cpu_model, write_json
from scenegen import mosaic_wall


def time_ooi(scene_path: Path, ooi_name: str, args: argparse.Namespace) -> dict[str, object]:
    info, _ = load_scene(scene_path)
    ooi = next(o for o in info.oois if o.name == ooi_name)
    azimuths = tuple(np.arange(args.azimuths) * 360.0 / args.azimuths)
    local = light_dome.ring_directions(tuple(args.elevations), azimuths)
    positions = light_dome.dome_positions(ooi.target_m, ooi.normal, local, args.radius)
    camera_m = ooi.target_m + 1.5 * np.asarray(ooi.normal)
    places = light_dome.place_sequence(positions, local, 0.0, camera_m, args.speed, args.hold)
    inside = light_dome.inside_box(positions, info.interior_min_m, info.interior_max_m, 0.0)
    offset = (positions - ooi.target_m) @ np.asarray(ooi.normal, dtype=float)
    truth = load_relief_truth(info.path, ooi.body)
    entry: dict[str, object] = {
        "scene": str(scene_path),
        "ooi": ooi_name,
        "frames": len(positions),
        "positions_inside_interior": int(inside.sum()),
        "positions_r_a_off_the_surface": int(np.sum(offset >= args.r_a)),
        "capture_flight_s": round(light_dome.capture_time_s(places, 0.0), 1),
        "models": {},
    }
    like = Spotlight.aimed_at(positions[0], ooi.target_m)
    for model in args.models:
        start = time.perf_counter()
        with ScoringScene(
            info.path, args.width, args.height, max_lights=1, shadowsize=args.shadowsize
        ) as sc:
            built = time.perf_counter()
            with tempfile.TemporaryDirectory() as out:
                result = relief_rti.capture_and_score(
                    sc,
                    ooi,
                    truth,
                    positions,
                    like,
                    model=model,
                    hold_s=args.hold,
                    out_dir=Path(out),
                )
        total = time.perf_counter() - start
        summary = result.to_json()
        summary.pop("outputs")
        summary["scene_build_s"] = round(built - start, 2)
        summary["render_fit_score_write_s"] = round(total - (built - start), 2)
        entry["models"][model] = summary  # type: ignore[index]
        print(json.dumps({ooi_name: {model: summary}}, default=float), file=sys.stderr)
    return entry


def flown(args: argparse.Namespace) -> dict[str, object]:
    from lightcrew.run.config import RunConfig
    from lightcrew.run.runner import run_mission

    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        config = RunConfig(out_dir=Path(folder), video=None, progress=False, plots=False)
        result = run_mission(args.mission, config)
        wall = time.perf_counter() - started
        metrics = json.loads((Path(folder) / "metrics.json").read_text())
    captures = []
    for entry in metrics["lighting"]:
        rti = entry.get("rti")
        if rti is None:
            continue
        rti = {k: v for k, v in rti.items() if k != "outputs"}
        captures.append({"segment": entry["segment"], "ooi": entry["ooi"], **rti})
    return {
        "mission": str(args.mission),
        "exit_status": result.exit_status,
        "sim_time_s": metrics["sim_time_s"],
        "flight_wall_s": metrics["wall_time_s"],
        "lighting_scoring_wall_s": metrics["timing"]["lighting_s"],
        "run_wall_s": round(wall, 1),
        "collisions": metrics["collisions"],
        "fov_intrusion_s": metrics["fov_intrusion_s"],
        "lighting_held": [
            {"segment": h["segment"], "shot_lost": h["shot_lost"],
             "lit_fraction": {r: v["lit_fraction"] for r, v in h["roles"].items()}}
            for h in metrics["lighting_held"]
        ],
        "captures": captures,
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=320)
    parser.add_argument("--shadowsize", type=int, default=4096)
    parser.add_argument(
        "--elevations", type=lambda s: [float(v) for v in s.split(",")], default=[12.0, 40.0]
    )
    parser.add_argument("--azimuths", type=int, default=6, help="lights per ring")
    parser.add_argument("--radius", type=float, default=1.5, help="dome radius, m")
    parser.add_argument("--speed", type=float, default=0.4, help="planning speed, m/s")
    parser.add_argument("--hold", type=float, default=2.0, help="hold per frame, s")
    parser.add_argument(
        "--r-a", type=float, default=0.55, help="wall clearance a flown light needs (raking.toml)"
    )
    parser.add_argument("--models", type=lambda s: s.split(","), default=["lambert"])
    parser.add_argument("--oois", type=lambda s: s.split(","), default=["mosaic", "plaster"])
    parser.add_argument("--layout-seed", type=int, default=None)
    parser.add_argument("--flown", action="store_true", help="fly --mission instead (above)")
    parser.add_argument(
        "--mission", type=Path, default=scenes_dir() / "mosaic_wall" / "missions" / "rti.toml"
    )
    args = parser.parse_args()
    start = time.perf_counter()
    if args.flown:
        results: dict[str, object] = {
            "flown": flown(args),
            "wall_s": round(time.perf_counter() - start, 1),
            "load_average": list(os.getloadavg()),
            "machine": (
                f"{cpu_model()}, {os.cpu_count()} cores, mujoco {version('mujoco')}, "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
            ),
        }
        write_json(args.json, json.loads(json.dumps(results, default=float)))
        print(json.dumps(results, indent=2, default=float))
        return
    entries = [time_ooi(scenes_dir() / "mosaic_wall" / "scene.xml", o, args) for o in args.oois]
    with tempfile.TemporaryDirectory() as folder:
        if args.layout_seed is not None:
            layout = mosaic_wall.MosaicLayout(
                seed=args.layout_seed, protruding=8, tilted=0, tilted_x=8, tilted_z=8
            )
            scene = mosaic_wall.build(Path(folder), layout)
            entries.append(time_ooi(scene, "mosaic", args))
    results = {
        "captures": entries,
        "settings": {k: v for k, v in vars(args).items() if k != "json"},
        "wall_s": round(time.perf_counter() - start, 1),
        "load_average": list(os.getloadavg()),
        "machine": (
            f"{cpu_model()}, {os.cpu_count()} cores, mujoco {version('mujoco')}, "
            f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}"
        ),
    }
    results["settings"]["json"] = str(args.json)
    write_json(args.json, json.loads(json.dumps(results, default=float)))
    print(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    main()
