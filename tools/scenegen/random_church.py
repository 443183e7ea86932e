"""Random church interiors that follow docs/scene_convention.md, each with a generated mission.

Churches nobody tuned for: a nave (and aisles behind column rows) of random size, a rood screen
or a wrought-iron grille with an opening, a gallery, chandeliers, a pulpit, side altars, and six
kinds of objects of interest (paintings on walls, statues on columns, an altarpiece) at random
heights. Everything is a convex primitive (group 3 collision, the same shape drawn in group 2),
so a scene builds in milliseconds and the obstacle map is exact. World frame ENU, metres, origin
on the floor at the nave's centre, x east towards the altar.

Each church gets a mission in the documented format (docs/missions.md) with 3–4 segments,
both techniques, and at least one expert waypoint placed inside an obstacle on purpose (an
infeasible path the crew must cope with).

    python tools/scenegen/random_church.py OUT_DIR --churches 5 --seed 0

Deterministic: the same seed gives byte-identical files. Used by benchmarks/any_church.py and
the test fixtures under tests/data/churches/.

One piece (over 400 lines): the church and its mission are generated together; the mission
reads the church's layout (openings, columns, OoIs).
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CAMERA_STANDOFF_M = (3.0, 4.2)
"""Camera distance from an OoI's target along its normal, m (a 2-4 m wide object fills the
frame of the 4:3 camera with its 90° horizontal view)."""
CRUISE_SPEED_M_S = 0.45
"""Speed the expert path is timed at between viewpoints, m/s (below the default v_max)."""
DWELL_S = (14.0, 20.0)
"""Time the camera holds each viewpoint, s (at least the transit time plus the margin below)."""
SETTLE_MARGIN_S = 12.0
"""Time after the camera arrives before filming starts, s: the followers settle into their
places (each segment's ``settle_s`` = its transit time + this)."""


def _fmt(values) -> str:
    return " ".join(f"{float(v):.4g}" for v in np.atleast_1d(values))


@dataclass
class _Ooi:
    ident: str
    target_m: np.ndarray
    normal: np.ndarray
    kind: str


@dataclass
class Church:
    """One generated interior: its MJCF text, OoIs and the free nave (for the mission)."""

    name: str
    length_m: float
    half_width_m: float
    height_m: float
    interior_min: np.ndarray
    interior_max: np.ndarray
    columns_xy: list[np.ndarray] = field(default_factory=list)
    column_radius_m: float = 0.4
    oois: list[_Ooi] = field(default_factory=list)
    blockers: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    """(name, box centre, box half size) of every obstacle, for the infeasible waypoint and the
    mission's clearance checks."""
    opening_x_m: float | None = None
    opening_y_m: tuple[float, float] | None = None
    xml: str = ""


class _Writer:
    def __init__(self, name: str, interior_min, interior_max, extent_m: float) -> None:
        self.root = ET.Element("mujoco", model=name)
        ET.SubElement(self.root, "compiler", angle="radian")
        ET.SubElement(self.root, "option", timestep="0.002")
        ET.SubElement(self.root, "statistic", extent=_fmt(extent_m), center="0 0 2")
        visual = ET.SubElement(self.root, "visual")
        ET.SubElement(
            visual, "headlight", active="0", ambient="0 0 0", diffuse="0 0 0", specular="0 0 0"
        )
        ET.SubElement(visual, "quality", shadowsize="2048")
        ET.SubElement(visual, "global", offwidth="1280", offheight="960")
        ET.SubElement(visual, "map", znear="0.002", zfar="80")
        custom = ET.SubElement(self.root, "custom")
        ET.SubElement(
            custom,
            "numeric",
            name="lightcrew_interior",
            data=_fmt(np.concatenate([interior_min, interior_max])),
        )
        default = ET.SubElement(self.root, "default")
        vis = ET.SubElement(default, "default", {"class": "visual"})
        ET.SubElement(vis, "geom", group="2", contype="0", conaffinity="0", mass="0")
        col = ET.SubElement(default, "default", {"class": "collision"})
        ET.SubElement(col, "geom", group="3", rgba="0.9 0.2 0.2 0.3", mass="0")
        asset = ET.SubElement(self.root, "asset")
        for mat, rgba in {
            "stone": "0.62 0.6 0.56 1",
            "plaster": "0.86 0.83 0.76 1",
            "wood": "0.4 0.27 0.16 1",
            "iron": "0.12 0.12 0.12 1",
            "gilt": "0.8 0.66 0.3 1",
            "canvas": "0.55 0.42 0.3 1",
        }.items():
            ET.SubElement(asset, "material", name=mat, rgba=rgba)
        self.world = ET.SubElement(self.root, "worldbody")
        ET.SubElement(
            self.world,
            "light",
            name="ambient",
            directional="true",
            dir="0 0 -1",
            diffuse="0 0 0",
            specular="0 0 0",
            ambient="0.08 0.08 0.08",
            castshadow="false",
        )

    def body(self, name: str) -> ET.Element:
        return ET.SubElement(self.world, "body", name=name)

    def shape(self, body: ET.Element, material: str, **attrs) -> None:
        """The same primitive as visual (group 2) and collision (group 3) geom."""
        text = {k: _fmt(v) if not isinstance(v, str) else v for k, v in attrs.items()}
        ET.SubElement(body, "geom", {"class": "visual", "material": material, **text})
        ET.SubElement(body, "geom", {"class": "collision", **text})

    def site(self, body: ET.Element, name: str, pos, zaxis) -> None:
        ET.SubElement(
            body, "site", name=name, pos=_fmt(pos), zaxis=_fmt(zaxis), size="0.03", group="4"
        )

    def text(self) -> str:
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="unicode") + "\n"


