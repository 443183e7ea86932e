"""Batch specification files (docs/batch.md): missions × seeds × fault sets × parameter sets.

A spec is one TOML file: ``[batch]`` run settings, a ``[grid]`` whose axes are crossed, named
``[faults.<name>]`` lists and ``[parameters.<name>]`` override tables the grid refers to, and any
number of explicit ``[[run]]`` entries. :func:`load_batch_spec` expands it into one
:class:`RunTask` per run, each carrying everything a worker needs to fly it alone (picklable,
no open resources), so any row can be rerun from its spec and seed.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lightcrew.errors import InputError, MissionError
from lightcrew.mission.limits import SPEC_FIELD_OPTIONS, out_of_range
from lightcrew.mission.overrides import APPEND_FAULTS_KEY
from lightcrew.mission.schema import TableReader, read_toml
from lightcrew.paths import scenes_dir
from lightcrew.run.config import VideoConfig

TOP_LEVEL_KEYS = ("batch", "grid", "faults", "parameters", "run")
BATCH_KEYS = ("name", "duration_s", "timeout_s", "video", "scoring", "plots", "trajectory_format")
VIDEO_KEYS = ("width", "height", "fps", "overview", "max_frames")
GRID_KEYS = ("missions", "seeds", "faults", "parameters")
RUN_KEYS = ("mission", "seed", "faults", "parameters", "overrides")
NO_FAULTS = "none"
"""Built-in fault set: no faults (the mission's own ``[[fault]]`` list is emptied)."""
MISSION_FAULTS = "mission"
"""Built-in fault set: the mission's own ``[[fault]]`` list, unchanged (the default);
``mission+<set>`` adds a set to it."""
DEFAULT_PARAMETERS = "default"
"""Built-in parameter set: no overrides (the default)."""

_UNSAFE = re.compile(r"[^A-Za-z0-9_.-]+")


class BatchSpecError(InputError):
    """A batch spec is malformed (docs/batch.md)."""


@dataclass(frozen=True)
class RunSettings:
    """Settings shared by every run of a batch.

    duration_s: fly only this much simulated time, s (None: path end + hold). timeout_s:
    wall-clock budget per run, s (None: unlimited). video: the preview/overview videos of each
    run (None: none; rendered in the worker process, which holds its own GL context). scoring:
    render and score the light. plots: per-run plots. trajectory_format: ``parquet`` or ``csv``.
    """

    duration_s: float | None = None
    timeout_s: float | None = None
    video: VideoConfig | None = None
    scoring: bool = True
    plots: bool = False
    trajectory_format: str = "parquet"


@dataclass(frozen=True)
class RunTask:
    """One run of a batch: a mission file, a seed and the overrides applied to the mission.

    ``overrides_json`` is a JSON object of dotted mission overrides
    (:mod:`lightcrew.mission.overrides`), the fault set's ``fault`` list included; kept as
    JSON text so the task is hashable and its table column is one string.
    """

    run_id: str
    mission_path: str
    seed: int
    fault_set: str
    parameter_set: str
    overrides_json: str
    settings: RunSettings

    @property
    def overrides(self) -> dict[str, Any]:
        return json.loads(self.overrides_json)

    def spec_columns(self) -> dict[str, Any]:
        """This run's spec as table columns (prefixed ``spec.``)."""
        return {
            "run_id": self.run_id,
            "spec.mission": self.mission_path,
            "spec.seed": self.seed,
            "spec.faults": self.fault_set,
            "spec.parameters": self.parameter_set,
            "spec.overrides": self.overrides_json,
        }


@dataclass(frozen=True)
class BatchSpec:
    """A loaded batch spec: its file, name, shared settings and runs in spec order."""

    file: Path
    name: str
    settings: RunSettings
    tasks: tuple[RunTask, ...]

    def task(self, run_id: str) -> RunTask:
        """The run named ``run_id`` (BatchSpecError if there is none)."""
        for task in self.tasks:
            if task.run_id == run_id:
                return task
        known = ", ".join(t.run_id for t in self.tasks[:5])
        raise BatchSpecError(
            self.file, "--only", f"no run {run_id!r}", f"use a run id of this spec ({known}, ...)"
        )


def _error(reader: TableReader, key: str | None, problem: str, fix: str) -> BatchSpecError:
    error = reader.error(key, problem, fix)
    return BatchSpecError(error.file, error.field, error.problem, error.fix)


def _is_file(path: Path, kind: str = "file") -> bool:
    """``path.is_file()`` (``is_dir()`` for kind "dir"), False for a name the OS refuses
    (too long, NUL byte)."""
    try:
        return path.is_file() if kind == "file" else path.is_dir()
    except (OSError, ValueError):
        return False


def _resolve_mission(reader: TableReader, key: str, ref: Any) -> str:
    if not isinstance(ref, str):
        raise _error(reader, key, "expected a mission path string", 'write "path/to/mission.toml"')
    base = reader.file.parent
    for candidate in (base / ref, scenes_dir() / ref):
        if _is_file(candidate):
            return str(candidate.resolve())
    raise _error(
        reader,
        key,
        f"no mission file {ref!r} (looked next to the spec and under the bundled scenes)",
        'give a path relative to the spec file, or "<scene>/missions/<name>.toml"',
    )


def _names(reader: TableReader, key: str, default: list[str], known: dict[str, Any]) -> list[str]:
    value = reader.table.get(key, default)
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise _error(reader, key, "expected a non-empty array of names", f'write ["{default[0]}"]')
    for name in value:
        if name not in known:
            raise _error(
                reader,
                key,
                f"no set named {name!r}",
                f"use one of: {', '.join(known)} (define others as [{key}.<name>])",
            )
    return value


def _fault_sets(root: TableReader) -> dict[str, list[dict[str, Any]] | None]:
    sets: dict[str, list[dict[str, Any]] | None] = {NO_FAULTS: [], MISSION_FAULTS: None}
    table = root.table.get("faults", {})
    if not isinstance(table, dict):
        raise _error(root, "faults", "expected tables", "write [[faults.<name>]] entries")
    for name, faults in table.items():
        if name in sets:
            raise _error(root, f"faults.{name}", "is a built-in set", "choose another name")
        if not isinstance(faults, list) or not all(isinstance(f, dict) for f in faults):
            raise _error(
                root,
                f"faults.{name}",
                "expected an array of fault tables",
                f"write [[faults.{name}]] with kind, uav, t_s, params as in a mission's [[fault]]",
            )
        sets[name] = faults
    for name in [n for n in sets if n not in (NO_FAULTS, MISSION_FAULTS)]:
        sets[f"{MISSION_FAULTS}+{name}"] = {APPEND_FAULTS_KEY: sets[name]}
    return sets


def _parameter_sets(root: TableReader) -> dict[str, dict[str, Any]]:
    sets: dict[str, dict[str, Any]] = {DEFAULT_PARAMETERS: {}}
    table = root.table.get("parameters", {})
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise _error(
            root, "parameters", "expected tables", '[parameters.<name>] with "mpc.alpha" = 2.0'
        )
    for name, overrides in table.items():
        if name in sets:
            raise _error(root, f"parameters.{name}", "is a built-in set", "choose another name")
        sets[name] = dotted(overrides)
    return sets


def dotted(overrides: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys: TOML's unquoted ``mpc.alpha = 2`` is ``{"mpc": {"alpha":
    2}}``, which must set one field like the quoted ``"mpc.alpha" = 2``, not replace ``[mpc]``."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(dotted(value, name))
        else:
            out[name] = value
    return out


