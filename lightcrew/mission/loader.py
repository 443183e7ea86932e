"""Expert missions: the TOML file format (docs/missions.md) loaded into frozen, typed objects.

A mission names a scene, gives the desired path of the camera (leader) UAV as timed waypoints,
labels each part of the path with the object of interest (OoI) filmed and the lighting
technique, and sets the formation, limits, MPC coefficients and faults to inject. World frame:
right-handed ENU, z up, metres; times in seconds from the mission start.

:func:`load_mission` (or :func:`load_mission_and_scene`, which also returns the scene it
checked against) raises one :class:`~lightcrew.errors.MissionError` naming the file, the field
(``path[3].t_s``) and the fix for anything malformed or impossible. Feasibility problems the MPC
is meant to handle (waypoints inside obstacles, jumps) are kept as ``Mission.warnings``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.mission.checks import check_against_scene
from lightcrew.mission.light_schedule import has_schedule, place_segments
from lightcrew.mission.limits import MAX_MISSION_DURATION_S
from lightcrew.mission.schema import TableReader, read_toml
from lightcrew.mission.sections import (
    MISSION_KEYS,
    TOP_LEVEL_KEYS,
    read_faults,
    read_formation,
    read_mpc_params,
    read_segments,
    read_waypoints,
    resolve_scene,
)
from lightcrew.mission.types import (
    FAULT_KINDS,
    LEADER,
    LIMIT_FIELDS,
    MAX_SEED,
    ROLES,
    TECHNIQUES,
    ExpertPath,
    Fault,
    Formation,
    Mission,
    Segment,
)
from lightcrew.sim.scene import SceneInfo, load_scene

__all__ = [
    "FAULT_KINDS",
    "LEADER",
    "LIMIT_FIELDS",
    "ROLES",
    "TECHNIQUES",
    "ExpertPath",
    "Fault",
    "Formation",
    "Mission",
    "Segment",
    "load_mission",
    "load_mission_and_scene",
    "load_mission_table",
]


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file against its scene; MissionError on any problem."""
    return load_mission_and_scene(path)[0]


def load_mission_and_scene(path: str | Path) -> tuple[Mission, SceneInfo, mujoco.MjModel]:
    """Load a mission and the scene it was checked against (compiled once).

    Raises MissionError (or SceneError for a scene that breaks the convention).
    """
    file = Path(path)
    return load_mission_table(read_toml(file), file)


def load_mission_table(
    table: dict[str, Any], file: str | Path
) -> tuple[Mission, SceneInfo, mujoco.MjModel]:
    """Like :func:`load_mission_and_scene` for an already-parsed TOML ``table``.

    ``file`` is the mission file the table came from: errors name it and relative scene paths
    resolve against its folder (:mod:`lightcrew.mission.overrides` edits the table first).
    """
    file = Path(file)
    root = TableReader(table, file, "")
    root.check_keys(TOP_LEVEL_KEYS)
    header = root.subtable("mission")
    if not root.has("mission"):
        raise root.error(
            "mission", "missing", 'add a [mission] table with name and scene = "<scene>"'
        )
    header.check_keys(MISSION_KEYS)
    name = header.string("name")
    scene_ref = header.string("scene")
    seed = header.integer("seed", default=0, minimum=0)
    if seed > MAX_SEED:
        raise header.error("seed", f"must be <= {MAX_SEED}, got {seed}", "use a smaller seed")
    hold_s = header.number("hold_s", default=0.0, minimum=0.0, unit="s")

    times_s, positions_m = read_waypoints(root)
    if float(times_s[-1]) + hold_s > MAX_MISSION_DURATION_S:
        raise header.error(
            "hold_s",
            f"the path ends at {float(times_s[-1]):g} s and the hold adds {hold_s:g} s: "
            f"{float(times_s[-1]) + hold_s:g} s in all, above the {MAX_MISSION_DURATION_S:g} s "
            "a mission may last",
            "shorten the hold or split the mission (docs/missions.md, Limits)",
        )
    formation = read_formation(root)
    segments = read_segments(root, times_s, formation)
    mpc = read_mpc_params(root)
    faults = read_faults(root, formation, float(times_s[-1]) + hold_s)

    scene_path = resolve_scene(header, scene_ref)
    scene_info, model = load_scene(scene_path)
    expert_path = ExpertPath(times_s=times_s, positions_m=positions_m, segments=segments)
    schedule_warnings: list[str] = []
    if any(has_schedule(s) for s in segments):  # RTI domes, multi-azimuth rakes
        expert_path, schedule_warnings = place_segments(
            root, expert_path, formation, mpc, scene_info, ObstacleMap.from_model(model)
        )
    warnings = check_against_scene(
        root, expert_path, formation, mpc, scene_info, model, hold_s=hold_s
    )
    warnings += schedule_warnings
    mission = Mission(
        name=name,
        file=file,
        scene_path=Path(scene_info.path),
        seed=seed,
        hold_s=hold_s,
        path=expert_path,
        formation=formation,
        mpc=mpc,
        faults=faults,
        warnings=tuple(warnings),
    )
    return mission, scene_info, model
