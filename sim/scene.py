"""Load a scene MJCF and read walls, obstacles and objects of interest by the scene convention.

The convention (docs/scene_convention.md): the flyable interior is a custom numeric
``lightcrew_interior``; the floor is a geom named ``floor``; walls, obstacles and objects of
interest (OoI) are bodies named ``wall_<id>``, ``obstacle_<id>`` and ``ooi_<id>``; their
collision shapes are convex geoms in group 3; each OoI has a site ``ooi_<id>_target`` whose +z
axis is the outward surface normal to film along. A scene that breaks a rule raises
``SceneError`` naming the scene file, the element and the fix. World frame: ENU, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lightcrew.errors import InputError, SceneError
from lightcrew.paths import scenes_dir
from lightcrew.sim.scene_convention import (
    COLLISION_GROUP,
    CONVEX_GEOM_KINDS,
    OBSTACLE_BODY_PREFIXES,
    obstacle_collision_geoms,
    owning_obstacle_body,
)

INTERIOR_NUMERIC = "lightcrew_interior"
FLOOR_GEOM = "floor"
TARGET_SITE_SUFFIX = "_target"
MAX_SCENE_LIGHTS = 1  # so that 7 follower spotlights fit MuJoCo's 8 drawn lights


@dataclass(frozen=True, eq=False)
class ObjectOfInterest:
    """An object to film.

    name: the id, without the ``ooi_`` prefix.
    body: MuJoCo body name (``ooi_<name>``).
    target_m: (3,) target point, world frame, m (the site ``ooi_<name>_target``).
    normal: (3,) outward unit surface normal to film along, world frame (the site's +z).
    """

    name: str
    body: str
    target_m: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True, eq=False)
class SceneInfo:
    """What the system reads from a scene: interior box, walls, obstacles and OoIs.

    name: scene name (its folder under scenes/, or the file stem).
    path: the scene MJCF file.
    interior_min_m, interior_max_m: (3,) corners of the flyable interior box, world frame, m.
    walls, obstacles: body names (``wall_*``, ``obstacle_*``), in model order.
    oois: the objects of interest, in model order.
    """

    name: str
    path: Path
    interior_min_m: np.ndarray
    interior_max_m: np.ndarray
    walls: tuple[str, ...]
    obstacles: tuple[str, ...]
    oois: tuple[ObjectOfInterest, ...]

    @property
    def obstacle_count(self) -> int:
        """Walls plus obstacles (the paper's count; floor, vault and OoIs not counted)."""
        return len(self.walls) + len(self.obstacles)

    def ooi(self, name: str) -> ObjectOfInterest:
        """The OoI with id ``name`` (with or without the ``ooi_`` prefix); InputError if unknown."""
        key = name.removeprefix("ooi_")
        for ooi in self.oois:
            if ooi.name == key:
                return ooi
        known = ", ".join(o.name for o in self.oois) or "none"
        raise InputError(
            self.path,
            "ooi",
            f"no object of interest {name!r} in scene {self.name!r}",
            f"use one of: {known}",
        )

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """Whether each point (M, 3) or (3,), world frame, m, lies inside the interior box."""
        points = np.asarray(points_m, dtype=float)
        inside = np.all((points >= self.interior_min_m) & (points <= self.interior_max_m), axis=-1)
        return inside


def resolve_scene_path(path_or_name: str | Path) -> Path:
    """The scene MJCF for a bundled scene name (folder under scenes/), a folder or a file.

    Raises SceneError when nothing matches.
    """
    candidate = Path(path_or_name)
    if candidate.is_dir():
        candidate = candidate / "scene.xml"
    elif not candidate.exists() and candidate.suffix == "" and len(candidate.parts) == 1:
        candidate = scenes_dir() / str(path_or_name) / "scene.xml"
    if not candidate.is_file():
        bundled = sorted(p.parent.name for p in scenes_dir().glob("*/scene.xml"))
        raise SceneError(
            path_or_name,
            "scene",
            "no scene file found",
            "give a scene.xml path, a folder holding scene.xml, or a bundled scene: "
            + ", ".join(bundled),
        )
    return candidate.resolve()


def load_scene(path_or_name: str | Path) -> tuple[SceneInfo, mujoco.MjModel]:
    """Compile a scene and read it by the convention; SceneError on any convention break."""
    path = resolve_scene_path(path_or_name)
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as error:
        raise SceneError(
            path, "MJCF", f"MuJoCo cannot compile the scene ({error})", "correct the MJCF"
        ) from error
    info = read_scene(model, path)
    return info, model


def read_scene(model: mujoco.MjModel, path: Path, name: str | None = None) -> SceneInfo:
    """Read a compiled scene model by the convention; ``path`` names it in errors."""
    path = Path(path)
    interior_min, interior_max = _interior(model, path)
    _check_floor(model, path)
    _check_lights(model, path)
    walls, obstacles, ooi_bodies = _marked_bodies(model, path)
    _check_collision_geoms(model, path, walls + obstacles)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    oois = tuple(_object_of_interest(model, data, path, body) for body in ooi_bodies)
    scene_name = name or (path.parent.name if path.name == "scene.xml" else path.stem)
    return SceneInfo(
        name=scene_name,
        path=path,
        interior_min_m=interior_min,
        interior_max_m=interior_max,
        walls=tuple(walls),
        obstacles=tuple(obstacles),
        oois=oois,
    )


def _interior(model: mujoco.MjModel, path: Path) -> tuple[np.ndarray, np.ndarray]:
    numeric_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, INTERIOR_NUMERIC)
    field = f"custom/numeric[{INTERIOR_NUMERIC}]"
    example = f'<custom><numeric name="{INTERIOR_NUMERIC}" data="xmin ymin zmin xmax ymax zmax"/>'
    if numeric_id < 0:
        raise SceneError(path, field, "the flyable interior box is not declared", f"add {example}")
    adr, size = int(model.numeric_adr[numeric_id]), int(model.numeric_size[numeric_id])
    values = np.asarray(model.numeric_data[adr : adr + size], dtype=float)
    if size != 6 or not np.all(np.isfinite(values)):
        raise SceneError(
            path, field, f"has {size} values, needs 6", f"write data as in {example}, in metres"
        )
    low, high = values[:3], values[3:]
    if np.any(low >= high):
        raise SceneError(
            path, field, f"min {low.tolist()} is not below max {high.tolist()}", "swap or fix them"
        )
    return low, high


def _check_floor(model: mujoco.MjModel, path: Path) -> None:
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM) < 0:
        raise SceneError(
            path,
            f"geom[{FLOOR_GEOM}]",
            "the scene has no floor geom",
            f'name the floor geom "{FLOOR_GEOM}" (a plane or box at z = 0)',
        )


