"""Typed reading of a parsed TOML table, with errors that name the file, the field and the fix.

:class:`TableReader` wraps one TOML table (a ``dict``) together with the file it came from and
its dotted location (``path[3]``, ``formation``), so every reader method can raise one
:class:`~lightcrew.errors.MissionError` naming exactly which field is wrong. Unknown keys get a
"did you mean" suggestion.
"""

from __future__ import annotations

import difflib
import math
import re
import stat
import tomllib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lightcrew.errors import MissionError
from lightcrew.mission.limits import (
    MAX_FAULTS,
    MAX_FILE_BYTES,
    MAX_SEGMENTS,
    MAX_STRING_CHARS,
    MAX_WAYPOINTS,
    field_range,
)

_MAX_BLOCKS = {"path": MAX_WAYPOINTS, "segment": MAX_SEGMENTS, "fault": MAX_FAULTS}
_BOM = "\ufeff"

_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error names the file, line and column.

    Only regular files up to :data:`~lightcrew.mission.limits.MAX_FILE_BYTES` are read: a FIFO
    or a device (``/dev/zero``) is refused before reading, so nothing blocks or fills memory.
    """
    try:
        info = path.stat()
    except FileNotFoundError:
        raise MissionError(
            path, None, "file not found", "give the path of an existing mission .toml file"
        ) from None
    except (OSError, ValueError) as error:  # ValueError: a NUL in the path
        raise MissionError(
            path, None, f"cannot read the file ({error})", "give a readable UTF-8 .toml file"
        ) from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise MissionError(
            path,
            None,
            f"is {kind} (a FIFO, device or socket is never read)",
            "give the path of a mission .toml file",
        )
    if info.st_size > MAX_FILE_BYTES:
        raise MissionError(
            path,
            None,
            f"is {info.st_size / 1e6:.1f} MB, above the {MAX_FILE_BYTES / 1e6:.1f} MB a mission "
            "file may have",
            "a mission needs a few kB: split it, or thin the waypoints (docs/missions.md, Limits)",
        )
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(
            path, None, "file not found", "give the path of an existing mission .toml file"
        ) from None
    except (OSError, UnicodeDecodeError, ValueError) as error:  # ValueError: a NUL in the path
        raise MissionError(
            path, None, f"cannot read the file ({error})", "give a readable UTF-8 .toml file"
        ) from None
    if text.startswith(_BOM):
        raise MissionError(
            path,
            "line 1, column 1",
            "the file starts with a UTF-8 byte-order mark (BOM), which TOML does not allow",
            "save the file as UTF-8 without BOM (most editors: 'UTF-8' rather than 'UTF-8 BOM')",
        )
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise MissionError(
            path,
            None,
            "TOML nested too deeply to parse",
            "flatten the arrays/tables (a mission needs at most three levels)",
        ) from None
    except tomllib.TOMLDecodeError as error:
        message = str(error)
        match = _TOML_POSITION.search(message)
        if match:
            where = f"line {match.group(1)}, column {match.group(2)}"
            problem = message[: match.start()].strip()
        else:  # tomllib reports errors at the very end of the text without a position
            lines = text.count("\n") + (0 if text.endswith("\n") else 1)
            where = f"line {max(lines, 1)} (end of file)"
            problem = message.replace("(at end of document)", "").strip()
        raise MissionError(
            path,
            where,
            f"TOML syntax error: {problem}",
            "correct the TOML syntax there (https://toml.io); strings need quotes, "
            "arrays need closing brackets",
        ) from None


def suggestion(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or an empty string."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


class TableReader:
    """One TOML table with its file and dotted location, read field by field with checks."""

    def __init__(self, table: dict[str, Any], file: Path, location: str) -> None:
        self.table = table
        self.file = file
        self.location = location

    def field(self, key: str) -> str:
        """Dotted name of ``key`` in this table, e.g. ``path[3].t_s``."""
        return f"{self.location}.{key}" if self.location else key

    def error(self, key: str | None, problem: str, fix: str) -> MissionError:
        """A MissionError for ``key`` (or this whole table when ``key`` is None)."""
        return MissionError(self.file, self.field(key) if key else self.location, problem, fix)

    def check_keys(self, allowed: Sequence[str]) -> None:
        """Refuse keys outside ``allowed``, suggesting the closest allowed key."""
        for key in self.table:
            if key not in allowed:
                raise self.error(
                    key,
                    f"unknown key {key!r}{suggestion(key, allowed)}",
                    f"use one of: {', '.join(allowed)} (docs/missions.md)",
                )

    def has(self, key: str) -> bool:
        return key in self.table

    def _required(self, key: str, what: str) -> Any:
        if key not in self.table:
            raise self.error(
                key, "missing", f"add `{key} = <{what}>` to {self.location or 'the file'}"
            )
        return self.table[key]

    def string(self, key: str, default: str | None = None, choices: Sequence[str] = ()) -> str:
        """A string field; with ``choices`` it must be one of them."""
        value = self._required(key, "string") if default is None else self.table.get(key, default)
        if not isinstance(value, str):
            raise self.error(
                key, f"expected a string, got {_type_name(value)}", 'put it in quotes: "..."'
            )
        if len(value) > MAX_STRING_CHARS:
            raise self.error(
                key,
                f"is {len(value)} characters long, above the {MAX_STRING_CHARS} allowed",
                f"shorten it to at most {MAX_STRING_CHARS} characters",
            )
        if choices and value not in choices:
            raise self.error(
                key,
                f"unknown value {value!r}{suggestion(value, choices)}",
                f"use one of: {', '.join(choices)}",
            )
        return value

    def optional_string(self, key: str, choices: Sequence[str] = ()) -> str | None:
        return self.string(key, choices=choices) if key in self.table else None

    def integer(self, key: str, default: int | None = None, minimum: int | None = None) -> int:
        """An integer field (a boolean or a float is refused)."""
        value = self._required(key, "integer") if default is None else self.table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(
                key, f"expected an integer, got {_type_name(value)}", "write a whole number, e.g. 3"
            )
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}", f"use a value >= {minimum}")
        return value

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
        positive: bool = False,
        below: float | None = None,
        unit: str = "",
    ) -> float:
        """A finite real field (integers accepted), optionally bounded."""
        value = self._required(key, "number") if default is None else self.table.get(key, default)
        return self.check_number(
            key, value, minimum=minimum, positive=positive, below=below, unit=unit
        )

    def optional_number(self, key: str, *, positive: bool = False, unit: str = "") -> float | None:
        if key not in self.table:
            return None
        return self.number(key, positive=positive, unit=unit)

    def check_number(
        self,
        key: str,
        value: Any,
        *,
        minimum: float | None = None,
        positive: bool = False,
        below: float | None = None,
        unit: str = "",
    ) -> float:
        """Check that ``value`` (the value of ``key``) is a finite real within the bounds."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(
                key, f"expected a number, got {_type_name(value)}", "write a number, e.g. 1.5"
            )
        try:
            finite = math.isfinite(value)
        except OverflowError:  # an integer too large for a float
            raise self.error(
                key, f"is too large ({len(str(value))} digits)", "use a value below 1e300"
            ) from None
        if not finite:
            raise self.error(
                key, f"must be finite, got {value}", "replace nan/inf by a finite number"
            )
        suffix = f" {unit}" if unit else ""
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value}{suffix}", "use a positive value")
        if minimum is not None and value < minimum:
            raise self.error(
                key, f"must be >= {minimum}{suffix}, got {value}", f"use a value >= {minimum}"
            )
        if below is not None and value >= below:
            raise self.error(
                key, f"must be < {below}{suffix}, got {value}", f"use a value below {below}"
            )
        allowed = field_range(key)
        if allowed is not None and not allowed.minimum <= value <= allowed.maximum:
            shown = f"{value:.6g}"
            raise self.error(
                key,
                f"{shown}{suffix} is outside its physical range "
                f"[{allowed.minimum:g}, {allowed.maximum:g}]{suffix} ({allowed.why})",
                f"use a value in [{allowed.minimum:g}, {allowed.maximum:g}] "
                "(docs/missions.md, Limits)",
            )
        return float(value)

    def vector3(self, key: str) -> np.ndarray:
        """A required array of three finite numbers, as a float (3,) array."""
        value = self._required(key, "[x, y, z]")
        if not isinstance(value, list) or len(value) != 3:
            got = f"{len(value)} values" if isinstance(value, list) else _type_name(value)
            raise self.error(
                key, f"expected [x, y, z] (three numbers), got {got}", "write e.g. [1.0, 2.0, 3.0]"
            )
        for item in value:
            if isinstance(item, bool) or not isinstance(item, int | float):
                raise self.error(
                    key, f"expected numbers, got {_type_name(item)}", "write e.g. [1.0, 2.0, 3.0]"
                )
            try:
                finite = math.isfinite(item)
            except OverflowError:  # an integer too large for a float
                finite = False
            if not finite:
                raise self.error(
                    key, f"must be finite, got {item}", "replace nan/inf by a finite number"
                )
        return np.array(value, dtype=float)

    def string_list(self, key: str, default: Sequence[str] | None = None) -> tuple[str, ...]:
        """An array of strings."""
        value = (
            self._required(key, "array of strings")
            if default is None
            else self.table.get(key, list(default))
        )
        if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
            raise self.error(
                key,
                f"expected an array of strings, got {_type_name(value)}",
                'write e.g. ["key", "fill"]',
            )
        return tuple(value)

    def subtable(self, key: str) -> TableReader:
        """A nested table (empty when absent)."""
        value = self.table.get(key, {})
        if not isinstance(value, dict):
            raise self.error(
                key,
                f"expected a table, got {_type_name(value)}",
                f"write it as [{self.field(key)}] or {{ ... }}",
            )
        return TableReader(value, self.file, self.field(key))

    def array_of_tables(self, key: str, *, required: bool) -> list[TableReader]:
        """An array of tables (``[[key]]`` blocks), each located as ``key[i]``."""
        if key not in self.table:
            if required:
                raise self.error(
                    key, "missing", f"add at least one [[{key}]] block (docs/missions.md)"
                )
            return []
        value = self.table[key]
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise self.error(
                key,
                f"expected [[{key}]] blocks, got {_type_name(value)}",
                f"write each entry as a [[{key}]] block",
            )
        if required and not value:
            raise self.error(key, "is empty", f"add at least one [[{key}]] block")
        cap = _MAX_BLOCKS.get(key)
        if cap is not None and len(value) > cap:
            raise self.error(
                key,
                f"has {len(value)} [[{key}]] blocks, above the {cap} allowed",
                f"give at most {cap} (docs/missions.md, Limits)",
            )
        prefix = f"{self.location}." if self.location else ""
        return [TableReader(item, self.file, f"{prefix}{key}[{i}]") for i, item in enumerate(value)]
