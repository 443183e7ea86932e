"""St. Nicholas (Old Town Square, Prague) style baroque interior: 6 OoIs, 14 obstacles.

World frame ENU, origin at the floor centre, x east (main altar), y north. Floor 30 m x 20 m,
walls 16 m, barrel vault to 19 m, central drum and dome (r 6.5 m) to 26 m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import shapes
from .fixtures import (
    AltarTable,
    boxed_fixture,
    column_statue,
    fixture_materials,
    hanging_chandelier,
    hull_fixture,
    organ_loft,
    painting_material,
    pews_either_side_of_aisle,
    pulpit,
    scaffold_tower,
    shell_materials,
    statue_altar,
    vault_ceiling,
    wall_painting,
)
from .mjcf import SceneWriter, fmt, wall

LENGTH_M, WIDTH_M, WALL_H_M = 30.0, 20.0, 16.0
INTERIOR_MIN = np.array([-14.5, -9.5, 0.3])
INTERIOR_MAX = np.array([14.5, 9.5, 15.0])


def build(folder: Path) -> Path:
    w = SceneWriter("saint_nicholas", folder, INTERIOR_MIN, INTERIOR_MAX, extent_m=20.0)
    shell_materials(w, [0.55, 0.52, 0.48, 1], [0.82, 0.78, 0.7, 1], [0.78, 0.7, 0.58, 1])
    fixture_materials(w, "marble", "stucco", "gilt")
    painting_material(w, "canvas", "altar_painting", 320, 460, seed=11)
    fixture_materials(w, "dark_wood", "pipe_tin", "brass", "scaffold_steel")
    w.material("pier_marble", [0.62, 0.5, 0.45, 1], specular=0.2)

    world = w.worldbody
    # Floor (not an obstacle) and vault (not an obstacle); the vault collision sits above
    # the interior box.
    w.geom(world, "collision", name="floor", type="plane", size=(LENGTH_M / 2, WIDTH_M / 2, 1))
    w.tiled_plane(world, [0, 0, 0], [1, 0, 0], [0, 1, 0], LENGTH_M, WIDTH_M, "floor_stone")
    vault = shapes.barrel_vault_with_dome(
        LENGTH_M, WIDTH_M / 2, WALL_H_M, 3.0, 6.5, 21.0, 5.0, shapes.COARSE_M
    )
    vault_ceiling(w, vault, (LENGTH_M / 2, WIDTH_M / 2), WALL_H_M)

    # Walls (4 of the 14 obstacles).
    for name, centre, normal, width in (
        ("east", [LENGTH_M / 2, 0, WALL_H_M / 2], [-1, 0, 0], WIDTH_M),
        ("west", [-LENGTH_M / 2, 0, WALL_H_M / 2], [1, 0, 0], WIDTH_M),
        ("north", [0, WIDTH_M / 2, WALL_H_M / 2], [0, -1, 0], LENGTH_M),
        ("south", [0, -WIDTH_M / 2, WALL_H_M / 2], [0, 1, 0], LENGTH_M),
    ):
        wall(w, name, centre, normal, width, WALL_H_M, 1.0, "wall_plaster")

    _obstacles(w)
    _objects_of_interest(w)
    return w.write()


def _obstacles(w: SceneWriter) -> None:
    # Four piers carrying the dome.
    pier_half = 0.6
    pier = w.mesh("pier", shapes.pier(WALL_H_M, pier_half, 0.1))
    for tag, (x, y) in {"ne": (6, 5), "nw": (-6, 5), "se": (6, -5), "sw": (-6, -5)}.items():
        boxed_fixture(
            w,
            f"obstacle_pier_{tag}",
            pier,
            pos=[x, y, 0],
            material="pier_marble",
            box_centre=[x, y, WALL_H_M / 2],
            box_half_m=[pier_half * 1.4, pier_half * 1.4, WALL_H_M / 2],
        )

    # The large chandelier hanging in the middle, under the dome.
    chandelier = w.mesh("chandelier", shapes.chandelier(0.04))
    hanging_chandelier(
        w,
        "obstacle_chandelier",
        chandelier,
        bottom=[0.0, 0.0, 9.2],
        anchor_z_m=21.0,
        chain_top_z_m=18.0,
        radius_m=1.3,
    )

    # Pew blocks west of the crossing, either side of the central aisle.
    pews = w.mesh("pews", shapes.pew_block(5.6, 5, 1.0, 0.1))
    pews_either_side_of_aisle(
        w, pews, 4.2, front_x_m=-12.6, box_centre_x_m=-10.6, box_half_m=[2.45, 2.85, 0.6]
    )

    # Confessional against the south wall.
    boxed_fixture(
        w,
        "obstacle_confessional",
        w.mesh("confessional", shapes.confessional(0.1)),
        pos=[1.5, -9.35, 0],
        material="dark_wood",
        box_centre=[1.5, -9.3, 1.45],
        box_half_m=[1.35, 0.7, 1.45],
        yaw=np.pi,
    )

    # Restorers' scaffold tower between the pulpit pier and the main altar.
    scaffold_tower(w, (10.0, 4.0), half_m=1.0, top_m=10.5, braces=True)

    # Octagonal baptismal font: a convex mesh, its own collision hull.
    font = w.mesh("font", shapes.octagonal_font(0.65, 1.1))
    hull_fixture(w, "obstacle_font", font, [-3.2, 2.2, 0], "marble")


def _objects_of_interest(w: SceneWriter) -> None:
    fine = shapes.FINE_M

    # 1. Main altar painting with a carved frame, above the altar table on the east wall.
    wall_painting(
        w,
        "ooi_altar_painting",
        "altar",
        centre=[LENGTH_M / 2, 0.0, 7.0],
        normal=[-1, 0],
        size_m=(3.2, 4.6),
        band_m=0.45,
        seed=11,
        canvas_material="canvas",
        table=AltarTable((LENGTH_M / 2 - 0.9, 0, 0.55), (0.7, 2.0, 0.55), mesh_spacing_m=0.1),
    )

    # 2. Organ loft with pipes on the west wall, loft floor at 6 m.
    organ_loft(w, [-LENGTH_M / 2, 0.0, 6.0], width_m=10.0, seed=5)

    # 3. Pulpit on the north-east pier, facing the crossing.
    base = np.array([4.55, 3.75, 3.0])
    pulpit(w, base, -base[:2] / np.linalg.norm(base[:2]), spacing_m=0.035)

    # 4. Statue of Christ on a fluted column, south-west of the crossing.
    normal = np.array([0.35, 0.94])
    column_statue(
        w, "ooi_christ_statue", "christ", [-2.6, -6.2, 0.0], normal / np.linalg.norm(normal), seed=3
    )

    # 5, 6. Side-altar statues on the north and south walls, plinths 5 cm proud of them.
    statue = w.mesh("side_statue", shapes.robed_figure(1.8, fine, blessing=False, seed=8))
    plinth = w.mesh("side_plinth", shapes.box([1.0, 0.5, 0.6], 0.08))
    for tag, (x, y, ny) in {"north": (-9.0, 9.4, -1.0), "south": (9.0, -9.4, 1.0)}.items():
        material = "stucco" if tag == "north" else "gilt"
        statue_altar(
            w,
            f"ooi_side_altar_{tag}",
            (x, y),
            normal_y=ny,
            statue_mesh=statue,
            statue_material=material,
            plinth_offset_m=0.05,
            plinth_mesh=plinth,
        )


if __name__ == "__main__":
    print(build(Path("scenes/saint_nicholas")))
    print(fmt([0]))
