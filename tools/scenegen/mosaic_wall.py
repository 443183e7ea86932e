"""A small chapel whose north wall holds a tile mosaic and a plaster panel with a buckled region.

World frame ENU, origin at the floor centre. Room 6 m x 5 m x 4 m. The mosaic: 60 x 40 tiles of
18 mm on a 20 mm pitch (2 mm grout), 6 mm proud of the wall, one box geom per tile; a seeded set
protrudes 1-3 mm further or is tilted 2-5 deg. The plaster panel is a mesh with <= 5 mm vertex
spacing and a smooth bulge. The ground truth is written to ground_truth.json beside the scene.

:class:`MosaicLayout` holds what may vary (seed, counts per defect kind and tilt axis, amounts);
its defaults give the bundled scene byte for byte, other layouts are for tests and benchmarks
(``build(tmp_path, MosaicLayout(seed=7, protruding=8, tilted=0, tilted_x=8, tilted_z=8))``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mesh import Mesh, grid_surface, segments
from .mjcf import SceneWriter, wall

SEED = 20170912
ROOM = np.array([6.0, 5.0, 4.0])
WALL_Y_M = ROOM[1] / 2  # inner face of the north wall
INTERIOR_MIN = np.array([-2.7, -2.2, 0.3])
INTERIOR_MAX = np.array([2.7, 2.2, 3.6])
TILE_PITCH_M, TILE_SIZE_M, TILE_THICKNESS_M = 0.020, 0.018, 0.006
TILE_COLUMNS, TILE_ROWS = 60, 40
MOSAIC_CENTRE = np.array([-0.9, WALL_Y_M, 1.8])  # on the wall face
N_PROTRUDING, N_TILTED = 12, 12
PLASTER_CENTRE = np.array([1.35, WALL_Y_M, 1.8])
PLASTER_SIZE_M = (0.7, 0.5)  # width (x), height (z)
PLASTER_THICKNESS_M = 0.015
PLASTER_SPACING_M = 0.005


@dataclass(frozen=True)
class MosaicLayout:
    """What varies between generated mosaics. ``tilted`` tiles draw their axis at random from
    ``tilt_axes``; ``tilted_x`` / ``tilted_z`` more tiles are tilted about that axis. Amounts are
    drawn uniformly from ``protrusion_mm`` and ``tilt_deg`` (min, max). The defaults are the
    bundled scene."""

    seed: int = SEED
    protruding: int = N_PROTRUDING
    tilted: int = N_TILTED
    tilted_x: int = 0
    tilted_z: int = 0
    protrusion_mm: tuple[float, float] = (1.0, 3.0)
    tilt_deg: tuple[float, float] = (2.0, 5.0)
    tilt_axes: tuple[str, ...] = ("x", "z")

    def __post_init__(self) -> None:
        counts = (self.protruding, self.tilted, self.tilted_x, self.tilted_z)
        if min(counts) < 0 or sum(counts) > 600:
            raise ValueError("defect counts must be >= 0 and at most 600 in all")
        if not set(self.tilt_axes) <= {"x", "z"} or (self.tilted and not self.tilt_axes):
            raise ValueError("tilt_axes must be a non-empty subset of ('x', 'z')")
        for low, high in (self.protrusion_mm, self.tilt_deg):
            if not 0 < low <= high:
                raise ValueError("amount ranges need 0 < min <= max")


def _palette(column: int, row: int, rng: np.random.Generator) -> np.ndarray:
    """A Byzantine-style pattern: gold ground, a blue-red medallion, slight per-tile variation."""
    u = (column + 0.5) / TILE_COLUMNS - 0.5
    v = (row + 0.5) / TILE_ROWS - 0.5
    r = np.hypot(u * 1.5, v)
    if r < 0.18:
        base = np.array([0.75, 0.2, 0.15])
    elif r < 0.26:
        base = np.array([0.15, 0.25, 0.6])
    elif abs(abs(u) - 0.42) < 0.03 or abs(abs(v) - 0.42) < 0.04:
        base = np.array([0.2, 0.45, 0.35])
    else:
        base = np.array([0.78, 0.62, 0.3])
    return np.clip(base * rng.uniform(0.88, 1.12), 0, 1)


def _defects(
    rng: np.random.Generator, layout: MosaicLayout
) -> dict[tuple[int, int], tuple[str, float, str]]:
    """(column, row) -> (kind, amount, axis) for the seeded set of faulty tiles, away from edges."""
    cells = [(c, r) for c in range(2, TILE_COLUMNS - 2) for r in range(2, TILE_ROWS - 2)]
    defects: dict[tuple[int, int], tuple[str, float, str]] = {}
    kinds = (
        ["protrude"] * layout.protruding
        + ["tilt"] * layout.tilted
        + ["tilt_x"] * layout.tilted_x
        + ["tilt_z"] * layout.tilted_z
    )
    for index in rng.permutation(len(cells)):
        if len(defects) == len(kinds):
            break
        cell = cells[int(index)]
        if any(abs(cell[0] - c) <= 1 and abs(cell[1] - r) <= 1 for c, r in defects):
            continue  # keep defects apart so that each has intact neighbours
        kind = kinds[len(defects)]
        if kind == "protrude":
            defects[cell] = ("protrude", round(float(rng.uniform(*layout.protrusion_mm)), 3), "")
        else:
            amount = round(float(rng.uniform(*layout.tilt_deg)), 3)
            axis = str(rng.choice(list(layout.tilt_axes))) if kind == "tilt" else kind[-1]
            defects[cell] = ("tilt", amount, axis)
    if len(defects) < len(kinds):
        raise ValueError(f"{len(kinds)} defects do not fit apart on the mosaic")
    return defects


def _bulge_height(x: np.ndarray, z: np.ndarray, bulge: dict) -> np.ndarray:
    """Outward (towards -y) displacement of the plaster, m: a smooth cosine cap."""
    cx, cz = bulge["centre_m"][0] - PLASTER_CENTRE[0], bulge["centre_m"][2] - PLASTER_CENTRE[2]
    r = np.hypot(x - cx, z - cz) / bulge["radius_m"]
    return bulge["height_m"] * np.where(r < 1.0, 0.5 * (1 + np.cos(np.pi * np.minimum(r, 1))), 0.0)


def _plaster_mesh(bulge: dict) -> Mesh:
    width, height = PLASTER_SIZE_M

    def front(u, v):
        x, z = (u - 0.5) * width, (v - 0.5) * height
        y = -PLASTER_THICKNESS_M - _bulge_height(x, z, bulge)
        return np.stack([x, y, z], axis=-1)

    # u along +x, v along +z: du x dv = -y, so the faces look into the room.
    return grid_surface(
        front, segments(width, PLASTER_SPACING_M), segments(height, PLASTER_SPACING_M)
    )


def build(folder: Path, layout: MosaicLayout | None = None) -> Path:
    """Write the scene (scene.xml, meshes/, ground_truth.json) into ``folder``; returns the XML."""
    layout = layout or MosaicLayout()
    rng = np.random.default_rng(layout.seed)
    w = SceneWriter("mosaic_wall", folder, INTERIOR_MIN, INTERIOR_MAX, extent_m=5.0)
    w.material("floor_stone", [0.5, 0.48, 0.45, 1])
    w.material("wall_plaster", [0.8, 0.78, 0.72, 1])
    w.material("fresh_plaster", [0.9, 0.88, 0.84, 1], specular=0.05)
    w.material("grout", [0.55, 0.53, 0.5, 1], specular=0.02)
    w.material("dark_wood", [0.32, 0.2, 0.12, 1])
    w.material("stone", [0.6, 0.58, 0.55, 1])

    world = w.worldbody
    w.geom(world, "collision", name="floor", type="plane", size=(ROOM[0] / 2, ROOM[1] / 2, 1))
    w.tiled_plane(world, [0, 0, 0], [1, 0, 0], [0, 1, 0], ROOM[0], ROOM[1], "floor_stone")
    w.tiled_plane(world, [0, 0, ROOM[2]], [1, 0, 0], [0, -1, 0], ROOM[0], ROOM[1], "wall_plaster")
    w.geom(
        world,
        "collision",
        name="vault",
        type="box",
        pos=[0, 0, ROOM[2] + 0.1],
        size=[ROOM[0] / 2, ROOM[1] / 2, 0.1],
    )
    h = ROOM[2] / 2
    wall(w, "north", [0, WALL_Y_M, h], [0, -1, 0], ROOM[0], ROOM[2], 0.5, "wall_plaster")
    wall(w, "south", [0, -WALL_Y_M, h], [0, 1, 0], ROOM[0], ROOM[2], 0.5, "wall_plaster")
    wall(w, "east", [ROOM[0] / 2, 0, h], [-1, 0, 0], ROOM[1], ROOM[2], 0.5, "wall_plaster")
    wall(w, "west", [-ROOM[0] / 2, 0, h], [1, 0, 0], ROOM[1], ROOM[2], 0.5, "wall_plaster")

    # Obstacles: a stone column and a bench in front of the wall.
    body = w.body("obstacle_column")
    w.geom(body, "visual", type="cylinder", size=[0.2, h], pos=[0.3, 0.9, h], material="stone")
    w.geom(
        body,
        "collision",
        name="obstacle_column_cylinder",
        type="cylinder",
        size=[0.2, h],
        pos=[0.3, 0.9, h],
    )
    body = w.body("obstacle_bench")
    w.geom(
        body,
        "visual",
        type="box",
        size=[1.0, 0.25, 0.25],
        pos=[-0.9, 0.6, 0.25],
        material="dark_wood",
    )
    w.geom(
        body,
        "collision",
        name="obstacle_bench_box",
        type="box",
        size=[1.0, 0.25, 0.25],
        pos=[-0.9, 0.6, 0.25],
    )

    # The mosaic: one box geom per tile, set on a grout bed.
    defects = _defects(rng, layout)
    body = w.body("ooi_mosaic")
    width, height = TILE_COLUMNS * TILE_PITCH_M, TILE_ROWS * TILE_PITCH_M
    w.geom(
        body,
        "visual",
        type="box",
        size=[width / 2, 0.002, height / 2],
        pos=MOSAIC_CENTRE - [0, 0.002, 0],
        material="grout",
    )
    tiles_truth = []
    for column in range(TILE_COLUMNS):
        for row in range(TILE_ROWS):
            centre = MOSAIC_CENTRE + np.array(
                [
                    (column + 0.5) * TILE_PITCH_M - width / 2,
                    -TILE_THICKNESS_M / 2,
                    (row + 0.5) * TILE_PITCH_M - height / 2,
                ]
            )
            kind, amount, axis = defects.get((column, row), ("", 0.0, ""))
            euler = [0.0, 0.0, 0.0]
            if kind == "protrude":
                centre = centre - [0, amount * 1e-3, 0]
            elif kind == "tilt":
                euler[0 if axis == "x" else 2] = np.deg2rad(amount)
            rgba = np.append(_palette(column, row, rng), 1.0)
            w.geom(
                body,
                "visual",
                type="box",
                size=[TILE_SIZE_M / 2, TILE_THICKNESS_M / 2, TILE_SIZE_M / 2],
                pos=centre,
                euler=euler,
                rgba=rgba,
            )
            if kind:
                tiles_truth.append(
                    {
                        "column": column,
                        "row": row,
                        "centre_m": [round(float(c), 6) for c in centre],
                        "kind": kind,
                        "protrusion_mm" if kind == "protrude" else "tilt_deg": round(amount, 3),
                        **({"tilt_axis": axis} if kind == "tilt" else {}),
                    }
                )
    w.geom(
        body,
        "collision",
        name="ooi_mosaic_panel",
        type="box",
        size=[width / 2, 0.01, height / 2],
        pos=MOSAIC_CENTRE - [0, 0.01, 0],
    )
    w.site(body, "ooi_mosaic_target", MOSAIC_CENTRE - [0, TILE_THICKNESS_M, 0], [0, -1, 0])

    # The plaster panel with its buckled region.
    bulge = {
        "centre_m": [
            round(float(PLASTER_CENTRE[0] + rng.uniform(-0.12, 0.12)), 4),
            round(float(PLASTER_CENTRE[1] - PLASTER_THICKNESS_M), 4),
            round(float(PLASTER_CENTRE[2] + rng.uniform(-0.08, 0.08)), 4),
        ],
        "radius_m": round(float(rng.uniform(0.07, 0.1)), 4),
        "height_m": round(float(rng.uniform(0.002, 0.004)), 5),
    }
    body = w.body("ooi_plaster")
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("plaster_panel", _plaster_mesh(bulge)),
        pos=PLASTER_CENTRE,
        material="fresh_plaster",
    )
    w.geom(
        body,
        "collision",
        name="ooi_plaster_panel",
        type="box",
        size=[PLASTER_SIZE_M[0] / 2, 0.01, PLASTER_SIZE_M[1] / 2],
        pos=PLASTER_CENTRE - [0, 0.01, 0],
    )
    w.site(body, "ooi_plaster_target", PLASTER_CENTRE - [0, PLASTER_THICKNESS_M, 0], [0, -1, 0])

    path = w.write()
    truth = {
        "description": "Ground truth of the mosaic_wall scene, world frame ENU, metres "
        "(generated by tools/generate_scenes.py).",
        "seed": layout.seed,
        "wall_plane_y_m": WALL_Y_M,
        "mosaic": {
            "body": "ooi_mosaic",
            "columns": TILE_COLUMNS,
            "rows": TILE_ROWS,
            "tile_pitch_m": TILE_PITCH_M,
            "tile_size_m": TILE_SIZE_M,
            "tile_thickness_m": TILE_THICKNESS_M,
            "origin_m": [round(float(c), 6) for c in MOSAIC_CENTRE - [width / 2, 0, height / 2]],
            "index": "column counts along +x from the west edge, row along +z from the bottom; "
            "tile (c, r) centre = origin + ((c + 0.5) pitch, -thickness / 2, (r + 0.5) pitch)",
            "tilt_axis": "x: rotation about +x, the top edge leans out of the wall (-y); "
            "z: rotation about +z, the west (-x) edge leans out",
            "defects": tiles_truth,
        },
        "plaster": {
            "body": "ooi_plaster",
            "panel_centre_m": [
                round(float(c), 6) for c in PLASTER_CENTRE - [0, PLASTER_THICKNESS_M, 0]
            ],
            "panel_size_m": list(PLASTER_SIZE_M),
            "vertex_spacing_m": PLASTER_SPACING_M,
            "bulge": {**bulge, "profile": "height * (1 + cos(pi r / radius)) / 2 towards -y"},
        },
    }
    (folder / "ground_truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    return path
