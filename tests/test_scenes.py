"""Bundled scenes: the convention, the paper's counts, tessellation, stability, ground truth."""

from __future__ import annotations

import lightcrew  # noqa: F401  (selects MUJOCO_GL=egl before mujoco is first imported)

# isort: split
import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.errors import InputError, SceneError
from lightcrew.paths import scenes_dir
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.scene import load_scene, resolve_scene_path

REPO = Path(__file__).resolve().parent.parent
BUNDLED = sorted(p.parent.name for p in scenes_dir().glob("*/scene.xml"))
MESH_BUDGET_BYTES = 25e6


def test_the_three_scenes_are_bundled():
    assert {"saint_nicholas", "sternberk", "mosaic_wall"} <= set(BUNDLED)


def test_saint_nicholas_has_the_papers_six_oois_and_fourteen_obstacles():
    info, model = load_scene("saint_nicholas")
    assert len(info.oois) == 6
    assert info.obstacle_count == 14
    assert len(info.walls) == 4
    assert {o.name for o in info.oois} == {
        "altar_painting", "organ_loft", "pulpit", "christ_statue",
        "side_altar_north", "side_altar_south",
    }  # fmt: skip
    # About 30 m x 20 m of floor and a vault of at least 15 m.
    size = info.interior_max_m - info.interior_min_m
    assert 28 <= size[0] <= 32 and 18 <= size[1] <= 22
    vault = model.geom("vault")
    assert model.geom_pos[vault.id][2] - model.geom_size[vault.id][2] >= 15.0
    assert info.interior_max_m[2] >= 14.0


@pytest.mark.parametrize("scene", BUNDLED)
def test_scene_follows_the_convention_and_lighting_rules(scene):
    info, model = load_scene(scene)
    assert info.path == resolve_scene_path(scene)
    assert not model.vis.headlight.active
    assert model.nlight == 1 and np.all(model.light_diffuse[0] == 0)
    assert model.vis.quality.shadowsize == 2048
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 960
    for ooi in info.oois:
        assert np.linalg.norm(ooi.normal) == pytest.approx(1.0)
        # The camera films from the normal's side: the point 2 m out is free space.
        ahead = ooi.target_m + 2.0 * ooi.normal
        assert info.contains(ahead), f"{ooi.name}: 2 m in front of the target leaves the interior"
    obstacle_map = ObstacleMap.from_model(model)
    free = obstacle_map.signed_distance(np.array([o.target_m + 2.0 * o.normal for o in info.oois]))
    assert np.all(free > 0.3), dict(zip([o.name for o in info.oois], free, strict=True))
    for geom_id in range(model.ngeom):
        if model.geom_group[geom_id] == 2:
            assert model.geom_contype[geom_id] == 0 and model.geom_conaffinity[geom_id] == 0


