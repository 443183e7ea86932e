"""Placements of church fixtures (OoIs, obstacles, vault) shared by the scene generators.

Each function adds one body (or worldbody geoms) to a ``SceneWriter``: visual geoms from the
meshes in ``shapes.py`` and the collision geoms and target sites of docs/scene_convention.md,
named ``<body>_<part>`` and ``<body>_target``. Positions are in the world frame (ENU: x east,
y north, z up, floor at z = 0) in metres, angles in radians. A ``normal`` is the horizontal
unit vector (x, y) a fixture faces, pointing into the room; a fixture's local frame (the
shapes' frame) has its front towards -y, turned by ``facing(normal)`` about +z.

One piece (over 400 lines): the church furniture of the bundled scenes, one small builder each,
sharing the placement helpers.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np

from . import shapes
from .mesh import Mesh
from .mjcf import SceneWriter
from .shapes import FINE_M

# Materials used by the fixtures in every scene: name -> (rgba, specular, shininess).
FIXTURE_MATERIALS = {
    "marble": ([0.86, 0.84, 0.8, 1], 0.3, 0.5),
    "stucco": ([0.92, 0.9, 0.86, 1], 0.1, 0.2),
    "gilt": ([0.78, 0.6, 0.28, 1], 0.5, 0.6),
    "dark_wood": ([0.32, 0.2, 0.12, 1], 0.1, 0.2),
    "pipe_tin": ([0.7, 0.7, 0.72, 1], 0.6, 0.7),
    "brass": ([0.7, 0.55, 0.3, 1], 0.5, 0.5),
    "scaffold_steel": ([0.5, 0.52, 0.55, 1], 0.3, 0.2),
}

# The chandelier mesh's crown (top of the stem) above its bottom finial, m.
CHANDELIER_HEIGHT_M = 1.6


def facing(normal_xy) -> float:
    """Yaw (rad) turning a local frame whose front is -y so that it faces ``normal_xy``."""
    return float(np.arctan2(normal_xy[1], normal_xy[0]) + np.pi / 2)


def shell_materials(w: SceneWriter, floor_rgba, wall_rgba, vault_rgba) -> None:
    """The building shell's matte materials: ``floor_stone``, ``wall_plaster``, ``vault_fresco``."""
    for name, rgba in (
        ("floor_stone", floor_rgba),
        ("wall_plaster", wall_rgba),
        ("vault_fresco", vault_rgba),
    ):
        w.material(name, rgba)


def fixture_materials(w: SceneWriter, *names: str) -> None:
    """Register the named ``FIXTURE_MATERIALS``, in the order given."""
    for name in names:
        rgba, specular, shininess = FIXTURE_MATERIALS[name]
        w.material(name, rgba, specular=specular, shininess=shininess)


def painting_material(
    w: SceneWriter, name: str, texture: str, width_px: int, height_px: int, seed: int
) -> None:
    """A canvas material textured with a procedural altarpiece (``shapes.painting_image``)."""
    image = w.texture(texture, shapes.painting_image(width_px, height_px, seed=seed))
    w.material(name, [1, 1, 1, 1], specular=0.05, texture=image)


def vault_ceiling(w: SceneWriter, mesh: Mesh, half_extent_xy, spring_z_m: float) -> None:
    """The vault (not an obstacle): its visual ``mesh`` (world frame) and a 0.5 m collision
    slab on top of the walls at ``spring_z_m``, covering +-``half_extent_xy`` (m) about the
    origin, so that it sits above the interior box."""
    hx, hy = half_extent_xy
    world = w.worldbody
    w.geom(
        world,
        "collision",
        name="vault",
        type="box",
        pos=[0, 0, spring_z_m + 0.25],
        size=[hx, hy, 0.25],
    )
    w.geom(
        world,
        "visual",
        name="vault_visual",
        type="mesh",
        mesh=w.mesh("vault", mesh),
        material="vault_fresco",
        castshadow="false",
    )


def _block(w: SceneWriter, body: ET.Element, pos, half_size_m, material: str, mesh=None) -> None:
    """A visual block at ``pos``: the registered box ``mesh`` or, without one, a primitive box
    of half-size ``half_size_m`` (m)."""
    if mesh is None:
        w.geom(body, "visual", type="box", size=half_size_m, pos=pos, material=material)
    else:
        w.geom(body, "visual", type="mesh", mesh=mesh, pos=pos, material=material)


def _turned_mesh(
    w: SceneWriter, body: ET.Element, mesh: str, pos, yaw: float, material: str
) -> None:
    """A visual geom of the registered ``mesh``, local origin at ``pos``, turned ``yaw`` rad."""
    w.geom(body, "visual", type="mesh", mesh=mesh, pos=pos, euler=[0, 0, yaw], material=material)


