"""Video frames rendered in worker processes equal frames rendered in the flight's loop.

The frames are drawn from the state a flight leaves at its frame ticks (``sim.step`` between
them: MuJoCo's poses lag ``qpos`` by one step, as in a run), with a follower in and out of the
leader camera's view and its spotlight dimmed between frames. Equality is exact (pixel-equal
uint8 images, the same follower pixel counts).
"""

from __future__ import annotations

import multiprocessing

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco renders
from lightcrew.evaluation.video import ChaseTracker, FramePasses, RunVideo, VideoConfig
from lightcrew.evaluation.video_workers import (
    DeferredVideo,
    MovingParts,
    RenderState,
    _render_batch,
    _start_worker,
    make_run_video,
)
from lightcrew.run.progress import flight_postfix, format_rtf
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.loop import Simulation

FOLLOWER_AT_M = [
    (3.0, 0.0, 2.0),
    (-3.0, 0.0, 2.0),
    (1.0, 0.3, 2.0),
    (3.0, 1.0, 2.5),
    (0.0, 3.0, 2.0),
]
"""In view, behind the camera, close in view, in view, beside it (out of view)."""
INTENSITY_CD = [800.0, 800.0, 300.0, 1500.0, 800.0]
CONFIG = VideoConfig(width=160, height=120, render_workers=2)


def _flight():
    fleet = Fleet.build(
        (UavSpec("leader", "camera", (0.0, 0.0, 2.0)), UavSpec("fill", "light", (3.0, 0.0, 2.0)))
    )
    sim = Simulation(fleet, seed=0)
    sim.reset(airborne=True, seed=0)
    return fleet, sim


def _frames(fleet, sim):
    """Move the follower and dim its light before each frame tick; yields (index, data)."""
    fill = fleet.uav("fill")
    for k, (position, intensity) in enumerate(zip(FOLLOWER_AT_M, INTENSITY_CD, strict=True)):
        sim.data.qpos[fill.qpos_adr : fill.qpos_adr + 3] = position
        fleet.lights.set_intensity_cd([fill.light_id], np.array([intensity]))
        sim.step(1)
        yield k, sim.data


def _overlay(k: int) -> list[str]:
    return [f"t = {k * 0.1:6.1f} s", "OoI: test"]


def test_moving_parts_are_the_jointed_bodies_and_a_state_round_trips() -> None:
    fleet, sim = _flight()
    model = fleet.model
    parts = MovingParts.of(model)
    uav_bodies = {
        b for u in fleet.uavs for b in range(model.nbody) if model.body_rootid[b] == u.body_id
    }
    assert set(parts.bodies.tolist()) == uav_bodies
    assert set(parts.geoms.tolist()) == {g for u in fleet.uavs for g in u.geom_ids}
    sim.step(3)
    state = RenderState.record(model, sim.data, parts, 0.2, 1, ["a"], None)
    other = mujoco.MjData(model)
    mujoco.mj_kinematics(model, other)
    mujoco.mj_camlight(model, other)
    state.apply(model, other, parts)
    for name in ("geom_xpos", "geom_xmat", "xpos", "xmat", "cam_xpos", "cam_xmat", "light_xpos"):
        np.testing.assert_array_equal(getattr(other, name), getattr(sim.data, name), err_msg=name)


def test_render_workers_are_checked_and_the_rtf_keeps_its_digits() -> None:
    with pytest.raises(ValueError, match="render_workers"):
        VideoConfig(render_workers=-1)
    assert VideoConfig().render_workers == 1  # the library renders in-process unless asked
    assert format_rtf(0.0512) == "0.0512"
    assert format_rtf(0.05) == "0.05"
    assert format_rtf(1.234) == "1.23"
    assert format_rtf(0.0) == "0"
    assert flight_postfix(0.049, "altar") == "RTF 0.049, OoI altar"


