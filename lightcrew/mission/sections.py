"""Reading each section of a mission TOML file into typed objects, with per-field errors.

Scene-independent checks only (types, ranges, ordering, coverage); the checks against the
scene are in :mod:`lightcrew.mission.checks`.
"""

from __future__ import annotations

import re
import types
import typing
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from lightcrew import photometry
from lightcrew.controllers.crew_status import uav_names
from lightcrew.controllers.formation import FormationGeometry, role_angle_rad
from lightcrew.controllers.params import MPCParams
from lightcrew.errors import MissionError
from lightcrew.mission.fault_schema import FAULT_KINDS as FAULT_KIND_TABLE
from lightcrew.mission.fault_schema import check_fault_params, check_fault_uav
from lightcrew.mission.light_schedule import SCHEDULE_KEYS, read_schedule_fields
from lightcrew.mission.schema import TableReader, suggestion
from lightcrew.mission.types import (
    DEFAULT_KEY_FILL_RATIO,
    DEFAULT_LIGHT_DISTANCE_MAX_M,
    DEFAULT_LIGHT_DISTANCE_MIN_M,
    FAULT_KINDS,
    LEADER,
    LIMIT_FIELDS,
    MAX_FOLLOWERS,
    ROLES,
    TECHNIQUES,
    TIME_TOLERANCE_S,
    Fault,
    Formation,
    Segment,
)
from lightcrew.paths import scenes_dir

TOP_LEVEL_KEYS = ("mission", "path", "segment", "formation", "limits", "mpc", "fault")
MISSION_KEYS = ("name", "scene", "seed", "hold_s")
WAYPOINT_KEYS = ("t_s", "position_m")
SEGMENT_KEYS = (
    "settle_s",
    "t_start_s",
    "t_end_s",
    "ooi",
    "technique",
    "target_lux",
    "key_fill_ratio",
    "light_distance_min_m",
    "light_distance_max_m",
    "dose_limit_lux_h",
    *SCHEDULE_KEYS,
)
FORMATION_KEYS = (
    "followers",
    "intensity_cd",
    "cutoff_deg",
    "exponent",
    "fov_horizontal_deg",
    "aspect_ratio",
    "three_point_angle_deg",
    "side_angle_deg",
    "back_elevation_deg",
    "light_height_offset_m",
    "dimming",
)
FAULT_KEYS = ("kind", "uav", "t_s", "params")


def resolve_scene(header: TableReader, scene_ref: str) -> Path:
    """A scene folder name under scenes/, or a path relative to the mission file."""
    bundled = sorted(p.parent.name for p in scenes_dir().glob("*/scene.xml"))
    fix = (
        f"use a bundled scene ({', '.join(bundled)}) or a scene.xml path relative to the "
        "mission file"
    )
    if "\x00" in scene_ref:
        raise header.error("scene", f"is not a scene name or path: {scene_ref!r}", fix)
    try:
        relative = (header.file.parent / scene_ref).resolve()
        candidates = [relative, relative / "scene.xml"]
        if "/" not in scene_ref and not scene_ref.endswith(".xml"):
            candidates.insert(0, scenes_dir() / scene_ref / "scene.xml")
        for candidate in candidates:
            if candidate.is_file():
                return candidate
    except (OSError, ValueError, RuntimeError) as error:  # name too long, symlink loop ...
        shown = scene_ref if len(scene_ref) <= 80 else scene_ref[:80] + "..."
        raise header.error("scene", f"cannot look up the scene {shown!r} ({error})", fix) from None
    raise header.error(
        "scene", f"no scene {scene_ref!r} (looked for {', '.join(str(c) for c in candidates)})", fix
    )


def read_waypoints(root: TableReader) -> tuple[np.ndarray, np.ndarray]:
    blocks = root.array_of_tables("path", required=True)
    if len(blocks) < 2:
        raise root.error(
            "path", f"has {len(blocks)} waypoint", "give at least two [[path]] waypoints"
        )
    times, positions = [], []
    for block in blocks:
        block.check_keys(WAYPOINT_KEYS)
        t = block.number("t_s", minimum=0.0, unit="s")
        if times and t <= times[-1]:
            raise block.error(
                "t_s",
                f"times must increase strictly: {t} s follows {times[-1]} s",
                "sort the waypoints by time or give this one a later t_s",
            )
        times.append(t)
        positions.append(block.vector3("position_m"))
    return np.array(times), np.array(positions)


