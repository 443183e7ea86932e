"""What a run computed, saved where it can be when its folder cannot take the outputs.

A disk that fills (``ENOSPC``, ``EDQUOT``, ``EFBIG``) or a write refused (``EACCES``, ``EPERM``,
``EROFS``) while a run's outputs are written must not lose the flight. The writer
(:func:`lightcrew.run.outputs.finish_outputs`) then writes the essentials (the trajectory
tables and metrics.json, without light scores, plots or videos) to the first place that takes
them (:func:`rescue_places`): the run's own folder (a video may be what filled it, the tables
are small), then a new folder ``lightcrew-rescue-<mission>-*`` in the system's temporary folder
(``tempfile.gettempdir()``, ``TMPDIR``), in ``/dev/shm`` (memory) and in the home folder; and
raises :class:`OutputsNotWrittenError` (exit status 2), which names the folder that holds them and
what to do.
"""

from __future__ import annotations

import errno
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from lightcrew.run.out_dir import STORAGE_ERRNOS, OutputFolderError

RESCUE_PREFIX = "lightcrew-rescue-"
"""Name prefix of a folder the essentials are saved in, outside the run's own folder."""

T = TypeVar("T")


def is_storage_error(error: BaseException) -> bool:
    """True for an OSError that says the disk is full or the folder refuses writes."""
    return isinstance(error, OSError) and error.errno in STORAGE_ERRNOS


def describe(error: OSError) -> str:
    """``the disk is full (No space left on device: 'trajectories/key.parquet.tmp')``."""
    what = {
        errno.ENOSPC: "the disk is full",
        errno.EDQUOT: "the disk quota is used up",
        errno.EFBIG: "a file grew past the file system's limit",
        errno.EROFS: "the file system is read-only",
    }.get(error.errno or 0, "a write was refused")
    detail = error.strerror or str(error)
    if error.filename:
        detail += f": {str(error.filename)!r}"
    return f"{what} ({detail})"


def rescue_places(failed_dir: Path) -> list[Path]:
    """Where the essentials are tried, in order: ``failed_dir`` itself, then the folders a new
    rescue folder may be made in (module doc); each place once."""
    places = [Path(failed_dir)]
    for candidate in (Path(tempfile.gettempdir()), Path("/dev/shm"), Path.home()):
        if candidate.is_dir() and candidate.resolve() not in [p.resolve() for p in places[1:]]:
            places.append(candidate)
    return places


def save_essentials(
    write: Callable[[Path], T], failed_dir: Path, mission_name: str
) -> tuple[T, Path] | None:
    """Call ``write(folder)`` for the first place of :func:`rescue_places` that takes it;
    returns what it returned and the folder, or None when every place refused (a storage
    error; any other error is raised). Leftovers of a refused attempt are removed: the
    ``*.tmp`` files of the writer in ``failed_dir``, a rescue folder whole."""
    prefix = RESCUE_PREFIX + (re.sub(r"[^A-Za-z0-9_.-]+", "_", mission_name)[:40] or "run")
    for place in rescue_places(failed_dir):
        own = place == Path(failed_dir)
        try:
            folder = place if own else Path(tempfile.mkdtemp(prefix=f"{prefix}-", dir=place))
        except OSError as error:
            if not is_storage_error(error):
                raise
            continue
        try:
            return write(folder), folder
        except OSError as error:
            if not is_storage_error(error):
                raise
            if own:
                for leftover in folder.rglob("*.tmp"):
                    leftover.unlink(missing_ok=True)
            else:
                shutil.rmtree(folder, ignore_errors=True)
    return None


class OutputsNotWrittenError(OutputFolderError):
    """A run's folder could not take its outputs (exit status 2): names the cause, where the
    essentials were saved (``saved_in``; None: nowhere) and what to do."""

    def __init__(self, out_dir: Path, cause: OSError, saved_in: Path | None, own: bool) -> None:
        self.out_dir = Path(out_dir)
        self.cause = cause
        self.saved_in = saved_in
        self.own = own
        essentials = "the flight's trajectory tables and metrics.json"
        skipped = "light scores, plots and videos were not written"
        if saved_in is None:
            saved = "Nothing could be saved: the temporary folders refused too"
        elif own:
            saved = f"It holds {essentials}; {skipped}"
        else:
            saved = f"{essentials.capitalize()} were saved in {str(saved_in)!r}; {skipped}"
        super().__init__(
            self.out_dir,
            f"could not be written to the end: {describe(cause)}. {saved}",
            "free some space (or fix the folder's permissions) and run again, or choose "
            "another --out"
            + ("" if saved_in is None or own else f"; copy what was saved from {saved_in}"),
        )

    def __reduce__(self):  # picklable (check's worker processes send it back)
        return (type(self), (self.out_dir, self.cause, self.saved_in, self.own))

    def for_folder(self, out_dir: Path) -> OutputsNotWrittenError:
        """The same error naming ``out_dir`` (the user's ``--out``, not the staging folder)."""
        saved_in = self.saved_in
        if saved_in is not None and self.own:
            saved_in = Path(out_dir)
        cause = self.cause
        if cause.filename and str(cause.filename).startswith(str(self.out_dir)):
            where = str(out_dir) + str(cause.filename)[len(str(self.out_dir)) :]
            cause = OSError(cause.errno, cause.strerror, where)
        return OutputsNotWrittenError(out_dir, cause, saved_in, self.own)


__all__ = [
    "RESCUE_PREFIX",
    "STORAGE_ERRNOS",
    "OutputsNotWrittenError",
    "describe",
    "is_storage_error",
    "rescue_places",
    "save_essentials",
]
