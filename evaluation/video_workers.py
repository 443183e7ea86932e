"""Video frames off the flight's critical path: record the render state, render in workers.

With ``VideoConfig.render_workers`` = N > 1, :class:`DeferredVideo` stands in for
:class:`~lightcrew.evaluation.video.RunVideo`: at each frame tick the flight only copies the
state a frame is drawn from (:class:`RenderState`: the poses of the moving bodies, their geoms,
sites, cameras and lights, the lights' intensity and on/off, a few kB), and hands batches of
frames to N worker processes (``spawn``: each opens its own EGL context, ``MUJOCO_GL`` as set
by ``import lightcrew``). Each worker holds a copy of the compiled model and renders with the
same :class:`~lightcrew.evaluation.video.FramePasses` as the in-process path, so the pixels are
the same. The flight's process encodes the frames in order as they come back (while flying
and, for the backlog, after the flight with a progress bar of its own), into the same
``preview.mp4`` and ``overview.mp4``.

Poses are copied as MuJoCo computed them (``xpos``, ``geom_xpos``, ...), not recomputed from
``qpos``: at a frame tick those were computed at the start of the last physics step, and this is
what the in-process renderer draws. Bodies with no joint in their chain (the church) never move,
so a worker computes them once.

Stopping: :meth:`DeferredVideo.finish_frames` takes a ``stop`` callable checked while it waits
for frames; when it answers True, or on ``KeyboardInterrupt`` (Ctrl-C, a second stop signal of
:mod:`lightcrew.run.signals`), the frames written so far (in order, a prefix) are kept, the
workers are stopped and the videos closed playable.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from tqdm import tqdm

from lightcrew.evaluation.video import (
    ChaseTracker,
    ChaseView,
    FramePasses,
    RenderedFrame,
    VideoConfig,
    VideoFiles,
    VideoTimings,
)
from lightcrew.sim.render import check_gl_backend

BATCH_FRAMES = 4
"""Frames handed to a worker at once (fewer round trips; small enough to keep order close)."""


def default_render_workers() -> int:
    """Every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class MovingParts:
    """Indices of what a flight moves: bodies with a joint (or a mocap body) in their chain,
    and their geoms and sites. Everything else keeps the pose of the compiled model."""

    bodies: np.ndarray
    geoms: np.ndarray
    sites: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel) -> MovingParts:
        moving = np.zeros(model.nbody, dtype=bool)
        for b in range(1, model.nbody):
            moving[b] = (
                moving[model.body_parentid[b]]
                or model.body_jntnum[b] > 0
                or model.body_mocapid[b] >= 0
            )
        return cls(
            np.flatnonzero(moving),
            np.flatnonzero(moving[model.geom_bodyid]),
            np.flatnonzero(moving[model.site_bodyid]) if model.nsite else np.zeros(0, int),
        )


