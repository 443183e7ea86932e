"""Videos of a run: the leader's camera (``preview.mp4``) and a chase view (``overview.mp4``).

``preview.mp4``: what the camera UAV films, with the follower spotlights and their shadows,
and an overlay of the simulated time, the OoI and the lighting technique. Each frame is also
rendered as a segmentation image: the pixels that show any part of a follower are counted
(``followers_in_frame_px`` in metrics.json, and the video part of ``fov_intrusion_s``).
``overview.mp4``: a third-person camera behind and above the formation's centroid, looking
along the leader camera's heading; rendered without shadows (half the cost of a frame) and
with a dim headlight, so that the formation is visible in the dark interior.

Cost on a 2-core CPU (``../shared/notes/rendering.md``): a 640x480 frame with 2-3 shadowed
spotlights takes 200-300 ms, segmentation ~25 ms; encoding H.264 is a few ms per frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import imageio.v2 as imageio
import mujoco
import numpy as np

from lightcrew.sim.render import RENDERER_KINDS, make_renderer

OVERVIEW_DISTANCE_M = 6.0
OVERVIEW_ELEVATION_DEG = -30.0
OVERVIEW_HEADLIGHT_AMBIENT = 0.25
OVERVIEW_HEADLIGHT_DIFFUSE = 0.35
OVERVIEW_SMOOTHING = 0.2
"""Fraction of the way the chase camera's look-at point moves to the centroid per frame."""


@dataclass(frozen=True)
class VideoConfig:
    """Videos of a run: ``width`` x ``height`` pixels (even), ``fps`` frames per simulated second.

    ``overview``: also render ``overview.mp4`` from a third-person camera following the
    formation (rendered without shadows: half the cost). ``max_frames``: stop recording after
    this many frames (None: the whole run). ``shadow_size``: shadow-map resolution, px.
    ``renderer``: ``"classic"`` (MuJoCo's OpenGL renderer) or ``"filament"`` (physically based,
    tone-mapped, at the leader camera's exposure; ``sim/render_filament.py``).
    """

    width: int = 640
    height: int = 480
    fps: float = 10.0
    overview: bool = True
    max_frames: int | None = None
    shadow_size: int = 1024
    renderer: str = "classic"

    def __post_init__(self) -> None:
        if self.renderer not in RENDERER_KINDS:
            raise ValueError(
                f"video renderer must be one of {', '.join(RENDERER_KINDS)}, got {self.renderer!r}"
            )
        if self.width <= 0 or self.height <= 0 or self.width % 2 or self.height % 2:
            raise ValueError(
                f"video size must be positive and even, got {self.width}x{self.height}"
            )
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"video fps must be > 0, got {self.fps}")
        if self.max_frames is not None and self.max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {self.max_frames}")


def _writer(path: Path, fps: float):
    return imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        pixelformat="yuv420p",
        ffmpeg_log_level="error",
    )