def read_formation(root: TableReader) -> Formation:
    table = root.subtable("formation")
    table.check_keys(FORMATION_KEYS)
    followers = table.string_list("followers", default=("key", "fill"))
    if not 1 <= len(followers) <= MAX_FOLLOWERS:
        raise table.error(
            "followers",
            f"has {len(followers)} lights",
            f"give 1 to {MAX_FOLLOWERS} roles (MuJoCo draws at most 8 lights, one is the scene's)",
        )
    for role in followers:
        if role not in ROLES:
            raise table.error(
                "followers",
                f"unknown role {role!r}{suggestion(role, ROLES)}",
                f"use roles from {ROLES}",
            )
    if len(set(followers)) != len(followers):
        raise table.error(
            "followers", f"repeats a role in {list(followers)}", "give each light a different role"
        )
    geometry = FormationGeometry(
        three_point_angle_deg=table.number(
            "three_point_angle_deg",
            FormationGeometry.three_point_angle_deg,
            positive=True,
            below=90.0,
            unit="deg",
        ),
        side_angle_deg=table.number(
            "side_angle_deg", FormationGeometry.side_angle_deg, positive=True, unit="deg"
        ),
        back_elevation_deg=table.number(
            "back_elevation_deg",
            FormationGeometry.back_elevation_deg,
            minimum=0.0,
            below=90.0,
            unit="deg",
        ),
        light_height_offset_m=table.number(
            "light_height_offset_m", FormationGeometry.light_height_offset_m, unit="m"
        ),
    )
    if geometry.side_angle_deg > 90.0:
        raise table.error(
            "side_angle_deg",
            f"must be <= 90 deg, got {geometry.side_angle_deg}",
            "use 75-90 deg (5-15 deg grazing)",
        )
    return Formation(
        followers=followers,
        intensity_cd=table.number(
            "intensity_cd", photometry.DEFAULT_INTENSITY_CD, positive=True, unit="cd"
        ),
        cutoff_deg=table.number(
            "cutoff_deg", photometry.DEFAULT_CUTOFF_DEG, positive=True, below=90.0, unit="deg"
        ),
        exponent=table.number("exponent", photometry.DEFAULT_EXPONENT, minimum=0.0),
        fov_horizontal_deg=table.number(
            "fov_horizontal_deg", 90.0, positive=True, below=180.0, unit="deg"
        ),
        aspect_ratio=table.number("aspect_ratio", 4.0 / 3.0, positive=True),
        geometry=geometry,
        dimming=_flag(table, "dimming", True),
    )


def _flag(table: TableReader, key: str, default: bool) -> bool:
    value = table.table.get(key, default)
    if not isinstance(value, bool):
        raise table.error(key, f"expected true or false, got {value!r}", f"write `{key} = true`")
    return value


def read_segments(
    root: TableReader, times_s: np.ndarray, formation: Formation
) -> tuple[Segment, ...]:
    blocks = root.array_of_tables("segment", required=True)
    segments = []
    for block in blocks:
        block.check_keys(SEGMENT_KEYS)
        t_start = block.number("t_start_s", minimum=0.0, unit="s")
        t_end = block.number("t_end_s", unit="s")
        if t_end <= t_start:
            raise block.error(
                "t_end_s",
                f"must be after t_start_s ({t_start} s), got {t_end} s",
                "swap or correct the times",
            )
        technique = block.string("technique", choices=TECHNIQUES)
        for role in formation.followers:
            try:
                role_angle_rad(role, technique, formation.geometry)
            except ValueError:
                raise block.error(
                    "technique",
                    f"{technique!r} has no place for the follower role {role!r} "
                    "of formation.followers",
                    "three_point uses key, fill, back; side_light and rti use key, side, fill: "
                    "change formation.followers or the technique",
                ) from None
        distance_min = block.number(
            "light_distance_min_m", DEFAULT_LIGHT_DISTANCE_MIN_M, positive=True, unit="m"
        )
        distance_max = block.number(
            "light_distance_max_m", DEFAULT_LIGHT_DISTANCE_MAX_M, positive=True, unit="m"
        )
        if distance_max < distance_min:
            raise block.error(
                "light_distance_max_m",
                f"is below light_distance_min_m ({distance_max} < {distance_min} m)",
                "give max >= min",
            )
        segments.append(
            Segment(
                t_start_s=t_start,
                t_end_s=t_end,
                ooi=block.string("ooi"),
                technique=technique,
                target_lux=block.number("target_lux", positive=True, unit="lux"),
                key_fill_ratio=block.number(
                    "key_fill_ratio", DEFAULT_KEY_FILL_RATIO[technique], minimum=1.0
                ),
                light_distance_min_m=distance_min,
                light_distance_max_m=distance_max,
                dose_limit_lux_h=block.optional_number(
                    "dose_limit_lux_h", positive=True, unit="lux·h"
                ),
                settle_s=block.optional_number("settle_s", unit="s"),
                **read_schedule_fields(block, technique, formation),
            )
        )
    _check_coverage(root, segments, float(times_s[0]), float(times_s[-1]))
    return tuple(segments)


