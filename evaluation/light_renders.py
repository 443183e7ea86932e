"""Offscreen render passes for scoring the light at one camera pose.

A :class:`ScoringScene` is the scene MJCF plus, added with MjSpec (as the fly-along does):
``max_lights`` spotlights, one stand-in hull (mocap body) per light UAV so that drones can be seen
and can cast shadows, one camera, and an "albedo" light. For a camera pose, a set of
:class:`~lightcrew.evaluation.photometric_model.Spotlight` and optional drone poses,
:meth:`ScoringScene.render_passes` draws

* ``full``: every spotlight and the scene's own lights, drones casting shadows;
* ``full_without_drone_shadows``: the same with the stand-in hulls casting no shadow;
* ``light_alone[k]``: spotlight ``k`` alone (``model.light_active``), nothing else (and its
  linear levels, re-rendered brighter when the light is dim: 8 bits would quantise a dim fill);
* ``albedo``: one directional light with ambient 1 and no diffuse: pixel/255 = surface albedo;
* ``geom_ids``: the segmentation render's geom id per pixel (-1 for background or non-geoms).

Photometry as the airframe's spotlight: ``diffuse = intensity_cd / full_scale_lux``,
``attenuation = 0 0 1`` (inverse square), no specular (the score reads diffuse light). Light
positions are refreshed with ``mj_camlight``: ``mj_kinematics`` alone leaves them stale.
World frame ENU, metres; the camera looks along ``forward`` with the world z axis up.

Renderer (``renderer="classic"|"filament"``, the seam of ``sim/render.py``): every pass comes
out as linear levels ``albedo * E / full_scale_lux`` whichever renderer drew it, so the scores
do not care. The classic renderer's frame is linear already (8 bits, clipped at 1). Filament
draws the light passes (``full``, ``light_alone``) at the camera's exposure as a float read-back
of the red channel (``render_linear``), coloured by the albedo pass's chromaticity (exact for the
white scoring lights on diffuse surfaces: ``level_c = albedo_c * E / full_scale_lux``) plus the
scene lights' ambient term, which Filament does not draw (``ambient * albedo``, unshadowed, as
the classic renderer draws it), diffuse only (the scene spec carries ``DIFFUSE_ONLY_FIELD`` = 0,
which mjrf reads). Albedo and segmentation are geometry, not light: a classic renderer beside
the Filament one draws them, from the same MJCF ``rgba`` read as linear
reflectance by both (``FilamentLook.linear_rgba``; textures are read as sRGB by Filament, so a
textured surface's lux reads ``decode(t) / t`` off in Filament frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lightcrew.evaluation.photometric_model import DEFAULT_EXPOSURE, Exposure, Spotlight
from lightcrew.photometry import diffuse_from_candela
from lightcrew.sim.render import make_measuring_renderer, make_renderer
from lightcrew.sim.render_filament import DIFFUSE_ONLY_FIELD

REEXPOSE_BELOW = 100
"""A light-alone frame whose brightest channel is below this (of 255) is rendered again brighter."""

REEXPOSED_PEAK = 240.0
"""Brightest channel (of 255) a re-exposed light-alone frame is brought to (clear of clipping)."""

HIDDEN_POSITION_M = np.array([0.0, 0.0, -50.0])
"""Where unused stand-in hulls are parked (below the floor, out of every view)."""

DRONE_RGBA = (0.12, 0.12, 0.14, 1.0)

# Stand-in hull of an x500 light UAV (assets/quadrotor/x500_frame.xml collision shapes): a hub
# box and four rotor guards. (type, size, position in the yaw frame), m.
_HULL_GEOMS = (
    (mujoco.mjtGeom.mjGEOM_BOX, (0.1, 0.08, 0.045), (0.0, 0.0, 0.0)),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, (0.14, 0.025, 0.0), (0.174, -0.174, 0.06)),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, (0.14, 0.025, 0.0), (-0.174, 0.174, 0.06)),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, (0.14, 0.025, 0.0), (0.174, 0.174, 0.06)),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, (0.14, 0.025, 0.0), (-0.174, -0.174, 0.06)),
)
LAMP_OFFSET_M = np.array([0.12, 0.0, -0.095])
"""Gimbal pivot of the spotlight from the hull origin, yaw frame (x500_light.xml), m."""
LAMP_FORWARD_M = 0.048
"""The spotlight sits this far ahead of the gimbal pivot along its axis, m."""


@dataclass(frozen=True, eq=False)
class CameraPose:
    """Camera at ``position_m`` (3,) looking along unit ``forward`` (3,), world z up, with a
    vertical field of view ``fovy_deg`` (deg)."""

    position_m: np.ndarray
    forward: np.ndarray
    fovy_deg: float

    def __post_init__(self) -> None:
        forward = np.asarray(self.forward, dtype=float).reshape(3)
        if not np.linalg.norm(forward[:2]) > 1e-6 or not 0 < self.fovy_deg < 180:
            raise ValueError("the camera must not look straight up or down; 0 < fovy_deg < 180")
        object.__setattr__(self, "position_m", np.asarray(self.position_m, float).reshape(3))
        object.__setattr__(self, "forward", forward / np.linalg.norm(forward))

    @staticmethod
    def looking_at(position_m: np.ndarray, target_m: np.ndarray, fovy_deg: float) -> CameraPose:
        position = np.asarray(position_m, dtype=float)
        return CameraPose(position, np.asarray(target_m, dtype=float) - position, fovy_deg)

    @property
    def xmat(self) -> np.ndarray:
        """Camera frame as MuJoCo uses it: columns right, up, backward (3, 3)."""
        right = np.cross(self.forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, self.forward)
        return np.stack([right, up, -self.forward], axis=1)

    def zoomed(self, fovy_deg: float) -> CameraPose:
        """The same pose with another field of view (a detail crop of a high-resolution frame)."""
        return CameraPose(self.position_m, self.forward, fovy_deg)


@dataclass(frozen=True, eq=False)
class DronePose:
    """A light UAV's hull: origin ``position_m`` (3,) world, m, heading ``yaw_rad``."""

    position_m: np.ndarray
    yaw_rad: float = 0.0

    @staticmethod
    def carrying(light: Spotlight) -> DronePose:
        """The hull that carries ``light`` on its gimbal (light ahead of and below the hull)."""
        yaw = math.atan2(light.direction[1], light.direction[0])
        c, s = math.cos(yaw), math.sin(yaw)
        offset = np.array([c * LAMP_OFFSET_M[0], s * LAMP_OFFSET_M[0], LAMP_OFFSET_M[2]])
        return DronePose(light.position_m - LAMP_FORWARD_M * light.direction - offset, yaw)


