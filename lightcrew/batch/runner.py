"""Run a batch: skip finished runs, fly the rest on a backend, write the table and summary.

Backends run the same task function (:func:`lightcrew.batch.task.run_task`) in worker
processes:

- ``local`` (default): a ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start
  method (MuJoCo's GL contexts and ``fork`` do not mix); each worker is its own process, so it
  holds its own GL context when videos or scoring render.
- ``ray``: ``ray.remote`` tasks, ``ray.init()`` on this machine (``num_cpus`` = workers) or on a
  cluster given its ``address`` (docs/batch.md). Needs the optional ``ray`` package.

Ctrl-C (or a KeyboardInterrupt raised by ``on_outcome``) stops the batch at once: runs in flight
are dropped (their temporary folders are removed on the next start), finished runs stay, and
the table and summary are written for what is done. Rerunning the same command resumes.
"""

from __future__ import annotations

import multiprocessing
import shutil
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from lightcrew.batch.results import (
    results_frame,
    row,
    summarize,
    write_plots,
    write_results,
    write_summary,
)
from lightcrew.batch.spec import BatchSpec, RunTask
from lightcrew.batch.task import (
    FAILED,
    FINISHED,
    TaskOutcome,
    complete_metrics,
    run_folder,
    run_task,
)
from lightcrew.errors import InputError

BACKENDS = ("local", "ray")
RUNS_FOLDER = "runs"


@dataclass(frozen=True)
class BatchResult:
    """What a batch did. ``outcomes`` in spec order (runs not reached when interrupted are
    missing); ``flown``: runs flown by this call; ``skipped``: found finished on disk."""

    out_dir: Path
    outcomes: tuple[TaskOutcome, ...]
    flown: int
    skipped: int
    failed: int
    interrupted: bool
    wall_s: float
    summary: dict[str, Any]


def _ignore_sigint() -> None:
    # Ctrl-C is the driver's to handle: it drops the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _local_outcomes(
    tasks: Sequence[RunTask], runs_dir: Path, workers: int
) -> Iterator[TaskOutcome]:
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_sigint)
    pending: dict[Future, RunTask] = {pool.submit(run_task, t, str(runs_dir)): t for t in tasks}
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                try:
                    yield future.result()
                except Exception as error:  # the worker died (e.g. a segfault in native code)
                    yield TaskOutcome(task.run_id, FAILED, f"worker: {error!r}", None, 0.0)
    finally:
        if pending:  # interrupted: drop queued runs and stop the workers in flight now
            # The executor has no public way to stop running tasks: end its processes.
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
            for process in processes:
                process.join(timeout=10)
        else:
            pool.shutdown(wait=True)


RAY_CONNECT_TIMEOUT_S = 3.0
"""How long ``--address`` may take to accept a TCP connection before the batch refuses it, s
(Ray itself retries for minutes)."""


def _check_reachable(address: str) -> None:
    """Refuse an ``--address`` (``host:port`` or ``ray://host:port``) that accepts no TCP
    connection within :data:`RAY_CONNECT_TIMEOUT_S`; ``auto`` and other forms are left to Ray."""
    import socket

    bare = address.removeprefix("ray://")
    host, sep, port_text = bare.rpartition(":")
    if not sep or not port_text.isdigit():
        if address != "auto" and ":" not in address:
            raise InputError(
                None,
                "--address",
                f"{address!r} is not a Ray address",
                "give HOST:PORT as `ray start --head` prints it, or 'auto'",
            )
        return
    try:
        socket.create_connection((host.strip("[]"), int(port_text)), RAY_CONNECT_TIMEOUT_S).close()
    except (OSError, ValueError) as error:
        raise InputError(
            None,
            "--address",
            f"no Ray cluster answers at {address!r} ({error})",
            "start one with `ray start --head` and pass the address it prints, or drop "
            "--address to start Ray on this machine",
        ) from None