def _check_lights(model: mujoco.MjModel, path: Path) -> None:
    if model.vis.headlight.active:
        raise SceneError(
            path,
            "visual/headlight",
            "the headlight is on (it takes one of MuJoCo's 8 light slots and lights everything)",
            'add <visual><headlight active="0"/></visual>',
        )
    if model.nlight > MAX_SCENE_LIGHTS:
        raise SceneError(
            path,
            "light",
            f"the scene has {model.nlight} lights, at most {MAX_SCENE_LIGHTS} is allowed",
            "keep one dim ambient light (diffuse 0); the followers bring the spotlights",
        )


def _marked_bodies(model: mujoco.MjModel, path: Path) -> tuple[list[str], list[str], list[str]]:
    walls: list[str] = []
    obstacles: list[str] = []
    oois: list[str] = []
    seen: dict[str, str] = {}
    for body_id in range(1, model.nbody):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id) or ""
        prefix = next((p for p in OBSTACLE_BODY_PREFIXES if body.startswith(p)), None)
        if prefix is None:
            continue
        ident = body.removeprefix(prefix)
        if not ident:
            raise SceneError(
                path, f"body[{body}]", "the id after the prefix is empty", f"name it {prefix}<id>"
            )
        if ident in seen:
            raise SceneError(
                path,
                f"body[{body}]",
                f"id {ident!r} is already used by body {seen[ident]!r}",
                "give every wall, obstacle and object of interest a unique id",
            )
        seen[ident] = body
        {"wall_": walls, "obstacle_": obstacles, "ooi_": oois}[prefix].append(body)
    return walls, obstacles, oois


def _check_collision_geoms(model: mujoco.MjModel, path: Path, required: list[str]) -> None:
    has_collision = set()
    for geom_id, body in obstacle_collision_geoms(model):
        geom_type = int(model.geom_type[geom_id])
        if geom_type not in CONVEX_GEOM_KINDS:
            owner = int(model.geom_bodyid[geom_id])
            geom = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or str(
                geom_id - int(model.body_geomadr[owner])  # unnamed: its index in its body
            )
            type_name = mujoco.mjtGeom(geom_type).name.removeprefix("mjGEOM_").lower()
            raise SceneError(
                path,
                f"body[{body}]/geom[{geom}]",
                f"collision geom of type {type_name} is not convex",
                "use box, sphere, cylinder, capsule, ellipsoid or a convex mesh in group 3",
            )
        has_collision.add(body)
    for body in required:
        if body not in has_collision:
            raise SceneError(
                path,
                f"body[{body}]",
                f"has no collision geom in group {COLLISION_GROUP}",
                f'add a convex geom with group="{COLLISION_GROUP}" (class "collision")',
            )


def _object_of_interest(
    model: mujoco.MjModel, data: mujoco.MjData, path: Path, body: str
) -> ObjectOfInterest:
    site_name = body + TARGET_SITE_SUFFIX
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
    if site_id < 0:
        raise SceneError(
            path,
            f"body[{body}]",
            f"object of interest has no target site {site_name!r}",
            f'add <site name="{site_name}" pos="..." zaxis="..."/> at the point to film, '
            "+z along the outward surface normal",
        )
    owner = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.site_bodyid[site_id]))
    if owning_obstacle_body(model, int(model.site_bodyid[site_id])) != body:
        raise SceneError(
            path,
            f"site[{site_name}]",
            f"the target site sits in body {owner!r}, not in {body!r}",
            f"move the site into body {body!r}",
        )
    normal = data.site_xmat[site_id].reshape(3, 3)[:, 2].copy()
    return ObjectOfInterest(
        name=body.removeprefix("ooi_"),
        body=body,
        target_m=data.site_xpos[site_id].copy(),
        normal=normal / np.linalg.norm(normal),
    )
