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

One frame's passes live in :class:`FramePasses`, used by :class:`RunVideo` (rendering in the
flight's own process) and by the render workers of :mod:`lightcrew.evaluation.video_workers`
(``VideoConfig.render_workers`` > 1: the flight records the render state, worker processes
render it), so both give the same pixels. The segmentation pass is skipped when no follower geom
can be in the camera's view (bounding spheres outside the view pyramid): its count is then 0
exactly, as the pass would have found.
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
    ``render_workers``: 0 or 1 renders each frame in the flight's process, at its frame tick;
    N > 1 records the render state in flight and renders the frames in N worker processes, each
    with its own GL context, beside and after the flight (``lightcrew run --render-workers``).
    """

    width: int = 640
    height: int = 480
    fps: float = 10.0
    overview: bool = True
    max_frames: int | None = None
    shadow_size: int = 1024
    renderer: str = "classic"
    render_workers: int = 1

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
        if self.render_workers < 0:
            raise ValueError(f"render_workers must be >= 0, got {self.render_workers}")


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


@dataclass(frozen=True)
class ChaseView:
    """The overview camera of one frame: its look-at point, m (world), and azimuth, deg."""

    lookat_m: tuple[float, float, float]
    azimuth_deg: float


class ChaseTracker:
    """The overview camera's smoothed look-at point: each frame moves it a fraction
    ``OVERVIEW_SMOOTHING`` of the way to the formation's centroid (stateful: call it once per
    frame, in order)."""

    def __init__(self) -> None:
        self._lookat: np.ndarray | None = None

    def next(self, centroid_m: np.ndarray, heading_rad: float) -> ChaseView:
        if self._lookat is None:
            self._lookat = np.array(centroid_m, dtype=float)
        else:
            self._lookat += OVERVIEW_SMOOTHING * (centroid_m - self._lookat)
        x, y, z = (float(v) for v in self._lookat)
        return ChaseView((x, y, z), math.degrees(heading_rad))


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    """One frame's images: ``preview`` (overlay drawn) and ``overview`` (None when off),
    (H, W, 3) uint8; ``follower_px``: follower pixels in the preview shot; the seconds spent in
    each pass; ``segmented``: False when the segmentation pass was skipped (no follower can
    show: ``follower_px`` is 0)."""

    preview: np.ndarray
    overview: np.ndarray | None
    follower_px: int
    preview_s: float
    segmentation_s: float
    overview_s: float
    segmented: bool = True


SEGMENTATION_CULL_MARGIN_M = 0.05
"""Added to each follower geom's bounding radius before the view test that skips segmentation."""