def draw_overlay(image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """``image`` with ``lines`` of white text on a dark band at the top-left (copy)."""
    out = np.ascontiguousarray(image).copy()
    scale = max(out.shape[0] / 480.0, 0.35) * 0.55
    line_h = int(22 * scale / 0.55)
    band_h = min(out.shape[0], 8 + line_h * len(lines))
    out[:band_h, : min(out.shape[1], int(360 * scale / 0.55))] //= 3
    for i, text in enumerate(lines):
        cv2.putText(
            out,
            text,
            (6, 4 + line_h * (i + 1) - line_h // 4),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return out


class RunVideo:
    """Renders and encodes the run's videos; use :meth:`capture` at every frame tick.

    ``model`` is the fleet's compiled model (its offscreen buffer and shadow map are enlarged
    here as needed); ``camera_id`` the leader camera; ``follower_geoms`` every geom of every
    follower (visual ones included: they are what shows in the image).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_id: int,
        follower_geoms: Sequence[int],
        config: VideoConfig,
        out_dir: Path,
    ) -> None:
        self.model = model
        self.config = config
        self.camera_id = int(camera_id)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, config.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, config.height)
        model.vis.quality.shadowsize = config.shadow_size
        self.renderer = make_renderer(model, config.width, config.height, kind=config.renderer)
        self._follower_geoms = np.zeros(model.ngeom, dtype=bool)
        self._follower_geoms[list(follower_geoms)] = True
        out_dir.mkdir(parents=True, exist_ok=True)
        self.preview_path = out_dir / "preview.mp4"
        self.overview_path = out_dir / "overview.mp4" if config.overview else None
        self._preview = _writer(self.preview_path, config.fps)
        self._overview = _writer(self.overview_path, config.fps) if config.overview else None
        self._chase = mujoco.MjvCamera()
        self._chase.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._chase.distance = OVERVIEW_DISTANCE_M
        self._chase.elevation = OVERVIEW_ELEVATION_DEG
        self._chase_lookat: np.ndarray | None = None
        self.frames = 0
        self.render_s = 0.0
        """All rendering (the three below and the overlay), s."""
        self.preview_s = 0.0
        self.segmentation_s = 0.0
        self.overview_s = 0.0
        self.encode_s = 0.0
        self.last_frame: np.ndarray | None = None

    @property
    def full(self) -> bool:
        """True once ``max_frames`` frames are written."""
        return self.config.max_frames is not None and self.frames >= self.config.max_frames

    def capture(
        self,
        data: mujoco.MjData,
        overlay: Sequence[str],
        centroid_m: np.ndarray,
        heading_rad: float,
    ) -> int:
        """Render and encode one frame of each video; returns the follower pixels in the shot."""
        started = time.perf_counter()
        renderer = self.renderer
        renderer.update_scene(data, camera=self.camera_id)
        image = renderer.render()
        segmentation_started = time.perf_counter()
        self.preview_s += segmentation_started - started
        renderer.enable_segmentation_rendering()
        segmentation = renderer.render()
        renderer.disable_segmentation_rendering()
        self.segmentation_s += time.perf_counter() - segmentation_started
        is_geom = segmentation[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
        ids = np.where(is_geom, segmentation[..., 0], -1)
        follower_px = int(np.count_nonzero((ids >= 0) & self._follower_geoms[np.maximum(ids, 0)]))
        frame = draw_overlay(image, overlay)
        overview_started = time.perf_counter()
        overview = self._render_overview(data, centroid_m, heading_rad) if self._overview else None
        encode_started = time.perf_counter()
        self.overview_s += encode_started - overview_started
        self.render_s += encode_started - started
        self._preview.append_data(frame)
        if overview is not None:
            self._overview.append_data(overview)
        self.encode_s += time.perf_counter() - encode_started
        self.frames += 1
        self.last_frame = frame
        return follower_px

    def _render_overview(self, data, centroid_m: np.ndarray, heading_rad: float) -> np.ndarray:
        if self._chase_lookat is None:
            self._chase_lookat = np.array(centroid_m, dtype=float)
        else:
            self._chase_lookat += OVERVIEW_SMOOTHING * (centroid_m - self._chase_lookat)
        self._chase.lookat[:] = self._chase_lookat
        self._chase.azimuth = math.degrees(heading_rad)
        model = self.model
        shadows = model.light_castshadow.copy()
        headlight = model.vis.headlight
        saved = (int(headlight.active), headlight.ambient.copy(), headlight.diffuse.copy())
        model.light_castshadow[:] = 0
        # A dim headlight so that the formation is visible in the dark church.
        headlight.active = 1
        headlight.ambient[:] = OVERVIEW_HEADLIGHT_AMBIENT
        headlight.diffuse[:] = OVERVIEW_HEADLIGHT_DIFFUSE
        try:
            self.renderer.update_scene(data, camera=self._chase)
            return self.renderer.render().copy()
        finally:
            model.light_castshadow[:] = shadows
            headlight.active, headlight.ambient[:], headlight.diffuse[:] = saved

    def close(self) -> None:
        """Finish both files (playable even after an interrupted run)."""
        started = time.perf_counter()
        for writer in (self._preview, self._overview):
            if writer is not None:
                writer.close()
        self.encode_s += time.perf_counter() - started
        self.renderer.close()