@dataclass(frozen=True, eq=False)
class RenderState:
    """What one video frame is drawn from (copies): the simulated time, s, and path segment;
    the overlay lines; the chase view (None: no overview); ``qpos``; the world poses of the
    moving bodies (``xpos`` m, ``xmat``, ``xquat``), geoms and sites, of every camera and light
    (``light_xpos`` m, ``light_xdir``); each light's ``diffuse``/``specular`` (intensity),
    ``active`` (on/off), ``cutoff`` (deg) and ``exponent``."""

    time_s: float
    segment: int
    overlay: tuple[str, ...]
    chase: ChaseView | None
    qpos: np.ndarray
    xpos: np.ndarray
    xmat: np.ndarray
    xquat: np.ndarray
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    site_xpos: np.ndarray
    site_xmat: np.ndarray
    cam_xpos: np.ndarray
    cam_xmat: np.ndarray
    light_xpos: np.ndarray
    light_xdir: np.ndarray
    light_diffuse: np.ndarray
    light_specular: np.ndarray
    light_active: np.ndarray
    light_cutoff: np.ndarray
    light_exponent: np.ndarray

    @classmethod
    def record(
        cls,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        parts: MovingParts,
        time_s: float,
        segment: int,
        overlay: Sequence[str],
        chase: ChaseView | None,
    ) -> RenderState:
        b, g, s = parts.bodies, parts.geoms, parts.sites
        return cls(
            float(time_s),
            int(segment),
            tuple(overlay),
            chase,
            data.qpos.copy(),
            data.xpos[b].copy(),
            data.xmat[b].copy(),
            data.xquat[b].copy(),
            data.geom_xpos[g].copy(),
            data.geom_xmat[g].copy(),
            data.site_xpos[s].copy(),
            data.site_xmat[s].copy(),
            data.cam_xpos.copy(),
            data.cam_xmat.copy(),
            data.light_xpos.copy(),
            data.light_xdir.copy(),
            model.light_diffuse.copy(),
            model.light_specular.copy(),
            model.light_active.copy(),
            model.light_cutoff.copy(),
            model.light_exponent.copy(),
        )

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, parts: MovingParts) -> None:
        """Put this state into ``model``/``data`` (whose static parts are already posed)."""
        b, g, s = parts.bodies, parts.geoms, parts.sites
        data.qpos[:] = self.qpos
        data.xpos[b] = self.xpos
        data.xmat[b] = self.xmat
        data.xquat[b] = self.xquat
        data.geom_xpos[g] = self.geom_xpos
        data.geom_xmat[g] = self.geom_xmat
        data.site_xpos[s] = self.site_xpos
        data.site_xmat[s] = self.site_xmat
        data.cam_xpos[:] = self.cam_xpos
        data.cam_xmat[:] = self.cam_xmat
        data.light_xpos[:] = self.light_xpos
        data.light_xdir[:] = self.light_xdir
        model.light_diffuse[:] = self.light_diffuse
        model.light_specular[:] = self.light_specular
        model.light_active[:] = self.light_active
        model.light_cutoff[:] = self.light_cutoff
        model.light_exponent[:] = self.light_exponent