def _check_coverage(root: TableReader, segments: list[Segment], t0: float, t1: float) -> None:
    """Segments, in file order, must tile [t0, t1] with no gap and no overlap."""
    expected = t0
    for i, segment in enumerate(segments):
        where = f"segment[{i}].t_start_s"
        if segment.t_start_s > expected + TIME_TOLERANCE_S:
            raise MissionError(
                root.file,
                where,
                f"gap: no segment covers {expected} s to {segment.t_start_s} s of the path",
                f"start this segment at {expected} s (where the previous one ends)",
            )
        if segment.t_start_s < expected - TIME_TOLERANCE_S:
            what = "the path start" if i == 0 else f"the end of segment[{i - 1}]"
            raise MissionError(
                root.file,
                where,
                f"overlap: starts at {segment.t_start_s} s, before {what} ({expected} s)",
                f"start it at {expected} s; list segments in time order",
            )
        expected = segment.t_end_s
    if abs(expected - t1) > TIME_TOLERANCE_S:
        raise MissionError(
            root.file,
            f"segment[{len(segments) - 1}].t_end_s",
            f"segments end at {expected} s but the path ends at {t1} s (last waypoint)",
            f"end the last segment at {t1} s",
        )


def _mpc_field_types() -> dict[str, type]:
    hints = typing.get_type_hints(MPCParams)
    return {f.name: hints[f.name] for f in fields(MPCParams)}


def read_mpc_params(root: TableReader) -> MPCParams:
    """[limits] and [mpc] overrides of MPCParams; its own validation reported per field."""
    types_by_field = _mpc_field_types()
    limit_fields = tuple(name for name in LIMIT_FIELDS if name in types_by_field)
    mpc_fields = tuple(name for name in types_by_field if name not in limit_fields)
    merged: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for section, allowed, other, other_name in (
        ("limits", limit_fields, mpc_fields, "mpc"),
        ("mpc", mpc_fields, limit_fields, "limits"),
    ):
        table = root.subtable(section)
        for key in table.table:
            if key in other:
                raise table.error(
                    key, f"belongs in [{other_name}], not [{section}]", f"move it to [{other_name}]"
                )
        table.check_keys(allowed)
        for key, value in table.table.items():
            if types_by_field[key] is int:
                merged[key] = table.integer(key)
            else:
                merged[key] = table.check_number(key, value)
            origin[key] = table.field(key)
    try:
        return MPCParams(**merged)
    except ValueError as error:
        message = str(error)
        mentioned = [name for name in types_by_field if re.search(rf"\b{name}\b", message)]
        given = [name for name in mentioned if name in origin]
        culprit = given[0] if given else (mentioned[0] if mentioned else None)
        section = "limits" if culprit in limit_fields else "mpc"
        where = origin.get(culprit, f"{section}.{culprit}") if culprit else "mpc"
        raise MissionError(
            root.file,
            where,
            f"invalid MPC parameters: {message}",
            "change the value(s) in [limits]/[mpc] (defaults in controllers/params.py)",
        ) from None


def read_faults(root: TableReader, formation: Formation, end_time_s: float) -> tuple[Fault, ...]:
    names = uav_names(formation.followers)
    faults = []
    for block in root.array_of_tables("fault", required=False):
        block.check_keys(FAULT_KEYS)
        kind = block.string("kind", choices=FAULT_KINDS)
        t_s = block.number("t_s", minimum=0.0, unit="s")
        if t_s > end_time_s:
            raise block.error(
                "t_s",
                f"is after the mission ends ({end_time_s} s)",
                f"use a time <= {end_time_s} s",
            )
        uav = block.optional_string("uav", choices=names)
        spec = FAULT_KIND_TABLE[kind]
        check_fault_uav(spec, uav, block, LEADER)
        params = check_fault_params(spec, block.subtable("params"))
        faults.append(Fault(kind=kind, t_s=t_s, uav=uav, params=types.MappingProxyType(params)))
    return tuple(faults)
