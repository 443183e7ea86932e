"""Planned missions in churches nobody tuned for: plan, validate and fly K random interiors.

    python benchmarks/plan_any_church.py --churches 20 --seed 0 --json out/plan_any_church.json

Each church comes from tools/scenegen/random_church.py exactly as benchmarks/any_church.py
makes it (``write_church``; its generated expert mission is not used). For each one:

1. ``plan --all --skip-unfilmable`` (:func:`lightcrew.plan.planner.plan_mission`, shortest
   order by default): the OoIs the planner refused, with the constraint each failed;
2. the written mission loaded back by the validator (``lightcrew validate``): its warnings;
3. ``lightcrew check`` with the lighting gate on and no video, one run at a time in its own
   process: passed (exit 0) or the verdict, collisions, view intrusion, shots lit;
4. with ``--repair``, the generated expert mission (one waypoint inside an obstacle on
   purpose) repaired (``plan --from``, :func:`lightcrew.plan.repair.repair_mission`): the
   validator's warnings before and after, and the changes made.

Prints one row per church and the totals, and (``--json``) writes, after every church so that a
run stopped early keeps what it measured: ``{"churches", "planned", "validated_clean",
"flown", "passed", "oois", "oois_refused", "refused_by_constraint", "segments", "segments_lit",
"collisions", "fov_intrusion_s", "wall_s", "seed", "order", "machine", "per_church"}``, with
``--repair`` also ``"repaired", "expert_warnings", "repaired_warnings",
"expert_path_warnings", "repaired_path_warnings"`` (warnings about the leader's path and its
timing, what the repair fixes; the rest are about the lights' places).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from machine_info import cpu_model, write_json  # noqa: E402
from scenegen.random_church import write_church  # noqa: E402

from lightcrew.errors import InputError  # noqa: E402
from lightcrew.mission.loader import load_mission  # noqa: E402
from lightcrew.plan.constraints import CONSTRAINTS, UnfilmableError  # noqa: E402
from lightcrew.plan.planner import PlanRequest, plan_mission  # noqa: E402
from lightcrew.plan.repair import repair_mission  # noqa: E402
from lightcrew.plan.repair_text import write_repaired  # noqa: E402
from lightcrew.plan.writer import write_plan  # noqa: E402


def constraint_of(why: str) -> str:
    """The constraint id a refusal's text names (lightcrew.plan.constraints), else ``other``."""
    for name, (what, _fix) in CONSTRAINTS.items():
        if f"'{what}'" in why:
            return name
    return "other"


def plan_church(scene_xml: Path, out_file: Path, order: str) -> dict[str, object]:
    """Plan every OoI of one church (the rest when some are refused) and validate the file."""
    started = time.perf_counter()
    row: dict[str, object] = {}
    try:
        plan = plan_mission(PlanRequest(scene=scene_xml, order=order, skip_unfilmable=True))
        mission = write_plan(plan, out_file)
    except InputError as error:  # nothing filmable, or a route the planner could not find
        row.update(planned=False, error=str(error)[-600:])
        if isinstance(error, UnfilmableError):  # every OoI refused: the first one's reason
            row["constraint"] = error.constraint
        row["plan_s"] = time.perf_counter() - started
        return row
    row.update(
        planned=True,
        oois=len(plan.shots) + len(plan.skipped),
        oois_planned=len(plan.shots),
        refused=[
            {"ooi": ooi, "constraint": constraint_of(why), "why": why} for ooi, why in plan.skipped
        ],
        duration_s=plan.duration_s,
        warnings=[str(w) for w in mission.warnings],
        plan_s=time.perf_counter() - started,
    )
    return row


def is_path_warning(warning: str) -> bool:
    """A validator warning about the leader's path or its timing (what ``--from`` repairs), not
    about the lights' places (the expert's lighting plan, which it keeps)."""
    return warning.startswith(("path[", "the leg ")) or "filming window opens" in warning


def repair_church(expert: Path, out_file: Path) -> dict[str, object]:
    """Repair the church's generated expert mission: warnings before and after, changes."""
    started = time.perf_counter()
    before = load_mission(expert).warnings
    try:
        repair = repair_mission(expert)
        after = write_repaired(repair, out_file).warnings
    except InputError as error:
        return {"repair_error": str(error)[-600:], "expert_warnings": len(before)}
    return {
        "expert_warnings": len(before),
        "repaired_warnings": len(after),
        "expert_path_warnings": sum(map(is_path_warning, before)),
        "repaired_path_warnings": sum(map(is_path_warning, after)),
        "repair_changes": len(repair.changes),
        "repaired_warning_texts": [str(w) for w in after],
        "repair_s": time.perf_counter() - started,
    }


