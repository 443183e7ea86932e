"""Signals and concurrent runs, with real processes: a stop signal always ends a run with every
output written and marked; a second run into the same folder fails at once."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"


def _start(out: Path, *extra: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "lightcrew.cli", "run", str(CI_SHORT), "--out", str(out)]
    command += ["--no-video", "--no-scoring", "--quiet", *extra]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_flight(out: Path, process: subprocess.Popen, timeout_s: float = 240.0) -> None:
    """Until the run has started flying (its staging folder holds the trajectory log)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        if any(out.parent.glob(f".{out.name}.partial-*")):
            time.sleep(4.0)  # setup (MPC build) then some flying
            return
        time.sleep(0.2)
    raise AssertionError("the run did not start in time")


@pytest.mark.slow
@pytest.mark.parametrize(("sent", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_signal_ends_the_run_with_every_output_marked(
    tmp_path: Path, sent: signal.Signals, code: int
) -> None:
    out = tmp_path / "run"
    process = _start(out)
    _wait_for_flight(out, process)
    process.send_signal(sent)
    started = time.monotonic()
    _, err = process.communicate(timeout=180)
    assert process.returncode == code, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["exit_status"] == "interrupted"
    assert metrics["partial"] is True and metrics["completed"] is False
    assert metrics["sim_time_s"] < 50.0
    assert (out / "trajectories" / "leader.parquet").exists()
    assert not list(tmp_path.glob(".run.*"))  # no staging folder or lock left behind
    assert time.monotonic() - started < 120.0


@pytest.mark.slow
def test_a_second_run_into_the_same_folder_fails_at_once(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = _start(out, "--duration", "20")
    _wait_for_flight(out, first)
    started = time.monotonic()
    second = _start(out, "--overwrite", "--duration", "2")
    _, err = second.communicate(timeout=120)
    assert second.returncode == 2
    assert "being written by another lightcrew run" in err
    assert time.monotonic() - started < 60.0
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert json.loads((out / "metrics.json").read_text())["sim_time_s"] == 20.0
