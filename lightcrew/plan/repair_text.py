"""A repaired mission as text, and its diff (``lightcrew plan --from``).

The repaired file is the expert's own file with the repaired values edited in: each changed
``[[path]]`` waypoint, ``[[segment]]`` time or ``settle_s`` and ``[[fault]]`` time gets its new
value and a ``# repaired`` comment saying why; inserted waypoints (route vertices, waits) are new
``[[path]]`` tables after the waypoint they follow; a relative ``scene`` path is rewritten for
the new file's folder. Everything else (comments, formation, limits, mpc, fault parameters)
stays as the expert wrote it, and a mission with nothing to repair is written unchanged.
:func:`write_repaired` writes it atomically once the validator has accepted it.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from lightcrew.errors import InputError, MissionError
from lightcrew.mission.loader import load_mission
from lightcrew.mission.types import Mission
from lightcrew.plan.repair import Change, RepairedPath
from lightcrew.plan.writer import comment_lines, scene_reference

_HEADER = re.compile(r"^\s*\[")
_ARRAY_HEADER = re.compile(r"^\s*\[\[\s*([A-Za-z0-9_]+)\s*\]\]\s*(#.*)?$")


def _number(x: float) -> str:
    """A time as written to the file: at most three decimals, always with a point."""
    text = repr(round(float(x), 3))
    return text if "." in text or "e" in text else text + ".0"


def _vector(p: np.ndarray) -> str:
    return "[" + ", ".join(_number(v) for v in p) + "]"


def _blocks(lines: list[str]) -> list[tuple[str | None, int, int]]:
    """Each table's (array-of-tables name or None, first line, end line): the header up to its
    last key line; comment and blank lines before the next header belong to that one."""
    heads = [i for i, line in enumerate(lines) if _HEADER.match(line)]
    blocks = []
    for n, start in enumerate(heads):
        stop = heads[n + 1] if n + 1 < len(heads) else len(lines)
        end = stop
        while end > start + 1 and (not lines[end - 1].strip() or lines[end - 1].lstrip()[0] == "#"):
            end -= 1
        match = _ARRAY_HEADER.match(lines[start])
        blocks.append((match.group(1) if match else None, start, end))
    return blocks


def _set_value(lines: list[str], start: int, end: int, key: str, value: str, note: str) -> bool:
    """Replace ``key``'s one-line value in lines[start:end] with ``value`` and the comment
    ``note``; False when the key has no one-line value there."""
    pattern = re.compile(rf"^(\s*{re.escape(key)}\s*=\s*)([^#]*?)(\s*#.*)?$")
    for i in range(start, end):
        match = pattern.match(lines[i])
        if not match:
            continue
        try:
            tomllib.loads(f"x = {match.group(2)}")
        except tomllib.TOMLDecodeError:
            return False  # a value over several lines
        lines[i] = f"{match.group(1)}{value}   # {note}"
        return True
    return False


def _comments(why: str) -> list[str]:
    return comment_lines(why, first="# repaired:", rest="#  ")


def _path_block(lines, start, end, t_old, t, p_old, p, why) -> list[str]:
    block = lines[start:end]
    if abs(t - t_old) < 1e-9 and np.linalg.norm(p - p_old) < 1e-9:
        return block
    block = [block[0], *_comments(why), *block[1:]]
    ok = True
    if abs(t - t_old) > 1e-9:
        ok &= _set_value(block, 1, len(block), "t_s", _number(t), f"repaired, was {t_old:g}")
    if np.linalg.norm(p - p_old) > 1e-9:
        was = "[" + ", ".join(f"{v:g}" for v in p_old) + "]"
        ok &= _set_value(block, 1, len(block), "position_m", _vector(p), f"repaired, was {was}")
    if not ok:  # written over several lines: the block afresh, its comment lines kept
        kept = [line for line in block[1:] if line.lstrip().startswith("#")]
        block = [block[0], *kept, f"t_s = {_number(t)}", f"position_m = {_vector(p)}"]
    return block


def _segment_block(lines, start, end, old, new, why) -> list[str]:
    block = lines[start:end]
    changed = [
        name
        for name in ("t_start_s", "t_end_s", "settle_s")
        if getattr(old, name) != getattr(new, name)
    ]
    if not changed:
        return block
    block = [block[0], *_comments(why), *block[1:]]
    for name in changed:
        before, value = getattr(old, name), getattr(new, name)
        note = f"repaired, was {'unset' if before is None else f'{before:g}'}"
        if not _set_value(block, 1, len(block), name, _number(value), note):
            block.append(f"{name} = {_number(value)}   # {note}")
    return block


def repaired_text(repair: RepairedPath, text: str, out_file: Path) -> str:
    """The expert's ``text`` with the repair edited in (module doc)."""
    expert = repair.expert
    lines = text.splitlines()
    blocks = _blocks(lines)
    counts = {kind: sum(b[0] == kind for b in blocks) for kind in ("path", "segment", "fault")}
    expected = {"path": len(expert.times_s), "segment": len(expert.segments),
                "fault": len(expert.fault_times_s)}  # fmt: skip
    for kind, count in counts.items():
        if count != expected[kind]:
            raise InputError(
                repair.source,
                kind,
                f"the file has {count} [[{kind}]] headers for {expected[kind]} entries",
                f"write each {kind} entry as its own [[{kind}]] table (docs/missions.md)",
            )
    changes = len(repair.changes)
    out: list[str] = []
    if changes:
        out += [
            f"# Repaired by `lightcrew plan --from {repair.source.name}` "
            f"(lightcrew/plan/repair.py): {_count(changes)}, each marked 'repaired' below.",
        ]
    cursor, index = 0, {"path": 0, "segment": 0, "fault": 0}
    new_of = {o: k for k, o in enumerate(repair.origin) if o is not None}
    for kind, start, end in blocks:
        out += lines[cursor:start]
        cursor = end
        if kind == "path":
            j = index["path"]
            k = new_of[j]
            out += _path_block(
                lines, start, end, float(expert.times_s[j]), float(repair.times_s[k]),
                expert.positions_m[j], repair.positions_m[k], _why(repair, f"path[{j}] ->"),
            )  # fmt: skip
            k += 1
            while k < len(repair.origin) and repair.origin[k] is None:
                out += ["", "[[path]]", *_comments(_why(repair, f"new path[{k}]", exact=True))]
                out += [f"t_s = {_number(repair.times_s[k])}   # inserted by the repair"]
                out += [f"position_m = {_vector(repair.positions_m[k])}"]
                k += 1
        elif kind == "segment":
            i = index["segment"]
            out += _segment_block(
                lines, start, end, expert.segments[i], repair.segments[i],
                _why(repair, f"segment[{i}] "),
            )  # fmt: skip
        elif kind == "fault":
            j = index["fault"]
            block = lines[start:end]
            t_old, t = expert.fault_times_s[j], repair.fault_times_s[j]
            if abs(t - t_old) > 1e-9:
                _set_value(block, 1, len(block), "t_s", _number(t),
                           f"repaired, was {t_old:g}: moved with the path's times")  # fmt: skip
            out += block
        else:
            block = lines[start:end]
            if block and block[0].strip() == "[mission]":
                _rewrite_scene(block, repair, out_file)
            out += block
        if kind in index:
            index[kind] += 1
    out += lines[cursor:]
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def _count(n: int) -> str:
    return f"{n} change" if n == 1 else f"{n} changes"