@pytest.mark.parametrize("scene", BUNDLED)
def test_walls_floor_and_oois_are_tessellated_for_per_vertex_lighting(scene):
    info, model = load_scene(scene)
    planes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    visual_planes = [g for g in planes if model.geom_group[g] == 2]
    assert visual_planes, "walls and floor are drawn as tiled visual planes"
    for g in visual_planes:
        half_w, half_h, grid = model.geom_size[g]
        assert max(half_w, half_h) <= 1.0 + 1e-9 and 0 < grid <= 0.25
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for ooi in info.oois:
        body_id = model.body(ooi.body).id
        visual = [
            g for g in range(model.ngeom)
            if model.geom_bodyid[g] == body_id and model.geom_group[g] == 2
        ]  # fmt: skip
        meshes = [g for g in visual if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
        boxes = [g for g in visual if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
        tiles = [g for g in boxes if model.geom_size[g].max() <= 0.0125]
        # Detail is dense meshes, or real tile geometry (one box per ~20 mm tile).
        assert meshes or len(tiles) >= 100, f"{ooi.body} has no detail"
        if not meshes:
            continue
        spacing, gap = {}, {}
        for g in meshes:
            assert model.geom_matid[g] >= 0, "every OoI mesh has a material"
            spacing[g] = float(np.median(_mesh_edge_lengths(model, int(model.geom_dataid[g]))))
            gap[g] = float(
                np.linalg.norm(_mesh_world_vertices(model, data, g) - ooi.target_m, axis=1).min()
            )
        filmed = min(gap, key=gap.get)
        # The filmed (lit) surface: vertex spacing 2-5 cm; the rest of the object <= 10 cm.
        assert gap[filmed] < 0.1, (ooi.name, gap[filmed])
        assert spacing[filmed] <= 0.05 + 1e-4, (ooi.name, spacing[filmed])
        assert max(spacing.values()) <= 0.1 + 1e-4, (ooi.name, spacing)


def _mesh_world_vertices(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    mesh = int(model.geom_dataid[geom])
    adr, num = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    local = model.mesh_vert[adr : adr + num]
    return local @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]


def _mesh_edge_lengths(model: mujoco.MjModel, mesh_id: int) -> np.ndarray:
    adr, num = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
    vertices = model.mesh_vert[adr : adr + num]
    fadr, fnum = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
    tri = vertices[model.mesh_face[fadr : fadr + fnum]]
    return np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).ravel()


def test_committed_meshes_fit_the_size_budget():
    files = [*scenes_dir().glob("*/meshes/*"), *scenes_dir().glob("*/textures/*")]
    total = sum(p.stat().st_size for p in files)
    assert 1e6 < total <= MESH_BUDGET_BYTES


@pytest.mark.parametrize("scene", BUNDLED)
def test_stability_lint_hovering_drones_one_second_no_warnings(scene):
    info, scene_model = load_scene(scene)
    starts = _free_start_points(info, ObstacleMap.from_model(scene_model), count=3)
    uavs = [UavSpec("leader", "camera", tuple(starts[0]))] + [
        UavSpec(f"light{k}", "light", tuple(p)) for k, p in enumerate(starts[1:])
    ]
    fleet = Fleet.build(uavs, scene=info.path)
    data = mujoco.MjData(fleet.model)
    fleet.reset(data, airborne=True)
    mujoco.mj_step(fleet.model, data, round(1.0 / fleet.model.opt.timestep))
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))
    for u, start in zip(fleet.uavs, starts, strict=True):
        drift = np.linalg.norm(data.xpos[u.body_id] - start)
        assert drift < 1.0, f"{u.name} drifted {drift:.2f} m in 1 s of open-loop hover"


def _free_start_points(info, obstacle_map: ObstacleMap, count: int) -> np.ndarray:
    """Points of a 0.5 m grid at 2 m height, >= 0.8 m from every obstacle, nearest the centre."""
    low, high = info.interior_min_m, info.interior_max_m
    xs, ys = np.arange(low[0], high[0], 0.5), np.arange(low[1], high[1], 0.5)
    grid = np.array([[x, y, 2.0] for x in xs for y in ys])
    grid = grid[obstacle_map.signed_distance(grid) > 0.8]
    centre = (low + high) / 2
    grid = grid[np.argsort(np.linalg.norm(grid[:, :2] - centre[:2], axis=1), kind="stable")]
    chosen = [grid[0]]
    for p in grid[1:]:
        if all(np.linalg.norm(p - q) >= 1.2 for q in chosen):
            chosen.append(p)
        if len(chosen) == count:
            break
    assert len(chosen) == count
    return np.array(chosen)


@pytest.mark.slow
def test_generator_reproduces_the_committed_scenes(tmp_path):
    """The committed files are what tools/generate_scenes.py makes (deterministic, up to date)."""
    script = (
        "import sys; from pathlib import Path; sys.path.insert(0, 'tools');"
        "from generate_scenes import BUILDERS;"
        f"[BUILDERS[n](Path({str(tmp_path)!r}) / n) for n in BUILDERS]"
    )
    subprocess.run([sys.executable, "-c", script], cwd=REPO, check=True)
    for scene in ("saint_nicholas", "sternberk", "mosaic_wall"):
        generated = sorted(p.relative_to(tmp_path / scene) for p in (tmp_path / scene).rglob("*.*"))
        committed = sorted(
            p.relative_to(scenes_dir() / scene)
            for p in (scenes_dir() / scene).rglob("*.*")
            if "missions" not in p.parts and p.suffix != ".md"
        )
        assert generated == committed, scene
        for rel in generated:
            assert (tmp_path / scene / rel).read_bytes() == (
                scenes_dir() / scene / rel
            ).read_bytes(), rel