def _seeds(reader: TableReader, key: str) -> list[int]:
    value = reader.table.get(key, [0])
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise _error(reader, key, "expected a non-empty array of seeds", "write [0, 1, 2]")
    for seed in value:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _error(reader, key, f"seed {seed!r} is not an integer >= 0", "write [0, 1, 2]")
    return value


def _video(batch: TableReader) -> VideoConfig | None:
    value = batch.table.get("video", False)
    if isinstance(value, bool):
        return VideoConfig() if value else None
    if not isinstance(value, dict):
        raise _error(batch, "video", "expected true, false or a table", "write video = true")
    reader = batch.subtable("video")
    reader.check_keys(VIDEO_KEYS)
    for key in value:
        _check_range(reader, key)
    try:
        return VideoConfig(**value)
    except (TypeError, ValueError) as error:
        raise _error(batch, "video", str(error), "see docs/batch.md, [batch] video") from None


def _check_range(reader: TableReader, key: str) -> None:
    """Refuse a number outside the range of the command-line option it stands for
    (``lightcrew.mission.limits.SPEC_FIELD_OPTIONS``: ``width`` as ``--width``); other values
    are left to the field's own check."""
    value = reader.table.get(key)
    flag = SPEC_FIELD_OPTIONS.get(key)
    if flag is None or isinstance(value, bool) or not isinstance(value, int | float):
        return
    refused = out_of_range(flag, value, name=key)
    if refused is not None:
        raise _error(reader, key, *refused)


def _settings(root: TableReader) -> tuple[str, RunSettings]:
    batch = root.subtable("batch")
    batch.check_keys(BATCH_KEYS)
    name = batch.string("name", default=root.file.stem)
    duration = batch.optional_number("duration_s", positive=True, unit="s")
    timeout = batch.optional_number("timeout_s", positive=True, unit="s")
    for key in ("duration_s", "timeout_s"):
        _check_range(batch, key)
    flags: dict[str, Any] = {"video": _video(batch)}
    for key, default in (("scoring", True), ("plots", False)):
        value = batch.table.get(key, default)
        if not isinstance(value, bool):
            raise _error(
                batch, key, "expected true or false", f"write {key} = {str(default).lower()}"
            )
        flags[key] = value
    trajectory_format = batch.string(
        "trajectory_format", default="parquet", choices=("parquet", "csv")
    )
    return name, RunSettings(duration, timeout, trajectory_format=trajectory_format, **flags)


