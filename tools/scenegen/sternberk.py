"""Long baroque nave with side chapels, after the Virgin Mary church in Šternberk.

World frame ENU, origin at the floor centre, x east (main altar). Nave 50 m x 14 m, walls 15 m,
barrel vault to 18 m; three side chapels per side (8 m wide, 4 m deep) between 2 m piers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import shapes
from .mjcf import SceneWriter, wall

NAVE_LENGTH_M, NAVE_HALF_WIDTH_M, CHAPEL_DEPTH_M, WALL_H_M = 50.0, 7.0, 4.0, 15.0
CHAPEL_CENTRES_X = (-10.0, 0.0, 10.0)
CHAPEL_WIDTH_M, DIVIDER_M = 8.0, 2.0
INTERIOR_MIN = np.array([-24.5, -10.5, 0.3])
INTERIOR_MAX = np.array([24.5, 10.5, 14.0])


def _facing(normal_xy) -> float:
    return float(np.arctan2(normal_xy[1], normal_xy[0]) + np.pi / 2)


def build(folder: Path) -> Path:
    w = SceneWriter("sternberk", folder, INTERIOR_MIN, INTERIOR_MAX, extent_m=28.0)
    w.material("floor_stone", [0.5, 0.48, 0.45, 1])
    w.material("wall_plaster", [0.88, 0.85, 0.78, 1])
    w.material("vault_fresco", [0.8, 0.74, 0.62, 1])
    w.material("marble", [0.86, 0.84, 0.8, 1], specular=0.3, shininess=0.5)
    w.material("stucco", [0.92, 0.9, 0.86, 1])
    w.material("gilt", [0.78, 0.6, 0.28, 1], specular=0.5, shininess=0.6)
    altar = w.texture("altar_painting", shapes.painting_image(300, 440, seed=21))
    w.material("canvas", [1, 1, 1, 1], specular=0.05, texture=altar)
    chapel = w.texture("chapel_painting", shapes.painting_image(200, 280, seed=22))
    w.material("chapel_canvas", [1, 1, 1, 1], specular=0.05, texture=chapel)
    w.material("dark_wood", [0.32, 0.2, 0.12, 1])
    w.material("pipe_tin", [0.7, 0.7, 0.72, 1], specular=0.6, shininess=0.7)
    w.material("brass", [0.7, 0.55, 0.3, 1], specular=0.5, shininess=0.5)
    w.material("scaffold_steel", [0.5, 0.52, 0.55, 1], specular=0.3)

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
    w.geom(
        world,
        "collision",
        name="vault",
        type="box",
        pos=[0, 0, WALL_H_M + 0.25],
        size=[NAVE_LENGTH_M / 2, outer_y, 0.25],
    )
    vault = shapes.barrel_vault_with_dome(
        NAVE_LENGTH_M, NAVE_HALF_WIDTH_M, WALL_H_M, 3.0, 0.0, 0.0, 0.0, shapes.COARSE_M
    )
    w.geom(
        world,
        "visual",
        name="vault_visual",
        type="mesh",
        mesh=w.mesh("vault", vault),
        material="vault_fresco",
        castshadow="false",
    )

    # Walls: east (presbytery), west (entrance), the nave walls beyond the chapels, the chapel
    # back walls, and the piers dividing the chapels.
    h = WALL_H_M / 2
    wall(
        w,
        "east",
        [NAVE_LENGTH_M / 2, 0, h],
        [-1, 0, 0],
        2 * NAVE_HALF_WIDTH_M,
        WALL_H_M,
        1.0,
        "wall_plaster",
    )
    wall(
        w,
        "west",
        [-NAVE_LENGTH_M / 2, 0, h],
        [1, 0, 0],
        2 * NAVE_HALF_WIDTH_M,
        WALL_H_M,
        1.0,
        "wall_plaster",
    )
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
    for tag, y in (("north", 3.8), ("south", -3.8)):
        body = w.body(f"obstacle_pews_{tag}")
        w.geom(body, "visual", type="mesh", mesh=pews, pos=[-14.0, y, 0], material="dark_wood")
        w.geom(
            body,
            "collision",
            name=f"obstacle_pews_{tag}_box",
            type="box",
            pos=[-10.5, y, 0.6],
            size=[3.85, 2.55, 0.6],
        )
    chandelier = w.mesh("chandelier", shapes.chandelier(0.05, arms=8))
    for tag, x in (("west", -8.0), ("east", 8.0)):
        body = w.body(f"obstacle_chandelier_{tag}")
        bottom = np.array([x, 0.0, 8.5])
        w.geom(body, "visual", type="mesh", mesh=chandelier, pos=bottom, material="brass")
        w.geom(
            body,
            "visual",
            type="cylinder",
            size=[0.02, (18.0 - 10.1) / 2],
            pos=[x, 0, (18.0 + 10.1) / 2],
            material="brass",
        )
        w.geom(
            body,
            "collision",
            name=f"obstacle_chandelier_{tag}_body",
            type="ellipsoid",
            pos=bottom + np.array([0, 0, 0.75]),
            size=[1.25, 1.25, 0.85],
        )
        w.geom(
            body,
            "collision",
            name=f"obstacle_chandelier_{tag}_chain",
            type="capsule",
            fromto=[x, 0, 10.1, x, 0, 16.0],
            size=[0.06],
        )
    body = w.body("obstacle_scaffold")
    cx, cy, half, top = -12.3, 8.0, 1.0, 9.0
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
    w.geom(
        body,
        "collision",
        name="obstacle_scaffold_box",
        type="box",
        pos=[cx, cy, top / 2],
        size=[half + 0.05, half + 0.05, top / 2],
    )
    body = w.body("obstacle_confessional")
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("confessional", shapes.confessional(0.1)),
        pos=[10.0, -10.3, 0],
        euler=[0, 0, np.pi],
        material="dark_wood",
    )
    w.geom(
        body,
        "collision",
        name="obstacle_confessional_box",
        type="box",
        pos=[10.0, -10.25, 1.45],
        size=[1.35, 0.7, 1.45],
    )


def _objects_of_interest(w: SceneWriter) -> None:
    fine = shapes.FINE_M
    # Main altar painting in the presbytery (east wall).
    body = w.body("ooi_main_altar")
    centre = np.array([NAVE_LENGTH_M / 2, 0.0, 6.5])
    yaw = _facing([-1, 0])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("altar_canvas", shapes.painting_canvas(3.0, 4.4, 0.04, seed=21)),
        pos=centre - [0.06, 0, 0],
        euler=[0, 0, yaw],
        material="canvas",
    )
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("altar_frame", shapes.carved_frame(3.0, 4.4, 0.4, fine)),
        pos=centre,
        euler=[0, 0, yaw],
        material="gilt",
    )
    w.geom(
        body,
        "visual",
        type="box",
        size=[0.7, 1.8, 0.55],
        pos=[NAVE_LENGTH_M / 2 - 0.9, 0, 0.55],
        material="marble",
    )
    w.geom(
        body,
        "collision",
        name="ooi_main_altar_frame",
        type="box",
        pos=centre - [0.1, 0, 0],
        size=[0.1, 1.9, 2.6],
    )
    w.geom(
        body,
        "collision",
        name="ooi_main_altar_table",
        type="box",
        pos=[NAVE_LENGTH_M / 2 - 0.9, 0, 0.55],
        size=[0.7, 1.8, 0.55],
    )
    w.site(body, "ooi_main_altar_target", centre - [0.07, 0, 0], [-1, 0, 0])

    # Chapel altars: statues in the north chapels, a painting in the middle south chapel.
    statue = w.mesh("chapel_statue", shapes.robed_figure(1.8, fine, blessing=False, seed=31))
    outer_y = NAVE_HALF_WIDTH_M + CHAPEL_DEPTH_M
    for tag, x in (("north_west", CHAPEL_CENTRES_X[0]), ("north_middle", CHAPEL_CENTRES_X[1])):
        body = w.body(f"ooi_chapel_{tag}")
        y = outer_y - 0.6
        w.geom(
            body,
            "visual",
            type="box",
            size=[1.0, 0.5, 0.6],
            pos=[x, y + 0.05, 0.6],
            material="marble",
        )
        w.geom(
            body,
            "visual",
            type="mesh",
            mesh=statue,
            pos=[x, y, 1.2],
            euler=[0, 0, _facing([0, -1])],
            material="stucco",
        )
        w.geom(
            body,
            "collision",
            name=f"ooi_chapel_{tag}_altar",
            type="box",
            pos=[x, y + 0.05, 0.6],
            size=[1.0, 0.55, 0.6],
        )
        w.geom(
            body,
            "collision",
            name=f"ooi_chapel_{tag}_statue",
            type="capsule",
            fromto=[x, y, 1.6, x, y, 2.7],
            size=[0.4],
        )
        w.site(body, f"ooi_chapel_{tag}_target", [x, y - 0.28, 2.55], [0, -1, 0])
    body = w.body("ooi_chapel_south_painting")
    centre = np.array([CHAPEL_CENTRES_X[1], -outer_y, 4.0])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("chapel_canvas", shapes.painting_canvas(2.0, 2.8, 0.04, seed=22)),
        pos=centre + np.array([0, 0.06, 0]),
        euler=[0, 0, _facing([0, 1])],
        material="chapel_canvas",
    )
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("chapel_frame", shapes.carved_frame(2.0, 2.8, 0.3, fine)),
        pos=centre,
        euler=[0, 0, _facing([0, 1])],
        material="gilt",
    )
    w.geom(
        body,
        "collision",
        name="ooi_chapel_south_painting_frame",
        type="box",
        pos=centre + np.array([0, 0.1, 0]),
        size=[1.3, 0.1, 1.7],
    )
    w.site(body, "ooi_chapel_south_painting_target", centre + np.array([0, 0.07, 0]), [0, 1, 0])

    # Pulpit on the nave face of a north pier.
    body = w.body("ooi_pulpit")
    base = np.array([5.0, NAVE_HALF_WIDTH_M - 0.75, 3.0])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("pulpit", shapes.pulpit(0.04)),
        pos=base,
        euler=[0, 0, _facing([0, -1])],
        material="gilt",
    )
    w.geom(
        body,
        "collision",
        name="ooi_pulpit_tub",
        type="cylinder",
        pos=base + np.array([0, 0, 0.8]),
        size=[0.8, 0.8],
    )
    w.geom(
        body,
        "collision",
        name="ooi_pulpit_canopy",
        type="cylinder",
        pos=base + np.array([0, 0, 3.3]),
        size=[1.05, 0.45],
    )
    w.site(body, "ooi_pulpit_target", base + np.array([0, -0.78, 1.2]), [0, -1, 0])

    # Organ loft over the west entrance.
    body = w.body("ooi_organ_loft")
    loft, pipes = shapes.organ(9.0, shapes.MEDIUM_M, seed=6)
    origin = np.array([-NAVE_LENGTH_M / 2, 0.0, 6.0])
    yaw = _facing([1, 0])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("organ_loft", loft),
        pos=origin,
        euler=[0, 0, yaw],
        material="stucco",
    )
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("organ_pipes", pipes),
        pos=origin,
        euler=[0, 0, yaw],
        material="pipe_tin",
    )
    w.geom(
        body,
        "collision",
        name="ooi_organ_loft_balcony",
        type="box",
        pos=origin + np.array([1.3, 0, 0.2]),
        size=[1.3, 4.5, 0.6],
    )
    w.geom(
        body,
        "collision",
        name="ooi_organ_loft_pipes",
        type="box",
        pos=origin + np.array([0.55, 0, 3.2]),
        size=[0.55, 4.4, 2.4],
    )
    w.site(body, "ooi_organ_loft_target", origin + np.array([1.0, 0, 2.6]), [1, 0, 0])