def check_church(mission: Path, out: Path, timeout_s: float) -> dict[str, object]:
    """``lightcrew check MISSION`` (lighting gate on, no video) in its own process, niced."""
    command = ["nice", "-n", "10", sys.executable, "-m", "lightcrew.cli", "check", str(mission)]
    command += ["--out", str(out), "--timeout", str(timeout_s)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    row: dict[str, object] = {"check_rc": done.returncode, "check_s": time.perf_counter() - started}
    metrics_files = sorted(out.glob("*/metrics.json"))
    if done.returncode not in (0, 1) or not metrics_files:
        row["check_error"] = (done.stderr or done.stdout).strip()[-600:]
        return row
    metrics = json.loads(metrics_files[0].read_text())
    held = metrics.get("lighting_held") or []
    row.update(
        passed=done.returncode == 0,
        exit_status=metrics.get("exit_status"),
        collisions=metrics.get("collisions"),
        fov_intrusion_s=metrics.get("fov_intrusion_s"),
        min_clearance_m=metrics.get("min_clearance_m"),
        segments=len(held),
        segments_lit=sum(not entry["shot_lost"] for entry in held),
        lost=[f"{e['ooi']}: {e['shot_lost_reason']}" for e in held if e["shot_lost"]],
        sim_s=metrics.get("sim_time_s"),
    )
    return row


def summarise(rows: list[dict[str, object]], wall_s: float) -> dict[str, object]:
    """The totals over the churches done so far (module doc)."""
    planned = [r for r in rows if r.get("planned")]
    flown = [r for r in planned if "passed" in r]
    refused = [x for r in planned for x in r["refused"]]
    return {
        "churches": len(rows),
        "planned": len(planned),
        "not_planned": {
            r["church"]: r.get("constraint", "error") for r in rows if not r.get("planned")
        },
        "validated_clean": sum(not r["warnings"] for r in planned),
        "flown": len(flown),
        "passed": sum(bool(r["passed"]) for r in flown),
        "oois": sum(int(r["oois"]) for r in planned),
        "oois_refused": len(refused),
        "refused_by_constraint": dict(Counter(x["constraint"] for x in refused)),
        "segments": sum(int(r["segments"]) for r in flown),
        "segments_lit": sum(int(r["segments_lit"]) for r in flown),
        "collisions": sum(int(r["collisions"] or 0) for r in flown),
        "fov_intrusion_s": sum(float(r["fov_intrusion_s"] or 0.0) for r in flown),
        "wall_s": wall_s,
        **_repair_totals(rows),
    }


def _repair_totals(rows: list[dict[str, object]]) -> dict[str, object]:
    done = [r for r in rows if "repaired_warnings" in r]
    if not any("expert_warnings" in r for r in rows):
        return {}
    return {
        "repaired": len(done),
        "expert_warnings": sum(int(r["expert_warnings"]) for r in done),
        "repaired_warnings": sum(int(r["repaired_warnings"]) for r in done),
        "expert_path_warnings": sum(int(r["expert_path_warnings"]) for r in done),
        "repaired_path_warnings": sum(int(r["repaired_path_warnings"]) for r in done),
    }


def row_line(name: str, r: dict[str, object]) -> str:
    if not r.get("planned"):
        return f"{name}: not planned: {r.get('error')}"
    text = (
        f"{name}: planned {r['oois_planned']}/{r['oois']} OoIs ({r['duration_s']:.0f} s), "
        f"{len(r['warnings'])} warnings"
    )
    if "passed" in r:
        text += (
            f", check {'passed' if r['passed'] else 'FAILED'} ({r['exit_status']}, "
            f"{r['collisions']} coll., {r['fov_intrusion_s']} s in view, "
            f"lit {r['segments_lit']}/{r['segments']})"
        )
    elif "check_error" in r:
        text += f", check did not run: {r['check_error']}"
    if "repaired_warnings" in r:
        text += (
            f"; expert mission repaired ({r['repair_changes']} changes): warnings "
            f"{r['expert_warnings']} -> {r['repaired_warnings']}, of them about the path "
            f"{r['expert_path_warnings']} -> {r['repaired_path_warnings']}"
        )
    elif "repair_error" in r:
        text += f"; repair refused: {r['repair_error']}"
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--churches", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--order", choices=("given", "shortest"), default="shortest")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--keep", type=Path, default=None, help="keep churches and runs here")
    parser.add_argument("--timeout", type=float, default=1800.0, help="wall s per flight")
    parser.add_argument("--no-flight", action="store_true", help="plan and validate only")
    parser.add_argument(
        "--repair", action="store_true", help="also repair each church's expert mission (--from)"
    )
    parser.add_argument(
        "--only", type=str, default=None, help="church indices to do, e.g. 4,7 (default all)"
    )
    args = parser.parse_args()
    started = time.perf_counter()
    info = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_at_start": os.getloadavg()[0]}
    work = args.keep or Path(tempfile.mkdtemp(prefix="plan_any_church-"))
    rows: list[dict[str, object]] = []
    indices = range(args.churches)
    if args.only:
        indices = [int(part) for part in args.only.split(",")]
    for index in indices:
        source = write_church(work / "churches", args.seed, index)
        name = source.parent.parent.name
        scene_xml = source.parent.parent / "scene.xml"
        planned = source.parent / "planned.toml"
        row: dict[str, object] = {"church": name, **plan_church(scene_xml, planned, args.order)}
        if row["planned"] and not args.no_flight:
            row.update(check_church(planned, work / "check" / name, args.timeout))
        if args.repair:
            row.update(repair_church(source, source.parent / "repaired.toml"))
        row["load_1min"] = os.getloadavg()[0]
        rows.append(row)
        print(row_line(name, row), flush=True)
        figures = summarise(rows, time.perf_counter() - started)
        if args.json:
            write_json(
                args.json,
                {
                    **figures,
                    "seed": args.seed,
                    "order": args.order,
                    "machine": info,
                    "per_church": rows,
                },
            )
    for key, value in summarise(rows, time.perf_counter() - started).items():
        print(f"{key:>22}: {value}")
    print(f"machine: {info}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