def generate_church(rng: np.random.Generator, name: str, narrow: bool = False) -> Church:
    """A random church interior (module doc). ``narrow``: a chapel-like nave with a grille and
    a 1.2–2.0 m gate across it, instead of a rood screen."""
    length = float(rng.uniform(16.0, 34.0)) if not narrow else float(rng.uniform(12.0, 18.0))
    half_width = float(rng.uniform(6.0, 10.0)) if not narrow else float(rng.uniform(3.0, 4.5))
    height = float(rng.uniform(9.0, 16.0)) if not narrow else float(rng.uniform(8.0, 14.0))
    wall_t = 0.5
    interior_min = np.array([-length / 2 + 0.5, -half_width + 0.5, 0.4])
    interior_max = np.array([length / 2 - 0.5, half_width - 0.5, height - 1.0])
    church = Church(name, length, half_width, height, interior_min, interior_max)
    w = _Writer(name, interior_min, interior_max, extent_m=max(length, 2 * half_width))
    ET.SubElement(
        w.world,
        "geom",
        name="floor",
        type="plane",
        size=_fmt([length / 2, half_width, 0.1]),
        material="stone",
    )
    ET.SubElement(
        w.world,
        "geom",
        name="vault",
        type="box",
        pos=_fmt([0, 0, height + 0.25]),
        size=_fmt([length / 2 + wall_t, half_width + wall_t, 0.25]),
        material="plaster",
        contype="0",
        conaffinity="0",
        group="2",
    )

    def block(ident: str, centre, half, material: str = "stone") -> None:
        body = w.body(ident)
        w.shape(body, material, type="box", pos=centre, size=half)
        church.blockers.append((ident, np.asarray(centre, float), np.asarray(half, float)))

    for ident, centre, half in (
        (
            "wall_east",
            [length / 2 + wall_t / 2, 0, height / 2],
            [wall_t / 2, half_width, height / 2],
        ),
        (
            "wall_west",
            [-length / 2 - wall_t / 2, 0, height / 2],
            [wall_t / 2, half_width, height / 2],
        ),
        (
            "wall_north",
            [0, half_width + wall_t / 2, height / 2],
            [length / 2, wall_t / 2, height / 2],
        ),
        (
            "wall_south",
            [0, -half_width - wall_t / 2, height / 2],
            [length / 2, wall_t / 2, height / 2],
        ),
    ):
        block(ident, centre, half, "plaster")

    # Column rows (the aisles behind them), skipped in a narrow chapel: pilasters instead.
    radius = float(rng.uniform(0.3, 0.55))
    church.column_radius_m = radius
    if not narrow:
        row_y = float(rng.uniform(0.42, 0.6)) * half_width
        spacing = float(rng.uniform(4.5, 7.0))
        count = max(2, int((length - 8.0) / spacing))
        xs = (np.arange(count) - (count - 1) / 2) * spacing
        for side in (-1, 1):
            for k, x in enumerate(xs):
                ident = f"obstacle_column_{'n' if side > 0 else 's'}{k}"
                body = w.body(ident)
                centre = [x, side * row_y, height / 2]
                w.shape(body, "stone", type="cylinder", pos=centre, size=[radius, height / 2])
                church.columns_xy.append(np.array([x, side * row_y]))
                church.blockers.append(
                    (ident, np.array(centre), np.array([radius, radius, height / 2]))
                )
    else:
        for side in (-1, 1):
            for k, x in enumerate((-length / 4, length / 4)):
                block(
                    f"obstacle_pilaster_{'n' if side > 0 else 's'}{k}",
                    [x, side * (half_width - 0.25), height / 2],
                    [0.35, 0.25, height / 2],
                )

    # A screen across the nave with an opening: a rood screen, or a thin grille and a gate.
    screen_x = float(rng.uniform(-0.15, 0.1)) * length
    if narrow:
        gate = float(rng.choice([1.2, 1.6, 2.0]))
        thickness, screen_h = float(rng.uniform(0.05, 0.1)), float(rng.uniform(2.6, 3.2))
    else:
        gate = float(rng.uniform(3.0, 4.5))
        thickness, screen_h = 0.4, float(rng.uniform(3.0, 4.5))
    gate_y = float(rng.uniform(-0.2, 0.2)) * half_width
    church.opening_x_m, church.opening_y_m = screen_x, (gate_y - gate / 2, gate_y + gate / 2)
    material = "iron" if narrow else "wood"
    kind = "grille" if narrow else "screen"
    for part, (lo, hi) in (
        ("s", (-half_width, gate_y - gate / 2)),
        ("n", (gate_y + gate / 2, half_width)),
    ):
        block(
            f"obstacle_{kind}_{part}",
            [screen_x, (lo + hi) / 2, screen_h / 2],
            [thickness / 2, (hi - lo) / 2, screen_h / 2],
            material,
        )
    if narrow:  # a low lamp over the path, beyond the gate
        lamp_x = screen_x + float(rng.uniform(2.0, 3.5))
        lamp_z = float(rng.uniform(3.2, 4.0))
        body = w.body("obstacle_lamp")
        w.shape(body, "gilt", type="sphere", pos=[lamp_x, gate_y, lamp_z], size=[0.3])
        w.shape(
            body,
            "iron",
            type="capsule",
            fromto=[lamp_x, gate_y, lamp_z + 0.3, lamp_x, gate_y, height],
            size=[0.02],
        )
        church.blockers.append(
            (
                "obstacle_lamp",
                np.array([lamp_x, gate_y, (lamp_z + height) / 2]),
                np.array([0.3, 0.3, (height - lamp_z) / 2 + 0.3]),
            )
        )

    # A gallery along the west wall, chandeliers over the nave, a pulpit on a column.
    if not narrow:
        gallery_z = float(rng.uniform(4.5, 6.0))
        depth = float(rng.uniform(2.0, 3.0))
        block(
            "obstacle_gallery",
            [-length / 2 + depth / 2, 0, gallery_z],
            [depth / 2, half_width, 0.3],
            "wood",
        )
        for k in range(int(rng.integers(1, 4))):
            x = float(rng.uniform(-0.3, 0.3)) * length
            z = float(rng.uniform(6.0, max(6.5, height - 3.0)))
            body = w.body(f"obstacle_chandelier_{k}")
            w.shape(body, "gilt", type="ellipsoid", pos=[x, 0.0, z], size=[0.7, 0.7, 0.6])
            w.shape(body, "gilt", type="capsule", fromto=[x, 0, z + 0.6, x, 0, height], size=[0.03])
            church.blockers.append(
                (
                    f"obstacle_chandelier_{k}",
                    np.array([x, 0, (z + height) / 2]),
                    np.array([0.7, 0.7, (height - z) / 2 + 0.6]),
                )
            )

    _add_oois(church, w, rng, narrow)
    church.xml = w.text()
    return church


