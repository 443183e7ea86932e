"""Narrow-passage fixtures (issue 22, item 4): small chapels, each with one tight place to pass.

Each fixture is a scene that follows docs/scene_convention.md (``scene.xml``) and one short
mission per cruise speed (``missions/<name>_v<speed>.toml``, e.g. ``gate_1_2_v0_6.toml``) in
the documented format (docs/missions.md): the leader starts in the west half, flies east
through the passage on a few waypoints and films the altarpiece on the east wall with
``three_point`` key + fill lights, which must pass the same place. About 28 s of simulated time.

| fixture | the tight place | limits |
|---|---|---|
| ``gate_1_2`` | a 0.05 m grille across the chapel, floor to vault, a 1.2 m gate | r_a 0.50 m |
| ``gate_1_6`` | a 0.10 m grille with a 1.6 m gate (the chapel of issue 22) | r_a 0.60 m |
| ``gate_2_0`` | a 0.08 m grille with a 2.0 m gate | r_a 0.85 m |
| ``corridor_2_0`` | a 2 m wide, 1.5 m long corridor between two pilasters | r_a 0.85 m |
| ``low_lamp`` | a lamp hanging 0.15 m above the path, its chain to the vault | defaults |

Why the margins: the crew keeps ``r_a_m`` between every body origin and every obstacle, so an
opening W wide leaves W − 2·r_a for origins; each gate mission sets r_a so that 0.1 m or more of
that remains on each side (``lightcrew validate`` warns, naming the margin, where it does not:
at the default r_a 1.0 m no gate here can be passed), ``r_s_m`` = r_a + 0.3 m. The UAVs pass one
after another (an opening under 2·(2·r_a) cannot hold two side by side). The grilles reach the
vault so the crew cannot fly over them.

    python tools/scenegen/narrow_passages.py tests/data/narrow --speeds 0.6,1.5

Deterministic (no randomness): the same arguments give byte-identical files. The committed
copies in ``tests/data/narrow/`` are checked against this generator by
``tests/test_narrow_passages.py``; ``benchmarks/narrow_passages.py`` flies them.
"""

from __future__ import annotations

import argparse
import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

HALF_LENGTH_M = 6.0
"""The chapel is 12 m long (x) ..."""
HALF_WIDTH_M = 3.0
"""... 6 m wide (y) ..."""
HEIGHT_M = 4.5
"""... and 4.5 m to the vault (z)."""
WALL_M = 0.3
CRUISE_Z_M = 1.6
"""Height of the path through the passage, m."""
START_HOVER_S = 2.0
"""The leader hovers at its start this long before the path moves, s."""
DURATION_S = 28.0
"""Path plus hold, s (at least 4 s of hold at the fastest speed)."""
TARGET_M = (HALF_LENGTH_M - 0.1, 0.0, 2.0)
"""The altarpiece's target point on the east wall, facing west."""


@dataclass(frozen=True)
class Fixture:
    """One narrow passage: its name, what it is, and the mission's margins (m)."""

    name: str
    title: str
    r_a_m: float | None  # None: the defaults (1.0 / 2.0 m)
    kind: str  # "gate", "corridor", "lamp"
    width_m: float = 0.0  # gate / corridor width
    thickness_m: float = 0.0  # grille thickness, corridor length


NOISE = {
    "kind": "localisation_noise",
    "t_s": 0.0,
    "params": {
        "position_std_m": 0.01,
        "velocity_std_m_s": 0.02,
        "position_drift_m_sqrt_s": 0.002,
        "neighbour_std_m": 0.03,
    },
}
"""The Monte Carlo's localisation noise (scenes/batches/monte_carlo.toml) as a fault table:
what the fixtures are flown under (benchmarks/narrow_passages.py, tests)."""

FIXTURES = (
    Fixture("gate_1_2", "a 0.05 m grille with a 1.2 m gate", 0.50, "gate", 1.2, 0.05),
    Fixture("gate_1_6", "a 0.10 m grille with a 1.6 m gate", 0.60, "gate", 1.6, 0.10),
    Fixture("gate_2_0", "a 0.08 m grille with a 2.0 m gate", 0.85, "gate", 2.0, 0.08),
    Fixture("corridor_2_0", "a 2 m corridor between pilasters", 0.85, "corridor", 2.0, 1.5),
    Fixture("low_lamp", "a low lamp over the path", None, "lamp"),
)
"""Every fixture, in the order the benchmark reports them."""


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