def _collision_box(w: SceneWriter, body: ET.Element, name: str, centre, half_size_m) -> None:
    """An axis-aligned collision box ``name``: ``centre`` and ``half_size_m`` in m."""
    w.geom(body, "collision", name=name, type="box", pos=centre, size=half_size_m)


def _collision_cylinder(
    w: SceneWriter, body: ET.Element, name: str, centre, radius_m: float, half_height_m: float
) -> None:
    """A vertical collision cylinder ``name`` about ``centre`` (m)."""
    w.geom(
        body, "collision", name=name, type="cylinder", pos=centre, size=[radius_m, half_height_m]
    )


def boxed_fixture(
    w: SceneWriter,
    name: str,
    mesh: str,
    pos,
    material: str,
    box_centre,
    box_half_m,
    yaw: float | None = None,
) -> ET.Element:
    """A body ``name`` showing the registered ``mesh`` with its local origin at ``pos`` (turned
    by ``yaw`` rad about +z if given), collided as one axis-aligned box ``<name>_box`` of
    centre ``box_centre`` and half-size ``box_half_m`` (m). Piers, pews, confessionals."""
    body = w.body(name)
    turn = {} if yaw is None else {"euler": [0, 0, yaw]}
    w.geom(body, "visual", type="mesh", mesh=mesh, pos=pos, **turn, material=material)
    _collision_box(w, body, f"{name}_box", box_centre, box_half_m)
    return body


def hull_fixture(w: SceneWriter, name: str, mesh: str, pos, material: str) -> ET.Element:
    """A body ``name`` showing the registered convex ``mesh`` at ``pos``; the mesh is also its
    collision hull ``<name>_hull`` (a baptismal font)."""
    body = w.body(name)
    w.geom(body, "visual", type="mesh", mesh=mesh, pos=pos, material=material)
    w.geom(body, "collision", name=f"{name}_hull", type="mesh", mesh=mesh, pos=pos)
    return body


def hanging_chandelier(
    w: SceneWriter,
    name: str,
    mesh: str,
    bottom,
    anchor_z_m: float,
    chain_top_z_m: float,
    radius_m: float,
) -> ET.Element:
    """A chandelier (registered ``shapes.chandelier`` ``mesh``) with its bottom finial at
    ``bottom`` (m), hung on a brass rod from its crown up to ``anchor_z_m`` (the vault).

    Collision: an ellipsoid ``<name>_body`` of horizontal radius ``radius_m`` around the arms
    and a capsule ``<name>_chain`` from the crown to ``chain_top_z_m``.
    """
    bottom = np.asarray(bottom, dtype=float)
    x, y = bottom[0], bottom[1]
    crown_z = bottom[2] + CHANDELIER_HEIGHT_M
    body = w.body(name)
    w.geom(body, "visual", type="mesh", mesh=mesh, pos=bottom, material="brass")
    w.geom(
        body,
        "visual",
        type="cylinder",
        size=[0.02, (anchor_z_m - crown_z) / 2],
        pos=[x, y, (anchor_z_m + crown_z) / 2],
        material="brass",
    )
    w.geom(
        body,
        "collision",
        name=f"{name}_body",
        type="ellipsoid",
        pos=bottom + np.array([0, 0, 0.75]),
        size=[radius_m, radius_m, 0.85],
    )
    w.geom(
        body,
        "collision",
        name=f"{name}_chain",
        type="capsule",
        fromto=[x, y, crown_z, x, y, chain_top_z_m],
        size=[0.06],
    )
    return body


def scaffold_tower(
    w: SceneWriter,
    centre_xy,
    half_m: float,
    top_m: float,
    braces: bool,
    name: str = "obstacle_scaffold",
) -> ET.Element:
    """A restorers' scaffold tower standing on the floor: four steel poles at +-``half_m``
    (m) about ``centre_xy``, up to ``top_m``; wooden decks every 1.5 m (with diagonal braces on
    the +-x faces if ``braces``). Collision: one box ``<name>_box`` 5 cm wider than the decks.
    """
    cx, cy = centre_xy
    half, top = half_m, top_m
    body = w.body(name)
    for sx in (-1, 1):
        for sy in (-1, 1):
            w.geom(
                body,
                "visual",
                type="cylinder",
                size=[0.025, top / 2],
                pos=[cx + sx * (half - 0.03), cy + sy * (half - 0.03), top / 2],
                material="scaffold_steel",
            )
    for z in np.arange(1.5, top + 0.01, 1.5):
        w.geom(
            body,
            "visual",
            type="box",
            size=[half, half, 0.02],
            pos=[cx, cy, z],
            material="dark_wood",
        )
        if not braces:
            continue
        for sx in (-1, 1):
            w.geom(
                body,
                "visual",
                type="capsule",
                size=[0.015],
                fromto=[cx + sx * half, cy - half, z - 1.5, cx + sx * half, cy + half, z],
                material="scaffold_steel",
            )
    _collision_box(w, body, f"{name}_box", [cx, cy, top / 2], [half + 0.05, half + 0.05, top / 2])
    return body


