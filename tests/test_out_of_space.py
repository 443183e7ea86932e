"""A full disk or a refused write while a run's outputs are written (issue 17): exit status 2
naming what to do, and the flight's tables and metrics.json saved where they can be
(lightcrew.run.rescue). No real full disk: the writer is patched to raise the OS error, which
works as root too (root ignores chmod)."""

from __future__ import annotations

import errno
import json
import pickle
import tempfile
from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.evaluation import trajectory_log
from lightcrew.evaluation.metrics_json import read_metrics, validate
from lightcrew.paths import scenes_dir
from lightcrew.run.rescue import (
    RESCUE_PREFIX,
    OutputsNotWrittenError,
    is_storage_error,
    save_essentials,
)

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"


@pytest.fixture
def temp_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The system temporary folder, here a fresh one (the rescue folders go there)."""
    folder = tmp_path / "system_tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _refusing(refused: Path, code: int = errno.ENOSPC):
    """A writer that fails in ``refused`` (leaving a half-written ``.tmp``) and writes
    elsewhere."""

    def write(folder: Path) -> str:
        if folder == refused:
            (folder / "leader.parquet.tmp").write_text("half")
            raise OSError(code, "No space left on device", str(folder / "leader.parquet.tmp"))
        (folder / "metrics.json").write_text("{}")
        return "written"

    return write


def test_the_essentials_go_to_the_run_folder_when_it_takes_them(tmp_path: Path) -> None:
    saved = save_essentials(_refusing(tmp_path / "elsewhere"), tmp_path, "m")
    assert saved == ("written", tmp_path)


def test_a_refusing_run_folder_sends_them_to_the_temporary_folder(
    tmp_path: Path, temp_dir: Path
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    result, folder = save_essentials(_refusing(run), run, "Saint Nicholas / CI")
    assert result == "written"
    assert folder.parent == temp_dir
    assert folder.name.startswith(f"{RESCUE_PREFIX}Saint_Nicholas_CI-")
    assert (folder / "metrics.json").is_file()
    assert not list(run.rglob("*.tmp"))  # the failed attempt's leftovers are removed


def test_nothing_saved_when_every_place_refuses(
    tmp_path: Path, temp_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(Path, "home", lambda: temp_dir)
    monkeypatch.setattr("lightcrew.run.rescue.Path", _NoShm)

    def write(folder: Path) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", str(folder))

    assert save_essentials(write, tmp_path, "m") is None
    assert not list(temp_dir.iterdir())  # no empty rescue folder left behind


class _NoShm(type(Path())):
    """``Path`` with no /dev/shm (so that only the test's folders are tried)."""

    def is_dir(self) -> bool:
        return str(self) != "/dev/shm" and super().is_dir()


def test_any_other_error_is_not_hidden(tmp_path: Path) -> None:
    def write(folder: Path) -> None:
        raise OSError(errno.EIO, "Input/output error")

    with pytest.raises(OSError, match="Input/output"):
        save_essentials(write, tmp_path, "m")
    assert not is_storage_error(OSError(errno.EIO, "x"))
    assert not is_storage_error(ValueError("x"))
    assert all(
        is_storage_error(OSError(code, "x"))
        for code in (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS)
    )


def test_the_error_names_the_folder_the_cause_and_where_the_tables_are(tmp_path: Path) -> None:
    staging = tmp_path / ".run.partial-1"
    cause = OSError(errno.ENOSPC, "No space left on device", str(staging / "metrics.json"))
    rescue = tmp_path / "lightcrew-rescue-x"
    error = OutputsNotWrittenError(staging, cause, rescue, own=False).for_folder(tmp_path / "run")
    text = str(error)
    assert error.exit_code == 2
    assert text.startswith(f"--out: '{tmp_path / 'run'}' could not be written to the end: ")
    assert "the disk is full" in text and f"'{tmp_path / 'run' / 'metrics.json'}'" in text
    assert f"saved in '{rescue}'" in text and "Fix: free some space" in text
    assert ".partial-" not in text
    assert str(pickle.loads(pickle.dumps(error))) == text  # crosses process boundaries
    kept = OutputsNotWrittenError(staging, cause, staging, own=True).for_folder(tmp_path / "run")
    assert kept.saved_in == tmp_path / "run" and "It holds the flight's" in str(kept)
    lost = OutputsNotWrittenError(staging, cause, None, own=False)
    assert "Nothing could be saved" in str(lost)


def _patch_tables(monkeypatch: pytest.MonkeyPatch, code: int, times: int) -> list[Path]:
    """Make the trajectory tables' writer refuse the run's staging folder ``times`` times."""
    real = trajectory_log.TrajectoryLog.write
    refused: list[Path] = []

    def write(self, folder: Path, fmt: str = "parquet"):
        if ".partial-" in str(folder) and len(refused) < times:
            refused.append(folder)
            raise OSError(code, "refused by the test", str(folder / "leader.parquet.tmp"))
        return real(self, folder, fmt)

    monkeypatch.setattr(trajectory_log.TrajectoryLog, "write", write)
    return refused


def _run(out: Path) -> list[str]:
    return ["run", str(CI_SHORT), "--out", str(out), "--no-video", "--no-scoring", "--quiet"]


@pytest.mark.slow
@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EACCES])
def test_a_run_folder_that_refuses_the_tables_saves_them_in_the_temporary_folder(
    tmp_path: Path, temp_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys, code: int
) -> None:
    refused = _patch_tables(monkeypatch, code, times=2)  # the run, then its essentials
    out = tmp_path / "run"
    assert cli.main([*_run(out), "--duration", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(refused) == 2 and len(err.splitlines()) == 1, err
    assert f"--out: '{out}' could not be written to the end" in err
    (rescue,) = temp_dir.iterdir()
    assert f"saved in '{rescue}'" in err and "Fix: " in err
    assert sorted(p.name for p in (rescue / "trajectories").iterdir()) == [
        "fill.parquet",
        "key.parquet",
        "leader.parquet",
    ]
    metrics = read_metrics(rescue / "metrics.json")
    validate(metrics)
    assert metrics["sim_time_s"] == 2.0 and metrics["exit_status"] == "cut_short"
    assert "outputs cut to the essentials" in metrics["exit_reason"]
    assert not list(tmp_path.glob(".run.*"))  # no staging folder or lock left


@pytest.mark.slow
def test_tables_that_fit_after_all_stay_in_the_run_folder(
    tmp_path: Path, temp_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """A disk that a video filled: the small tables still fit in --out, which is then a valid
    run folder (metrics.json lists what it holds) and nothing goes elsewhere."""
    _patch_tables(monkeypatch, errno.ENOSPC, times=1)
    out = tmp_path / "run"
    assert cli.main([*_run(out), "--duration", "2"]) == 2
    err = capsys.readouterr().err
    assert "It holds the flight's trajectory tables and metrics.json" in err
    assert not list(temp_dir.iterdir())
    metrics = json.loads((out / "metrics.json").read_text())
    assert "outputs cut to the essentials: the disk is full" in metrics["exit_reason"]
    for name in metrics["outputs"]:
        assert (out / name).is_file(), name
    assert not any(name.startswith("plots/") for name in metrics["outputs"])


def test_a_disk_too_full_for_the_staging_folder_is_refused_before_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from lightcrew.run.out_dir import OutputFolderError, RunFolder

    real = Path.mkdir

    def mkdir(self: Path, *args, **kwargs) -> None:
        if ".partial-" in self.name:
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    refused = pytest.raises(OutputFolderError, match=r"cannot be written \(No space left on")
    with refused, RunFolder(tmp_path / "run", overwrite=False):
        raise AssertionError("entered")
    assert not list(tmp_path.iterdir())  # the lock released and removed


@pytest.mark.slow
def test_a_batch_run_whose_disk_fills_fails_keeping_its_tables_and_is_flown_on_resume(
    tmp_path: Path, temp_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from lightcrew.batch.spec import load_batch_spec
    from lightcrew.batch.task import FAILED, complete_metrics, run_task

    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'[batch]\nname = "full"\nduration_s = 2.0\nscoring = false\n\n'
        f'[grid]\nmissions = ["{CI_SHORT}"]\n',
        encoding="utf-8",
    )
    (task,) = load_batch_spec(spec).tasks
    real = trajectory_log.TrajectoryLog.write
    calls: list[Path] = []

    def write(self, folder: Path, fmt: str = "parquet"):  # the first write finds a full disk
        calls.append(folder)
        if len(calls) == 1:
            raise OSError(errno.ENOSPC, "No space left on device", str(folder))
        return real(self, folder, fmt)

    monkeypatch.setattr(trajectory_log.TrajectoryLog, "write", write)
    outcome = run_task(task, tmp_path / "runs")
    folder = tmp_path / "runs" / task.run_id
    assert outcome.status == FAILED
    assert f"'{folder}' could not be written to the end: the disk is full" in outcome.error
    assert "It holds the flight's trajectory tables and metrics.json" in outcome.error
    assert (folder / "trajectories" / "leader.parquet").is_file()
    assert (folder / "failure.json").is_file()
    assert complete_metrics(folder) is None  # a resumed batch flies it again
