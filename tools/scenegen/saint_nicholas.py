"""St. Nicholas (Old Town Square, Prague) style baroque interior: 6 OoIs, 14 obstacles.

World frame ENU, origin at the floor centre, x east (main altar), y north. Floor 30 m x 20 m,
walls 16 m, barrel vault to 19 m, central drum and dome (r 6.5 m) to 26 m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import shapes
from .mjcf import SceneWriter, fmt, wall

LENGTH_M, WIDTH_M, WALL_H_M = 30.0, 20.0, 16.0
INTERIOR_MIN = np.array([-14.5, -9.5, 0.3])
INTERIOR_MAX = np.array([14.5, 9.5, 15.0])


def _facing(normal_xy) -> float:
    """Yaw (rad) turning a local frame whose front is -y so that it faces ``normal_xy``."""
    return float(np.arctan2(normal_xy[1], normal_xy[0]) + np.pi / 2)


def build(folder: Path) -> Path:
    w = SceneWriter("saint_nicholas", folder, INTERIOR_MIN, INTERIOR_MAX, extent_m=20.0)
    w.material("floor_stone", [0.55, 0.52, 0.48, 1])
    w.material("wall_plaster", [0.82, 0.78, 0.7, 1])
    w.material("vault_fresco", [0.78, 0.7, 0.58, 1])
    w.material("marble", [0.86, 0.84, 0.8, 1], specular=0.3, shininess=0.5)
    w.material("stucco", [0.92, 0.9, 0.86, 1])
    w.material("gilt", [0.78, 0.6, 0.28, 1], specular=0.5, shininess=0.6)
    painting = w.texture("altar_painting", shapes.painting_image(320, 460, seed=11))
    w.material("canvas", [1, 1, 1, 1], specular=0.05, texture=painting)
    w.material("dark_wood", [0.32, 0.2, 0.12, 1])
    w.material("pipe_tin", [0.7, 0.7, 0.72, 1], specular=0.6, shininess=0.7)
    w.material("brass", [0.7, 0.55, 0.3, 1], specular=0.5, shininess=0.5)
    w.material("scaffold_steel", [0.5, 0.52, 0.55, 1], specular=0.3)
    w.material("pier_marble", [0.62, 0.5, 0.45, 1], specular=0.2)

    world = w.worldbody
    # Floor (not an obstacle) and vault (not an obstacle); the vault collision sits above
    # the interior box.
    w.geom(world, "collision", name="floor", type="plane", size=(LENGTH_M / 2, WIDTH_M / 2, 1))
    w.tiled_plane(world, [0, 0, 0], [1, 0, 0], [0, 1, 0], LENGTH_M, WIDTH_M, "floor_stone")
    w.geom(
        world,
        "collision",
        name="vault",
        type="box",
        pos=[0, 0, WALL_H_M + 0.25],
        size=[LENGTH_M / 2, WIDTH_M / 2, 0.25],
    )
    vault = shapes.barrel_vault_with_dome(
        LENGTH_M, WIDTH_M / 2, WALL_H_M, 3.0, 6.5, 21.0, 5.0, shapes.COARSE_M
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
        body = w.body(f"obstacle_pier_{tag}")
        w.geom(body, "visual", type="mesh", mesh=pier, pos=[x, y, 0], material="pier_marble")
        w.geom(
            body,
            "collision",
            name=f"obstacle_pier_{tag}_box",
            type="box",
            pos=[x, y, WALL_H_M / 2],
            size=[pier_half * 1.4, pier_half * 1.4, WALL_H_M / 2],
        )

    # The large chandelier hanging in the middle, under the dome.
    body = w.body("obstacle_chandelier")
    bottom = np.array([0.0, 0.0, 9.2])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("chandelier", shapes.chandelier(0.04)),
        pos=bottom,
        material="brass",
    )
    w.geom(
        body,
        "visual",
        type="cylinder",
        size=[0.02, (21.0 - 10.8) / 2],
        pos=[0, 0, (21.0 + 10.8) / 2],
        material="brass",
    )
    w.geom(
        body,
        "collision",
        name="obstacle_chandelier_body",
        type="ellipsoid",
        pos=bottom + np.array([0, 0, 0.75]),
        size=[1.3, 1.3, 0.85],
    )
    w.geom(
        body,
        "collision",
        name="obstacle_chandelier_chain",
        type="capsule",
        fromto=[0, 0, 10.8, 0, 0, 18.0],
        size=[0.06],
    )

    # Pew blocks west of the crossing, either side of the central aisle.
    pews = w.mesh("pews", shapes.pew_block(5.6, 5, 1.0, 0.1))
    for tag, y in (("north", 4.2), ("south", -4.2)):
        body = w.body(f"obstacle_pews_{tag}")
        w.geom(body, "visual", type="mesh", mesh=pews, pos=[-12.6, y, 0], material="dark_wood")
        w.geom(
            body,
            "collision",
            name=f"obstacle_pews_{tag}_box",
            type="box",
            pos=[-10.6, y, 0.6],
            size=[2.45, 2.85, 0.6],
        )

    # Confessional against the south wall.
    body = w.body("obstacle_confessional")
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("confessional", shapes.confessional(0.1)),
        pos=[1.5, -9.35, 0],
        euler=[0, 0, np.pi],
        material="dark_wood",
    )
    w.geom(
        body,
        "collision",
        name="obstacle_confessional_box",
        type="box",
        pos=[1.5, -9.3, 1.45],
        size=[1.35, 0.7, 1.45],
    )

    # Restorers' scaffold tower between the pulpit pier and the main altar.
    body = w.body("obstacle_scaffold")
    cx, cy, half, top = 10.0, 4.0, 1.0, 10.5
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
        for sx in (-1, 1):
            w.geom(
                body,
                "visual",
                type="capsule",
                size=[0.015],
                fromto=[cx + sx * half, cy - half, z - 1.5, cx + sx * half, cy + half, z],
                material="scaffold_steel",
            )
    w.geom(
        body,
        "collision",
        name="obstacle_scaffold_box",
        type="box",
        pos=[cx, cy, top / 2],
        size=[half + 0.05, half + 0.05, top / 2],
    )

    # Octagonal baptismal font: a convex mesh, its own collision hull.
    body = w.body("obstacle_font")
    font = w.mesh("font", shapes.octagonal_font(0.65, 1.1))
    w.geom(body, "visual", type="mesh", mesh=font, pos=[-3.2, 2.2, 0], material="marble")
    w.geom(body, "collision", name="obstacle_font_hull", type="mesh", mesh=font, pos=[-3.2, 2.2, 0])


def _objects_of_interest(w: SceneWriter) -> None:
    fine = shapes.FINE_M

    # 1. Main altar painting with a carved frame, above the altar table on the east wall.
    body = w.body("ooi_altar_painting")
    yaw = _facing([-1, 0])
    centre = np.array([LENGTH_M / 2, 0.0, 7.0])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("altar_canvas", shapes.painting_canvas(3.2, 4.6, 0.04, seed=11)),
        pos=centre - [0.06, 0, 0],
        euler=[0, 0, yaw],
        material="canvas",
    )
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("altar_frame", shapes.carved_frame(3.2, 4.6, 0.45, fine)),
        pos=centre,
        euler=[0, 0, yaw],
        material="gilt",
    )
    table = shapes.box([0.7, 2.0, 0.55], 0.1)
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("altar_table", table),
        pos=[LENGTH_M / 2 - 0.9, 0, 0.55],
        material="marble",
    )
    w.geom(
        body,
        "collision",
        name="ooi_altar_painting_frame",
        type="box",
        pos=centre - [0.1, 0, 0],
        size=[0.1, 2.05, 2.75],
    )
    w.geom(
        body,
        "collision",
        name="ooi_altar_painting_table",
        type="box",
        pos=[LENGTH_M / 2 - 0.9, 0, 0.55],
        size=[0.7, 2.0, 0.55],
    )
    w.site(body, "ooi_altar_painting_target", centre - [0.07, 0, 0], [-1, 0, 0])

    # 2. Organ loft with pipes on the west wall, loft floor at 6 m.
    body = w.body("ooi_organ_loft")
    loft, pipes = shapes.organ(10.0, shapes.MEDIUM_M, seed=5)
    origin = np.array([-LENGTH_M / 2, 0.0, 6.0])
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
        size=[1.3, 5.0, 0.6],
    )
    w.geom(
        body,
        "collision",
        name="ooi_organ_loft_pipes",
        type="box",
        pos=origin + np.array([0.55, 0, 3.2]),
        size=[0.55, 4.9, 2.4],
    )
    w.site(body, "ooi_organ_loft_target", origin + np.array([1.0, 0, 2.6]), [1, 0, 0])

    # 3. Pulpit on the north-east pier, facing the crossing.
    body = w.body("ooi_pulpit")
    base = np.array([4.55, 3.75, 3.0])
    normal = -base[:2] / np.linalg.norm(base[:2])
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("pulpit", shapes.pulpit(0.035)),
        pos=base,
        euler=[0, 0, _facing(normal)],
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
    w.site(body, "ooi_pulpit_target", base + np.array([*(0.78 * normal), 1.2]), [*normal, 0])

    # 4. Statue of Christ on a fluted column, south-west of the crossing.
    body = w.body("ooi_christ_statue")
    foot = np.array([-2.6, -6.2, 0.0])
    normal = np.array([0.35, 0.94])
    normal = normal / np.linalg.norm(normal)
    yaw = _facing(normal)
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("christ_column", shapes.column(3.4, 0.32, 0.04)),
        pos=foot,
        material="marble",
    )
    w.geom(
        body,
        "visual",
        type="mesh",
        mesh=w.mesh("christ_figure", shapes.robed_figure(2.1, fine, blessing=True, seed=3)),
        pos=foot + np.array([0, 0, 3.4]),
        euler=[0, 0, yaw],
        material="marble",
    )
    w.geom(
        body,
        "collision",
        name="ooi_christ_statue_column",
        type="cylinder",
        pos=foot + np.array([0, 0, 1.7]),
        size=[0.48, 1.7],
    )
    w.geom(
        body,
        "collision",
        name="ooi_christ_statue_figure",
        type="capsule",
        fromto=[*foot[:2], 3.85, *foot[:2], 5.15],
        size=[0.45],
    )
    w.site(body, "ooi_christ_statue_target", foot + np.array([*(0.3 * normal), 4.9]), [*normal, 0])

    # 5, 6. Side-altar statues on the north and south walls.
    statue = w.mesh("side_statue", shapes.robed_figure(1.8, fine, blessing=False, seed=8))
    plinth = w.mesh("side_plinth", shapes.box([1.0, 0.5, 0.6], 0.08))
    for tag, (x, y, ny) in {"north": (-9.0, 9.4, -1.0), "south": (9.0, -9.4, 1.0)}.items():
        body = w.body(f"ooi_side_altar_{tag}")
        yaw = _facing([0, ny])
        w.geom(
            body, "visual", type="mesh", mesh=plinth, pos=[x, y + 0.05 * ny, 0.6], material="marble"
        )
        w.geom(
            body,
            "visual",
            type="mesh",
            mesh=statue,
            pos=[x, y, 1.2],
            euler=[0, 0, yaw],
            material="stucco" if tag == "north" else "gilt",
        )
        w.geom(
            body,
            "collision",
            name=f"ooi_side_altar_{tag}_altar",
            type="box",
            pos=[x, y + 0.05 * ny, 0.6],
            size=[1.0, 0.55, 0.6],
        )
        w.geom(
            body,
            "collision",
            name=f"ooi_side_altar_{tag}_statue",
            type="capsule",
            fromto=[x, y, 1.6, x, y, 2.7],
            size=[0.4],
        )
        w.site(body, f"ooi_side_altar_{tag}_target", [x, y + 0.28 * ny, 2.55], [0, ny, 0])


if __name__ == "__main__":
    print(build(Path("scenes/saint_nicholas")))
    print(fmt([0]))