def test_mosaic_ground_truth_matches_the_model():
    info, model = load_scene("mosaic_wall")
    truth = json.loads((info.path.parent / "ground_truth.json").read_text())
    mosaic = truth["mosaic"]
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = model.body("ooi_mosaic").id
    tile_size = [mosaic["tile_size_m"], mosaic["tile_thickness_m"], mosaic["tile_size_m"]]
    tiles = [
        g for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and model.geom_group[g] == 2
        and np.allclose(2 * model.geom_size[g], tile_size)
    ]  # fmt: skip
    assert len(tiles) == mosaic["columns"] * mosaic["rows"]
    centres = data.geom_xpos[tiles]
    kinds = [d["kind"] for d in mosaic["defects"]]
    assert kinds.count("protrude") == 12 and kinds.count("tilt") == 12
    wall_y = truth["wall_plane_y_m"]
    nominal_y = wall_y - mosaic["tile_thickness_m"] / 2
    origin = np.array(mosaic["origin_m"])
    pitch = mosaic["tile_pitch_m"]
    for defect in mosaic["defects"]:
        offset = np.array([defect["column"] + 0.5, 0.0, defect["row"] + 0.5]) * pitch
        expected = origin + offset
        k = int(np.argmin(np.linalg.norm(centres[:, [0, 2]] - expected[[0, 2]], axis=1)))
        np.testing.assert_allclose(centres[k], defect["centre_m"], atol=1e-6)
        normal = data.geom_xmat[tiles[k]].reshape(3, 3)[:, 1]
        if defect["kind"] == "protrude":
            assert 1.0 <= defect["protrusion_mm"] <= 3.0
            assert (nominal_y - centres[k][1]) * 1e3 == pytest.approx(
                defect["protrusion_mm"], abs=1e-3
            )
        else:
            assert 2.0 <= defect["tilt_deg"] <= 5.0
            angle = np.degrees(np.arccos(abs(normal[1])))
            assert angle == pytest.approx(defect["tilt_deg"], abs=1e-3)
    intact = [
        g for g, c in zip(tiles, centres, strict=True)
        if abs(c[1] - nominal_y) < 1e-9 and abs(data.geom_xmat[g][4]) > 1 - 1e-12
    ]  # fmt: skip
    assert len(intact) == len(tiles) - 24
    # The plaster bulge: the mesh's most displaced vertex sits at the documented centre and height.
    bulge = truth["plaster"]["bulge"]
    geom = next(
        g for g in range(model.ngeom)
        if model.geom_bodyid[g] == model.body("ooi_plaster").id
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
    )  # fmt: skip
    mesh = int(model.geom_dataid[geom])
    world = _mesh_world_vertices(model, data, geom)
    panel_y = truth["plaster"]["panel_centre_m"][1]
    displacement = panel_y - world[:, 1]
    top = world[np.argmax(displacement)]
    assert displacement.max() == pytest.approx(bulge["height_m"], rel=0.05)
    assert np.hypot(*(top - bulge["centre_m"])[[0, 2]]) < 0.006
    assert np.median(_mesh_edge_lengths(model, mesh)) <= 0.005 + 1e-6


# --- convention breaks give clear errors --------------------------------------------------------

