"""Parameter overrides of a mission: dotted keys set in the parsed TOML table before validation.

An override ``"mpc.alpha" = 2.0`` sets ``alpha`` in the mission's ``[mpc]`` table (creating the
table when the file has none), ``"segment[1].target_lux" = 80.0`` a field of the second
``[[segment]]``, ``"fault" = [...]`` replaces the whole ``[[fault]]`` list and
``"fault+" = [...]`` appends to it. The edited table is then validated by the mission loader
itself, so a bad override gets the loader's error naming the field, the fix and that the value
came from an override.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco

from lightcrew.errors import MissionError
from lightcrew.mission.fault_schema import FaultSpecError, parse_fault_spec
from lightcrew.mission.loader import Mission, load_mission_table
from lightcrew.mission.schema import read_toml
from lightcrew.sim.scene import SceneInfo

APPEND_FAULTS_KEY = "fault+"
"""Override key whose list of fault tables is appended to the mission's own ``[[fault]]`` list."""
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _parts(key: str, file: Path) -> list[tuple[str, int | None]]:
    parts = []
    for part in key.split("."):
        match = _PART.match(part)
        if match is None:
            raise MissionError(
                file,
                key,
                f"override key part {part!r} is not a field name or name[index]",
                'write dotted keys such as "mpc.alpha" or "segment[0].target_lux"',
            )
        parts.append((match.group(1), int(match.group(2)) if match.group(2) else None))
    return parts


def apply_overrides(
    table: Mapping[str, Any], overrides: Mapping[str, Any], file: str | Path
) -> dict[str, Any]:
    """A deep copy of the mission ``table`` with each dotted override set (in the given order).

    Raises MissionError when a key's path cannot be followed (a field that is not a table, an
    index past the end of an array of tables). Unknown or ill-typed values are left for the
    mission loader to reject.
    """
    file = Path(file)
    out = copy.deepcopy(dict(table))
    for key, value in overrides.items():
        node: Any = out
        parts = _parts(key, file)
        for depth, (name, index) in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(f"{n}[{i}]" if i is not None else n for n, i in parts[: depth + 1])
            if index is None:
                if last:
                    node[name] = copy.deepcopy(value)
                    break
                child = node.setdefault(name, {})
                if not isinstance(child, dict):
                    raise MissionError(
                        file,
                        key,
                        f"override goes through {where!r}, which is not a table",
                        "override the field itself, or a field of a [table]",
                    )
                node = child
                continue
            items = node.get(name)
            if not isinstance(items, list) or index >= len(items):
                count = len(items) if isinstance(items, list) else 0
                raise MissionError(
                    file,
                    key,
                    f"override names {where!r}, but the mission has {count} [[{name}]] entries",
                    f"use an index below {count}, or set the whole list with {name!r}",
                )
            if last:
                items[index] = copy.deepcopy(value)
                break
            if not isinstance(items[index], dict):
                raise MissionError(
                    file, key, f"{where!r} is not a table", "override a field of a table"
                )
            node = items[index]
    return out


def _names_override(field: str | None, keys: list[str]) -> str | None:
    if not field:
        return None
    for key in sorted(keys, key=len, reverse=True):
        if field == key or field.startswith((f"{key}.", f"{key}[")):
            return key
    return None


def load_mission_with_overrides(
    path: str | Path, overrides: Mapping[str, Any]
) -> tuple[Mission, SceneInfo, mujoco.MjModel]:
    """Load the mission at ``path`` with ``overrides`` applied, validated like the file itself.

    A MissionError whose field was set by an override says so (``... (value from the override
    'mpc.alpha')``).
    """
    file = Path(path)
    overrides = dict(overrides)
    appended = overrides.pop(APPEND_FAULTS_KEY, None)
    table = apply_overrides(read_toml(file), overrides, file)
    if appended is not None:
        own = table.get("fault", [])
        table["fault"] = [*own, *appended] if isinstance(own, list) else own
    try:
        return load_mission_table(table, file)
    except MissionError as error:
        key = _names_override(error.field, list(overrides))
        if key is None:
            raise
        raise MissionError(
            error.file, error.field, f"{error.problem} (value from the override {key!r})", error.fix
        ) from None


def load_mission_with_faults(
    path: str | Path, fault_specs: Sequence[str]
) -> tuple[Mission, SceneInfo, mujoco.MjModel]:
    """Load the mission at ``path`` with the ``--fault`` texts appended to its ``[[fault]]`` list.

    A malformed text or a fault the mission refuses raises a MissionError naming the text.
    """
    file = Path(path)
    table = read_toml(file)
    own = table.get("fault", [])
    if not isinstance(own, list):
        return load_mission_table(table, file)  # the loader names the malformed field
    extra = []
    for text in fault_specs:
        try:
            extra.append(parse_fault_spec(text))
        except FaultSpecError as error:
            raise MissionError(
                file, "--fault", str(error), "write KIND[:UAV]@T_S[,NAME=VALUE]... (docs/faults.md)"
            ) from None
    table = {**table, "fault": [*own, *extra]}
    try:
        return load_mission_table(table, file)
    except MissionError as error:
        match = re.match(r"fault\[(\d+)\]", error.field or "")
        if match is None or int(match.group(1)) < len(own):
            raise
        text = fault_specs[int(match.group(1)) - len(own)]
        raise MissionError(
            error.file, error.field, f"{error.problem} (from --fault {text!r})", error.fix
        ) from None
