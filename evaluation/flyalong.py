"""Fly-along video of the expert plan, seen from the camera UAV, lit by the planned lights.

The scene is rendered without drones: the camera moves along the expert path and looks at the
OoI of the current segment; each follower's spotlight sits at its desired formation position
(method.md §5) aimed at the OoI target, drawn as a small marker. Photometry as in flight:
``diffuse = intensity_cd / full_scale_lux``, inverse-square attenuation, shadows on.

Frame budget: with 2-3 shadowed spotlights the classic renderer on CPU costs about 130-300 ms
per frame (``../shared/notes/rendering.md``), so the defaults are small: 320x240, 5 fps, at
most 60 frames sampled evenly over the whole mission.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from tqdm import tqdm

from lightcrew.evaluation.preflight_geometry import planned_frame
from lightcrew.mission.loader import Mission
from lightcrew.photometry import diffuse_from_candela
from lightcrew.sim.render import make_renderer
from lightcrew.sim.scene import SceneInfo

LIGHT_MARKER_RADIUS_M = 0.12
MARKER_RGBA = {"key": (1.0, 0.7, 0.0, 1.0), "fill": (0.2, 0.5, 1.0, 1.0)}
DEFAULT_MARKER_RGBA = (0.8, 0.3, 1.0, 1.0)


@dataclass(frozen=True)
class VideoSettings:
    """Fly-along video: ``width`` x ``height`` pixels (even), ``fps`` frames/s, ``max_frames``."""

    width: int = 320
    height: int = 240
    fps: float = 5.0
    max_frames: int = 60

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.width % 2 or self.height % 2:
            raise ValueError(
                f"video size must be positive and even, got {self.width}x{self.height}"
            )
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")
        if self.max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {self.max_frames}")


def preview_model(mission: Mission, scene: SceneInfo, settings: VideoSettings) -> mujoco.MjModel:
    """The scene plus one spotlight and one marker (mocap body) per follower."""
    spec = mujoco.MjSpec.from_file(str(scene.path))
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, settings.width)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, settings.height)
    spec.visual.global_.fovy = mission.formation.fov_vertical_deg
    formation = mission.formation
    diffuse = diffuse_from_candela(formation.intensity_cd)
    for role in formation.followers:
        light = spec.worldbody.add_light()
        light.name = f"preview_light_{role}"
        light.type = mujoco.mjtLightType.mjLIGHT_SPOT
        light.diffuse = [diffuse] * 3
        light.ambient = [0.0] * 3
        light.specular = [0.0] * 3
        light.attenuation = [0.0, 0.0, 1.0]
        light.cutoff = formation.cutoff_deg
        light.exponent = formation.exponent
        light.castshadow = True
        light.pos = [0.0, 0.0, 1.0]
        light.dir = [0.0, 0.0, -1.0]
        marker = spec.worldbody.add_body(name=f"preview_marker_{role}", mocap=True)
        geom = marker.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[LIGHT_MARKER_RADIUS_M, 0, 0],
            rgba=MARKER_RGBA.get(role, DEFAULT_MARKER_RGBA),
            contype=0,
            conaffinity=0,
            group=2,
        )
        geom.castshadow = False  # the light sits inside its marker
    return spec.compile()


def frame_times(mission: Mission, max_frames: int) -> np.ndarray:
    """Evenly spaced times over the whole mission (path and hold), s."""
    t0 = float(mission.path.times_s[0])
    return np.linspace(t0, mission.end_time_s, max_frames) if max_frames > 1 else np.array([t0])


class FlyAlongRenderer:
    """Renders the expert plan from the camera at any time ``t_s``; use as a context manager."""

    def __init__(self, mission: Mission, scene: SceneInfo, settings: VideoSettings) -> None:
        self.mission = mission
        self.scene = scene
        self.settings = settings
        self.model = preview_model(mission, scene, settings)
        self.data = mujoco.MjData(self.model)
        roles = mission.formation.followers
        self.light_ids = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_LIGHT, f"preview_light_{r}")
            for r in roles
        ]
        marker_bodies = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"preview_marker_{r}")
            for r in roles
        ]
        self.mocap_ids = [int(self.model.body_mocapid[b]) for b in marker_bodies]
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 1.0
        self.renderer = make_renderer(self.model, settings.width, settings.height)

    def __enter__(self) -> FlyAlongRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.renderer.close()

    def set_lights_active(self, active: bool) -> None:
        """Switch the planned spotlights on or off (for checks that they light the OoI)."""
        self.model.light_active[self.light_ids] = active

    def render(self, t_s: float) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the plan at ``t_s``."""
        plan = planned_frame(self.mission, self.scene, float(t_s))
        target = self.scene.ooi(plan.ooi).target_m
        for k, light_id in enumerate(self.light_ids):
            position = plan.lights_m[k]
            aim = target - position
            self.model.light_pos[light_id] = position
            self.model.light_dir[light_id] = aim / max(float(np.linalg.norm(aim)), 1e-9)
            self.data.mocap_pos[self.mocap_ids[k]] = position
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # light_xpos/xdir: not set by mj_kinematics
        forward = np.array(
            [
                math.cos(plan.pitch_rad) * math.cos(plan.yaw_rad),
                math.cos(plan.pitch_rad) * math.sin(plan.yaw_rad),
                math.sin(plan.pitch_rad),
            ]
        )
        self.camera.lookat[:] = plan.camera_m + forward * self.camera.distance
        self.camera.azimuth = math.degrees(plan.yaw_rad)
        self.camera.elevation = math.degrees(plan.pitch_rad)
        self.renderer.update_scene(self.data, camera=self.camera)
        return self.renderer.render()


def write_flyalong(
    mission: Mission,
    scene: SceneInfo,
    out_path: Path,
    settings: VideoSettings | None = None,
    progress: bool = True,
) -> Path:
    """Render the fly-along MP4 (H.264) to ``out_path``; returns the path."""
    settings = settings or VideoSettings()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    times = frame_times(mission, settings.max_frames)
    with (
        FlyAlongRenderer(mission, scene, settings) as flyalong,
        imageio.get_writer(
            out_path,
            fps=settings.fps,
            codec="libx264",
            macro_block_size=1,
            pixelformat="yuv420p",
            ffmpeg_log_level="error",
        ) as writer,
    ):
        for t in tqdm(times, desc="fly-along", unit="frame", file=sys.stderr, disable=not progress):
            writer.append_data(flyalong.render(float(t)))
    return out_path
