"""Run a batch: skip finished runs, fly the rest on a backend, write the table and summary.

Backends run the same task function (:func:`lightcrew.batch.task.run_task`) in worker
processes:

- ``local`` (default): a ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start
  method (MuJoCo's GL contexts and ``fork`` do not mix); each worker is its own process, so it
  holds its own GL context when videos or scoring render.
- ``ray``: ``ray.remote`` tasks, ``ray.init()`` on this machine (``num_cpus`` = workers) or on a
  cluster given its ``address`` (docs/batch.md). Needs the optional ``ray`` package.

Signals (docs/batch.md, "Stopping a batch"):

- the first Ctrl-C (SIGINT) starts no new run: the runs in flight finish normally (runs are
  handed to the backend at most ``workers`` at a time, so none is queued), then the table and
  summary are written, the runs never started marked ``interrupted``;
- a second Ctrl-C, or SIGTERM, or a KeyboardInterrupt raised by ``on_outcome``, stops now: the
  runs in flight are dropped (their worker processes ended, their temporary folders removed),
  the finished ones stay, and the table and summary are written for what is done, the rest
  marked ``interrupted``. Further signals cannot interrupt that write (it takes well under a
  second; only the plots, written last, are skipped on a further signal).

Either way :func:`run_batch` raises KeyboardInterrupt after writing, and rerunning the same
command resumes.

One piece (over 400 lines): the two backends' outcome streams, the window that hands them runs
and the marked writing of a stopped batch all answer to one stop request and one set of
outcomes; the task, the spec and the results table live in their own modules.
"""

from __future__ import annotations

import multiprocessing
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager, suppress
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
from lightcrew.run.signals import STOP, StopRequest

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


INTERRUPTED = "interrupted"
"""Table status of a run a stopped batch did not finish (never started, or dropped in flight)."""


class _Window:
    """The tasks not yet handed to a backend, handed out at most ``size`` in flight at a time
    and none once a stop is requested (so a first Ctrl-C starts nothing new)."""

    def __init__(self, tasks: Sequence[RunTask], size: int, stop: StopRequest) -> None:
        self.queue = list(reversed(tasks))
        self.size = max(size, 1)
        self.stop = stop

    def take(self, in_flight: int) -> list[RunTask]:
        taken = []
        while self.queue and in_flight + len(taken) < self.size and not self.stop.requested:
            taken.append(self.queue.pop())
        return taken


def _local_outcomes(
    tasks: Sequence[RunTask], runs_dir: Path, workers: int, stop: StopRequest
) -> Iterator[TaskOutcome | None]:
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_ignore_sigint)
    window = _Window(tasks, workers, stop)
    pending: dict[Future, RunTask] = {}
    try:
        while True:
            for task in window.take(len(pending)):
                pending[pool.submit(run_task, task, str(runs_dir))] = task
            if not pending:
                break
            done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                try:
                    yield future.result()
                except Exception as error:  # the worker died (e.g. a segfault in native code)
                    yield TaskOutcome(task.run_id, FAILED, f"worker: {error!r}", None, 0.0)
            if not done:
                yield None  # lets the driver see a first Ctrl-C while runs are in flight
    finally:
        with stop.shielded():
            if pending:  # stopped now: end the workers in flight
                # The executor has no public way to stop running tasks: end its processes.
                processes = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for process in processes:
                    process.terminate()
                for process in processes:
                    process.join(timeout=10)
                _clean_temporaries(runs_dir)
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


def _ray_authentication_error(address: str) -> InputError:
    """The clear error for a Ray cluster that asks for a token this client lacks."""
    return InputError(
        None,
        "--address",
        f"the Ray cluster at {address!r} refused this client: it asks for an authentication "
        "token, and this machine has none or another",
        "run `ray get-auth-token` on the head node and put the token in ~/.ray/auth_token here "
        "(or in a file that RAY_AUTH_TOKEN_PATH names), or drop --address to start Ray on this "
        "machine",
    )


def _ray_outcomes(
    tasks: Sequence[RunTask], runs_dir: Path, workers: int, address: str | None, stop: StopRequest
) -> Iterator[TaskOutcome | None]:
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
            refused = getattr(ray.exceptions, "AuthenticationError", ())  # Ray >= 2.5x
            try:
                ray.init(address=address, log_to_driver=False)
            except refused:
                raise _ray_authentication_error(address) from None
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
    # As many in flight as the cluster has CPUs: none waits queued in Ray when a stop comes.
    cpus = int(ray.cluster_resources().get("CPU", workers)) if address else workers
    window = _Window(tasks, cpus, stop)
    pending: dict[Any, RunTask] = {}
    try:
        while True:
            for task in window.take(len(pending)):
                pending[remote.remote(task, str(runs_dir))] = task
            if not pending:
                break
            done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in done:
                task = pending.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as error:  # the worker died
                    yield TaskOutcome(task.run_id, FAILED, f"worker: {error!r}", None, 0.0)
            if not done:
                yield None  # lets the driver see a first Ctrl-C while runs are in flight
    finally:
        with stop.shielded():
            for ref in pending:
                ray.cancel(ref, force=True)
            if started_here:
                ray.shutdown()
            if pending:
                _clean_temporaries(runs_dir)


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
    SIGINT and SIGTERM are caught while it runs in the main thread (module doc: a first Ctrl-C
    drains, a second one or SIGTERM stops now). Raises KeyboardInterrupt after writing the
    partial results, marked, when stopped.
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
    with _stop_installed() as stop:
        interrupted, stopped_now = _fly(
            spec, tasks, todo, outcomes, runs_dir, workers, backend, address, stop, progress,
            on_outcome,
        )  # fmt: skip
        interrupted |= stop.requested
        marks = _interruption_marks(tasks, outcomes, stop, stopped_now) if interrupted else {}
        summary = write_outputs(spec, out_dir, tasks, outcomes, marks, stop)
    ordered = tuple(outcomes[t.run_id] for t in tasks if t.run_id in outcomes)
    result = BatchResult(
        out_dir=out_dir,
        outcomes=ordered,
        flown=len(ordered) - skipped,
        skipped=skipped,
        failed=sum(o.status == FAILED for o in ordered),
        interrupted=interrupted,
        wall_s=time.perf_counter() - started,
        summary=summary,
    )
    if interrupted:
        raise KeyboardInterrupt
    return result