def pews_either_side_of_aisle(
    w: SceneWriter,
    mesh: str,
    aisle_offset_y_m: float,
    front_x_m: float,
    box_centre_x_m: float,
    box_half_m,
) -> None:
    """Two blocks of the registered ``shapes.pew_block`` ``mesh``, ``obstacle_pews_north`` at
    y = +``aisle_offset_y_m`` and ``obstacle_pews_south`` at y = -``aisle_offset_y_m`` (m),
    first row at x = ``front_x_m``; each collided as one box of half-size ``box_half_m``
    centred at x = ``box_centre_x_m``, 0.6 m up."""
    for tag, y in (("north", aisle_offset_y_m), ("south", -aisle_offset_y_m)):
        boxed_fixture(
            w,
            f"obstacle_pews_{tag}",
            mesh,
            pos=[front_x_m, y, 0],
            material="dark_wood",
            box_centre=[box_centre_x_m, y, 0.6],
            box_half_m=box_half_m,
        )


def column_statue(
    w: SceneWriter, name: str, mesh_prefix: str, foot, normal, seed: int
) -> ET.Element:
    """An OoI marble statue (a 2.1 m blessing robed figure, drapery ``seed``) on a 3.4 m fluted
    column (shaft radius 0.32 m) standing at ``foot`` (m) on the floor, facing ``normal``.

    Meshes ``<mesh_prefix>_column`` and ``_figure``. Collision: the cylinder ``<name>_column``
    and the capsule ``<name>_figure``. Target: the figure's chest, 4.9 m up, 0.3 m in front of
    the axis.
    """
    foot = np.asarray(foot, dtype=float)
    normal = np.asarray(normal, dtype=float)
    body = w.body(name)
    column = w.mesh(f"{mesh_prefix}_column", shapes.column(3.4, 0.32, 0.04))
    w.geom(body, "visual", type="mesh", mesh=column, pos=foot, material="marble")
    figure = shapes.robed_figure(2.1, FINE_M, blessing=True, seed=seed)
    figure_pos = foot + np.array([0, 0, 3.4])
    _turned_mesh(
        w, body, w.mesh(f"{mesh_prefix}_figure", figure), figure_pos, facing(normal), "marble"
    )
    _collision_cylinder(w, body, f"{name}_column", foot + np.array([0, 0, 1.7]), 0.48, 1.7)
    w.geom(
        body,
        "collision",
        name=f"{name}_figure",
        type="capsule",
        fromto=[*foot[:2], 3.85, *foot[:2], 5.15],
        size=[0.45],
    )
    w.site(body, f"{name}_target", foot + np.array([*(0.3 * normal), 4.9]), [*normal, 0])
    return body


class AltarTable(NamedTuple):
    """An altar table below a wall painting: centre and half-size (m, world, axis-aligned);
    ``mesh_spacing_m`` tessellates it as a mesh ``<prefix>_table`` (None: a primitive box)."""

    centre: tuple[float, float, float]
    half_size_m: tuple[float, float, float]
    mesh_spacing_m: float | None = None


def wall_painting(
    w: SceneWriter,
    name: str,
    mesh_prefix: str,
    centre,
    normal,
    size_m: tuple[float, float],
    band_m: float,
    seed: int,
    canvas_material: str,
    table: AltarTable | None = None,
) -> ET.Element:
    """An OoI painting hung on a wall: a canvas (width, height ``size_m``, m; relief ``seed``)
    in a carved gilt frame of band ``band_m``, its face centred on ``centre`` and facing the
    axis-aligned ``normal``; optionally an altar ``table`` below it.

    Meshes ``<mesh_prefix>_canvas``, ``_frame`` (and ``_table``). Collision: a 0.2 m deep box
    ``<name>_frame`` behind the frame (and ``<name>_table``). Target: 7 cm in front of the
    canvas centre, along the normal.
    """
    n = np.array([*normal, 0.0])
    centre = np.asarray(centre, dtype=float)
    width, height = size_m
    yaw = facing(normal)
    body = w.body(name)
    canvas = w.mesh(f"{mesh_prefix}_canvas", shapes.painting_canvas(width, height, 0.04, seed))
    _turned_mesh(w, body, canvas, centre + 0.06 * n, yaw, canvas_material)
    frame = w.mesh(f"{mesh_prefix}_frame", shapes.carved_frame(width, height, band_m, FINE_M))
    _turned_mesh(w, body, frame, centre, yaw, "gilt")
    if table is not None:
        mesh = None
        if table.mesh_spacing_m is not None:
            table_mesh = shapes.box(list(table.half_size_m), table.mesh_spacing_m)
            mesh = w.mesh(f"{mesh_prefix}_table", table_mesh)
        _block(w, body, list(table.centre), list(table.half_size_m), "marble", mesh)
    along, up = width / 2 + band_m, height / 2 + band_m
    frame_half = [0.1, along, up] if abs(n[0]) > 0.5 else [along, 0.1, up]
    _collision_box(w, body, f"{name}_frame", centre + 0.1 * n, frame_half)
    if table is not None:
        _collision_box(w, body, f"{name}_table", list(table.centre), list(table.half_size_m))
    w.site(body, f"{name}_target", centre + 0.07 * n, n)
    return body