@pytest.mark.render
def test_frames_rendered_in_worker_processes_equal_frames_rendered_in_the_loop() -> None:
    fleet, sim = _flight()
    model, leader, fill = fleet.model, fleet.uav("leader"), fleet.uav("fill")
    context = multiprocessing.get_context("spawn")
    # The workers get the model as it is when the flight starts, as in a run.
    with context.Pool(
        2,
        initializer=_start_worker,
        initargs=(model, leader.camera_id, fill.geom_ids, CONFIG, True),
    ) as pool:
        in_loop = FramePasses(
            model, leader.camera_id, fill.geom_ids, CONFIG, cull_segmentation=False
        )
        parts, chase = MovingParts.of(model), ChaseTracker()
        expected, states = [], []
        try:
            for k, data in _frames(fleet, sim):
                view = chase.next(data.xpos[leader.body_id], 0.3 * k)
                expected.append(in_loop.render(data, _overlay(k), view))
                states.append(RenderState.record(model, data, parts, 0.1 * k, 0, _overlay(k), view))
        finally:
            in_loop.close()
        batches = pool.map(_render_batch, [states[:2], states[2:]])
    rendered = [frame for batch in batches for frame in batch]
    assert len(rendered) == len(expected)
    for k, (got, want) in enumerate(zip(rendered, expected, strict=True)):
        np.testing.assert_array_equal(got.preview, want.preview, err_msg=f"preview {k}")
        np.testing.assert_array_equal(got.overview, want.overview, err_msg=f"overview {k}")
        assert got.follower_px == want.follower_px, k
    pixels = [f.follower_px for f in expected]
    assert pixels[0] > 0 and pixels[2] > pixels[0] and pixels[1] == 0 and pixels[4] == 0
    # Segmentation was skipped in the workers where no follower can show, and only there.
    assert [f.segmented for f in rendered] == [True, False, True, True, False]
    assert not np.array_equal(expected[0].preview, expected[3].preview)  # the light changed


def _mp4(path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:
        return [np.asarray(frame) for frame in reader]


@pytest.mark.render
def test_deferred_video_writes_the_in_loop_mp4s_and_a_stopped_one_stays_playable(tmp_path) -> None:
    fleet, sim = _flight()
    leader, fill = fleet.uav("leader"), fleet.uav("fill")
    args = (fleet.model, leader.camera_id, fill.geom_ids)
    loop_video = RunVideo(*args, CONFIG, tmp_path / "loop")
    deferred = make_run_video(*args, CONFIG, tmp_path / "workers")
    stopped = DeferredVideo(*args, CONFIG, tmp_path / "stopped")
    assert isinstance(deferred, DeferredVideo)
    expected = []
    try:
        for k, data in _frames(fleet, sim):
            centroid, heading = data.xpos[leader.body_id].copy(), 0.3 * k
            expected.append((0.1 * k, k, loop_video.capture(data, _overlay(k), centroid, heading)))
            for video in (deferred, stopped):
                assert video.capture(data, _overlay(k), centroid, heading, 0.1 * k, k) is None
    finally:
        loop_video.close()
    assert deferred.finish_frames() == expected
    deferred.close()
    # Stopped once the first batch (4 frames) is written: those 4 frames, closed playable.
    got = stopped.finish_frames(stop=lambda: stopped.written >= 4)
    stopped.close()
    assert got == expected[:4]
    for name in ("preview.mp4", "overview.mp4"):
        want = _mp4(tmp_path / "loop" / name)
        assert len(want) == len(FOLLOWER_AT_M)
        for got_frame, want_frame in zip(_mp4(tmp_path / "workers" / name), want, strict=True):
            np.testing.assert_array_equal(got_frame, want_frame)
        # The stopped file holds the first 4 frames; H.264 codes a 4-frame stream a little
        # differently from a 5-frame one, hence a tolerance (mean |difference| < 1 level).
        prefix = _mp4(tmp_path / "stopped" / name)
        assert len(prefix) == 4
        for got_frame, want_frame in zip(prefix, want[:4], strict=True):
            assert np.abs(got_frame.astype(int) - want_frame).mean() < 1.0
