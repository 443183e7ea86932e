"""Narrow passages under localisation noise: fly every fixture at each speed for N seeds.

    python benchmarks/narrow_passages.py --seeds 20 --speeds 0.6,1.5 \
        --json benchmarks/narrow_passages.json

The fixtures are tools/scenegen/narrow_passages.py's (1.2 / 1.6 / 2.0 m gates in 0.05-0.1 m
grilles, a 2 m corridor between pilasters, a low lamp over the path; the committed copies are
tests/data/narrow/), generated into the work folder for the speeds asked: a speed is the
mission's ``v_max_m_s`` and the speed its legs are timed at (1.5 m/s is the default v_max).
Every run adds the Monte Carlo's localisation noise (scenes/batches/monte_carlo.toml: 1 cm /
2 cm/s white noise, 2 mm/sqrt(s) drift, 3 cm on teammates' positions) to the mission, seeds
0..N-1, no video, no scoring, flown by lightcrew.batch's process pool. Written:

``{fixture: {speed: {"runs", "collisions", "min_hull_clearance_m", "completed_rate",
"passed_rate", "min_separation_m", "filter_setpoints_changed"}}, "machine", "wall_s", "seeds",
"failures"}`` where ``min_hull_clearance_m`` is metrics.json's ``min_clearance_m`` (exact
distance of the collision geoms to the scene), ``min_separation_m`` the closest two UAVs'
hulls came, and ``passed_rate`` the share of runs whose three UAVs all ended beyond the
passage (x > 0.5 m).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from machine_info import cpu_model, write_json  # noqa: E402
from scenegen.narrow_passages import FIXTURES, NOISE, speed_tag, write_all  # noqa: E402

PASSED_X_M = 0.5
"""A UAV that ends east of this has passed the passage (at x = 0, at most 0.75 m deep)."""


def machine() -> dict[str, object]:
    """CPU model, core count and load when the benchmark started."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "load_at_start": os.getloadavg()[0]}


def _toml_value(value) -> str:
    return json.dumps(value)  # strings, numbers and lists of them read the same in TOML


def batch_spec(missions: list[Path], seeds: int) -> str:
    """The batch spec (docs/batch.md) flying ``missions`` x seeds with the noise added, as
    ``[[run]]`` entries seed by seed (so an interrupted benchmark has every fixture at the
    seeds it reached; rerun with the same ``--keep`` to resume)."""
    params = ", ".join(f"{k} = {_toml_value(v)}" for k, v in NOISE["params"].items())
    lines = [
        "[batch]",
        'name = "narrow_passages"',
        "scoring = false",
        "video = false",
        "",
        "[[faults.noise]]",
        f'kind = "{NOISE["kind"]}"',
        f"t_s = {NOISE['t_s']}",
        f"params = {{ {params} }}",
        "",
    ]
    for seed in range(seeds):
        for mission in missions:
            lines += [
                "[[run]]",
                f"mission = {_toml_value(str(mission))}",
                f"seed = {seed}",
                'faults = "mission+noise"',
                "",
            ]
    return "\n".join(lines)


def passed(run_folder: Path) -> bool:
    """Did every UAV end beyond the passage (its trajectory's last x > PASSED_X_M)?"""
    import pandas as pd

    files = sorted((run_folder / "trajectories").glob("*.parquet"))
    if not files:
        return False
    return all(
        float(pd.read_parquet(f, columns=["x_m"])["x_m"].iloc[-1]) > PASSED_X_M for f in files
    )


def summarise(rows: list[dict]) -> dict[str, object]:
    """One fixture-speed cell from its runs' rows."""
    flown = rows

    def smallest(key: str):
        values = [r["metrics"][key] for r in flown if r["metrics"].get(key) is not None]
        return min(values) if values else None

    changed = 0
    for r in flown:
        safety = r["metrics"].get("safety_filter") or {}
        changed += sum((safety.get("setpoints_changed") or {}).values())
    return {
        "runs": len(rows),
        "collisions": int(sum(int(r["metrics"]["collisions"]) for r in flown)),
        "min_hull_clearance_m": smallest("min_clearance_m"),
        "completed_rate": sum(r["metrics"]["exit_status"] == "completed" for r in flown)
        / max(len(rows), 1),
        "passed_rate": sum(r["passed"] for r in rows) / max(len(rows), 1),
        "min_separation_m": smallest("min_separation_m"),
        "filter_setpoints_changed": changed,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0..N-1 per fixture and speed")
    parser.add_argument("--speeds", default="0.6,1.5", help="m/s, comma-separated")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--only", default="", help="fixtures to fly, comma-separated (all)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--keep", type=Path, default=None, help="keep fixtures and runs here")
    args = parser.parse_args()

    import lightcrew  # noqa: F401  (MUJOCO_GL before mujoco)
    from lightcrew.batch.runner import RUNS_FOLDER, run_batch
    from lightcrew.batch.spec import load_batch_spec
    from lightcrew.batch.task import FAILURE_FILE, complete_metrics, run_folder

    started = time.perf_counter()
    info = machine()
    speeds = tuple(float(s) for s in args.speeds.split(","))
    work = args.keep or Path(tempfile.mkdtemp(prefix="narrow_passages-"))
    fixtures = write_all(work / "fixtures", speeds)
    wanted = [f.name for f in FIXTURES if not args.only or f.name in args.only.split(",")]
    missions = [m for name in wanted for m in fixtures[name]]
    spec_file = work / "narrow_passages.toml"
    spec_file.write_text(batch_spec(missions, args.seeds))
    spec = load_batch_spec(spec_file)
    try:
        run_batch(spec, work / "batch", workers=args.workers, progress=True)
    except KeyboardInterrupt:  # the runs finished so far are summarised
        print("interrupted: summarising the runs finished so far")

    figures: dict[str, object] = {}
    failures = []
    for name in wanted:
        cells = {}
        for speed, mission in zip(speeds, fixtures[name], strict=True):
            rows = []
            for task in spec.tasks:
                if Path(task.mission_path) != mission.resolve():
                    continue
                folder = run_folder(work / "batch" / RUNS_FOLDER, task.run_id)
                metrics = complete_metrics(folder)
                if metrics is None:
                    if (folder / FAILURE_FILE).exists():
                        failures.append(f"{task.run_id}: failed: {folder / FAILURE_FILE}")
                    continue  # not flown (interrupted)
                rows.append({"metrics": metrics, "passed": passed(folder)})
                if metrics["collisions"] or metrics["exit_status"] != "completed":
                    failures.append(
                        f"{task.run_id}: {metrics['exit_status']}: {metrics['exit_reason']} "
                        f"{metrics.get('collision_events')}"
                    )
                elif not rows[-1]["passed"]:
                    failures.append(f"{task.run_id}: a UAV did not pass ({folder})")
            cells[f"{speed:g}"] = summarise(rows)
            print(f"{name:>14} {speed_tag(speed):>5}: {cells[f'{speed:g}']}")
        figures[name] = cells
    figures["seeds_asked"] = args.seeds
    figures["machine"] = info
    figures["wall_s"] = round(time.perf_counter() - started, 1)
    figures["failures"] = failures
    for line in failures:
        print("  failed:", line)
    print(f"machine: {info}; wall {figures['wall_s']} s; runs kept in {work}")
    if args.json:
        write_json(args.json, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
