"""``lightcrew validate MISSION [--json]``: check a mission and its scene, print a summary.

Exit status 0 when the mission is valid, 2 with one clear error (file, field, fix) otherwise.
``--json`` prints ``{"valid", "oois", "obstacles", "warnings", "errors", ...}`` in both cases.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from lightcrew.commands import input_path
from lightcrew.errors import LightcrewError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="check a mission file against its scene and print a summary",
        description=(
            "Check a mission TOML file (docs/missions.md) and its scene: exit 0 when valid, 2 "
            "with the error (file, field and fix) otherwise. Warnings (an infeasible path, "
            "jumps, clipped light distances) do not make a mission invalid."
        ),
    )
    parser.add_argument("mission", type=input_path, help="mission .toml file")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(handler=run)


def summary(mission_path: str) -> tuple[dict[str, Any], LightcrewError | None]:
    """Validation result as a JSON-ready dict, and the error that made it invalid (or None).

    ``oois`` and ``obstacles`` are 0 when the mission or its scene could not be loaded.
    """
    from lightcrew.mission.loader import load_mission_and_scene

    try:
        mission, scene, _ = load_mission_and_scene(mission_path)
    except LightcrewError as error:
        result = {
            "valid": False,
            "mission": str(mission_path),
            "oois": 0,
            "obstacles": 0,
            "warnings": [],
            "errors": [str(error)],
        }
        return result, error
    return {
        "valid": True,
        "mission": str(mission.file),
        "name": mission.name,
        "scene": scene.name,
        "scene_path": str(scene.path),
        "oois": len(scene.oois),
        "ooi_names": [ooi.name for ooi in scene.oois],
        "obstacles": scene.obstacle_count,
        "walls": list(scene.walls),
        "obstacle_names": list(scene.obstacles),
        "followers": list(mission.formation.followers),
        "waypoints": len(mission.path.times_s),
        "path_length_m": round(mission.path.length_m, 3),
        "path_duration_s": mission.path.duration_s,
        "hold_s": mission.hold_s,
        "segments": [
            {
                "t_start_s": s.t_start_s,
                "t_end_s": s.t_end_s,
                "ooi": s.ooi,
                "technique": s.technique,
                "target_lux": s.target_lux,
            }
            for s in mission.segments
        ],
        "faults": len(mission.faults),
        "warnings": list(mission.warnings),
        "errors": [],
    }, None


def _print_text(result: dict[str, Any]) -> None:
    print(f"mission: {result['name']} ({result['mission']})")
    print(f"scene: {result['scene']} ({result['scene_path']})")
    print(f"objects of interest: {result['oois']} ({', '.join(result['ooi_names'])})")
    print(
        f"obstacles: {result['obstacles']} (walls: {len(result['walls'])}, "
        f"others: {', '.join(result['obstacle_names']) or 'none'})"
    )
    print(f"followers: {', '.join(result['followers'])}")
    print(
        f"path: {result['waypoints']} waypoints, {result['path_length_m']:.1f} m, "
        f"{result['path_duration_s']:g} s (+ {result['hold_s']:g} s hold)"
    )
    print(f"segments: {len(result['segments'])}")
    for i, s in enumerate(result["segments"]):
        print(
            f"  [{i}] {s['t_start_s']:g}-{s['t_end_s']:g} s  {s['ooi']}  {s['technique']}  "
            f"{s['target_lux']:g} lux"
        )
    if result["faults"]:
        print(f"faults: {result['faults']}")
    print(f"warnings: {len(result['warnings'])}")
    for warning in result["warnings"]:
        print(f"  - {warning}")
    print("valid")


def run(args: argparse.Namespace) -> int:
    result, error = summary(args.mission)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0 if error is None else error.exit_code
    if error is not None:
        raise error  # the CLI prints it as one line, without a traceback, and exits 2
    _print_text(result)
    return 0
