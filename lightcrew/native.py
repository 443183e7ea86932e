"""Small C kernels compiled with gcc at first use, cached on disk and loaded with ``ctypes``.

A library is named by a hash of its source and flags and lives in ``$LIGHTCREW_CACHE_DIR`` or
``~/.cache/lightcrew/<subfolder>``; it is written to a temporary file and moved into place with
``os.replace``, so concurrent processes never load half a file. Used by the flight controller's
rate loop (``lightcrew.sim.rate_loop``) and the MPC's obstacle searches
(``lightcrew.controllers.mpc_obstacles``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

COMPILER = "gcc"


def cache_dir(subfolder: str) -> Path:
    """Folder holding compiled libraries (created): ``$LIGHTCREW_CACHE_DIR`` or
    ``~/.cache/lightcrew/<subfolder>``."""
    root = os.environ.get("LIGHTCREW_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "lightcrew" / subfolder
    path.mkdir(parents=True, exist_ok=True)
    return path


def build_library(name: str, source: str, flags: tuple[str, ...], subfolder: str) -> Path:
    """Path of the shared library ``<name>_<hash>.so`` compiled from ``source`` with ``flags``
    (linked with libm), built now unless cached. Raises RuntimeError with gcc's error output."""
    digest = hashlib.sha256((source + " ".join(flags)).encode()).hexdigest()[:16]
    folder = cache_dir(subfolder)
    library = folder / f"{name}_{digest}.so"
    if library.exists():
        return library
    with tempfile.TemporaryDirectory(dir=folder) as build:
        source_file = Path(build) / f"{name}.c"
        source_file.write_text(source)
        partial = Path(build) / library.name
        try:
            done = subprocess.run(
                [COMPILER, *flags, str(source_file), "-o", str(partial), "-lm"],
                capture_output=True,
                text=True,
                check=False,
            )
        except OSError as error:  # no compiler
            raise RuntimeError(f"cannot run {COMPILER} for {name}: {error}") from error
        if done.returncode != 0:
            raise RuntimeError(f"{COMPILER} failed on {name}: {done.stderr[-2000:]}")
        os.replace(partial, library)  # atomic: other processes never load half a file
    return library


def load_library(name: str, source: str, flags: tuple[str, ...], subfolder: str) -> ctypes.CDLL:
    """:func:`build_library`, then load it. Raises RuntimeError (build) or OSError (load)."""
    return ctypes.CDLL(str(build_library(name, source, flags, subfolder)))
