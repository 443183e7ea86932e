"""``lightcrew check [MISSION...] [--seeds K]``: fly missions headless, print a table, gate CI.

Exit status 1 if any run collides, has a view intrusion (``fov_intrusion_s`` > 0) or does not
complete; 0 otherwise. Each run's outputs go to ``--out/<mission>-seed<k>/`` (no videos).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lightcrew.errors import InputError

COLUMNS = (
    "mission",
    "seed",
    "status",
    "sim s",
    "RTF",
    "coll.",
    "fov s",
    "clear. m",
    "sep. m",
    "track m",
    "fails",
    "verdict",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check",
        help="fly missions headless and fail on any collision, view intrusion or abort",
        description=(
            "Fly each MISSION (default: the Saint Nicholas tour) for seeds 0..K-1 without video "
            "and print one row per run. Exits 1 if any run collides, has a follower in the "
            "camera view (fov_intrusion_s > 0) or does not complete."
        ),
    )
    parser.add_argument("missions", nargs="*", help="mission .toml files (default: tour)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1 per mission (1)")
    parser.add_argument("--out", type=Path, default=Path("runs/check"), help="output folder")
    parser.add_argument("--timeout", type=float, default=None, help="wall-clock budget per run")
    parser.add_argument(
        "--duration", type=float, default=None, help="fly only the first N sim s of each mission"
    )
    parser.add_argument("--progress", action="store_true", help="show each run's progress bar")
    parser.set_defaults(handler=run)


def verdict(metrics: dict) -> str:
    """``ok`` or the reasons a run fails the check, comma-separated."""
    reasons = []
    if not metrics["completed"]:
        reasons.append(metrics["exit_status"])
    if metrics["collisions"]:
        reasons.append("collision")
    if (metrics["fov_intrusion_s"] or 0.0) > 0.0:
        reasons.append("view intrusion")
    return ", ".join(dict.fromkeys(reasons)) or "ok"


def _fmt(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def format_table(rows: list[list[str]]) -> str:
    widths = [max(len(str(r[i])) for r in [list(COLUMNS), *rows]) for i in range(len(COLUMNS))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(COLUMNS, widths, strict=True))]
    lines += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from lightcrew.paths import default_mission
    from lightcrew.sim.run_config import RunConfig
    from lightcrew.sim.runner import run_mission

    if args.seeds < 1:
        raise InputError(
            None, "--seeds", f"must be >= 1, got {args.seeds}", "use --seeds 1 or more"
        )
    missions = [Path(m) for m in args.missions] or [default_mission()]
    rows, failed = [], False
    for mission in missions:
        for seed in range(args.seeds):
            config = RunConfig(
                out_dir=args.out / f"{mission.stem}-seed{seed}",
                seed=seed,
                video=None,
                progress=args.progress,
                timeout_s=args.timeout,
                duration_s=args.duration,
            )
            m = run_mission(mission, config).metrics
            result = verdict(m)
            failed |= result != "ok"
            rows.append(
                [
                    mission.stem,
                    str(seed),
                    m["exit_status"],
                    _fmt(m["sim_time_s"], 1),
                    _fmt(m["realtime_factor"], 1),
                    str(m["collisions"]),
                    _fmt(m["fov_intrusion_s"]),
                    _fmt(m["min_clearance_m"]),
                    _fmt(m["min_separation_m"]),
                    _fmt(m["tracking_rmse_m"]),
                    str(m["mpc"]["failures"]),
                    result,
                ]
            )
            print(f"{mission.stem} seed {seed}: {m['exit_status']}, {result}", flush=True)
    print()
    print(format_table(rows))
    print("check:", "FAILED" if failed else "passed")
    return 1 if failed else 0