@contextmanager
def _stop_installed() -> Iterator[StopRequest]:
    """The process's stop request, with SIGINT/SIGTERM caught when in the main thread (signal
    handlers can only be set there; elsewhere Ctrl-C is the caller's)."""
    if threading.current_thread() is threading.main_thread():
        with STOP.installed(immediate=(signal.SIGTERM,)) as stop:
            yield stop
    else:
        yield StopRequest()


def _fly(
    spec: BatchSpec,
    tasks: Sequence[RunTask],
    todo: Sequence[RunTask],
    outcomes: dict[str, TaskOutcome],
    runs_dir: Path,
    workers: int,
    backend: str,
    address: str | None,
    stop: StopRequest,
    progress: bool,
    on_outcome: Callable[[TaskOutcome], None] | None,
) -> tuple[bool, bool]:
    """Fly ``todo`` into ``outcomes``; returns (interrupted, stopped now: runs were dropped)."""
    skipped = len(tasks) - len(todo)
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
    stream = (
        _local_outcomes(todo, runs_dir, min(workers, max(len(todo), 1)), stop)
        if backend == "local"
        else _ray_outcomes(todo, runs_dir, workers, address, stop)
    )
    announced = False
    try:
        if todo:
            for outcome in stream:
                if stop.requested and not announced:
                    announced = True
                    bar.write(
                        f"{stop.describe()}: no new runs; the runs in flight finish first "
                        "(Ctrl-C again to stop them now)",
                        file=sys.stderr,
                    )
                if outcome is None:
                    continue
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
        with stop.shielded():
            stream.close()  # ends the workers in flight
            bar.close()
        return True, True
    with stop.shielded():
        stream.close()
        bar.close()
    return stop.requested, False


def _interruption_marks(
    tasks: Sequence[RunTask], outcomes: dict[str, TaskOutcome], stop: StopRequest, now: bool
) -> dict[str, str]:
    """run id -> why it has no result, for the runs a stopped batch did not finish."""
    what = stop.describe() or "an interrupt"
    if now:
        why = f"not finished: the batch was stopped by {what}"
    else:
        why = f"not started: the batch was drained after {what}"
    return {
        t.run_id: f"{why}; rerun the command to resume" for t in tasks if t.run_id not in outcomes
    }


def write_outputs(
    spec: BatchSpec,
    out_dir: Path,
    tasks: Sequence[RunTask],
    outcomes: dict[str, TaskOutcome],
    interrupted: dict[str, str] | None = None,
    stop: StopRequest | None = None,
) -> dict[str, Any]:
    """results.parquet/.csv, summary.json and plots for the runs with an outcome.

    ``interrupted``: run id -> why, for the runs of a stopped batch with no outcome: they get a
    table row of status ``interrupted`` and are counted apart in the summary (``interrupted``,
    ``stopped_by``), which describes the runs that ended. The table and the summary are written
    shielded from further stop signals (``stop``); a signal during the plots only skips them.
    """
    interrupted = interrupted or {}
    rows, ended = [], []
    for task in tasks:
        outcome = outcomes.get(task.run_id)
        if outcome is not None:
            rows.append(row(task.spec_columns(), outcome.status, outcome.error, outcome.metrics))
            ended.append(True)
        elif task.run_id in interrupted:
            rows.append(row(task.spec_columns(), INTERRUPTED, interrupted[task.run_id], None))
            ended.append(False)
    if not rows:
        return {}
    stop = stop or StopRequest()
    with stop.shielded():
        frame = results_frame(rows)
        write_results(frame, out_dir)
        flown = frame[ended].reset_index(drop=True)
        summary = summarize(flown, spec.name) if len(flown) else {"batch": spec.name, "runs": 0}
        if interrupted:
            summary["interrupted"] = len(interrupted)
            summary["stopped_by"] = stop.signal.name if stop.signal else "KeyboardInterrupt"
        write_summary(summary, out_dir)
    if len(flown):
        with suppress(KeyboardInterrupt):  # a further stop signal: the plots only are lost
            write_plots(flown, summary, out_dir)
    return summary
