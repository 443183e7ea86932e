"""Command-line requests refused before any work (issue: never lose a result): every case is a
clear one-line error and exit 2, and nothing is flown first."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
SMOKE = scenes_dir() / "batches" / "smoke.toml"


def test_check_validates_every_mission_before_flying_any(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[mission]\nname = "bad"\n')
    started = time.perf_counter()
    assert cli.main(["check", str(CI_SHORT), str(bad), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert "seed 0" not in captured.out  # the good mission was not flown
    assert "bad.toml" in captured.err
    assert time.perf_counter() - started < 60.0


@pytest.mark.parametrize("workers", ["0", "-2", "65"])
def test_batch_refuses_a_worker_count_out_of_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], workers: str
) -> None:
    assert cli.main(["batch", str(SMOKE), "--out", str(tmp_path), "--workers", workers]) == 2
    assert "--workers" in capsys.readouterr().err


def test_an_unreachable_ray_address_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket() as probe:  # a loopback port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    started = time.perf_counter()
    argv = ["batch", str(SMOKE), "--out", str(tmp_path), "--backend", "ray"]
    assert cli.main([*argv, "--address", f"127.0.0.1:{port}", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--address" in err and "no Ray cluster answers" in err
    assert "Traceback" not in err
    assert time.perf_counter() - started < 20.0


@pytest.mark.parametrize("command", ["check", "batch"])
def test_an_out_that_is_a_file_is_refused_before_flying(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    target = tmp_path / "a_file"
    target.write_text("x")
    subject = str(CI_SHORT) if command == "check" else str(SMOKE)
    assert cli.main([command, subject, "--out", str(target)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