VALID_SCENE = """
<mujoco model="tiny">
  <visual><headlight active="0"/></visual>
  <custom><numeric name="lightcrew_interior" data="-4 -4 0.3 4 4 3"/></custom>
  <worldbody>
    <light name="ambient" directional="true" diffuse="0 0 0" ambient="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="wall_east"><geom type="box" size="0.5 5 2" pos="5 0 2" group="3"/></body>
    <body name="obstacle_pillar">
      <geom type="cylinder" size="0.3 2" pos="0 0 2" group="3"/>
      <geom type="box" size="1 1 1" group="2" contype="0" conaffinity="0"/>
    </body>
    <body name="ooi_statue" pos="2 2 0">
      <geom type="capsule" size="0.3 0.5" pos="0 0 1" group="3"/>
      <site name="ooi_statue_target" pos="0 -0.3 1.5" zaxis="0 -1 0"/>
    </body>
  </worldbody>
</mujoco>
"""

BROKEN_SCENES = [
    ("no interior", ('<custom><numeric name="lightcrew_interior"', '<custom><numeric name="other"'),
     "custom/numeric[lightcrew_interior]", "add <custom>"),
    ("interior of 5 values", ('data="-4 -4 0.3 4 4 3"', 'data="-4 -4 0.3 4 4"'),
     "custom/numeric[lightcrew_interior]", "needs 6"),
    ("interior min above max", ('data="-4 -4 0.3 4 4 3"', 'data="4 -4 0.3 -4 4 3"'),
     "custom/numeric[lightcrew_interior]", "is not below max"),
    ("no floor", ('name="floor"', 'name="ground"'), "geom[floor]", 'name the floor geom "floor"'),
    ("headlight on", ('<headlight active="0"/>', ""), "visual/headlight", 'active="0"'),
    ("two lights", ('<geom name="floor"', '<light name="extra" pos="0 0 3"/><geom name="floor"'),
     "light", "at most 1"),
    ("wall without collision geom", ('pos="5 0 2" group="3"', 'pos="5 0 2" group="2"'),
     "body[wall_east]", 'group="3"'),
    ("non-convex collision geom", ('type="cylinder" size="0.3 2" pos="0 0 2" group="3"',
                                   'type="plane" size="1 1 1" pos="0 0 2" group="3"'),
     "body[obstacle_pillar]/geom[0]", "not convex"),
    ("OoI without target", ('name="ooi_statue_target"', 'name="statue_target"'),
     "body[ooi_statue]", 'add <site name="ooi_statue_target"'),
    ("duplicate id", ('name="obstacle_pillar"', 'name="obstacle_east"'),
     "body[obstacle_east]", "unique id"),
    ("empty id", ('name="obstacle_pillar"', 'name="obstacle_"'),
     "body[obstacle_]", "obstacle_<id>"),
    ("MJCF that does not compile", ('type="capsule"', 'type="capsul"'), "MJCF", "correct the MJCF"),
]  # fmt: skip


def test_the_valid_tiny_scene_loads(tmp_path):
    path = tmp_path / "scene.xml"
    path.write_text(VALID_SCENE)
    info, _ = load_scene(path)
    assert info.walls == ("wall_east",) and info.obstacles == ("obstacle_pillar",)
    statue = info.ooi("statue")
    np.testing.assert_allclose(statue.target_m, [2, 1.7, 1.5])
    np.testing.assert_allclose(statue.normal, [0, -1, 0], atol=1e-12)
    assert info.ooi("ooi_statue") is statue
    np.testing.assert_array_equal(
        info.contains(np.array([[0, 0, 1], [0, 0, 0.1], [4.5, 0, 1]])), [True, False, False]
    )
    assert load_scene(tmp_path)[0].path == path.resolve()  # a folder holding scene.xml


@pytest.mark.parametrize(
    ("case", "edit", "field", "fix"), BROKEN_SCENES, ids=[c[0] for c in BROKEN_SCENES]
)
def test_convention_break_names_file_field_and_fix(tmp_path, case, edit, field, fix):
    old, new = edit
    assert old in VALID_SCENE, case
    path = tmp_path / "scene.xml"
    path.write_text(VALID_SCENE.replace(old, new, 1))
    with pytest.raises(SceneError) as raised:
        load_scene(path)
    error = raised.value
    assert error.file == str(path.resolve())
    assert error.field == field
    assert fix in str(error), str(error)