def run_id(mission_path: str, seed: int, fault_set: str, parameter_set: str) -> str:
    """Folder-safe id of a run: ``<mission>-s<seed>-f<faults>-p<parameters>``."""
    raw = f"{Path(mission_path).stem}-s{seed}-f{fault_set}-p{parameter_set}"
    return _UNSAFE.sub("_", raw)


def _task(
    mission: str,
    seed: int,
    fault_set: str,
    parameter_set: str,
    fault_sets: dict[str, Any],
    parameter_sets: dict[str, dict[str, Any]],
    extra: dict[str, Any],
    settings: RunSettings,
    rid: str,
) -> RunTask:
    overrides = dict(parameter_sets[parameter_set])
    faults = fault_sets[fault_set]
    if isinstance(faults, dict):  # "mission+<set>": the mission's own faults and the set's
        overrides.update(faults)
    elif faults is not None:
        overrides["fault"] = faults
    overrides.update(extra)
    return RunTask(
        run_id=rid,
        mission_path=mission,
        seed=seed,
        fault_set=fault_set,
        parameter_set=parameter_set,
        overrides_json=json.dumps(overrides, sort_keys=True),
        settings=settings,
    )


def load_batch_spec(path: str | Path) -> BatchSpec:
    """Load a batch spec and expand it into runs; BatchSpecError naming the field on any problem.

    Mission overrides are validated when each run loads its mission (a bad one fails that run
    with the loader's error, the others still fly).
    """
    file = Path(path)
    if not _is_file(file):
        problem = "is a folder, not a file" if _is_file(file, "dir") else "file not found"
        raise BatchSpecError(
            file, None, problem, "give the path of a batch spec .toml (docs/batch.md)"
        )
    try:
        return _load(file)
    except MissionError as error:  # a TableReader check: same message, the batch's error type
        raise BatchSpecError(error.file, error.field, error.problem, error.fix) from None


def _load(file: Path) -> BatchSpec:
    root = TableReader(read_toml(file), file, "")
    root.check_keys(TOP_LEVEL_KEYS)
    name, settings = _settings(root)
    fault_sets = _fault_sets(root)
    parameter_sets = _parameter_sets(root)
    tasks: list[RunTask] = []

    if root.has("grid"):
        grid = root.subtable("grid")
        grid.check_keys(GRID_KEYS)
        refs = grid.table.get("missions")
        if isinstance(refs, str):
            refs = [refs]
        if not isinstance(refs, list) or not refs:
            raise _error(grid, "missions", "missing or empty", 'write missions = ["a.toml"]')
        missions = [_resolve_mission(grid, f"missions[{i}]", r) for i, r in enumerate(refs)]
        seeds = _seeds(grid, "seeds")
        faults = _names(grid, "faults", [MISSION_FAULTS], fault_sets)
        params = _names(grid, "parameters", [DEFAULT_PARAMETERS], parameter_sets)
        for mission, seed, fault, param in itertools.product(missions, seeds, faults, params):
            rid = run_id(mission, seed, fault, param)
            tasks.append(
                _task(mission, seed, fault, param, fault_sets, parameter_sets, {}, settings, rid)
            )

    runs = root.table.get("run", [])
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise _error(root, "run", "expected an array of tables", "write [[run]] entries")
    for index, entry in enumerate(runs):
        reader = TableReader(entry, file, f"run[{index}]")
        reader.check_keys(RUN_KEYS)
        if "mission" not in entry:
            raise _error(reader, "mission", "missing", 'add mission = "path/to/mission.toml"')
        mission = _resolve_mission(reader, "mission", entry["mission"])
        seed = reader.integer("seed", default=0, minimum=0)
        fault = reader.string("faults", default=MISSION_FAULTS, choices=tuple(fault_sets))
        param = reader.string(
            "parameters", default=DEFAULT_PARAMETERS, choices=tuple(parameter_sets)
        )
        extra = entry.get("overrides", {})
        if not isinstance(extra, dict):
            raise _error(reader, "overrides", "expected a table", '{ "mpc.alpha" = 2.0 }')
        extra = dotted(extra)
        rid = run_id(mission, seed, fault, param) + (f"-run{index}" if extra else "")
        tasks.append(
            _task(mission, seed, fault, param, fault_sets, parameter_sets, extra, settings, rid)
        )

    if not tasks:
        raise _error(root, None, "the spec has no runs", "add a [grid] or [[run]] entries")
    seen: set[str] = set()
    for task in tasks:
        if task.run_id in seen:
            raise _error(
                root, None, f"run {task.run_id!r} appears twice", "remove the duplicate run"
            )
        seen.add(task.run_id)
    return BatchSpec(file=file, name=name, settings=settings, tasks=tuple(tasks))
