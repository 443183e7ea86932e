"""Output folders as transactions: checked before flying, locked, written aside, moved in whole.

A run never writes into ``--out`` directly. :class:`RunFolder`:

1. checks ``--out`` before anything is flown (:func:`check_output_folder`): not empty, not a
   file nor under one, creatable and writable, with room for the expected outputs, and not an
   earlier run's folder unless ``overwrite``;
2. takes an exclusive lock (``flock`` on ``.<name>.lock`` beside the folder; the kernel drops it
   when the process dies, so no stale lock survives a crash): a second run into the same folder
   fails at once with a clear message;
3. hands out a staging folder ``.<name>.partial-<pid>`` beside ``--out`` for every output;
4. on :meth:`RunFolder.commit` moves the staging folder into place in one ``rename``; with
   ``overwrite`` the earlier run is first renamed aside and removed after, so the folder holds
   one run's files, never a mix.

A run that is killed (SIGKILL, power loss) leaves the earlier run untouched and its own files in
the hidden staging folder, which the next run into the same folder removes.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import tempfile
from pathlib import Path
from types import TracebackType

from lightcrew.errors import InputError
from lightcrew.run.signals import STOP

STORAGE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EACCES, errno.EPERM, errno.EROFS}
)
"""OS errors that say the folder cannot take the outputs (space, quota, permission), not a bug."""

FREE_SPACE_MARGIN = 1.5
"""Free space asked for, as a multiple of the estimated outputs (the estimate is rough)."""


class OutputFolderError(InputError):
    """``--out`` cannot hold this run's outputs (exit status 2)."""

    def __init__(self, out_dir: Path, problem: str, fix: str) -> None:
        super().__init__(None, "--out", f"{str(out_dir)!r} {problem}", fix)


def _first_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists() or candidate.is_symlink():
            return candidate
    return Path("/")


def check_output_folder(
    out_dir: str | Path, *, overwrite: bool, expected_bytes: int = 0, expected_detail: str = ""
) -> None:
    """Refuse an ``--out`` that cannot take a run, before anything is flown
    (:class:`OutputFolderError`). ``expected_bytes``: estimated size of the outputs
    (``lightcrew.run.output_size``), ``expected_detail`` its parts, named in the error."""
    if not str(out_dir).strip():
        raise OutputFolderError(out_dir, "is empty", "give a folder: --out runs/NAME")
    out_dir = Path(out_dir)
    existing = _first_existing(out_dir.absolute())
    if existing != out_dir.absolute() and not existing.is_dir():
        raise OutputFolderError(
            out_dir, f"lies under {str(existing)!r}, which is not a folder", "choose another --out"
        )
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputFolderError(
            out_dir, "is a file, not a folder", "choose another --out, or remove the file"
        )
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        what = "an earlier run" if (out_dir / "metrics.json").exists() else "other files"
        raise OutputFolderError(
            out_dir,
            f"already holds {what}",
            "choose a new --out, or add --overwrite to replace it whole",
        )
    parent = out_dir.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=parent, prefix=f".{out_dir.name}.probe-"):
            pass
    except OSError as error:
        raise OutputFolderError(
            out_dir,
            f"cannot be written ({error.strerror or error})",
            "choose a writable folder for --out",
        ) from None
    check_free_space(out_dir, expected_bytes, expected_detail)


def check_free_space(out_dir: Path, expected_bytes: int, expected_detail: str = "") -> None:
    """Refuse an ``out_dir`` whose file system has less free space than ``expected_bytes``
    (the estimated outputs, ``lightcrew.run.output_size``) times :data:`FREE_SPACE_MARGIN`,
    naming the estimate, its parts (``expected_detail``) and the free space."""
    free = shutil.disk_usage(_first_existing(Path(out_dir).absolute())).free
    needed = int(expected_bytes * FREE_SPACE_MARGIN)
    if needed > free:
        detail = f": {expected_detail}" if expected_detail else ""
        raise OutputFolderError(
            out_dir,
            f"has {free / 1e6:.0f} MB free, and this run needs about {needed / 1e6:.0f} MB "
            f"(its outputs estimated at {expected_bytes / 1e6:.0f} MB{detail}; "
            f"x{FREE_SPACE_MARGIN:g} margin)",
            "free some space, choose another --out, or pass --no-video (videos are most of it)",
        )