def _add_oois(church: Church, w: _Writer, rng: np.random.Generator, narrow: bool) -> None:
    L, H = church.length_m, church.half_width_m
    top = church.interior_max[2] - 1.5
    # The altarpiece on the east wall.
    alt_y = float(rng.uniform(-0.3, 0.3)) * H
    alt_z = float(rng.uniform(2.5, min(5.0, top)))
    body = w.body("ooi_altarpiece")
    w.shape(body, "gilt", type="box", pos=[L / 2 - 0.05, alt_y, alt_z], size=[0.05, 1.2, 1.5])
    target = np.array([L / 2 - 0.1, alt_y, alt_z])
    w.site(body, "ooi_altarpiece_target", target, [-1, 0, 0])
    church.oois.append(_Ooi("altarpiece", target, np.array([-1.0, 0, 0]), "altar"))
    # Paintings on the side walls, between columns.
    for side in (-1, 1):
        x = float(rng.uniform(-0.35, 0.35)) * L
        if church.opening_x_m is not None and abs(x - church.opening_x_m) < 2.5:
            x = church.opening_x_m + 3.0 * (1 if x >= church.opening_x_m else -1)
        z = float(rng.uniform(2.2, min(6.0, top)))
        ident = f"painting_{'n' if side > 0 else 's'}"
        body = w.body(f"ooi_{ident}")
        y_face = side * (H - 0.06)
        w.shape(body, "canvas", type="box", pos=[x, side * (H - 0.03), z], size=[0.9, 0.03, 0.7])
        target = np.array([x, y_face, z])
        normal = np.array([0.0, -float(side), 0.0])
        w.site(body, f"ooi_{ident}_target", target, normal)
        church.oois.append(_Ooi(ident, target, normal, "wall"))

    # A statue on a column's nave side (or on a pilaster in a chapel).
    if church.columns_xy:
        column = church.columns_xy[int(rng.integers(len(church.columns_xy)))]
        side = -1.0 if column[1] > 0 else 1.0  # facing the nave's centre line
        z = float(rng.uniform(2.0, min(4.5, top)))
        r = church.column_radius_m
        target = np.array([column[0], column[1] + side * (r + 0.25), z])
        body = w.body("ooi_column_statue")
        w.shape(
            body,
            "stone",
            type="capsule",
            pos=target - np.array([0, side * 0.1, 0]),
            size=[0.22, 0.5],
        )
        w.site(
            body, "ooi_column_statue_target", target + np.array([0, side * 0.12, 0]), [0, side, 0]
        )
        church.oois.append(
            _Ooi(
                "column_statue",
                target + np.array([0, side * 0.12, 0]),
                np.array([0, side, 0.0]),
                "column",
            )
        )
    # The west-facing side of the screen (a carved relief), in big churches.
    if not narrow and church.opening_x_m is not None:
        lo, hi = church.opening_y_m
        y = (-H + lo) / 2 if rng.random() < 0.5 else (hi + H) / 2
        target = np.array([church.opening_x_m - 0.25, y, 1.8])
        body = w.body("ooi_screen_relief")
        w.shape(
            body, "wood", type="box", pos=target + np.array([0.05, 0, 0]), size=[0.04, 0.8, 0.5]
        )
        w.site(body, "ooi_screen_relief_target", target - np.array([0.0, 0, 0]), [-1, 0, 0])
        church.oois.append(_Ooi("screen_relief", target, np.array([-1.0, 0, 0]), "screen"))