class FramePasses:
    """The passes of one video frame on one renderer: the leader camera's image with shadows,
    its segmentation (follower pixels; skipped when no follower geom's bounding sphere reaches
    the view pyramid, ``cull_segmentation``), the overlay and the overview without shadows.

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
        cull_segmentation: bool = True,
    ) -> None:
        self.model = model
        self.config = config
        self.camera_id = int(camera_id)
        self.cull_segmentation = cull_segmentation
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, config.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, config.height)
        model.vis.quality.shadowsize = config.shadow_size
        self.renderer = make_renderer(model, config.width, config.height, kind=config.renderer)
        self._follower_geoms = np.zeros(model.ngeom, dtype=bool)
        self._follower_geoms[list(follower_geoms)] = True
        self._follower_ids = np.array(sorted(set(int(g) for g in follower_geoms)), dtype=int)
        self._chase = mujoco.MjvCamera()
        self._chase.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._chase.distance = OVERVIEW_DISTANCE_M
        self._chase.elevation = OVERVIEW_ELEVATION_DEG

    def followers_may_show(self, data: mujoco.MjData) -> bool:
        """False only when every follower geom lies surely outside the leader camera's view
        pyramid (bounding spheres plus a margin against its four side planes and its back)."""
        if not len(self._follower_ids):
            return False
        cam = self.camera_id
        rotation = data.cam_xmat[cam].reshape(3, 3)
        local = (data.geom_xpos[self._follower_ids] - data.cam_xpos[cam]) @ rotation
        radius = self.model.geom_rbound[self._follower_ids] + SEGMENTATION_CULL_MARGIN_M
        depth = -local[:, 2]
        half_v = math.radians(float(self.model.cam_fovy[cam])) / 2.0
        half_h = math.atan(math.tan(half_v) * self.config.width / self.config.height)
        inside = depth > -radius
        for half, axis in ((half_v, 1), (half_h, 0)):
            inside &= np.abs(local[:, axis]) * math.cos(half) - depth * math.sin(half) < radius
        return bool(np.any(inside))

    def render(
        self, data: mujoco.MjData, overlay: Sequence[str], chase: ChaseView | None
    ) -> RenderedFrame:
        """Every pass of one frame of ``data`` (``chase`` None: no overview)."""
        started = time.perf_counter()
        renderer = self.renderer
        renderer.update_scene(data, camera=self.camera_id)
        image = renderer.render()
        segmentation_started = time.perf_counter()
        follower_px = 0
        segmented = not self.cull_segmentation or self.followers_may_show(data)
        if segmented:
            renderer.enable_segmentation_rendering()
            segmentation = renderer.render()
            renderer.disable_segmentation_rendering()
            is_geom = segmentation[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
            ids = np.where(is_geom, segmentation[..., 0], -1)
            follower_px = int(
                np.count_nonzero((ids >= 0) & self._follower_geoms[np.maximum(ids, 0)])
            )
        overlay_started = time.perf_counter()
        frame = draw_overlay(image, overlay)
        overview_started = time.perf_counter()
        overview = None if chase is None else self._render_overview(data, chase)
        done = time.perf_counter()
        return RenderedFrame(
            frame,
            overview,
            follower_px,
            preview_s=(segmentation_started - started) + (overview_started - overlay_started),
            segmentation_s=overlay_started - segmentation_started,
            overview_s=done - overview_started,
            segmented=segmented,
        )

    def _render_overview(self, data, chase: ChaseView) -> np.ndarray:
        self._chase.lookat[:] = chase.lookat_m
        self._chase.azimuth = chase.azimuth_deg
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
        self.renderer.close()


class VideoFiles:
    """The run's MP4 writers (``preview.mp4``, ``overview.mp4`` when on) and the pass timings
    of the frames appended in order."""

    def __init__(self, config: VideoConfig, out_dir: Path) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        self.preview_path = out_dir / "preview.mp4"
        self.overview_path = out_dir / "overview.mp4" if config.overview else None
        self._preview = _writer(self.preview_path, config.fps)
        self._overview = _writer(self.overview_path, config.fps) if config.overview else None
        self.written = 0
        self.render_s = 0.0
        """All rendering (the three below and the overlay), s (summed over processes)."""
        self.preview_s = 0.0
        self.segmentation_s = 0.0
        self.overview_s = 0.0
        self.encode_s = 0.0
        self.last_frame: np.ndarray | None = None

    def append(self, frame: RenderedFrame) -> None:
        """Encode ``frame`` (the next in order) into each video."""
        self.preview_s += frame.preview_s
        self.segmentation_s += frame.segmentation_s
        self.overview_s += frame.overview_s
        self.render_s += frame.preview_s + frame.segmentation_s + frame.overview_s
        started = time.perf_counter()
        self._preview.append_data(frame.preview)
        if self._overview is not None and frame.overview is not None:
            self._overview.append_data(frame.overview)
        self.encode_s += time.perf_counter() - started
        self.written += 1
        self.last_frame = frame.preview

    def close(self) -> None:
        """Finish both files (playable even after an interrupted run)."""
        started = time.perf_counter()
        for writer in (self._preview, self._overview):
            if writer is not None:
                writer.close()
        self._preview = self._overview = None
        self.encode_s += time.perf_counter() - started


class VideoTimings:
    """The per-pass wall times of a video's ``files`` (:class:`VideoFiles`), s: shared by the
    in-loop :class:`RunVideo` and the worker-rendered ``DeferredVideo``."""

    files: VideoFiles

    @property
    def render_s(self) -> float:
        return self.files.render_s

    @property
    def preview_s(self) -> float:
        return self.files.preview_s

    @property
    def segmentation_s(self) -> float:
        return self.files.segmentation_s

    @property
    def overview_s(self) -> float:
        return self.files.overview_s

    @property
    def encode_s(self) -> float:
        return self.files.encode_s


class RunVideo(VideoTimings):
    """Renders and encodes the run's videos in the flight's process; use :meth:`capture` at
    every frame tick (see :class:`FramePasses` for the arguments)."""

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
        self.passes = FramePasses(model, camera_id, follower_geoms, config)
        self.files = VideoFiles(config, out_dir)
        self.preview_path = self.files.preview_path
        self.overview_path = self.files.overview_path
        self._chase = ChaseTracker()
        self.frames = 0

    @property
    def renderer(self):
        """The renderer the frames are drawn with (``FrameRenderer``)."""
        return self.passes.renderer

    @property
    def last_frame(self) -> np.ndarray | None:
        return self.files.last_frame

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
        time_s: float = 0.0,
        segment: int = 0,
    ) -> int | None:
        """Render and encode one frame of each video; returns the follower pixels in the shot.
        (``time_s`` and ``segment`` serve the deferred recorder; here they are unused.)"""
        chase = self._chase.next(centroid_m, heading_rad) if self.config.overview else None
        frame = self.passes.render(data, overlay, chase)
        self.files.append(frame)
        self.frames += 1
        return frame.follower_px

    def finish_frames(self, stop=None, progress: bool = False) -> list[tuple[float, int, int]]:
        """Frames still to render: none here (each was rendered at its tick)."""
        return []

    def close(self) -> None:
        """Finish both files (playable even after an interrupted run)."""
        self.files.close()
        self.passes.close()