def out_of_space_error(out_dir: Path, error: OSError, saved: str) -> OutputFolderError:
    """The clear error for a disk that filled (or refused a write) during a run; ``saved``
    says what was kept."""
    what = "the disk is full" if error.errno == errno.ENOSPC else (error.strerror or str(error))
    return OutputFolderError(
        out_dir,
        f"could not be written to the end: {what}. {saved}",
        "free some space (or fix the permissions) and run again, or choose another --out",
    )


class FolderLock:
    """An exclusive, non-blocking lock on ``out_dir`` (``flock`` on ``.<name>.lock`` beside it):
    a second holder fails at once with :class:`OutputFolderError`. Context manager."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir.absolute().parent / f".{self.out_dir.name}.lock"
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputFolderError(
                self.out_dir,
                f"is being written by another lightcrew run (pid {holder})",
                "wait for it to finish, or give this run another --out",
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None


class RunFolder:
    """The lock and staging folder of one run into ``out_dir`` (module doc). Use as a context
    manager; :attr:`staging` is where outputs go, :meth:`commit` puts them in place."""

    def __init__(
        self, out_dir: Path, *, overwrite: bool, expected_bytes: int = 0, expected_detail: str = ""
    ) -> None:
        self.out_dir = Path(out_dir)
        self.overwrite = overwrite
        self.expected_bytes = expected_bytes
        self.expected_detail = expected_detail
        parent = self.out_dir.absolute().parent
        self._lock = FolderLock(self.out_dir)
        self.staging = parent / f".{self.out_dir.name}.partial-{os.getpid()}"
        self.committed = False

    def _unwritable(self, error: OSError) -> Exception:
        """The error to raise for ``error`` while the folder was being set up: a clear
        :class:`OutputFolderError` for a storage error (full, read-only, refused), else itself."""
        if error.errno not in STORAGE_ERRNOS:
            return error
        return OutputFolderError(
            self.out_dir,
            f"cannot be written ({error.strerror or error})",
            "free some space, or choose a writable folder for --out",
        )

    def __enter__(self) -> RunFolder:
        check_output_folder(
            self.out_dir,
            overwrite=self.overwrite,
            expected_bytes=self.expected_bytes,
            expected_detail=self.expected_detail,
        )
        try:
            self._lock.__enter__()
        except OSError as error:  # the lock file itself refused (a disk full to the last inode)
            raise self._unwritable(error) from None
        try:
            parent = self._lock.path.parent
            for pattern in (".partial-*", ".old-*"):  # a killed run's: we hold the lock
                for stale in parent.glob(f".{self.out_dir.name}{pattern}"):
                    shutil.rmtree(stale, ignore_errors=True)
            self.staging.mkdir()
        except OSError as error:
            self._lock.__exit__()
            raise self._unwritable(error) from None
        except BaseException:
            self._lock.__exit__()
            raise
        return self

    def require_space(self, expected_bytes: int, expected_detail: str = "") -> None:
        """Refuse to go on (:class:`OutputFolderError`) when the folder's file system cannot
        hold the estimated outputs; for an estimate known only once the lock is held (the
        mission loaded), still before flying."""
        check_free_space(self.out_dir, expected_bytes, expected_detail)

    def commit(self) -> Path:
        """Move the staging folder into place (replacing an earlier run whole); idempotent."""
        if self.committed:
            return self.out_dir
        aside = None
        with STOP.shielded():  # a stop signal between the two renames would lose the folder
            if self.out_dir.exists():
                aside = self.out_dir.with_name(f".{self.out_dir.name}.old-{os.getpid()}")
                os.rename(self.out_dir, aside)
            os.rename(self.staging, self.out_dir)
            self.committed = True
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        return self.out_dir

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        try:
            # Whatever was written is kept in place, marked by the run itself (metrics.json
            # ``partial``): an error or a signal loses nothing already computed.
            if not self.committed and self.staging.exists() and any(self.staging.iterdir()):
                self.commit()
            elif not self.committed:
                shutil.rmtree(self.staging, ignore_errors=True)
        finally:
            self._lock.__exit__()


__all__ = [
    "STORAGE_ERRNOS",
    "FolderLock",
    "OutputFolderError",
    "RunFolder",
    "check_free_space",
    "check_output_folder",
    "out_of_space_error",
]