class _Scene:
    def __init__(self, name: str) -> None:
        self.root = ET.Element("mujoco", model=name)
        ET.SubElement(self.root, "compiler", angle="radian")
        ET.SubElement(self.root, "option", timestep="0.002")
        ET.SubElement(self.root, "statistic", extent="12", center="0 0 2")
        visual = ET.SubElement(self.root, "visual")
        ET.SubElement(visual, "headlight", active="0")
        ET.SubElement(visual, "quality", shadowsize="2048")
        ET.SubElement(visual, "global", offwidth="1280", offheight="960")
        custom = ET.SubElement(self.root, "custom")
        lo = (-HALF_LENGTH_M + 0.4, -HALF_WIDTH_M + 0.4, 0.4)
        hi = (HALF_LENGTH_M - 0.4, HALF_WIDTH_M - 0.4, HEIGHT_M - 0.3)
        ET.SubElement(custom, "numeric", name="lightcrew_interior", data=_fmt(lo + hi))
        default = ET.SubElement(self.root, "default")
        vis = ET.SubElement(default, "default", {"class": "visual"})
        ET.SubElement(vis, "geom", group="2", contype="0", conaffinity="0", mass="0")
        col = ET.SubElement(default, "default", {"class": "collision"})
        ET.SubElement(col, "geom", group="3", rgba="0.9 0.2 0.2 0.3", mass="0")
        asset = ET.SubElement(self.root, "asset")
        for mat, rgba in (
            ("stone", "0.62 0.6 0.56 1"),
            ("plaster", "0.86 0.83 0.76 1"),
            ("iron", "0.12 0.12 0.12 1"),
            ("gilt", "0.8 0.66 0.3 1"),
        ):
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
            ambient="0.1 0.1 0.1",
            castshadow="false",
        )
        ET.SubElement(
            self.world,
            "geom",
            name="floor",
            type="plane",
            size=_fmt((HALF_LENGTH_M, HALF_WIDTH_M, 0.1)),
            material="stone",
        )
        ET.SubElement(
            self.world,
            "geom",
            name="vault",
            type="box",
            pos=_fmt((0, 0, HEIGHT_M + 0.1)),
            size=_fmt((HALF_LENGTH_M + WALL_M, HALF_WIDTH_M + WALL_M, 0.1)),
            material="plaster",
            contype="0",
            conaffinity="0",
            group="2",
        )

    def body(self, name: str) -> ET.Element:
        return ET.SubElement(self.world, "body", name=name)

    def shape(self, body: ET.Element, material: str, **attrs) -> None:
        """The same primitive as visual (group 2) and collision (group 3) geom."""
        text = {k: v if isinstance(v, str) else _fmt(v) for k, v in attrs.items()}
        ET.SubElement(body, "geom", {"class": "visual", "material": material, **text})
        ET.SubElement(body, "geom", {"class": "collision", **text})

    def box(self, name: str, lo, hi, material: str) -> None:
        centre = [(a + b) / 2 for a, b in zip(lo, hi, strict=True)]
        half = [(b - a) / 2 for a, b in zip(lo, hi, strict=True)]
        self.shape(self.body(name), material, type="box", pos=centre, size=half)

    def text(self) -> str:
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="unicode") + "\n"


def scene_xml(fixture: Fixture) -> str:
    """The fixture's scene (module doc) as MJCF text."""
    s = _Scene(f"narrow_{fixture.name}")
    L, W, H, t = HALF_LENGTH_M, HALF_WIDTH_M, HEIGHT_M, WALL_M
    s.box("wall_east", (L, -W, 0), (L + t, W, H), "plaster")
    s.box("wall_west", (-L - t, -W, 0), (-L, W, H), "plaster")
    s.box("wall_north", (-L, W, 0), (L, W + t, H), "plaster")
    s.box("wall_south", (-L, -W - t, 0), (L, -W, H), "plaster")
    if fixture.kind == "gate":  # two grille panels, floor to vault, the gate between them
        half_t, half_gate = fixture.thickness_m / 2, fixture.width_m / 2
        s.box("obstacle_grille_south", (-half_t, -W, 0), (half_t, -half_gate, H), "iron")
        s.box("obstacle_grille_north", (-half_t, half_gate, 0), (half_t, W, H), "iron")
    elif fixture.kind == "corridor":
        half_l, half_w = fixture.thickness_m / 2, fixture.width_m / 2
        s.box("obstacle_pilaster_south", (-half_l, -W, 0), (half_l, -half_w, H), "stone")
        s.box("obstacle_pilaster_north", (-half_l, half_w, 0), (half_l, W, H), "stone")
    elif fixture.kind == "lamp":  # a lamp whose bottom hangs 0.15 m above the path
        radius, z = 0.25, CRUISE_Z_M + 0.15 + 0.25
        body = s.body("obstacle_lamp")
        s.shape(body, "gilt", type="sphere", pos=(0.0, 0.0, z), size=(radius,))
        s.shape(body, "iron", type="capsule", fromto=(0, 0, z + radius, 0, 0, H), size=(0.02,))
    else:
        raise ValueError(f"unknown fixture kind {fixture.kind!r}")
    body = s.body("ooi_altarpiece")
    s.shape(body, "gilt", type="box", pos=(L - 0.05, 0.0, 2.0), size=(0.05, 1.0, 1.2))
    ET.SubElement(
        body,
        "site",
        name="ooi_altarpiece_target",
        pos=_fmt(TARGET_M),
        zaxis="-1 0 0",
        size="0.03",
        group="4",
    )
    return s.text()