def _why(repair: RepairedPath, field: str, exact: bool = False) -> str:
    """The reasons of the changes to ``field`` (a prefix of theirs unless ``exact``)."""
    return "; ".join(
        c.why for c in repair.changes if (c.field == field if exact else c.field.startswith(field))
    )


def _rewrite_scene(block: list[str], repair: RepairedPath, out_file: Path) -> None:
    """A relative scene path written for the repaired file's folder (a bundled name stays)."""
    reference = scene_reference(repair.scene, out_file)
    pattern = re.compile(r'^(\s*scene\s*=\s*)"([^"]*)"(.*)$')
    for i, line in enumerate(block):
        match = pattern.match(line)
        written = match.group(2) if match else reference
        if written != reference and ("/" in written or written.endswith(".xml")):
            block[i] = f'{match.group(1)}"{reference}"{match.group(3)}'


def format_diff(repair: RepairedPath) -> str:
    """The diff, one line per change: field, old -> new, why; or that nothing changed."""
    if not repair.changes:
        return f"{repair.source}: nothing to repair (empty diff)"
    lines = [f"{repair.source}: {_count(len(repair.changes))}"]
    lines += [f"  {c.field}: {c.old} -> {c.new}  ({c.why})" for c in repair.changes]
    return "\n".join(lines)


def write_repaired(repair: RepairedPath, out_file: str | Path) -> Mission:
    """Write the repaired mission and load it back (the validator's checks): the loaded
    mission, whose ``warnings`` list what the repair could not fix. The file appears only once
    the validator has accepted it (MissionError otherwise, nothing written)."""
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = repaired_text(repair, repair.source.read_text(encoding="utf-8"), out)
    temporary = out.with_name(out.name + ".part.toml")
    temporary.write_text(text, encoding="utf-8")
    try:
        mission = load_mission(temporary)
    except MissionError as error:
        temporary.unlink(missing_ok=True)
        raise MissionError(
            repair.source,
            error.field,
            f"the repaired mission is still refused: {error.problem}",
            error.fix,
        ) from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    os.replace(temporary, out)
    return dataclasses.replace(mission, file=out)


__all__ = ["Change", "format_diff", "repaired_text", "write_repaired"]
