"""Long baroque nave with side chapels, after the Virgin Mary church in Šternberk.

World frame ENU, origin at the floor centre, x east (main altar). Nave 50 m x 14 m, walls 15 m,
barrel vault to 18 m; three side chapels per side (8 m wide, 4 m deep) between 2 m piers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import shapes
from .fixtures import (
    AltarTable,
    boxed_fixture,
    fixture_materials,
    hanging_chandelier,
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
from .mjcf import SceneWriter, wall

NAVE_LENGTH_M, NAVE_HALF_WIDTH_M, CHAPEL_DEPTH_M, WALL_H_M = 50.0, 7.0, 4.0, 15.0
CHAPEL_CENTRES_X = (-10.0, 0.0, 10.0)
CHAPEL_WIDTH_M, DIVIDER_M = 8.0, 2.0
INTERIOR_MIN = np.array([-24.5, -10.5, 0.3])
INTERIOR_MAX = np.array([24.5, 10.5, 14.0])


def build(folder: Path) -> Path:
    w = SceneWriter("sternberk", folder, INTERIOR_MIN, INTERIOR_MAX, extent_m=28.0)
    shell_materials(w, [0.5, 0.48, 0.45, 1], [0.88, 0.85, 0.78, 1], [0.8, 0.74, 0.62, 1])
    fixture_materials(w, "marble", "stucco", "gilt")
    painting_material(w, "canvas", "altar_painting", 300, 440, seed=21)
    painting_material(w, "chapel_canvas", "chapel_painting", 200, 280, seed=22)
    fixture_materials(w, "dark_wood", "pipe_tin", "brass", "scaffold_steel")

    world = w.worldbody
    outer_y = NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M
    chapels_half_x = CHAPEL_CENTRES_X[-1] + CHAPEL_WIDTH_M / 2 + DIVIDER_M
    w.geom(world, "collision", name="floor", type="plane", size=(NAVE_LENGTH_M / 2, outer_y, 1))
    w.tiled_plane(
        world, [0, 0, 0], [1, 0, 0], [0, 1, 0], NAVE_LENGTH_M, 2 * NAVE_HALF_WIDTH_M, "floor_stone"
    )
    for sign in (-1, 1):
        w.tiled_plane(
            world,
            [0, sign * (NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M / 2), 0],
            [1, 0, 0],
            [0, 1, 0],
            2 * chapels_half_x,
            CHAPEL_DEPTH_M,
            "floor_stone",
        )
        # Flat chapel ceilings at the springing of the nave vault, facing down.
        w.tiled_plane(
            world,
            [0, sign * (NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M / 2), WALL_H_M],
            [1, 0, 0],
            [0, -1, 0],
            2 * chapels_half_x,
            CHAPEL_DEPTH_M,
            "vault_fresco",
        )
    vault = shapes.barrel_vault_with_dome(
        NAVE_LENGTH_M, NAVE_HALF_WIDTH_M, WALL_H_M, 3.0, 0.0, 0.0, 0.0, shapes.COARSE_M
    )
    vault_ceiling(w, vault, (NAVE_LENGTH_M / 2, outer_y), WALL_H_M)

    # Walls: east (presbytery), west (entrance), the nave walls beyond the chapels, the chapel
    # back walls, and the piers dividing the chapels.
    h = WALL_H_M / 2
    for end, sign in (("east", 1), ("west", -1)):
        centre = [sign * NAVE_LENGTH_M / 2, 0, h]
        wall(w, end, centre, [-sign, 0, 0], 2 * NAVE_HALF_WIDTH_M, WALL_H_M, 1.0, "wall_plaster")
    stub = NAVE_LENGTH_M / 2 - chapels_half_x
    for side, sign in (("north", 1), ("south", -1)):
        n = [0, -sign, 0]
        for end, ex in (("east", 1), ("west", -1)):
            wall(
                w,
                f"{side}_{end}",
                [ex * (chapels_half_x + stub / 2), sign * NAVE_HALF_WIDTH_M, h],
                n,
                stub,
                WALL_H_M,
                # As deep as the chapels, so the interior box beside them is inside a wall.
                CHAPEL_DEPTH_M + 1.0,
                "wall_plaster",
                extend_m=0.0,
            )
        wall(
            w,
            f"{side}_chapels",
            [0, sign * outer_y, h],
            n,
            2 * chapels_half_x,
            WALL_H_M,
            1.0,
            "wall_plaster",
            # Only the chapels' back walls show; the rest is hidden in the piers.
            visible_spans=[(sign * c, CHAPEL_WIDTH_M) for c in CHAPEL_CENTRES_X],
        )
        divider_xs = [c - CHAPEL_WIDTH_M / 2 - DIVIDER_M / 2 for c in CHAPEL_CENTRES_X]
        divider_xs.append(CHAPEL_CENTRES_X[-1] + CHAPEL_WIDTH_M / 2 + DIVIDER_M / 2)
        for k, x in enumerate(divider_xs):
            body = w.body(f"wall_{side}_pier_{k + 1}")
            cy = sign * (NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M / 2)
            w.geom(
                body,
                "collision",
                name=f"wall_{side}_pier_{k + 1}_box",
                type="box",
                pos=[x, cy, h],
                size=[DIVIDER_M / 2, CHAPEL_DEPTH_M / 2, h],
            )
            for face, (cx, fy, nx, ny, width) in {
                "nave": (x, sign * NAVE_HALF_WIDTH_M, 0, -sign, DIVIDER_M),
                "east": (x + DIVIDER_M / 2, cy, 1, 0, CHAPEL_DEPTH_M),
                "west": (x - DIVIDER_M / 2, cy, -1, 0, CHAPEL_DEPTH_M),
            }.items():
                hidden = (face == "west" and k == 0) or (
                    face == "east" and k == len(divider_xs) - 1
                )
                if hidden:  # the outermost faces abut the nave walls beside the chapels
                    continue
                normal = np.array([nx, ny, 0.0])
                u = np.cross([0, 0, 1.0], normal)
                w.tiled_plane(body, [cx, fy, h], u, [0, 0, 1], width, WALL_H_M, "wall_plaster")

    _obstacles(w)
    _objects_of_interest(w)
    return w.write()


def _obstacles(w: SceneWriter) -> None:
    pews = w.mesh("pews", shapes.pew_block(5.0, 8, 1.0, 0.1))
    pews_either_side_of_aisle(
        w, pews, 3.8, front_x_m=-14.0, box_centre_x_m=-10.5, box_half_m=[3.85, 2.55, 0.6]
    )
    chandelier = w.mesh("chandelier", shapes.chandelier(0.05, arms=8))
    for tag, x in (("west", -8.0), ("east", 8.0)):
        hanging_chandelier(
            w,
            f"obstacle_chandelier_{tag}",
            chandelier,
            bottom=[x, 0.0, 8.5],
            anchor_z_m=18.0,
            chain_top_z_m=16.0,
            radius_m=1.25,
        )
    scaffold_tower(w, (-12.3, 8.0), half_m=1.0, top_m=9.0, braces=False)
    boxed_fixture(
        w,
        "obstacle_confessional",
        w.mesh("confessional", shapes.confessional(0.1)),
        pos=[10.0, -10.3, 0],
        material="dark_wood",
        box_centre=[10.0, -10.25, 1.45],
        box_half_m=[1.35, 0.7, 1.45],
        yaw=np.pi,
    )


def _objects_of_interest(w: SceneWriter) -> None:
    fine = shapes.FINE_M
    outer_y = NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M
    # Main altar painting in the presbytery (east wall).
    wall_painting(
        w,
        "ooi_main_altar",
        "altar",
        centre=[NAVE_LENGTH_M / 2, 0.0, 6.5],
        normal=[-1, 0],
        size_m=(3.0, 4.4),
        band_m=0.4,
        seed=21,
        canvas_material="canvas",
        table=AltarTable((NAVE_LENGTH_M / 2 - 0.9, 0, 0.55), (0.7, 1.8, 0.55)),
    )

    # Chapel altars: statues in the north chapels (plinths 5 cm back towards the chapel wall),
    # a painting in the middle south chapel.
    statue = w.mesh("chapel_statue", shapes.robed_figure(1.8, fine, blessing=False, seed=31))
    for tag, x in (("north_west", CHAPEL_CENTRES_X[0]), ("north_middle", CHAPEL_CENTRES_X[1])):
        statue_altar(
            w,
            f"ooi_chapel_{tag}",
            (x, outer_y - 0.6),
            normal_y=-1.0,
            statue_mesh=statue,
            statue_material="stucco",
            plinth_offset_m=-0.05,
        )
    wall_painting(
        w,
        "ooi_chapel_south_painting",
        "chapel",
        centre=[CHAPEL_CENTRES_X[1], -outer_y, 4.0],
        normal=[0, 1],
        size_m=(2.0, 2.8),
        band_m=0.3,
        seed=22,
        canvas_material="chapel_canvas",
    )

    # Pulpit on the nave face of a north pier.
    pulpit(w, [5.0, NAVE_HALF_WIDTH_M - 0.75, 3.0], [0, -1], spacing_m=0.04)

    # Organ loft over the west entrance.
    organ_loft(w, [-NAVE_LENGTH_M / 2, 0.0, 6.0], width_m=9.0, seed=6)