WAYPOINTS_M = ((-3.5, 0.0, CRUISE_Z_M), (-1.0, 0.0, CRUISE_Z_M), (1.0, 0.0, CRUISE_Z_M))
"""The path: start, before the passage, beyond it; then the viewpoint (``VIEW_M``)."""
VIEW_M = (3.0, 0.0, 1.7)


def speed_tag(speed_m_s: float) -> str:
    """``0.6`` -> ``v0_6``: the mission file's stem for a cruise speed."""
    return "v" + f"{speed_m_s:g}".replace(".", "_")


def mission_toml(fixture: Fixture, speed_m_s: float) -> str:
    """The fixture's mission at cruise speed ``speed_m_s`` (legs timed at it, v_max = it)."""
    if not 0.1 <= speed_m_s <= 3.0:
        raise ValueError(f"speed_m_s must be in [0.1, 3] m/s, got {speed_m_s}")
    points = [*WAYPOINTS_M, VIEW_M]
    times = [0.0, START_HOVER_S]
    for a, b in itertools.pairwise(points):
        # Each leg at (just under) the cruise speed: times rounded up to 0.1 s.
        times.append(times[-1] + math.ceil(math.dist(a, b) / speed_m_s * 10.0) / 10.0)
    positions = [points[0], *points]
    hold = max(DURATION_S - times[-1], 4.0)
    lines = [
        f"# Generated by tools/scenegen/narrow_passages.py: {fixture.title}, crossed at",
        f"# {speed_m_s:g} m/s (v_max_m_s = the cruise speed). Regenerate, do not edit.",
        "",
        "[mission]",
        f'name = "narrow {fixture.name} at {speed_m_s:g} m/s"',
        'scene = "../scene.xml"',
        "seed = 0",
        f"hold_s = {hold:.1f}",
        "",
        "[formation]",
        'followers = ["key", "fill"]',
        "",
        "[limits]",
        f"v_max_m_s = {speed_m_s:g}",
    ]
    if fixture.r_a_m is not None:
        lines += [
            f"r_a_m = {fixture.r_a_m:g}   # the opening leaves W - 2 r_a >= 0.2 m for body origins",
            f"r_s_m = {fixture.r_a_m + 0.3:g}",
        ]
    lines.append("")
    for t_s, p in zip(times, positions, strict=True):
        lines += [
            "[[path]]",
            f"t_s = {t_s:.1f}",
            f"position_m = [{_fmt(p).replace(' ', ', ')}]",
            "",
        ]
    lines += [
        "[[segment]]",
        "t_start_s = 0.0",
        f"t_end_s = {times[-1]:.1f}",
        'ooi = "altarpiece"',
        'technique = "three_point"',
        "target_lux = 250.0",
        "key_fill_ratio = 1.0   # both lights at the same distance, inside the chapel",
        "light_distance_min_m = 1.5",
        "light_distance_max_m = 2.6",
        f"settle_s = {min(times[-1] / 2, times[-1] - START_HOVER_S):.1f}",
        "",
    ]
    return "\n".join(lines)


def write_fixture(folder: Path, fixture: Fixture, speeds_m_s=(0.6, 1.5)) -> list[Path]:
    """Write ``folder/<name>/scene.xml`` and one mission per speed; returns the missions."""
    out = Path(folder) / fixture.name
    (out / "missions").mkdir(parents=True, exist_ok=True)
    (out / "scene.xml").write_text(scene_xml(fixture))
    missions = []
    for speed in speeds_m_s:
        mission = out / "missions" / f"{fixture.name}_{speed_tag(speed)}.toml"
        mission.write_text(mission_toml(fixture, speed))
        missions.append(mission)
    return missions


def write_all(folder: Path, speeds_m_s=(0.6, 1.5)) -> dict[str, list[Path]]:
    """Every fixture into ``folder``: {fixture name: its mission paths, in speed order}."""
    return {f.name: write_fixture(folder, f, speeds_m_s) for f in FIXTURES}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--speeds", default="0.6,1.5", help="cruise speeds, m/s, comma-separated")
    args = parser.parse_args()
    speeds = tuple(float(s) for s in args.speeds.split(","))
    for name, missions in write_all(args.out, speeds).items():
        print(name, *missions)


if __name__ == "__main__":
    main()