def _inside_blocker(church: Church, point: np.ndarray, margin: float) -> bool:
    for _, centre, half in church.blockers:
        if np.all(np.abs(point - centre) <= half + margin):
            return True
    return False


def _viewpoint(church: Church, ooi: _Ooi, rng: np.random.Generator) -> np.ndarray:
    lo = church.interior_min + np.array([1.0, 1.0, 1.0])
    hi = church.interior_max - np.array([1.0, 1.0, 1.5])
    for _ in range(60):
        d = float(rng.uniform(*CAMERA_STANDOFF_M))
        p = ooi.target_m + d * ooi.normal + np.array([0.0, 0.0, float(rng.uniform(0.0, 0.8))])
        p = np.clip(p, lo, hi)
        if not _inside_blocker(church, p, 1.1):
            return p
    return np.clip(ooi.target_m + CAMERA_STANDOFF_M[0] * ooi.normal, lo, hi)


def _centre_line_point(church: Church, x: float, z: float) -> np.ndarray:
    """A transit point on the nave's centre line (through the screen's opening)."""
    y = 0.0
    if church.opening_y_m is not None:
        y = sum(church.opening_y_m) / 2
    return np.array([x, y, z])


def generate_mission(
    church: Church,
    rng: np.random.Generator,
    scene_ref: str,
    cruise_m_s: float = CRUISE_SPEED_M_S,
) -> str:
    """A mission for ``church`` (module doc) as TOML text; ``scene_ref``: its ``scene`` field;
    ``cruise_m_s``: the speed its transits are timed at, m/s (at most the default v_max)."""
    oois = list(church.oois)
    rng.shuffle(oois)
    chosen = oois[: int(rng.integers(3, 5))]
    cruise_z = float(min(3.2, church.interior_max[2] - 1.0))
    start = _centre_line_point(church, church.interior_min[0] + 2.5, cruise_z)
    if church.opening_x_m is not None and start[0] > church.opening_x_m - 1.5:
        start[0] = church.opening_x_m - 2.0
    waypoints: list[tuple[float, np.ndarray, str]] = [(0.0, start, "leader start")]
    segments = []
    t = 0.0
    infeasible_done = False
    techniques = ["three_point", "side_light"]
    rng.shuffle(techniques)
    for index, ooi in enumerate(chosen):
        seg_start = t
        view = _viewpoint(church, ooi, rng)
        here = waypoints[-1][1]
        # Transit along the centre line: to the view's x, then out to the view.
        via = [_centre_line_point(church, here[0], cruise_z)]
        if (
            church.opening_x_m is not None
            and (here[0] - church.opening_x_m) * (view[0] - church.opening_x_m) < 0
        ):
            via += [
                _centre_line_point(
                    church, church.opening_x_m - np.sign(view[0] - here[0]) * 1.5, cruise_z
                ),
                _centre_line_point(
                    church, church.opening_x_m + np.sign(view[0] - here[0]) * 1.5, cruise_z
                ),
            ]
        via.append(_centre_line_point(church, view[0], cruise_z))
        for point in [*via, view]:
            if np.linalg.norm(point - waypoints[-1][1]) < 0.3:
                continue
            t += max(2.0, float(np.linalg.norm(point - waypoints[-1][1])) / cruise_m_s)
            waypoints.append((t, point, ""))
        if not infeasible_done and church.columns_xy:
            # One expert waypoint inside a column on purpose: the crew must fly around it.
            column = church.columns_xy[int(rng.integers(len(church.columns_xy)))]
            bad = np.array([column[0], column[1], cruise_z])
            t += 6.0
            waypoints.append((t, bad, "inside a column on purpose (infeasible)"))
            t += 6.0
            waypoints.append((t, view, "back to the viewpoint"))
            infeasible_done = True
        # Filming starts when the camera has arrived and the lights have had time to follow
        # (the segment's settle_s); the hold is at least that long, so the filming window is
        # at least half of the segment.
        settle = (t - seg_start) + SETTLE_MARGIN_S
        dwell = max(float(rng.uniform(*DWELL_S)), settle)
        t += dwell
        waypoints.append((t, view + np.array([0.0, 0.0, 0.05]), f"hold on {ooi.ident}"))
        technique = techniques[index % 2]
        segments.append((seg_start, t, ooi, technique, settle))
    if not infeasible_done:  # a chapel without columns: a waypoint inside the grille
        lo = (church.opening_y_m or (0.0, 0.0))[0]
        bad = np.array([church.opening_x_m or 0.0, lo - 0.6, min(2.0, cruise_z)])
        t_bad = (waypoints[1][0] + waypoints[0][0]) / 2
        waypoints.insert(1, (t_bad, bad, "inside the grille on purpose (infeasible)"))
    lines = [
        f"# Generated by tools/scenegen/random_church.py for {church.name}: a church nobody",
        "# tuned for. One waypoint lies inside an obstacle on purpose.",
        "",
        "[mission]",
        f'name = "{church.name} generated tour"',
        f'scene = "{scene_ref}"',
        f"seed = {int(rng.integers(0, 1000))}",
        "hold_s = 4.0",
        "",
        "[formation]",
        'followers = ["key", "fill"]',
        "side_angle_deg = 80.0   # raking light 10° off the surface, as conservators set it",
        "",
    ]
    for t_s, p, note in waypoints:
        comment = f"   # {note}" if note else ""
        lines += [
            "[[path]]",
            f"t_s = {t_s:.1f}",
            f"position_m = [{p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}]{comment}",
            "",
        ]
    for t0, t1, ooi, technique, settle in segments:
        lux = 150.0 if ooi.kind in ("altar", "column", "screen") else 100.0
        if technique == "side_light":
            # Raking light shows relief, not colour: 50 lux, as the bundled side_light mission
            # (at 10° grazing, from outside the camera's view, a light gives cos 80° = 0.17 of
            # its frontal illuminance: 150 lux would need ~20 kcd).
            lux = 50.0
        lines += [
            "[[segment]]",
            f"t_start_s = {t0:.1f}",
            f"t_end_s = {t1:.1f}",
            f'ooi = "{ooi.ident}"',
            f'technique = "{technique}"',
            f"settle_s = {settle:.1f}   # the camera arrives, the lights follow, then it films",
            f"target_lux = {lux:.1f}",
            "light_distance_min_m = 1.5",
            "light_distance_max_m = 8.0",
            "",
        ]
    return "\n".join(lines)


def write_church(
    folder: Path,
    seed: int,
    index: int,
    narrow: bool | None = None,
    cruise_m_s: float = CRUISE_SPEED_M_S,
) -> Path:
    """Generate church ``index`` of ``seed`` into ``folder/<name>/`` (scene.xml and
    missions/tour.toml); returns the mission path. ``narrow`` None: one church in four is a
    narrow chapel with a grille and a gate. ``cruise_m_s``: the transits' speed, m/s (the
    church is the same at every speed)."""
    rng = np.random.default_rng([seed, index])
    if narrow is None:
        narrow = bool(rng.random() < 0.25)
    name = f"church_{seed}_{index:02d}"
    church = generate_church(rng, name, narrow=narrow)
    out = folder / name
    (out / "missions").mkdir(parents=True, exist_ok=True)
    (out / "scene.xml").write_text(church.xml)
    mission = out / "missions" / "tour.toml"
    mission.write_text(generate_mission(church, rng, "../scene.xml", cruise_m_s))
    return mission


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--churches", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for index in range(args.churches):
        print(write_church(args.out, args.seed, index))


if __name__ == "__main__":
    main()
