"""``lightcrew check [MISSION...] [--seeds K] [--score]``: fly missions headless, gate CI.

Exit status 1 if any run collides, has a view intrusion (``fov_intrusion_s`` > 0) or does not
complete; 0 otherwise; 130 (Ctrl-C) or 143 (SIGTERM) when stopped. Each run's outputs go to
``--out/<mission>-seed<k>/`` (no videos), each folder a transaction (``RunFolder``): a rerun
replaces an earlier check's run whole, never mixing their files; one check at a time holds
``--out`` (a lock). A stop signal ends the run flying in this process (its outputs written,
marked ``interrupted``) and starts no other; the runs of ``--workers`` processes in flight
finish, unless a second signal stops them now.

Light scoring is off by default: the check is a flight-safety gate, its verdict never reads a
light score, and scoring renders (seconds per segment on a CPU) would only lengthen CI and make
it need GL. ``--score`` scores each run as ``lightcrew run`` does (metrics.json ``lighting``,
contact sheets) and adds a ``quality`` column (the mean overall light quality of the scored
segments), still without gating on it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from lightcrew.commands import input_path
from lightcrew.commands.run import (
    add_fault_argument,
    add_guidance_argument,
    check_option_ranges,
    output_path,
)
from lightcrew.errors import InputError
from lightcrew.evaluation.gate_mission import unexplained_losses

if TYPE_CHECKING:
    from lightcrew.run.results import RunMetrics

MAX_SEEDS = 10_000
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
    "quality",
    "verdict",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check",
        help="fly missions headless and fail on any collision, view intrusion or abort",
        description=(
            "Fly each MISSION (default: the Saint Nicholas tour) for seeds 0..K-1 without video "
            "and print one row per run. Exits 1 if any run collides, has a follower in the "
            "camera view (fov_intrusion_s > 0) or does not complete. Light scores only with "
            "--score (they never change the verdict)."
        ),
    )
    parser.add_argument(
        "missions", nargs="*", type=input_path, help="mission .toml files (default: tour)"
    )
    parser.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1 per mission (1)")
    parser.add_argument("--out", type=output_path, default=Path("runs/check"), help="output folder")
    parser.add_argument("--timeout", type=float, default=None, help="wall-clock budget per run")
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="fly only the first N sim s of each mission",
    )
    parser.add_argument("--progress", action="store_true", help="show each run's progress bar")
    parser.add_argument(
        "--score",
        action="store_true",
        help="also render and score the light of each run (off: the check gates flight safety "
        "only; scoring needs offscreen GL)",
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="runs in parallel, one process each (1)"
    )
    add_fault_argument(parser)
    add_guidance_argument(parser)
    parser.add_argument(
        "--safety-only",
        action="store_true",
        help="gate flight safety only (collisions, view intrusion, completion), not whether "
        "each shot was lit (the lighting gate, docs/outputs.md)",
    )
    parser.set_defaults(handler=run)


def verdict(metrics: RunMetrics, safety_only: bool = False) -> str:
    """``ok`` or the reasons a run fails the check, comma-separated: not completed, a
    collision, a follower in the camera's view, or (unless ``safety_only``) a shot the lighting
    gate lost that no injected fault explains."""
    reasons = []
    cut_short = metrics.exit_status == "cut_short"  # --duration: flown as asked
    if not metrics.completed and not cut_short:
        reasons.append(metrics.exit_status)
    if metrics.flight.collisions:
        reasons.append("collision")
    if (metrics.flight.fov_intrusion_s or 0.0) > 0.0:
        reasons.append("view intrusion")
    lost = unexplained_losses(metrics.lighting_held)
    if cut_short:  # the segments --duration left unflown are not lost shots
        lost = [reason for reason in lost if ": not flown" not in reason]
    if not safety_only and lost:
        reasons.append("shot lost")
    return ", ".join(dict.fromkeys(reasons)) or "ok"


def summary_line(flown: list[RunMetrics], safety_only: bool = False) -> str:
    """Success rate and the worst margins over all runs (hull clearances, m)."""

    def worst(values) -> str:
        values = [v for v in values if v is not None]
        return f"{min(values):.3f}" if values else "-"

    passed = sum(verdict(m, safety_only) == "ok" for m in flown)
    segments = [h for m in flown for h in m.lighting_held]
    lit = sum(not h.shot_lost for h in segments)
    view = [min(m.flight.min_frustum_distance_m.values(), default=None) for m in flown]
    return (
        f"runs {len(flown)}, passed {passed} ({100.0 * passed / max(len(flown), 1):.0f} %); "
        f"worst clearance {worst(m.flight.min_clearance_m for m in flown)} m, separation "
        f"{worst(m.flight.min_separation_m for m in flown)} m, view distance {worst(view)} m; "
        f"shots lit {lit} of {len(segments)}"
    )


def mean_quality(metrics: RunMetrics) -> float | None:
    """Mean overall light quality (0-1) of the scored segments; None when none was scored."""
    scores = [
        e.scores.quality
        for e in metrics.lighting
        if e.scores is not None and math.isfinite(e.scores.quality)
    ]
    return sum(scores) / len(scores) if scores else None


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
    from lightcrew.run.config import RunConfig

    check_option_ranges(args, ("--duration", "--timeout"))
    if not 1 <= args.seeds <= MAX_SEEDS:
        raise InputError(
            None,
            "--seeds",
            f"must be in 1..{MAX_SEEDS}, got {args.seeds}",
            "use --seeds 1 or more (or lightcrew batch for larger sweeps)",
        )
    try:  # refuse bad --timeout/--duration before the first run flies
        RunConfig(out_dir=args.out, seed=0, timeout_s=args.timeout, duration_s=args.duration)
    except ValueError as error:
        raise InputError(
            None, "--timeout/--duration", str(error), "use positive, finite seconds"
        ) from None
    if not 1 <= args.workers <= 64:
        raise InputError(
            None, "--workers", f"must be in 1..64, got {args.workers}", "use --workers 2 here"
        )
    from lightcrew.run.out_dir import FolderLock, check_output_folder

    check_output_folder(args.out, overwrite=True)  # a file or an unwritable path: before flying
    missions = list(args.missions) or [default_mission()]
    # Every mission (with its --fault texts) is checked before any flies: a bad second mission
    # must not cost the first one's flight and leave no summary.
    from lightcrew.mission.overrides import load_mission_with_faults

    loaded = {mission: load_mission_with_faults(mission, args.fault)[0] for mission in missions}
    jobs = []
    for mission in missions:
        for seed in range(args.seeds):
            config = RunConfig(
                out_dir=args.out / f"{mission.stem}-seed{seed}",
                seed=seed,
                video=None,
                progress=args.progress and args.workers == 1,
                timeout_s=args.timeout,
                duration_s=args.duration,
                scoring=args.score,
                guidance=not args.no_guidance,
                safety_filter=not args.no_safety_filter,
            )
            jobs.append((mission, seed, config))
    for _, _, config in jobs:
        _refuse_foreign_folder(config.out_dir)
    from lightcrew.run.out_dir import check_free_space
    from lightcrew.run.output_size import NOTHING, estimate_outputs

    expected = sum((estimate_outputs(c, loaded[m]) for m, _, c in jobs), NOTHING)
    check_free_space(args.out, expected.total_bytes, expected.describe())  # before any flies
    from lightcrew.run.signals import EXIT_CODES, STOP

    # One check at a time into --out; each run's folder is its own transaction (_fly).
    with FolderLock(args.out), STOP.installed():
        failed = _fly_all(args, jobs)
    if STOP.signal is not None:
        print(f"check: stopped by {STOP.describe()}; the runs above are kept in {args.out}")
        return EXIT_CODES[STOP.signal]
    return 1 if failed else 0


def _refuse_foreign_folder(folder: Path) -> None:
    """A run's folder is replaced whole by the check's rerun: refuse one that holds files but
    no earlier run (no metrics.json), before anything flies."""
    if folder.is_dir() and any(folder.iterdir()) and not (folder / "metrics.json").exists():
        raise InputError(
            None,
            "--out",
            f"{str(folder)!r} holds files that are not an earlier run, and the check would "
            "replace it whole",
            "choose another --out, or move those files away",
        )


def _fly_all(args: argparse.Namespace, jobs: list) -> bool:
    """Fly ``jobs`` (one process or a pool), print a row per run and the table; True if any
    run fails the check. A stop signal ends the run in flight (outputs written, marked) and
    flies no other (lightcrew.run.signals); a second one stops the pool's runs now."""
    from lightcrew.run.signals import STOP

    pool = None
    if args.workers == 1 or len(jobs) == 1:
        results = (_fly(mission, config, args.fault) for mission, _, config in jobs)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"))
        results = pool.map(_fly, *zip(*[(m, c, args.fault) for m, _, c in jobs], strict=True))
    rows, failed, flown, stopped_now = [], False, [], False
    try:
        for (mission, seed, _), m in zip(jobs, results, strict=True):
            failed |= _report_row(args, mission, seed, m, rows, flown)
            if STOP.requested:  # no other run starts
                break
    except KeyboardInterrupt:  # a second stop signal: stop the pool's runs in flight now
        stopped_now = True
    finally:
        if pool is not None:
            with STOP.shielded():
                processes = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                if stopped_now:  # their folders stay hidden, removed by the next check
                    for process in processes:
                        process.terminate()
                for process in processes:
                    process.join()
    print()
    print(format_table(rows))
    print(summary_line(flown, args.safety_only))
    print("check:", "FAILED" if failed else "passed")
    return failed