class StateRenderer:
    """Renders :class:`RenderState` frames of a model copy (one per worker process)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_id: int,
        follower_geoms: Sequence[int],
        config: VideoConfig,
        cull_segmentation: bool = True,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, self.data)  # the static parts, once
        mujoco.mj_camlight(model, self.data)
        self.parts = MovingParts.of(model)
        self.passes = FramePasses(model, camera_id, follower_geoms, config, cull_segmentation)

    def render(self, state: RenderState) -> RenderedFrame:
        state.apply(self.model, self.data, self.parts)
        return self.passes.render(self.data, state.overlay, state.chase)

    def close(self) -> None:
        self.passes.close()


_WORKER: StateRenderer | None = None
_WORKER_ERROR: Exception | None = None


def _start_worker(model, camera_id, follower_geoms, config, cull_segmentation) -> None:
    global _WORKER, _WORKER_ERROR
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the flight's process decides when to stop
    try:
        _WORKER = StateRenderer(model, camera_id, follower_geoms, config, cull_segmentation)
    except Exception as error:  # raised by the first batch: a failing initializer respawns
        _WORKER_ERROR = error


def _render_batch(states: list[RenderState]) -> list[RenderedFrame]:
    if _WORKER is None:
        raise _WORKER_ERROR or RuntimeError("render worker not started")
    return [_WORKER.render(state) for state in states]


class DeferredVideo(VideoTimings):
    """Records each frame's :class:`RenderState` and renders it in ``config.render_workers``
    worker processes; the same interface as :class:`~lightcrew.evaluation.video.RunVideo`
    (:meth:`capture` returns None: the follower pixels come from :meth:`finish_frames`)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        camera_id: int,
        follower_geoms: Sequence[int],
        config: VideoConfig,
        out_dir: Path,
        cull_segmentation: bool = True,
    ) -> None:
        self.model = model
        self.config = config
        self.camera_id = int(camera_id)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, config.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, config.height)
        model.vis.quality.shadowsize = config.shadow_size
        self.parts = MovingParts.of(model)
        check_gl_backend()  # fail here, loudly, rather than in every worker
        self.workers = max(1, config.render_workers)
        context = multiprocessing.get_context("spawn")  # a fresh GL context per worker
        self._pool = context.Pool(
            self.workers,
            initializer=_start_worker,
            initargs=(model, camera_id, list(follower_geoms), config, cull_segmentation),
        )
        self.files = VideoFiles(config, out_dir)
        self.preview_path = self.files.preview_path
        self.overview_path = self.files.overview_path
        self._chase = ChaseTracker()
        self._batch: list[RenderState] = []
        self._pending: deque = deque()
        self._times: list[tuple[float, int]] = []
        self._pixels: list[int] = []
        self.frames = 0
        """Frames recorded (each becomes one frame of each video)."""
        self.record_s = 0.0
        """Time the flight spent recording states, s."""
        self.drain_s = 0.0
        """Wall time spent after the flight waiting for and encoding the backlog, s."""
        self._closed = False

    @property
    def last_frame(self) -> np.ndarray | None:
        return None  # frames are not back at their tick (Rerun renders in the loop instead)

    @property
    def written(self) -> int:
        """Frames encoded so far."""
        return self.files.written

    @property
    def full(self) -> bool:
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
        """Record the frame of ``data`` at ``time_s`` (path segment index ``segment``); encode
        what the workers have sent back. Returns None (pixels: :meth:`finish_frames`)."""
        started = time.perf_counter()
        chase = self._chase.next(centroid_m, heading_rad) if self.config.overview else None
        state = RenderState.record(self.model, data, self.parts, time_s, segment, overlay, chase)
        self._batch.append(state)
        self._times.append((float(time_s), int(segment)))
        self.frames += 1
        if len(self._batch) >= BATCH_FRAMES:
            self._submit()
        self._encode_ready(block=False)
        self.record_s += time.perf_counter() - started
        return None

    def _submit(self) -> None:
        if self._batch:
            self._pending.append(self._pool.apply_async(_render_batch, (self._batch,)))
            self._batch = []

    def _encode_ready(self, block: bool, stop: Callable[[], bool] | None = None, bar=None) -> bool:
        """Encode the finished batches at the head of the queue, in order; with ``block``, wait
        for all. Returns False when ``stop`` asked to stop first."""
        while self._pending:
            head = self._pending[0]
            if not block and not head.ready():
                return True
            if stop is not None and stop():
                return False
            while not head.ready():
                if stop is not None and stop():
                    return False
                head.wait(0.2)
            for frame in head.get():
                self.files.append(frame)
                self._pixels.append(frame.follower_px)
                if bar is not None:
                    bar.update(1)
            self._pending.popleft()
        return True

    def finish_frames(
        self, stop: Callable[[], bool] | None = None, progress: bool = False
    ) -> list[tuple[float, int, int]]:
        """Render and encode every recorded frame not yet written (a bar with its own ETA when
        ``progress``); (time s, segment, follower pixels) of each frame written, in order.
        Stops early, keeping the frames written so far, when ``stop()`` answers True."""
        if self._closed:
            return []
        started = time.perf_counter()
        self._submit()
        bar = tqdm(
            total=self.frames,
            initial=self.files.written,
            desc="rendering video",
            unit="frame",
            file=sys.stderr,
            disable=not progress,
        )
        try:
            self._encode_ready(block=True, stop=stop, bar=bar)
        except KeyboardInterrupt:  # Ctrl-C, or a second stop signal: keep what is written
            pass
        finally:
            bar.close()
            self._shutdown()
            self.drain_s += time.perf_counter() - started
        return [(t, k, px) for (t, k), px in zip(self._times, self._pixels, strict=False)]

    def _shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._pool.terminate()
        self._pool.join()
        self.files.close()

    def close(self) -> None:
        """Stop the workers and finish both files (playable: the frames written so far)."""
        self._shutdown()


def make_run_video(
    model: mujoco.MjModel,
    camera_id: int,
    follower_geoms: Sequence[int],
    config: VideoConfig,
    out_dir: Path,
    in_process: bool = False,
):
    """The run's video recorder: :class:`DeferredVideo` with ``config.render_workers`` > 1
    (unless ``in_process``), else :class:`~lightcrew.evaluation.video.RunVideo`."""
    if config.render_workers > 1 and not in_process:
        return DeferredVideo(model, camera_id, follower_geoms, config, out_dir)
    from lightcrew.evaluation.video import RunVideo

    return RunVideo(model, camera_id, follower_geoms, config, out_dir)
