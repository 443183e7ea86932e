"""The scene naming convention (docs/scene_convention.md) in code: which geoms are obstacles.

Group-3 geoms of bodies named ``wall_*``, ``obstacle_*`` or ``ooi_*`` are the collision shapes
every layer above reads (the scene checks, the obstacle map, the flight metrics); nested bodies
belong to their nearest such ancestor.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco

OBSTACLE_BODY_PREFIXES = ("wall_", "obstacle_", "ooi_")
COLLISION_GROUP = 3
CONVEX_GEOM_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


def obstacle_collision_geoms(model: mujoco.MjModel) -> Iterator[tuple[int, str]]:
    """(geom id, owning body name) of every group-3 geom of a wall_/obstacle_/ooi_* body."""
    for geom_id in range(model.ngeom):
        if model.geom_group[geom_id] != COLLISION_GROUP:
            continue
        body = owning_obstacle_body(model, int(model.geom_bodyid[geom_id]))
        if body is not None:
            yield geom_id, body


def owning_obstacle_body(model: mujoco.MjModel, body_id: int) -> str | None:
    """Name of the nearest body (itself or an ancestor) named wall_/obstacle_/ooi_*, else None."""
    while body_id > 0:
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id) or ""
        if name.startswith(OBSTACLE_BODY_PREFIXES):
            return name
        body_id = int(model.body_parentid[body_id])
    return None
