"""Output folders as transactions (lightcrew/run/out_dir.py)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from lightcrew.run.out_dir import OutputFolderError, RunFolder, check_output_folder


def _fill(folder: Path, **files: str) -> None:
    for name, text in files.items():
        (folder / name).write_text(text)


def test_outputs_appear_only_on_commit(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, overwrite=False) as folder:
        _fill(folder.staging, **{"metrics.json": "{}"})
        assert not out.exists()
    assert (out / "metrics.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no lock, no staging left


def test_a_rerun_refuses_an_earlier_run_without_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    _fill(out, **{"metrics.json": "{}"})
    with pytest.raises(OutputFolderError, match=r"already holds an earlier run.*--overwrite"):
        RunFolder(out, overwrite=False).__enter__()


def test_overwrite_replaces_the_earlier_run_whole(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    _fill(out, **{"metrics.json": "old", "key.parquet": "old table"})
    with RunFolder(out, overwrite=True) as folder:
        _fill(folder.staging, **{"metrics.json": "new", "key.csv": "new table"})
    assert sorted(p.name for p in out.iterdir()) == ["key.csv", "metrics.json"]
    assert (out / "metrics.json").read_text() == "new"


def test_an_error_inside_keeps_what_was_written(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), RunFolder(out, overwrite=False) as folder:
        _fill(folder.staging, **{"key.parquet": "table"})
        raise RuntimeError("boom")
    assert (out / "key.parquet").exists()


def test_a_second_concurrent_run_fails_at_once(tmp_path: Path) -> None:
    out = tmp_path / "run"
    busy = f"another lightcrew run \\(pid {os.getpid()}"
    with RunFolder(out, overwrite=False), pytest.raises(OutputFolderError, match=busy):
        RunFolder(out, overwrite=True).__enter__()


def test_a_killed_runs_staging_folder_is_removed_by_the_next(tmp_path: Path) -> None:
    stale = tmp_path / ".run.partial-999999"
    stale.mkdir()
    _fill(stale, **{"preview.mp4": "half a video"})
    with RunFolder(tmp_path / "run", overwrite=False) as folder:
        _fill(folder.staging, **{"metrics.json": "{}"})
    assert not stale.exists()
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["metrics.json"]


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda t: (t / "f").write_text("x") and t / "f", "is a file"),
        (lambda t: (t / "f").write_text("x") and t / "f" / "run", "not a folder"),
        (lambda t: Path("/proc/lightcrew-run"), "cannot be written"),
        (lambda t: Path("/dev/null"), "is a file"),
        (lambda t: "", "is empty"),
    ],
)
def test_unusable_out_folders_are_refused_before_flying(tmp_path: Path, make, match: str) -> None:
    with pytest.raises(OutputFolderError, match=match):
        check_output_folder(make(tmp_path), overwrite=False)


def test_too_little_free_space_is_refused(tmp_path: Path) -> None:
    with pytest.raises(OutputFolderError, match="MB free, and this run needs about"):
        check_output_folder(tmp_path / "run", overwrite=False, expected_bytes=10**18)


@pytest.mark.parametrize("command", ["run", "check", "batch"])
def test_an_empty_out_is_a_usage_error_for_every_command(
    command: str, tmp_path: Path, monkeypatch, capsys
) -> None:
    from lightcrew.cli import main
    from lightcrew.paths import scenes_dir

    monkeypatch.chdir(tmp_path)  # Path("") is this folder: nothing may land here
    given = scenes_dir() / ("batches/smoke.toml" if command == "batch" else "tour_unused.toml")
    with pytest.raises(SystemExit) as stop:
        main([command, str(given), "--out", ""])
    assert stop.value.code == 2
    assert "--out: empty path" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
