"""``lightcrew plan SCENE --out MISSION.toml``: a flyable, lit mission from a list of objects.

Picks a viewpoint and light places per OoI, orders them, routes and times the path on the
scene's free space and writes segments (lightcrew/plan/, docs/missions.md "Planning a
mission"). ``--from MISSION.toml`` repairs an expert's mission instead (lightcrew/plan/repair.py):
waypoints moved out of obstacles, blocked legs re-routed, times stretched where the crew cannot
keep up, with the diff printed. Exit status 0 with the mission written (and loaded back: its
validator warnings are printed), 2 with one clear error (the OoI, the constraint and a fix)
otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lightcrew.errors import InputError


def _technique(text: str) -> tuple[str, str]:
    ooi, sep, technique = text.partition("=")
    if not sep or not ooi.strip() or not technique.strip():
        raise argparse.ArgumentTypeError(f"{text!r}: write ID=three_point or ID=side_light")
    return ooi.strip(), technique.strip()


def _ids(text: str) -> tuple[str, ...]:
    ids = tuple(part.strip() for part in text.split(",") if part.strip())
    if not ids:
        raise argparse.ArgumentTypeError("give at least one OoI id (ID,ID,...)")
    return ids


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "plan",
        help="plan a feasible, lit mission from a scene and a list of objects",
        description=(
            "Write a mission (docs/missions.md) that films the given objects of interest: a "
            "camera viewpoint per OoI (framed by its size and the lens, along its filming "
            "normal, clear of obstacles, the formation's light places reachable, clear and out "
            "of view), the order (given or the shortest tour), collision-free routes on the "
            "scene's route graph timed so every follower keeps up, and segments with lighting "
            "defaults by technique and material. An OoI that cannot be filmed is one error "
            "naming the constraint and a fix (or left out with --skip-unfilmable). With --from, "
            "repair an expert's mission instead: waypoints moved out of obstacles, blocked legs "
            "re-routed, times stretched where the crew cannot keep up; the diff is printed."
        ),
    )
    parser.add_argument(
        "scene",
        nargs="?",
        default=None,
        help="a bundled scene's name, or a scene.xml (or its folder); with --from, the mission's",
    )
    parser.add_argument("--out", required=True, type=Path, help="mission .toml to write")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--oois", type=_ids, default=None, help="OoI ids to film, in this order")
    which.add_argument("--all", action="store_true", help="every OoI of the scene (default)")
    parser.add_argument(
        "--technique",
        type=_technique,
        action="append",
        default=[],
        metavar="ID=TECHNIQUE",
        help="three_point (default) or side_light for one OoI; repeat for others",
    )
    parser.add_argument("--order", choices=("given", "shortest"), default="given")
    parser.add_argument(
        "--dwell-s", type=float, default=None, help="least hold per viewpoint, s (20)"
    )
    parser.add_argument("--v-max", type=float, default=None, help="limits.v_max_m_s, m/s (1.5)")
    parser.add_argument("--r-a-m", type=float, default=None, help="limits.r_a_m, m (1.0)")
    parser.add_argument("--r-s-m", type=float, default=None, help="limits.r_s_m, m (2.0)")
    parser.add_argument(
        "--skip-unfilmable",
        action="store_true",
        help="leave out (and report) the OoIs no viewpoint can film, plan the rest",
    )
    parser.add_argument(
        "--from",
        dest="repair_from",
        type=Path,
        default=None,
        metavar="MISSION.toml",
        help="repair this expert mission instead of planning one: waypoints inside or near "
        "obstacles moved, blocked legs re-routed, times stretched where the crew cannot keep "
        "up; prints the diff",
    )
    parser.set_defaults(handler=run)


PLAN_ONLY = {
    "oois": "--oois",
    "all": "--all",
    "technique": "--technique",
    "order": "--order",
    "dwell_s": "--dwell-s",
    "v_max": "--v-max",
    "r_a_m": "--r-a-m",
    "r_s_m": "--r-s-m",
    "skip_unfilmable": "--skip-unfilmable",
}
"""Options that shape a new plan; a repair keeps the mission's own (its limits included)."""


def _repair(args: argparse.Namespace) -> int:
    from lightcrew.plan.repair import repair_mission
    from lightcrew.plan.repair_text import format_diff, write_repaired

    defaults = {"order": "given", "technique": [], "all": False, "skip_unfilmable": False}
    for name, option in PLAN_ONLY.items():
        if getattr(args, name) != defaults.get(name):
            raise InputError(
                None,
                option,
                "does not apply with --from (a repair keeps the mission's objects, order and "
                "limits)",
                f"drop {option}, or edit the mission's own fields",
            )
    repair = repair_mission(args.repair_from)
    if args.scene is not None:
        from lightcrew.sim.scene import load_scene

        asked = Path(load_scene(args.scene)[0].path).resolve()
        if asked != Path(repair.scene.path).resolve():
            raise InputError(
                args.repair_from,
                "mission.scene",
                f"the mission's scene is {repair.scene.path}, not {asked}",
                "leave SCENE out with --from (the mission names its scene)",
            )
    print(format_diff(repair))
    mission = write_repaired(repair, args.out)
    print(f"wrote {args.out}: {len(mission.path.times_s)} waypoints, {mission.end_time_s:g} s")
    print(f"warnings: {len(mission.warnings)}")
    for warning in mission.warnings:
        print(f"  - {warning}")
    return 0


def run(args: argparse.Namespace) -> int:
    from lightcrew.plan import defaults
    from lightcrew.plan.planner import PlanRequest, plan_mission
    from lightcrew.plan.writer import write_plan

    if args.out.suffix != ".toml":
        raise InputError(args.out, "--out", "the mission file must end in .toml", "name it X.toml")
    if args.repair_from is not None:
        return _repair(args)
    if args.scene is None:
        raise InputError(
            None, "SCENE", "no scene to plan in", "give a scene's name or scene.xml (or --from)"
        )
    techniques: dict[str, str] = {}
    for ooi, technique in args.technique:
        if ooi in techniques:
            raise InputError(None, "--technique", f"{ooi!r} is given twice", "give it once")
        techniques[ooi] = technique
    request = PlanRequest(
        scene=args.scene,
        oois=args.oois,
        techniques=techniques,
        order=args.order,
        dwell_s=defaults.DWELL_S if args.dwell_s is None else args.dwell_s,
        v_max_m_s=args.v_max,
        r_a_m=args.r_a_m,
        r_s_m=args.r_s_m,
        skip_unfilmable=args.skip_unfilmable,
    )
    plan = plan_mission(request)
    mission = write_plan(plan, args.out)
    for ooi, why in plan.skipped:
        print(f"left out {ooi}: {why}")
    filmed = ", ".join(shot.segment.ooi for shot in plan.shots)
    print(
        f"wrote {args.out}: {len(plan.shots)} OoIs ({filmed}), {len(plan.waypoints)} "
        f"waypoints, {plan.duration_s:g} s + {plan.hold_s:g} s hold"
    )
    print(f"warnings: {len(mission.warnings)}")
    for warning in mission.warnings:
        print(f"  - {warning}")
    return 0
