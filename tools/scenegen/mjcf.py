"""Small MJCF writer shared by the scene generators (ElementTree, the scene convention's marks)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from .mesh import Mesh, write_obj

# Visual tessellation of flat walls and floor: planes of at most 2 m with this grid, m.
PLANE_TILE_M = 2.0
PLANE_GRID_M = 0.1


def fmt(values) -> str:
    """Space-separated numbers, 6 decimals (1 µm, 1 µrad), trailing zeros trimmed."""
    out = []
    for value in np.atleast_1d(np.asarray(values, dtype=float)):
        text = f"{value:.6f}".rstrip("0").rstrip(".")
        out.append("0" if text in ("-0", "") else text)
    return " ".join(out)


class SceneWriter:
    """Builds one scene MJCF: header, defaults, materials, meshes, bodies; then writes it."""

    def __init__(self, name: str, folder: Path, interior_min, interior_max, extent_m: float):
        self.name, self.folder = name, folder
        self.root = ET.Element("mujoco", model=name)
        ET.SubElement(
            self.root, "compiler", angle="radian", meshdir="meshes", texturedir="textures"
        )
        ET.SubElement(self.root, "option", timestep="0.002")
        ET.SubElement(self.root, "statistic", extent=fmt(extent_m), center="0 0 2")
        visual = ET.SubElement(self.root, "visual")
        ET.SubElement(
            visual, "headlight", active="0", ambient="0 0 0", diffuse="0 0 0", specular="0 0 0"
        )
        ET.SubElement(visual, "quality", shadowsize="2048")
        ET.SubElement(visual, "global", offwidth="1280", offheight="960")
        ET.SubElement(visual, "map", znear="0.002", zfar="60")
        custom = ET.SubElement(self.root, "custom")
        ET.SubElement(
            custom,
            "numeric",
            name="lightcrew_interior",
            data=fmt(np.concatenate([interior_min, interior_max])),
        )
        default = ET.SubElement(self.root, "default")
        visual_class = ET.SubElement(default, "default", {"class": "visual"})
        ET.SubElement(visual_class, "geom", group="2", contype="0", conaffinity="0", mass="0")
        collision_class = ET.SubElement(default, "default", {"class": "collision"})
        ET.SubElement(collision_class, "geom", group="3", rgba="0.9 0.2 0.2 0.3", mass="0")
        self.asset = ET.SubElement(self.root, "asset")
        self.worldbody = ET.SubElement(self.root, "worldbody")
        self.mesh_files: dict[str, Mesh] = {}
        self.texture_files: dict[str, np.ndarray] = {}
        ET.SubElement(
            self.worldbody,
            "light",
            name="ambient",
            directional="true",
            pos="0 0 30",
            dir="0 0 -1",
            diffuse="0 0 0",
            specular="0 0 0",
            ambient="0.06 0.06 0.06",
            castshadow="false",
        )

    def material(
        self, name: str, rgba, specular: float = 0.1, shininess: float = 0.2, texture: str = ""
    ) -> None:
        attrs = {"name": name, "rgba": fmt(rgba), "specular": fmt(specular)}
        attrs["shininess"] = fmt(shininess)
        if texture:
            attrs["texture"] = texture
        ET.SubElement(self.asset, "material", attrs)

    def texture(self, name: str, image: np.ndarray) -> str:
        """Register a 2D texture (uint8 RGB, row 0 at the top), written to textures/<name>.png."""
        self.texture_files[name] = image
        ET.SubElement(self.asset, "texture", name=name, type="2d", file=f"{name}.png")
        return name

    def mesh(self, name: str, mesh: Mesh) -> str:
        """Register a mesh asset (written to meshes/<name>.obj); returns its name."""
        self.mesh_files[name] = mesh
        ET.SubElement(self.asset, "mesh", name=name, file=f"{name}.obj", inertia="shell")
        return name

    def body(self, name: str, parent: ET.Element | None = None, pos=(0, 0, 0)) -> ET.Element:
        return ET.SubElement(
            self.worldbody if parent is None else parent, "body", name=name, pos=fmt(pos)
        )

    @staticmethod
    def geom(parent: ET.Element, cls: str, **attrs) -> ET.Element:
        """A geom of class ``visual`` or ``collision``; numeric attributes are formatted."""
        text = {k: (v if isinstance(v, str) else fmt(v)) for k, v in attrs.items()}
        return ET.SubElement(parent, "geom", {"class": cls, **text})

    @staticmethod
    def site(parent: ET.Element, name: str, pos, zaxis) -> ET.Element:
        return ET.SubElement(
            parent, "site", name=name, pos=fmt(pos), zaxis=fmt(zaxis), size="0.03", group="4"
        )

    def tiled_plane(
        self, parent: ET.Element, centre, u_axis, v_axis, width_m, height_m, material: str
    ) -> None:
        """Visual planes of <= PLANE_TILE_M covering a rectangle; the normal is u x v."""
        centre, u_axis, v_axis = (np.asarray(a, dtype=float) for a in (centre, u_axis, v_axis))
        nu = int(np.ceil(width_m / PLANE_TILE_M - 1e-9))
        nv = int(np.ceil(height_m / PLANE_TILE_M - 1e-9))
        du, dv = width_m / nu, height_m / nv
        for i in range(nu):
            for j in range(nv):
                c = centre + ((i + 0.5) * du - width_m / 2) * u_axis
                c = c + ((j + 0.5) * dv - height_m / 2) * v_axis
                self.geom(
                    parent,
                    "visual",
                    type="plane",
                    size=(du / 2, dv / 2, PLANE_GRID_M),
                    pos=c,
                    xyaxes=np.concatenate([u_axis, v_axis]),
                    material=material,
                    castshadow="false",
                )

    def write(self) -> Path:
        """Write scene.xml and the meshes; returns the scene path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        mesh_dir = self.folder / "meshes"
        if mesh_dir.is_dir():
            for old in mesh_dir.glob("*.obj"):
                old.unlink()
        for name, mesh in self.mesh_files.items():
            write_obj(mesh, mesh_dir / f"{name}.obj")
        texture_dir = self.folder / "textures"
        if texture_dir.is_dir():
            for old in texture_dir.glob("*.png"):
                old.unlink()
        for name, image in self.texture_files.items():
            texture_dir.mkdir(parents=True, exist_ok=True)
            iio.imwrite(texture_dir / f"{name}.png", image)
        tree = ET.ElementTree(self.root)
        ET.indent(tree, space="  ")
        path = self.folder / "scene.xml"
        comment = (
            f"<!-- {self.name}: generated by tools/generate_scenes.py; edit the generator, "
            "not this file. Convention: docs/scene_convention.md -->\n"
        )
        path.write_text(comment + ET.tostring(self.root, encoding="unicode") + "\n")
        return path