def organ_loft(
    w: SceneWriter, origin, width_m: float, seed: int, name: str = "ooi_organ_loft"
) -> ET.Element:
    """An OoI organ loft (``shapes.organ``) on a west wall, facing east (+x): ``origin`` is the
    point on the wall at the loft floor's top (m), the loft ``width_m`` wide along y.

    Collision: the balcony ``<name>_balcony`` and the pipe case ``<name>_pipes``. Target: the
    pipe front, 2.6 m above the loft floor.
    """
    origin = np.asarray(origin, dtype=float)
    loft, pipes = shapes.organ(width_m, shapes.MEDIUM_M, seed=seed)
    yaw = facing([1, 0])
    body = w.body(name)
    _turned_mesh(w, body, w.mesh("organ_loft", loft), origin, yaw, "stucco")
    _turned_mesh(w, body, w.mesh("organ_pipes", pipes), origin, yaw, "pipe_tin")
    balcony = origin + np.array([1.3, 0, 0.2])
    _collision_box(w, body, f"{name}_balcony", balcony, [1.3, width_m / 2, 0.6])
    case = origin + np.array([0.55, 0, 3.2])
    _collision_box(w, body, f"{name}_pipes", case, [0.55, width_m / 2 - 0.1, 2.4])
    w.site(body, f"{name}_target", origin + np.array([1.0, 0, 2.6]), [1, 0, 0])
    return body


def pulpit(w: SceneWriter, base, normal, spacing_m: float, name: str = "ooi_pulpit") -> ET.Element:
    """An OoI pulpit (``shapes.pulpit``, vertex spacing ``spacing_m``) with its corbel foot
    at ``base`` (m), facing ``normal``.

    Collision: cylinders ``<name>_tub`` and ``<name>_canopy`` (the sounding board). Target: the
    tub's carved front, 1.2 m above ``base``.
    """
    base = np.asarray(base, dtype=float)
    normal = np.asarray(normal, dtype=float)
    body = w.body(name)
    _turned_mesh(w, body, w.mesh("pulpit", shapes.pulpit(spacing_m)), base, facing(normal), "gilt")
    _collision_cylinder(w, body, f"{name}_tub", base + np.array([0, 0, 0.8]), 0.8, 0.8)
    _collision_cylinder(w, body, f"{name}_canopy", base + np.array([0, 0, 3.3]), 1.05, 0.45)
    w.site(body, f"{name}_target", base + np.array([*(0.78 * normal), 1.2]), [*normal, 0])
    return body


def statue_altar(
    w: SceneWriter,
    name: str,
    statue_xy,
    normal_y: float,
    statue_mesh: str,
    statue_material: str,
    plinth_offset_m: float,
    plinth_mesh: str | None = None,
) -> ET.Element:
    """An OoI side altar against a north or south wall: a registered 1.8 m ``statue_mesh``
    standing at ``statue_xy`` (m) on a 1.2 m high marble plinth, facing ``(0, normal_y)``.

    The plinth (2.0 x 1.0 x 1.2 m; the registered box ``plinth_mesh`` or a primitive) is centred
    ``plinth_offset_m`` from the statue along the normal (negative: towards the wall).
    Collision: ``<name>_altar`` (the plinth, 5 cm deeper) and the capsule ``<name>_statue``.
    Target: the statue's chest, 2.55 m up, 0.28 m in front of its axis.
    """
    x, y = statue_xy
    ny = normal_y
    plinth_pos = [x, y + plinth_offset_m * ny, 0.6]
    body = w.body(name)
    _block(w, body, plinth_pos, [1.0, 0.5, 0.6], "marble", plinth_mesh)
    _turned_mesh(w, body, statue_mesh, [x, y, 1.2], facing([0, ny]), statue_material)
    _collision_box(w, body, f"{name}_altar", plinth_pos, [1.0, 0.55, 0.6])
    w.geom(
        body,
        "collision",
        name=f"{name}_statue",
        type="capsule",
        fromto=[x, y, 1.6, x, y, 2.7],
        size=[0.4],
    )
    w.site(body, f"{name}_target", [x, y + 0.28 * ny, 2.55], [0, ny, 0])
    return body