def _ray_outcomes(
    tasks: Sequence[RunTask], runs_dir: Path, workers: int, address: str | None
) -> Iterator[TaskOutcome]:
    try:
        import ray
    except ImportError:
        raise InputError(
            None,
            "--backend",
            "the ray backend needs the ray package, which is not installed",
            "pip install 'lightcrew[ray]' (or ray), or use --backend local",
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            _check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as error:
                first_line = str(error).strip().splitlines()[0][:200] if str(error) else ""
                raise InputError(
                    None,
                    "--address",
                    f"cannot connect to the Ray cluster at {address!r} "
                    f"({type(error).__name__}: {first_line})",
                    "start one with `ray start --head` and pass the address it prints, give "
                    "its token (RAY_AUTH_TOKEN) if it asks for one, or drop --address to start "
                    "Ray on this machine",
                ) from None
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(run_task)
    pending = {remote.remote(t, str(runs_dir)): t for t in tasks}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as error:  # the worker died
                    yield TaskOutcome(task.run_id, FAILED, f"worker: {error!r}", None, 0.0)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def _previous(task: RunTask, runs_dir: Path) -> TaskOutcome | None:
    metrics = complete_metrics(run_folder(runs_dir, task.run_id))
    if metrics is None:
        return None
    return TaskOutcome(task.run_id, FINISHED, None, metrics, 0.0, skipped=True)


def _clean_temporaries(runs_dir: Path) -> None:
    for stale in runs_dir.glob(".tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)


def _postfix(finished: int, failed: int, remaining: int) -> str:
    return f"finished {finished}, failed {failed}, remaining {remaining}"


def run_batch(
    spec: BatchSpec,
    out_dir: str | Path,
    *,
    workers: int = 2,
    backend: str = "local",
    address: str | None = None,
    only: Sequence[str] = (),
    progress: bool = True,
    on_outcome: Callable[[TaskOutcome], None] | None = None,
) -> BatchResult:
    """Run ``spec`` into ``out_dir`` (``runs/<run_id>/``, results, summary, plots).

    Runs with a complete metrics.json are skipped (resume); ``only``: just these run ids.
    ``on_outcome`` is called in the driver after each run flown (tests interrupt through it).
    Raises KeyboardInterrupt after writing the partial results when interrupted.
    """
    if backend not in BACKENDS:
        raise InputError(None, "--backend", f"unknown backend {backend!r}", "use local or ray")
    if workers < 1:
        raise InputError(None, "--workers", f"must be >= 1, got {workers}", "use 1 or more")
    out_dir = Path(out_dir)
    runs_dir = out_dir / RUNS_FOLDER
    runs_dir.mkdir(parents=True, exist_ok=True)
    _clean_temporaries(runs_dir)
    tasks = [spec.task(run_id) for run_id in only] if only else list(spec.tasks)

    outcomes: dict[str, TaskOutcome] = {}
    for task in tasks:
        previous = _previous(task, runs_dir)
        if previous is not None:
            outcomes[task.run_id] = previous
    todo = [t for t in tasks if t.run_id not in outcomes]
    skipped = len(outcomes)
    started = time.perf_counter()
    bar = tqdm(
        total=len(tasks),
        initial=skipped,
        unit="run",
        file=sys.stderr,
        disable=not progress,
        desc=spec.name,
        bar_format="{desc}: {n}/{total} runs |{bar}| {elapsed}<{remaining} ETA{postfix}",
    )
    counts = {FINISHED: skipped, FAILED: 0}
    bar.set_postfix_str(_postfix(counts[FINISHED], 0, len(todo)), refresh=False)
    interrupted = False
    stream = (
        _local_outcomes(todo, runs_dir, min(workers, max(len(todo), 1)))
        if backend == "local"
        else _ray_outcomes(todo, runs_dir, workers, address)
    )
    try:
        if todo:
            for outcome in stream:
                outcomes[outcome.run_id] = outcome
                counts[outcome.status] += 1
                bar.set_postfix_str(
                    _postfix(counts[FINISHED], counts[FAILED], len(tasks) - len(outcomes)),
                    refresh=False,
                )
                bar.update(1)
                if on_outcome is not None:
                    on_outcome(outcome)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if hasattr(stream, "close"):
            stream.close()
        bar.close()

    ordered = tuple(outcomes[t.run_id] for t in tasks if t.run_id in outcomes)
    summary = write_outputs(spec, out_dir, tasks, outcomes)
    result = BatchResult(
        out_dir=out_dir,
        outcomes=ordered,
        flown=len(ordered) - skipped,
        skipped=skipped,
        failed=counts[FAILED],
        interrupted=interrupted,
        wall_s=time.perf_counter() - started,
        summary=summary,
    )
    if interrupted:
        raise KeyboardInterrupt
    return result


def write_outputs(
    spec: BatchSpec, out_dir: Path, tasks: Sequence[RunTask], outcomes: dict[str, TaskOutcome]
) -> dict[str, Any]:
    """results.parquet/.csv, summary.json and plots for the runs with an outcome."""
    rows = []
    for task in tasks:
        outcome = outcomes.get(task.run_id)
        if outcome is None:
            continue
        rows.append(row(task.spec_columns(), outcome.status, outcome.error, outcome.metrics))
    if not rows:
        return {}
    frame = results_frame(rows)
    write_results(frame, out_dir)
    summary = summarize(frame, spec.name)
    write_plots(frame, summary, out_dir)
    write_summary(summary, out_dir)
    return summary