def wall(
    writer: SceneWriter,
    name: str,
    inner_centre,
    normal,
    width_m: float,
    height_m: float,
    thickness_m: float,
    material: str,
    visible_spans: list[tuple[float, float]] | None = None,
    extend_m: float | None = None,
) -> ET.Element:
    """A vertical wall body: a collision box behind the inner face, visual tiles on the face.

    ``inner_centre`` is the centre of the inner face (m), ``normal`` the horizontal unit
    normal pointing into the room. ``visible_spans``: (offset, width) pieces of the face along
    the wall to tile (default: all of it), to leave out parts hidden behind other walls.
    ``extend_m``: how far the collision box reaches past each end of the face (default: the
    thickness, closing the corners).
    """
    n = np.asarray(normal, dtype=float)
    up = np.array([0.0, 0.0, 1.0])
    u = np.cross(up, n)
    body = writer.body(f"wall_{name}")
    centre = np.asarray(inner_centre, dtype=float)
    writer.geom(
        body,
        "collision",
        name=f"wall_{name}_box",
        type="box",
        pos=centre - n * thickness_m / 2,
        size=(
            width_m / 2 + (thickness_m if extend_m is None else extend_m),
            thickness_m / 2,
            height_m / 2,
        ),
        xyaxes=np.concatenate([u, n]),
    )
    for offset, width in visible_spans or [(0.0, width_m)]:
        writer.tiled_plane(body, centre + offset * u, u, up, width, height_m, material)
    return body
