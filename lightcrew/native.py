"""Small C kernels compiled with gcc at first use, cached on disk and loaded with ``ctypes``.

A library is named by a hash of its source and flags and lives in ``$LIGHTCREW_CACHE_DIR`` or
``~/.cache/lightcrew/<subfolder>``; it is written to a temporary file and moved into place with
``os.replace``, so concurrent processes never load half a file. :class:`Kernel` is the one loader
of such a function (built on first use, a fallback to the caller's Python or NumPy code with one
warning when there is no compiler, an environment switch that asks for the fallback); used by
the flight controller's rate loop (``lightcrew.sim.rate_loop``) and the MPC's obstacle searches
(``lightcrew.controllers.mpc_obstacles``).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import subprocess
import tempfile
from collections.abc import Sequence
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


class Kernel:
    """One C function compiled from ``source`` at first use and loaded with ``ctypes``.

    Calling the kernel object returns the ``ctypes`` function (``argtypes`` and ``restype`` set),
    or None when the caller should run its own Python or NumPy form: when the environment
    variable ``switch`` is ``python``, or when the build or the load failed — then ``logger``
    warns once, ``"<fallback>: <error>"``, and later calls return None without trying again.
    The switch is read at every call; the build is tried once per process (:meth:`forget` tries
    again).
    """

    def __init__(
        self,
        name: str,
        source: str,
        flags: tuple[str, ...],
        subfolder: str,
        *,
        symbol: str,
        argtypes: Sequence[type],
        restype: type | None = None,
        switch: str,
        fallback: str,
        logger: logging.Logger,
    ) -> None:
        self.name, self.source, self.flags, self.subfolder = name, source, flags, subfolder
        self.symbol, self.argtypes, self.restype = symbol, list(argtypes), restype
        self.switch, self.fallback, self.logger = switch, fallback, logger
        self._function: ctypes._CFuncPtr | None = None
        self._tried = False

    def __call__(self) -> ctypes._CFuncPtr | None:
        if os.environ.get(self.switch, "c") == "python":
            return None
        if not self._tried:
            self._tried = True
            try:
                library = load_library(self.name, self.source, self.flags, self.subfolder)
                function = getattr(library, self.symbol)
            except (OSError, RuntimeError, AttributeError) as error:
                self.logger.warning("%s: %s", self.fallback, error)
            else:
                function.argtypes = self.argtypes
                function.restype = self.restype
                self._function = function
        return self._function

    def forget(self) -> None:
        """Drop the loaded function (and a failed try): the next call builds or loads again."""
        self._function = None
        self._tried = False
