"""Compile CasADi functions to C with gcc once, cached on disk by a hash of the generated code.

The cache folder is ``$LIGHTCREW_CACHE_DIR`` or ``~/.cache/lightcrew/mpc``. A cold build of a
problem takes seconds (``-O1``, see :data:`COMPILE_FLAGS`); every compile is logged and recorded in
:data:`COMPILE_LOG` so benchmarks and runs can report the first-use cost.
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

LOGGER = logging.getLogger(__name__)
COMPILER = "gcc"
# -O1: the linearisation of the current problems (straight-line code) runs 3x faster than at
# -O0 (follower, 2 teammates: 14 µs per call vs 43 µs; -O2 12 µs) and it is called once per
# SQP iteration; a cold compile takes ~4 s per 3-UAV position problem instead of 1.7 s (-O2 7 s).
COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")


@dataclass(frozen=True)
class CompileRecord:
    """One request for compiled code: name, seconds spent compiling (0 if cached), cache hit."""

    name: str
    compile_s: float
    cached: bool
    code_bytes: int


COMPILE_LOG: list[CompileRecord] = []


def cache_dir() -> Path:
    """Folder holding the compiled ``.so`` files."""
    root = os.environ.get("LIGHTCREW_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "lightcrew" / "mpc"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _generate(name: str, functions: list[ca.Function]) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for function in functions:
            generator.add(function)
        generator.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def compile_batches(batches: dict[str, list[ca.Function]]) -> dict[str, dict[str, ca.Function]]:
    """Compile several libraries at once (gcc processes run in parallel), load their functions.

    ``batches`` maps a library name to the functions it holds. Returns, per library, its
    external functions by name, with the same inputs and outputs as the originals.
    """
    libraries: dict[str, Path] = {}
    pending: list[tuple[str, Path, str, subprocess.Popen, tempfile.TemporaryDirectory]] = []
    started = time.perf_counter()
    for name, functions in batches.items():
        code = _generate(name, functions)
        digest = hashlib.sha256((code + " ".join(COMPILE_FLAGS)).encode()).hexdigest()[:16]
        library = cache_dir() / f"{name}_{digest}.so"
        libraries[name] = library
        if library.exists():
            COMPILE_LOG.append(CompileRecord(name, 0.0, True, len(code)))
            continue
        build = tempfile.TemporaryDirectory(dir=cache_dir())
        source = Path(build.name) / f"{name}.c"
        source.write_text(code)
        partial = Path(build.name) / library.name
        command = [COMPILER, *COMPILE_FLAGS, str(source), "-o", str(partial), "-lm"]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        pending.append((name, partial, code, process, build))
    for name, partial, code, process, build in pending:
        _, stderr = process.communicate()
        if process.returncode != 0:
            build.cleanup()
            raise RuntimeError(f"gcc failed on {name}: {stderr.decode()[-2000:]}")
        os.replace(partial, libraries[name])  # atomic: other processes never load half a file
        build.cleanup()
        elapsed = time.perf_counter() - started
        COMPILE_LOG.append(CompileRecord(name, elapsed, False, len(code)))
        LOGGER.warning(
            "compiled MPC problem %s (%d kB of C, %s) in %.1f s; cached in %s",
            name, len(code) // 1000, " ".join(COMPILE_FLAGS), elapsed, cache_dir(),
        )  # fmt: skip
    return {
        name: {f.name(): ca.external(f.name(), str(libraries[name])) for f in functions}
        for name, functions in batches.items()
    }


def compile_functions(name: str, functions: list[ca.Function]) -> dict[str, ca.Function]:
    """Compile (or load from the cache) one library holding ``functions``."""
    return compile_batches({name: functions})[name]