def test_target_site_outside_its_ooi_body_is_refused(tmp_path):
    moved = VALID_SCENE.replace(
        '<site name="ooi_statue_target" pos="0 -0.3 1.5" zaxis="0 -1 0"/>', ""
    )
    moved = moved.replace(
        '<geom name="floor"', '<site name="ooi_statue_target"/><geom name="floor"'
    )
    path = tmp_path / "scene.xml"
    path.write_text(moved)
    with pytest.raises(SceneError, match=r"site\[ooi_statue_target\].*move the site into body"):
        load_scene(path)


def test_unknown_scene_and_unknown_ooi_name_the_fix(tmp_path):
    with pytest.raises(SceneError, match="saint_nicholas"):
        load_scene("no_such_church")
    info, _ = load_scene("saint_nicholas")
    with pytest.raises(InputError, match=r"use one of: .*pulpit") as raised:
        info.ooi("font")
    assert raised.value.file == str(info.path)


@pytest.mark.render
def test_a_spotlight_lights_every_saint_nicholas_ooi_per_vertex():
    """A narrow spot (15 deg) aimed at each OoI visibly brightens it: meshes dense enough."""
    info, _ = load_scene("saint_nicholas")
    spec = mujoco.MjSpec.from_file(str(info.path))
    spot = spec.worldbody.add_light(
        name="test_spot", type=mujoco.mjtLightType.mjLIGHT_SPOT, cutoff=15.0, exponent=10.0,
        diffuse=[0.8, 0.8, 0.8], castshadow=False,
    )  # fmt: skip
    del spot
    model = spec.compile()
    data = mujoco.MjData(model)
    light = model.light("test_spot").id
    renderer = mujoco.Renderer(model, 240, 320)
    camera = mujoco.MjvCamera()
    for ooi in info.oois:
        model.light_pos[light] = ooi.target_m + 3.0 * ooi.normal
        model.light_dir[light] = -ooi.normal
        mujoco.mj_forward(model, data)
        camera.lookat[:] = ooi.target_m
        camera.distance = 4.0
        camera.azimuth = np.degrees(np.arctan2(-ooi.normal[1], -ooi.normal[0]))
        camera.elevation = -5.0
        frames = []
        for active in (0, 1):
            model.light_active[light] = active
            renderer.update_scene(data, camera)
            frames.append(renderer.render().astype(int).sum(axis=2))
        brighter = (frames[1] - frames[0]) > 30
        # The lit patch is ~0.8 m across at 3 m: many pixels, centred on the target.
        assert brighter.mean() > 0.02, (ooi.name, brighter.mean())
        assert brighter[100:140, 140:180].mean() > 0.5, ooi.name
    renderer.close()


@pytest.mark.parametrize("scene", BUNDLED)
def test_wall_tiles_face_into_the_building(scene):
    """Planes are one-sided and lit by their normal: each wall tile's +z points away from walls."""
    info, model = load_scene(scene)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    obstacle_map = ObstacleMap.from_model(model)
    walls = [o for o in obstacle_map.obstacles if o.body.startswith("wall_")]
    wall_map = ObstacleMap.from_obstacles(walls)
    wall_ids = {model.body(w).id for w in info.walls}
    tiles = [
        g for g in range(model.ngeom)
        if model.geom_bodyid[g] in wall_ids and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    ]  # fmt: skip
    assert len(tiles) >= 4 * len(info.walls) // 2
    centres = data.geom_xpos[tiles]
    normals = data.geom_xmat[tiles].reshape(-1, 3, 3)[:, :, 2]
    assert np.all(wall_map.signed_distance(centres + 0.2 * normals) > 0.1)
    assert np.all(wall_map.signed_distance(centres - 0.2 * normals) < -0.1)
    floor = model.geom("floor").id
    assert data.geom_xpos[floor][2] == pytest.approx(0.0)
