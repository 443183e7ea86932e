"""The task function of a batch: fly one :class:`~lightcrew.batch.spec.RunTask` headless.

Both backends (the local process pool and Ray) call :func:`run_task` in a worker process. It
writes the run's outputs into a temporary folder next to the final one and moves it into
place with ``os.replace`` only when done, so ``runs/<run_id>/`` is either absent or complete.
A run that raises is recorded in ``runs/<run_id>/failure.json`` (no metrics.json: a resumed
batch tries it again) and returned as failed; it never stops the other runs.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import traceback
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from lightcrew.batch.spec import RunTask
    from lightcrew.run.config import RunConfig
    from lightcrew.run.results import RunResult

METRICS_FILE = "metrics.json"
FAILURE_FILE = "failure.json"
FINISHED = "finished"
FAILED = "failed"


@dataclass(frozen=True)
class TaskOutcome:
    """How one run ended: ``status`` is ``finished`` (metrics.json written, whatever the flight's
    exit status) or ``failed`` (an exception; ``error`` is its message). ``metrics``: the
    metrics.json document (the batch's results flatten it whatever its fields; a skipped run's
    is read from disk). ``skipped``: found complete on disk, not flown again. ``wall_s``: this
    task's wall-clock time, s."""

    run_id: str
    status: str
    error: str | None
    metrics: dict[str, Any] | None
    wall_s: float
    skipped: bool = False


def run_folder(runs_dir: Path, run_id: str) -> Path:
    return runs_dir / run_id


def complete_metrics(folder: Path) -> dict[str, Any] | None:
    """The run's metrics.json when present, parseable and complete (contract fields), else None;
    None too beside a failure.json (a run whose disk filled: its essentials are kept there, but
    a resumed batch flies it again)."""
    from lightcrew.evaluation.metrics_json import read_metrics, validate

    if (folder / FAILURE_FILE).exists():
        return None
    try:
        metrics = read_metrics(folder / METRICS_FILE)
        validate(metrics)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return metrics


def run_config(task: RunTask, out_dir: Path) -> RunConfig:
    """The run settings of ``task`` with its outputs in ``out_dir``."""
    from lightcrew.run.config import RunConfig

    settings = task.settings
    return RunConfig(
        out_dir=out_dir,
        seed=task.seed,
        video=settings.video,
        progress=False,
        plots=settings.plots,
        duration_s=settings.duration_s,
        timeout_s=settings.timeout_s,
        trajectory_format=settings.trajectory_format,
        scoring=settings.scoring,
    )


def fly(task: RunTask, out_dir: Path) -> RunResult:
    """Fly ``task`` with its overrides, outputs in ``out_dir``."""
    from lightcrew.mission.overrides import load_mission_with_overrides
    from lightcrew.run.runner import MissionRun

    mission, scene, model = load_mission_with_overrides(task.mission_path, task.overrides)
    return MissionRun(mission, scene, model, run_config(task, out_dir)).run()


def _error_message(error: BaseException) -> str:
    from lightcrew.errors import InputError

    if isinstance(error, InputError):
        return str(error)
    return f"{type(error).__name__}: {error}"


def _publish(temporary: Path, final: Path) -> None:
    if final.exists():  # a failed attempt's folder: replaced by this attempt
        shutil.rmtree(final)
    os.replace(temporary, final)


def run_task(task: RunTask, runs_dir: str | Path) -> TaskOutcome:
    """Fly one run into ``runs_dir/<run_id>/`` atomically; never raises for a failing run."""
    import lightcrew  # noqa: F401  (sets MUJOCO_GL before mujoco is imported in this worker)

    runs_dir = Path(runs_dir)
    runs_dir.mkdir(parents=True, exist_ok=True)
    final = run_folder(runs_dir, task.run_id)
    temporary = runs_dir / f".tmp-{task.run_id}-{os.getpid()}"
    if temporary.exists():
        shutil.rmtree(temporary)
    started = time.perf_counter()
    try:
        result = fly(task, temporary)
    except Exception as error:  # recorded per run: one bad run must not stop the batch
        from lightcrew.run.rescue import OutputsNotWrittenError

        if isinstance(error, OutputsNotWrittenError):  # name the run's folder, not the staging
            error = error.for_folder(final)
        message = _error_message(error)
        with suppress(OSError):  # a full disk: the message still reaches the batch's table
            temporary.mkdir(parents=True, exist_ok=True)
            with open(temporary / FAILURE_FILE, "w", encoding="utf-8") as stream:
                json.dump(
                    {"run_id": task.run_id, "error": message, "traceback": traceback.format_exc()},
                    stream,
                    indent=2,
                )
        _publish(temporary, final)
        return TaskOutcome(task.run_id, FAILED, message, None, time.perf_counter() - started)
    if result.exit_status == "interrupted":  # Ctrl-C reached the worker: not a result
        shutil.rmtree(temporary, ignore_errors=True)
        return TaskOutcome(task.run_id, FAILED, "interrupted", None, time.perf_counter() - started)
    _publish(temporary, final)
    from lightcrew.run.results import to_json

    metrics = to_json(result.metrics)
    return TaskOutcome(task.run_id, FINISHED, None, metrics, time.perf_counter() - started)
