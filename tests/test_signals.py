"""Signals and concurrent runs, with real processes: a stop signal always ends a run with every
output written and marked; a second run into the same folder fails at once."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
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


def _staging(out: Path) -> Path:
    return next(out.parent.glob(f".{out.name}.partial-*"))


class _Flight:
    """``lightcrew run`` with its progress bar read as it goes (stderr), to signal it once it
    really flies (the set-up before may take many seconds on a loaded machine)."""

    def __init__(self, out: Path) -> None:
        command = [sys.executable, "-m", "lightcrew.cli", "run", str(CI_SHORT), "--out", str(out)]
        command += ["--no-video", "--no-scoring"]
        self.process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.err: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        while chunk := self.process.stderr.read(1):
            self.err.append(chunk)

    def sim_s(self) -> float:
        shown = re.findall(r"(\d+\.\d)/\d+\.\d sim s", "".join(self.err))
        return float(shown[-1]) if shown else 0.0

    def wait_for_sim_s(self, sim_s: float, timeout_s: float = 240.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.sim_s() < sim_s:
            assert self.process.poll() is None, "".join(self.err)
            assert time.monotonic() < deadline, "the run did not fly in time"
            time.sleep(0.05)

    def finish(self, timeout_s: float) -> str:
        self.process.wait(timeout_s)
        self.reader.join(10)
        return "".join(self.err)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sent", "code", "when"),
    [(signal.SIGINT, 130, "writing"), (signal.SIGTERM, 143, "0.3 s later")],
)
def test_a_second_signal_stops_at_once_leaving_a_valid_marked_folder(
    tmp_path: Path, sent: signal.Signals, code: int, when: str
) -> None:
    """The second signal cuts the outputs to the essentials (trajectories, metrics.json marked
    interrupted), whether it comes while the outputs are written or still in flight."""
    out = tmp_path / "run"
    flight = _Flight(out)
    flight.wait_for_sim_s(1.0)
    flight.process.send_signal(sent)
    if when == "writing":  # the trajectory tables are the first output written
        deadline = time.monotonic() + 120.0
        while not (_staging(out) / "trajectories").exists():
            assert time.monotonic() < deadline and flight.process.poll() is None
            time.sleep(0.01)
    else:
        time.sleep(0.3)
    flight.process.send_signal(sent)
    err = flight.finish(timeout_s=120)
    assert flight.process.returncode == code, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["exit_status"] == "interrupted" and metrics["partial"] is True
    assert metrics["sim_time_s"] < 10.0  # of 50 s: stopped in flight, not flown on
    assert "cut to the essentials by a second stop signal" in metrics["exit_reason"]
    assert not any(name.startswith("plots/") for name in metrics["outputs"])
    for name in metrics["outputs"]:  # every output listed is there
        assert (out / name).is_file(), name
    assert not list(tmp_path.glob(".run.*"))
