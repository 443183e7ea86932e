"""Documented physical ranges and size caps of mission files (docs/missions.md, "Limits").

Every numeric field of a mission has a range a real crew could fly: a value outside it is a
typo or a hostile file, refused with one clear error naming the field, its range and the
reason, before anything is flown or drawn. The caps on sizes keep a malformed file from
exhausting memory or time (a 50 MB name drawn as a plot title, 100 000 waypoints, a mission
that would fly for 1e300 s). :data:`OPTION_RANGES` gives the same for the numeric command-line
options (``--width 100000``, ``--fps 0``, NaN): refused before anything loads.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FieldRange:
    """Inclusive range of one numeric field, in the unit of its name, and why."""

    minimum: float
    maximum: float
    why: str


MAX_MISSION_DURATION_S = 3600.0
"""Longest mission, path end plus hold, s: three times an x500's flight time on one battery."""

PHYSICAL_RANGES: dict[str, FieldRange] = {
    "t_s": FieldRange(0.0, MAX_MISSION_DURATION_S, "a mission is at most 1 h of flight"),
    "t_start_s": FieldRange(0.0, MAX_MISSION_DURATION_S, "a mission is at most 1 h of flight"),
    "t_end_s": FieldRange(0.0, MAX_MISSION_DURATION_S, "a mission is at most 1 h of flight"),
    "hold_s": FieldRange(0.0, MAX_MISSION_DURATION_S, "a mission is at most 1 h of flight"),
    "settle_s": FieldRange(0.0, MAX_MISSION_DURATION_S, "a mission is at most 1 h of flight"),
    "target_lux": FieldRange(
        0.0, 10_000.0, "conservation lighting asks 50-200 lux; 10 klux is studio daylight"
    ),
    "intensity_cd": FieldRange(
        0.0, 200_000.0, "a drone-borne LED spot gives at most ~1e5 cd on axis"
    ),
    "key_fill_ratio": FieldRange(1.0, 64.0, "1:1 flat to 64:1 (six stops) low key"),
    "dose_limit_lux_h": FieldRange(0.0, 1e7, "museum annual limits are 1.5e4-6e5 lux·h"),
    "light_distance_min_m": FieldRange(0.0, 50.0, "inside a church: at most 50 m"),
    "light_distance_max_m": FieldRange(0.0, 50.0, "inside a church: at most 50 m"),
    "light_height_offset_m": FieldRange(-20.0, 20.0, "within a vault's height"),
    "exponent": FieldRange(0.0, 128.0, "MuJoCo's spot exponent range"),
    "aspect_ratio": FieldRange(0.2, 5.0, "camera sensors are 1:5 to 5:1"),
}
"""Field name -> its range (fields of the same name share it wherever they appear)."""

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest mission file read, bytes (the 250 s tour is 6 kB; 10 000 waypoints are ~0.6 MB)."""
MAX_STRING_CHARS = 200
"""Longest string field (names, ids, scene references), characters."""
MAX_WAYPOINTS = 10_000
"""Most ``[[path]]`` waypoints (one every 0.36 s over the longest mission)."""
MAX_SEGMENTS = 1_000
"""Most ``[[segment]]`` blocks."""
MAX_FAULTS = 1_000
"""Most ``[[fault]]`` blocks."""


@dataclass(frozen=True)
class OptionRange:
    """Inclusive range of one numeric command-line option, in ``unit``, why, and a value to
    suggest in the error's fix."""

    minimum: float
    maximum: float
    unit: str
    why: str
    example: str


OPTION_RANGES: dict[str, OptionRange] = {
    "--width": OptionRange(16, 7680, "px", "8K UHD is the widest H.264 video", "1280"),
    "--height": OptionRange(16, 4320, "px", "8K UHD is the tallest H.264 video", "720"),
    "--fps": OptionRange(
        0.1, 240.0, "frames per simulated s", "each frame costs 0.1-0.3 s to render", "10"
    ),
    "--max-frames": OptionRange(
        1, 100_000, "frames", "100 000 frames take hours to render on a CPU", "600"
    ),
    "--duration": OptionRange(
        0.002, MAX_MISSION_DURATION_S, "s", "a mission is at most 1 h of flight", "60"
    ),
    "--timeout": OptionRange(0.001, 7 * 86_400.0, "s", "at most a week of wall-clock", "3600"),
}
"""Command-line option -> its range, checked as the command line is read (before flying)."""

SPEC_FIELD_OPTIONS: dict[str, str] = {
    "width": "--width",
    "height": "--height",
    "fps": "--fps",
    "max_frames": "--max-frames",
    "duration_s": "--duration",
    "timeout_s": "--timeout",
}
"""Batch spec field (``[batch]`` and its ``video`` table) -> the option whose range it shares:
one rule for the command line and the spec (docs/batch.md)."""


def out_of_range(flag: str, value: float, name: str | None = None) -> tuple[str, str] | None:
    """``(problem, fix)`` when ``value`` lies outside ``OPTION_RANGES[flag]`` (NaN included),
    None inside. ``name``: the batch spec field that gave the value (the fix then says
    ``name = example``); None: the command-line ``flag`` itself."""
    limit = OPTION_RANGES[flag]
    if limit.minimum <= value <= limit.maximum:
        return None
    span = f"{limit.minimum:g}..{limit.maximum:g} {limit.unit}"
    problem = f"{value:g} is outside {span} ({limit.why})"
    if name is None:
        return problem, f"give {flag} within {span}, e.g. {flag} {limit.example}"
    return problem, f"give {name} within {span}, e.g. {name} = {limit.example}"


def field_range(key: str) -> FieldRange | None:
    """The documented range of a numeric field named ``key``, if it has one."""
    return PHYSICAL_RANGES.get(key)


__all__ = [
    "MAX_FAULTS",
    "MAX_FILE_BYTES",
    "MAX_MISSION_DURATION_S",
    "MAX_SEGMENTS",
    "MAX_STRING_CHARS",
    "MAX_WAYPOINTS",
    "OPTION_RANGES",
    "PHYSICAL_RANGES",
    "SPEC_FIELD_OPTIONS",
    "FieldRange",
    "OptionRange",
    "field_range",
    "out_of_range",
]
