"""Stopping a batch (lightcrew/batch/runner.py): a first Ctrl-C starts no new run and lets the
runs in flight finish, a second one stops now; either way the results table and summary are
written, the runs not finished marked ``interrupted``. Real signals to a real subprocess."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lightcrew.batch.runner import INTERRUPTED, write_outputs
from lightcrew.batch.spec import load_batch_spec
from lightcrew.batch.task import FINISHED, TaskOutcome
from lightcrew.paths import scenes_dir
from lightcrew.run.signals import StopRequest

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"


def _spec(folder: Path, duration_s: float, seeds: int = 2) -> Path:
    path = folder / "spec.toml"
    path.write_text(
        f'[batch]\nname = "stop"\nduration_s = {duration_s}\nscoring = false\n\n'
        f'[grid]\nmissions = ["{CI_SHORT}"]\nseeds = {list(range(seeds))}\n',
        encoding="utf-8",
    )
    return path


def test_a_stopped_batchs_table_marks_the_runs_not_finished(tmp_path: Path) -> None:
    spec = load_batch_spec(_spec(tmp_path, 2.0, seeds=3))
    first, *rest = (t.run_id for t in spec.tasks)
    metrics = {"exit_status": "cut_short", "completed": False, "min_clearance_m": 0.8}
    outcomes = {first: TaskOutcome(first, FINISHED, None, metrics, 1.0)}
    marks = {run_id: "not started: the batch was drained after Ctrl-C" for run_id in rest}
    stop = StopRequest()
    stop.signal = signal.SIGINT
    summary = write_outputs(spec, tmp_path, spec.tasks, outcomes, marks, stop)
    table = pd.read_parquet(tmp_path / "results.parquet")
    assert list(table["run_id"]) == [t.run_id for t in spec.tasks]
    assert list(table["status"]) == [FINISHED, INTERRUPTED, INTERRUPTED]
    assert table["error"].iloc[1].startswith("not started")
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary, default=str))
    # The summary describes the runs that ended; the others are counted apart.
    assert (on_disk["runs"], on_disk["finished"], on_disk["failed"]) == (1, 1, 0)
    assert (on_disk["interrupted"], on_disk["stopped_by"]) == (2, "SIGINT")


def _start(spec: Path, out: Path) -> subprocess.Popen:
    command = [sys.executable, "-m", "lightcrew.cli", "batch", str(spec), "--out", str(out)]
    command += ["--workers", "1", "--quiet"]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_a_run_in_flight(out: Path, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 240.0
    while not list((out / "runs").glob(".tmp-*")):  # a worker's run folder, while it flies
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no run started in time"
        time.sleep(0.05)


@pytest.mark.slow
def test_a_first_ctrl_c_lets_the_run_in_flight_finish_and_starts_no_other(tmp_path: Path) -> None:
    spec, out = _spec(tmp_path, 2.0), tmp_path / "out"
    process = _start(spec, out)
    _wait_for_a_run_in_flight(out, process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=240)
    assert process.returncode == 130, err
    assert "no new runs" in err and "rerun the same command to resume" in err
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["status"]) == [FINISHED, INTERRUPTED]
    assert table["sim_time_s"].iloc[0] == pytest.approx(2.0)
    assert "not started" in table["error"].iloc[1]
    finished, never = table["run_id"]
    assert (out / "runs" / finished / "metrics.json").is_file()
    assert not (out / "runs" / never).exists()
    assert json.loads((out / "summary.json").read_text())["interrupted"] == 1
    assert not list((out / "runs").glob(".tmp-*"))


@pytest.mark.slow
def test_two_ctrl_c_stop_now_and_still_write_the_marked_table(tmp_path: Path) -> None:
    spec, out = _spec(tmp_path, 30.0), tmp_path / "out"
    process = _start(spec, out)
    _wait_for_a_run_in_flight(out, process)
    process.send_signal(signal.SIGINT)
    time.sleep(0.3)  # the case: two Ctrl-C 0.3 s apart
    process.send_signal(signal.SIGINT)
    second = time.monotonic()
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert time.monotonic() - second < 30.0  # not the 30 s flight
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["status"]) == [INTERRUPTED, INTERRUPTED]
    assert "stopped by Ctrl-C" in table["error"].iloc[0]
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["interrupted"], summary["stopped_by"]) == (2, "SIGINT")
    assert not list((out / "runs").iterdir())  # the run in flight dropped, no temporary left
