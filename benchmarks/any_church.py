"""Churches nobody tuned for: generate K random interiors with missions and fly them.

    python benchmarks/any_church.py --churches 20 --seed 0 --json out/any_church.json
    python benchmarks/any_church.py --churches 20 --cruise-m-s 1.5 --json out/fast.json

Each church comes from tools/scenegen/random_church.py (nave and aisles of random size, column
rows, a screen or a thin grille with an opening, galleries, chandeliers, OoIs on walls, columns,
altars and screens; one church in four a narrow chapel with a 1.2–2.0 m gate and a low lamp),
with a generated 3–4 segment mission (both techniques, one expert waypoint inside an obstacle on
purpose). Every mission is flown headless (`lightcrew run --no-video --no-scoring`) in worker
processes, and the flight figures and the lighting gate (``lighting_held`` in metrics.json) are
summarised:

``{"churches", "runs", "completed_rate", "collisions", "fov_intrusion_s", "segments",
"lit_segment_rate", "lit_fraction_p10", "lit_fraction_median", "wall_s"}`` plus the machine,
the per-run rows and what failed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from machine_info import cpu_model, write_json  # noqa: E402
from scenegen.random_church import CRUISE_SPEED_M_S, write_church  # noqa: E402


def machine() -> dict[str, object]:
    """CPU model, core count and load when the benchmark started."""
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "load_at_start": os.getloadavg()[0]}


def fly(mission: Path, out: Path, timeout_s: float) -> dict[str, object]:
    """One headless run; its metrics.json as a dict (or the failure)."""
    command = [
        sys.executable,
        "-m",
        "lightcrew.cli",
        "run",
        str(mission),
        "--out",
        str(out),
        "--no-video",
        "--no-scoring",
        "--quiet",
        "--timeout",
        str(timeout_s),
    ]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    metrics_file = out / "metrics.json"
    if not metrics_file.exists():
        return {"mission": str(mission), "error": done.stderr.strip()[-500:], "wall_s": wall}
    metrics = json.loads(metrics_file.read_text())
    metrics["wall_s_total"] = wall
    return metrics


def summarise(rows: list[dict[str, object]], churches: int, wall_s: float) -> dict[str, object]:
    """The benchmark's figures from the runs' metrics (module doc)."""
    flown = [r for r in rows if "error" not in r]
    lit_fractions, segments, lit_segments, failures = [], 0, 0, []
    for r in flown:
        held = r.get("lighting_held") or []
        for entry in held:
            segments += 1
            fractions = [role["lit_fraction"] for role in entry["roles"].values()]
            lit_fractions.append(min(fractions) if fractions else 0.0)
            if not entry["shot_lost"]:
                lit_segments += 1
            else:
                failures.append(f"{r['mission']}: {entry['ooi']}: {entry['shot_lost_reason']}")
        if r["exit_status"] != "completed":
            failures.append(f"{r['mission']}: {r['exit_status']}: {r.get('exit_reason')}")
        if r["collisions"]:
            failures.append(f"{r['mission']}: collision {r.get('collision_events')}")
    failures += [f"{r['mission']}: did not run: {r['error']}" for r in rows if "error" in r]
    fractions = np.array(lit_fractions) if lit_fractions else np.array([np.nan])
    return {
        "churches": churches,
        "runs": len(rows),
        "completed_rate": sum(r.get("exit_status") == "completed" for r in rows)
        / max(len(rows), 1),
        "collisions": int(sum(int(r["collisions"]) for r in flown)),
        "fov_intrusion_s": float(sum(float(r.get("fov_intrusion_s") or 0.0) for r in flown)),
        "segments": segments,
        "lit_segment_rate": lit_segments / segments if segments else None,
        "lit_fraction_p10": float(np.nanpercentile(fractions, 10)),
        "lit_fraction_median": float(np.nanmedian(fractions)),
        "min_clearance_m": min((float(r["min_clearance_m"]) for r in flown), default=None),
        "wall_s": wall_s,
        "failures": failures,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--churches", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--keep", type=Path, default=None, help="keep churches and runs here")
    parser.add_argument("--timeout", type=float, default=1800.0, help="wall s per run")
    parser.add_argument(
        "--cruise-m-s",
        type=float,
        default=CRUISE_SPEED_M_S,
        help=f"speed the missions' transits are timed at, m/s (default {CRUISE_SPEED_M_S})",
    )
    args = parser.parse_args()
    started = time.perf_counter()
    info = machine()
    work = args.keep or Path(tempfile.mkdtemp(prefix="any_church-"))
    missions = [
        write_church(work / "churches", args.seed, i, cruise_m_s=args.cruise_m_s)
        for i in range(args.churches)
    ]
    outs = [work / "runs" / m.parent.parent.name for m in missions]
    with ThreadPoolExecutor(args.workers) as pool:  # each run is its own process
        rows = list(
            pool.map(lambda mo: fly(mo[0], mo[1], args.timeout), zip(missions, outs, strict=True))
        )
    for row, mission in zip(rows, missions, strict=True):
        row["mission"] = mission.parent.parent.name
    figures = summarise(rows, args.churches, time.perf_counter() - started)
    figures["seed"] = args.seed
    figures["cruise_m_s"] = args.cruise_m_s
    figures["machine"] = info
    figures["per_run"] = [
        {
            "church": r["mission"],
            "exit_status": r.get("exit_status", "error"),
            "collisions": r.get("collisions"),
            "fov_intrusion_s": r.get("fov_intrusion_s"),
            "min_clearance_m": r.get("min_clearance_m"),
            "lit": [not e["shot_lost"] for e in r.get("lighting_held") or []],
            "wall_s": r.get("wall_s_total", r.get("wall_s")),
        }
        for r in rows
    ]
    for key in (
        "churches",
        "runs",
        "completed_rate",
        "collisions",
        "fov_intrusion_s",
        "segments",
        "lit_segment_rate",
        "lit_fraction_p10",
        "lit_fraction_median",
        "min_clearance_m",
        "wall_s",
    ):
        print(f"{key:>20}: {figures[key]}")
    for line in figures["failures"]:
        print("  failed:", line)
    print(f"machine: {info}")
    if args.json:
        write_json(args.json, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
