"""``lightcrew batch SPEC.toml --out DIR``: fly a grid of runs headless in worker processes.

Missions × seeds × fault sets × parameter overrides (docs/batch.md). Finished runs are skipped
on rerun; each run's outputs land in ``DIR/runs/<run_id>/``; ``DIR/results.parquet``,
``results.csv``, ``summary.json`` and ``plots/`` describe the whole batch. Exit status 0 when
every run finished (whatever its flight's exit status), 1 when any run failed, 130 on Ctrl-C
(the first lets the runs in flight finish, a second stops them), 143 on SIGTERM (stops now);
a stopped batch still writes its table and summary, the runs it did not finish marked
``interrupted`` (docs/batch.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from lightcrew.commands import input_path
from lightcrew.commands.run import output_path

if TYPE_CHECKING:
    from lightcrew.batch.spec import BatchSpec


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "batch",
        help="fly missions x seeds x faults x parameters headless, locally or on Ray",
        description=(
            "Fly every run of SPEC (docs/batch.md) headless in worker processes, skipping runs "
            "already finished in --out, and write results.parquet/.csv, summary.json and plots."
        ),
    )
    parser.add_argument("spec", type=input_path, help="batch spec .toml")
    parser.add_argument("--out", type=output_path, default=None, help="output folder (resumable)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default: the CPU count; Ray: CPUs for a local ray.init)",
    )
    parser.add_argument(
        "--backend", choices=("local", "ray"), default="local", help="local pool (default) or Ray"
    )
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (ray start --head prints it; 'auto' finds a local one)",
    )
    parser.add_argument(
        "--only", action="append", default=[], metavar="RUN_ID", help="run just this run id"
    )
    parser.add_argument("--list", action="store_true", help="print the run ids and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lightcrew.batch.runner import run_batch
    from lightcrew.batch.spec import load_batch_spec
    from lightcrew.errors import InputError

    spec = load_batch_spec(args.spec)
    if args.list:
        for task in spec.tasks:
            print(task.run_id)
        return 0
    if args.out is None:
        raise InputError(None, "--out", "missing", "give the output folder: --out DIR")
    from lightcrew.run.out_dir import check_output_folder

    check_output_folder(args.out, overwrite=True)  # resumable: an earlier batch there is kept
    if args.address and args.backend != "ray":
        raise InputError(None, "--address", "only the ray backend takes it", "add --backend ray")
    if args.workers is not None and not 1 <= args.workers <= 64:
        raise InputError(
            None,
            "--workers",
            f"must be in 1..64, got {args.workers}",
            f"use --workers {os.cpu_count() or 1} here, or leave it out for the CPU count",
        )
    _check_space(spec, args.out, args.only)
    workers = args.workers or os.cpu_count() or 1
    try:
        result = run_batch(
            spec,
            args.out,
            workers=workers,
            backend=args.backend,
            address=args.address,
            only=args.only,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        return _stopped(args.out)
    summary = result.summary
    print(
        f"batch {spec.name}: {len(result.outcomes)} runs ({result.flown} flown, "
        f"{result.skipped} already done), {result.failed} failed, "
        f"{summary.get('completed', 0)} completed, {result.wall_s:.1f} s"
    )
    for failure in summary.get("failures", []):
        print(f"  failed {failure['run_id']}: {failure['error']}")
    print(f"results: {args.out / 'results.parquet'}, summary: {args.out / 'summary.json'}")
    _write_report(args.out)
    return 1 if summary.get("failed") else 0


def _check_space(spec: BatchSpec, out: Path, only: list[str]) -> None:
    """Refuse an ``--out`` without room for the runs still to fly (exit status 2), before any
    flies: each run's outputs estimated from its mission and settings
    (``lightcrew.run.output_size``; the mission as its file gives it, without the run's
    overrides). A mission that does not load is left to its runs, which fail naming it."""
    from lightcrew.batch.runner import RUNS_FOLDER
    from lightcrew.batch.task import complete_metrics, run_config, run_folder
    from lightcrew.errors import LightcrewError
    from lightcrew.mission.loader import Mission, load_mission
    from lightcrew.run.out_dir import check_free_space
    from lightcrew.run.output_size import NOTHING, estimate_outputs

    tasks = [spec.task(run_id) for run_id in only] if only else list(spec.tasks)
    missions: dict[str, Mission | None] = {}
    total = NOTHING
    for task in tasks:
        folder = run_folder(out / RUNS_FOLDER, task.run_id)
        if complete_metrics(folder) is not None:  # finished: skipped on resume
            continue
        if task.mission_path not in missions:
            try:
                missions[task.mission_path] = load_mission(task.mission_path)
            except LightcrewError:
                missions[task.mission_path] = None
        mission = missions[task.mission_path]
        if mission is not None:
            total = total + estimate_outputs(run_config(task, folder), mission)
    check_free_space(out, total.total_bytes, total.describe())


def _stopped(out: Path) -> int:
    """The lines and exit status (130 after Ctrl-C, 143 after SIGTERM) of a stopped batch,
    whose table and summary :func:`~lightcrew.batch.runner.run_batch` wrote, marked."""
    import json

    from lightcrew.run.signals import EXIT_CODES, STOP

    try:
        summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        summary = {}
    print(
        f"batch stopped ({STOP.describe() or 'interrupted'}): {summary.get('finished', 0)} runs "
        f"finished, {summary.get('failed', 0)} failed, {summary.get('interrupted', 0)} not "
        f"finished (marked interrupted in {out / 'results.parquet'}); rerun the same command "
        "to resume",
        file=sys.stderr,
    )
    return EXIT_CODES.get(STOP.signal, 130)


def _write_report(out: Path) -> None:
    """report.html of the batch (and of each run without one); a failure never costs the
    batch's results: it is printed, and ``lightcrew report DIR`` rebuilds the page."""
    from lightcrew.evaluation.report import write_batch_report

    try:
        print(f"report: {write_batch_report(out)}")
    except Exception as error:  # the results above are already written
        print(f"report.html not written ({error}); rebuild it with: lightcrew report {out}")