def _report_row(args, mission: Path, seed: int, m: RunMetrics, rows: list, flown: list) -> bool:
    """Print and keep one run's row; True if it fails the check."""
    flown.append(m)
    result = verdict(m, args.safety_only)
    rows.append(
        [
            mission.stem,
            str(seed),
            m.exit_status,
            _fmt(m.sim_time_s, 1),
            _fmt(m.realtime_factor, 1),
            str(m.flight.collisions),
            _fmt(m.flight.fov_intrusion_s),
            _fmt(m.flight.min_clearance_m),
            _fmt(m.flight.min_separation_m),
            _fmt(m.flight.tracking_rmse_m),
            str(m.mpc.failures),
            _fmt(mean_quality(m)),
            result,
        ]
    )
    print(f"{mission.stem} seed {seed}: {m.exit_status}, {result}", flush=True)
    for reason in unexplained_losses(m.lighting_held):
        print(f"  shot lost: {reason}", flush=True)
    return result != "ok"


def _fly(mission: Path, config, faults: list[str]) -> RunMetrics:
    """One run of the check (module level: worker processes import it; the metrics come back
    pickled), into its folder as a transaction (lightcrew.run.out_dir.RunFolder): an earlier
    check's run there is replaced whole, never mixed with this one's files."""
    from dataclasses import replace

    from lightcrew.run.out_dir import RunFolder
    from lightcrew.run.rescue import OutputsNotWrittenError
    from lightcrew.run.runner import run_mission

    with RunFolder(config.out_dir, overwrite=True) as folder:
        try:
            metrics = run_mission(mission, replace(config, out_dir=folder.staging), faults).metrics
        except OutputsNotWrittenError as error:  # a full disk: the essentials saved elsewhere
            raise error.for_folder(config.out_dir) from None
        folder.commit()
    return metrics