@dataclass(frozen=True, eq=False)
class RenderPasses:
    """Images of one scoring frame, each (H, W, 3) uint8 except ``geom_ids`` (H, W) int and
    ``light_alone_levels`` (H, W, 3) float: each light alone as linear levels at the camera's
    exposure, re-exposed when dim (:meth:`ScoringScene.render_light_alone_levels`).

    ``lights`` and ``drones`` are what was drawn; ``camera`` the pose used.
    """

    camera: CameraPose
    lights: tuple[Spotlight, ...]
    drones: tuple[DronePose, ...]
    full: np.ndarray
    full_without_drone_shadows: np.ndarray
    light_alone: tuple[np.ndarray, ...]
    albedo: np.ndarray
    geom_ids: np.ndarray
    light_alone_levels: tuple[np.ndarray, ...] = ()


def _quat_from_xmat(xmat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(xmat, dtype=float).reshape(9))
    return quat


class ScoringScene:
    """The scene with scoring lights, stand-in hulls and a camera; renders :class:`RenderPasses`.

    ``max_lights``: spotlights available (the classic renderer draws 8 lights in all, the scene's
    own included). ``shadowsize``: shadow-map texels per side (None keeps the scene's); raking
    light needs fine shadow maps to draw millimetre relief. ``renderer``: ``"classic"`` or
    ``"filament"`` draws the light passes (module doc); RenderBackendError when it cannot start
    (no fallback). Use as a context manager.
    """

    def __init__(
        self,
        scene_path: Path | str,
        width: int = 320,
        height: int = 240,
        max_lights: int = 3,
        exposure: Exposure = DEFAULT_EXPOSURE,
        shadowsize: int | None = None,
        renderer: str = "classic",
    ) -> None:
        spec = mujoco.MjSpec.from_file(str(scene_path))
        spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, width)
        spec.visual.global_.offheight = max(spec.visual.global_.offheight, height)
        if shadowsize is not None:
            spec.visual.quality.shadowsize = shadowsize
        # The headlight would add a hidden frontal fill to every pass (and take a light slot).
        spec.visual.headlight.active = 0
        spec.visual.headlight.ambient = [0.0] * 3
        spec.visual.headlight.diffuse = [0.0] * 3
        spec.visual.headlight.specular = [0.0] * 3
        # Diffuse light only (the score reads diffuse light): Filament draws MuJoCo's Phong
        # specular unless the model says otherwise; the classic scoring lights have none.
        if not any(n.name == DIFFUSE_ONLY_FIELD for n in spec.numerics):
            field = spec.add_numeric()
            field.name, field.size, field.data = DIFFUSE_ONLY_FIELD, 1, [0.0]
        scene_light_count = len(spec.lights)
        if max_lights < 1 or scene_light_count + max_lights > 8:
            raise ValueError(
                f"{scene_light_count} scene lights + {max_lights} spotlights exceed the 8 lights "
                "the classic renderer draws"
            )
        for k in range(max_lights):
            light = spec.worldbody.add_light()
            light.name = f"score_light_{k}"
            light.type = mujoco.mjtLightType.mjLIGHT_SPOT
            light.ambient = [0.0] * 3
            light.specular = [0.0] * 3
            light.attenuation = [0.0, 0.0, 1.0]
            light.castshadow = True
            hull = spec.worldbody.add_body(name=f"score_drone_{k}", mocap=True)
            hull.pos = HIDDEN_POSITION_M.tolist()
            for j, (kind, size, pos) in enumerate(_HULL_GEOMS):
                hull.add_geom(
                    name=f"score_drone_{k}_{j}",
                    type=kind,
                    size=list(size),
                    pos=list(pos),
                    rgba=DRONE_RGBA,
                    contype=0,
                    conaffinity=0,
                    group=1,
                )
        albedo = spec.worldbody.add_light()
        albedo.name = "score_albedo"
        albedo.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        albedo.dir = [0.0, 0.0, -1.0]
        albedo.diffuse = [0.0] * 3
        albedo.specular = [0.0] * 3
        albedo.ambient = [1.0] * 3
        albedo.castshadow = False
        albedo.active = False
        spec.worldbody.add_camera(name="score_camera")
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.width, self.height = width, height
        self.exposure = exposure
        self.max_lights = max_lights

        def ident(kind: mujoco.mjtObj, name: str) -> int:
            return mujoco.mj_name2id(self.model, kind, name)

        self.scene_light_ids = np.array(
            [
                i
                for i in range(self.model.nlight)
                if not (self.model.light(i).name.startswith("score_"))
            ],
            dtype=int,
        )
        self.light_ids = np.array(
            [ident(mujoco.mjtObj.mjOBJ_LIGHT, f"score_light_{k}") for k in range(max_lights)]
        )
        self.albedo_light_id = ident(mujoco.mjtObj.mjOBJ_LIGHT, "score_albedo")
        self.camera_id = ident(mujoco.mjtObj.mjOBJ_CAMERA, "score_camera")
        bodies = [ident(mujoco.mjtObj.mjOBJ_BODY, f"score_drone_{k}") for k in range(max_lights)]
        self.drone_body_ids = np.array(bodies)
        self.mocap_ids = np.array([int(self.model.body_mocapid[b]) for b in bodies])
        self.drone_geom_ids = np.flatnonzero(np.isin(self.model.geom_bodyid, bodies))
        self.renderer = make_measuring_renderer(
            self.model, width, height, renderer, exposure.full_scale_lux
        )
        """Draws the light passes (``full``, ``light_alone``)."""
        self.geometry_renderer = (
            self.renderer if renderer == "classic" else make_renderer(self.model, width, height)
        )
        """Draws the albedo and segmentation passes (the classic renderer)."""
        self._scene_light_active = self.model.light_active[self.scene_light_ids].copy()
        self._albedo_levels: np.ndarray | None = None  # of the current pose (Filament's colour)

    def __enter__(self) -> ScoringScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.renderer.close()
        if self.geometry_renderer is not self.renderer:
            self.geometry_renderer.close()

    @property
    def renderer_kind(self) -> str:
        """The renderer of the light passes: ``"classic"`` or ``"filament"``."""
        return self.renderer.kind

    def body_geom_ids(self, body_name: str) -> np.ndarray:
        """Geoms of a body and of every body below it (e.g. an OoI's tiles), (K,) int."""
        root = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if root < 0:
            raise ValueError(f"the scene has no body {body_name!r}")
        bodies = [b for b in range(self.model.nbody) if self._descends(b, root)]
        return np.flatnonzero(np.isin(self.model.geom_bodyid, bodies))

    def _descends(self, body: int, root: int) -> bool:
        while body > 0 and body != root:
            body = int(self.model.body_parentid[body])
        return body == root

    def pose(
        self,
        camera: CameraPose,
        lights: tuple[Spotlight, ...],
        drones: tuple[DronePose, ...] = (),
    ) -> None:
        """Place camera, spotlights and hulls, and update the kinematics (and light poses)."""
        if len(lights) > self.max_lights or len(drones) > self.max_lights:
            raise ValueError(f"at most {self.max_lights} lights and drones in this scoring scene")
        m, d = self.model, self.data
        m.cam_pos[self.camera_id] = camera.position_m
        m.cam_quat[self.camera_id] = _quat_from_xmat(camera.xmat)
        m.cam_fovy[self.camera_id] = camera.fovy_deg
        for k, light_id in enumerate(self.light_ids):
            if k < len(lights):
                light = lights[k]
                m.light_pos[light_id] = light.position_m
                m.light_dir[light_id] = light.direction
                diffuse = diffuse_from_candela(light.intensity_cd, self.exposure.full_scale_lux)
                m.light_diffuse[light_id] = diffuse
                m.light_cutoff[light_id] = light.cutoff_deg
                m.light_exponent[light_id] = light.exponent
        for k, mocap in enumerate(self.mocap_ids):
            if k < len(drones):
                yaw = drones[k].yaw_rad
                d.mocap_pos[mocap] = drones[k].position_m
                d.mocap_quat[mocap] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
            else:
                d.mocap_pos[mocap] = HIDDEN_POSITION_M
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        self._albedo_levels = None

    def _activate(self, spots: list[int], scene_lights: bool, albedo: bool = False) -> None:
        m = self.model
        m.light_active[self.light_ids] = False
        m.light_active[self.light_ids[spots]] = True
        m.light_active[self.scene_light_ids] = self._scene_light_active & scene_lights
        m.light_active[self.albedo_light_id] = albedo

    def _render(self) -> np.ndarray:
        """The light pass as set up (lights active), (H, W, 3) uint8 linear levels * 255."""
        if self.renderer_kind == "classic":
            self.renderer.update_scene(self.data, camera=self.camera_id)
            return self.renderer.render().copy()
        return _to_uint8(self._render_levels())

    def _render_levels(self) -> np.ndarray:
        """The light pass as set up, linear levels (H, W, 3) float: the classic frame / 255, or
        Filament's float red channel coloured by the albedo and the ambient term added (module
        doc), unclipped."""
        if self.renderer_kind == "classic":
            return self._render() / 255.0
        active = self.model.light_active.copy()
        albedo = self._albedo()
        self.model.light_active[:] = active
        ambient = self.model.light_ambient[active.astype(bool)].sum(axis=0)
        self.renderer.update_scene(self.data, camera=self.camera_id)
        red = np.asarray(self.renderer.render_linear(), dtype=float)
        has_red = albedo[..., 0] >= 0.5 / 255.0
        chroma = np.where(has_red[..., None], albedo / np.maximum(albedo[..., :1], 1e-6), 0.0)
        return red[..., None] * chroma + ambient * albedo

    def _albedo(self) -> np.ndarray:
        """Albedo levels of the current pose (H, W, 3) float, drawn once per pose."""
        if self._albedo_levels is None:
            self.render_albedo()
        return self._albedo_levels

    def render_full(self, light_count: int, drone_shadows: bool = True) -> np.ndarray:
        """All ``light_count`` spotlights and the scene's lights, (H, W, 3) uint8."""
        self.model.geom_castshadow[self.drone_geom_ids] = drone_shadows
        self._activate(list(range(light_count)), scene_lights=True)
        image = self._render()
        self.model.geom_castshadow[self.drone_geom_ids] = True
        return image

    def render_light_alone(self, k: int, gain: float = 1.0) -> np.ndarray:
        """Spotlight ``k`` alone, (H, W, 3) uint8; ``gain`` multiplies its intensity for this
        render only (a longer exposure of a dim light)."""
        self._activate([k], scene_lights=False)
        light_id = self.light_ids[k]
        diffuse = self.model.light_diffuse[light_id].copy()
        self.model.light_diffuse[light_id] = diffuse * gain
        try:
            return self._render()
        finally:
            self.model.light_diffuse[light_id] = diffuse

    def render_light_alone_levels(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Spotlight ``k`` alone: the frame at the camera's exposure (H, W, 3) uint8, and its
        linear levels (H, W, 3) float at full precision. A dim light (brightest channel below
        :data:`REEXPOSE_BELOW`) is rendered again at a gain that brings its brightest channel to
        :data:`REEXPOSED_PEAK` and divided back: the renderer is linear, and 8 bits alone would
        quantise a dim fill's 5/255 by ±10 %."""
        if self.renderer_kind != "classic":  # a float read-back: no 8-bit floor to re-expose
            self._activate([k], scene_lights=False)
            levels = self._render_levels()
            return _to_uint8(levels), levels
        image = self.render_light_alone(k)
        peak = int(image.max())
        if peak == 0 or peak >= REEXPOSE_BELOW:
            return image, image / 255.0
        gain = REEXPOSED_PEAK / peak
        return image, self.render_light_alone(k, gain) / (255.0 * gain)

    def render_albedo(self) -> np.ndarray:
        """Surface albedo (pixel/255), (H, W, 3) uint8."""
        self._activate([], scene_lights=False, albedo=True)
        self.geometry_renderer.update_scene(self.data, camera=self.camera_id)
        image = self.geometry_renderer.render().copy()
        self._albedo_levels = image / 255.0
        return image

    def render_geom_ids(self) -> np.ndarray:
        """Geom id seen through each pixel, -1 for background and non-geom objects, (H, W)."""
        geometry = self.geometry_renderer
        geometry.enable_segmentation_rendering()
        try:
            geometry.update_scene(self.data, camera=self.camera_id)
            seg = geometry.render()
        finally:
            geometry.disable_segmentation_rendering()
        return np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)

    def render_passes(
        self,
        camera: CameraPose,
        lights: tuple[Spotlight, ...],
        drones: tuple[DronePose, ...] = (),
        drone_shadow_pass: bool = True,
    ) -> RenderPasses:
        """Every pass of one scoring frame (``full_without_drone_shadows`` is ``full`` itself
        when there are no drones or ``drone_shadow_pass`` is False)."""
        self.pose(camera, lights, drones)
        full = self.render_full(len(lights))
        no_drone_shadows = (
            self.render_full(len(lights), drone_shadows=False)
            if drones and drone_shadow_pass
            else full
        )
        alone = [self.render_light_alone_levels(k) for k in range(len(lights))]
        return RenderPasses(
            camera=camera,
            lights=tuple(lights),
            drones=tuple(drones),
            full=full,
            full_without_drone_shadows=no_drone_shadows,
            light_alone=tuple(image for image, _ in alone),
            albedo=self.render_albedo(),
            geom_ids=self.render_geom_ids(),
            light_alone_levels=tuple(levels for _, levels in alone),
        )


def _to_uint8(levels: np.ndarray) -> np.ndarray:
    """Linear levels as an 8-bit frame (level * 255, rounded, clipped at 255)."""
    return np.clip(np.rint(255.0 * levels), 0, 255).astype(np.uint8)
