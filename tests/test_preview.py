"""``lightcrew preview``: PNG views and the fly-along MP4 for every bundled mission; rendering.

These tests need an offscreen GL context (MUJOCO_GL=egl): without one they fail, never skip.
mujoco is imported inside the tests, after lightcrew has selected the backend.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from lightcrew import cli
from lightcrew.evaluation.flyalong import FlyAlongRenderer, VideoSettings
from lightcrew.evaluation.preflight import FIGURE_DPI, figure_size_in
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir
from lightcrew.sim import render

pytestmark = pytest.mark.render

BUNDLED = sorted(scenes_dir().glob("*/missions/*.toml"))
VIDEO_W, VIDEO_H, FRAMES = 160, 120, 3


def read_video(path: Path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:
        return [np.asarray(frame) for frame in reader]


@pytest.mark.parametrize("mission", BUNDLED, ids=lambda p: str(p.relative_to(scenes_dir())))
def test_preview_writes_readable_nonblank_files(mission: Path, tmp_path: Path) -> None:
    out = tmp_path / "preview"
    argv = ["preview", str(mission), "--out", str(out), "--quiet", "--max-frames", str(FRAMES)]
    argv += ["--width", str(VIDEO_W), "--height", str(VIDEO_H)]
    assert cli.main(argv) == 0
    _, scene, _ = load_mission_and_scene(mission)
    for view in ("top", "side"):
        image = imageio.imread(out / f"{view}_view.png")
        width_in, height_in = figure_size_in(scene, view)
        assert image.shape[1] == pytest.approx(width_in * FIGURE_DPI, abs=1)
        assert image.shape[0] == pytest.approx(height_in * FIGURE_DPI, abs=1)
        rgb = image[..., :3].astype(float)
        assert rgb.std() > 10.0, "a blank plot"
        assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50
    frames = read_video(out / "flyalong.mp4")
    assert len(frames) == FRAMES
    for frame in frames:
        assert frame.shape == (VIDEO_H, VIDEO_W, 3)
        assert int(frame.max()) - int(frame.min()) > 30, "a blank frame"
        assert frame.astype(float).std() > 2.0, "a blank frame"


def test_no_video_writes_only_the_views(tmp_path: Path) -> None:
    mission = scenes_dir() / "saint_nicholas/missions/ci_short.toml"
    assert cli.main(["preview", str(mission), "--out", str(tmp_path), "--no-video"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["side_view.png", "top_view.png"]


def test_odd_video_size_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = scenes_dir() / "saint_nicholas/missions/ci_short.toml"
    assert cli.main(["preview", str(mission), "--out", str(tmp_path), "--width", "161"]) == 2
    assert "even" in capsys.readouterr().err


def test_planned_lights_light_the_ooi() -> None:
    """Switching the planned spotlights off must darken the OoI at the image centre."""
    mission, scene, _ = load_mission_and_scene(
        scenes_dir() / "saint_nicholas/missions/ci_short.toml"
    )
    with FlyAlongRenderer(mission, scene, VideoSettings(width=160, height=120)) as flyalong:
        lit = flyalong.render(15.0).astype(float)
        flyalong.set_lights_active(False)
        dark = flyalong.render(15.0).astype(float)
    centre = (slice(40, 80), slice(60, 100))
    assert lit[centre].mean() > 3.0 * dark[centre].mean() + 5.0
    assert dark.mean() < 20.0, "the church interior is dark without the lights"


def test_renderer_fails_loudly_without_gl(monkeypatch: pytest.MonkeyPatch) -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    monkeypatch.setattr(mujoco, "GLContext", None)
    with pytest.raises(render.RenderBackendError) as caught:
        render.make_renderer(model, 64, 48)
    message = str(caught.value)
    assert "MUJOCO_GL" in message
    for package in ("libegl1", "libegl-mesa0", "libgl1-mesa-dri"):
        assert package in message


def test_mujoco_imported_before_the_backend_was_chosen_is_reported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(render, "backend_read_by_mujoco", lambda: "")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(render.RenderBackendError, match="imported before MUJOCO_GL was set"):
        render.check_gl_backend()


def test_renderer_reports_a_failing_context(monkeypatch: pytest.MonkeyPatch) -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("eglInitialize failed")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(render.RenderBackendError, match="eglInitialize failed"):
        render.make_renderer(model, 64, 48)


def test_renderer_renders_and_checks_the_buffer_size() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><visual><global offwidth="64" offheight="48"/></visual><worldbody>'
        '<light pos="0 0 3" dir="0 0 -1"/><geom type="sphere" size="0.5" rgba="1 1 1 1"/>'
        "</worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="offscreen buffer"):
        render.make_renderer(model, 128, 48)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with render.make_renderer(model, 64, 48) as renderer:
        renderer.update_scene(data)
        image = renderer.render()
    assert image.shape == (48, 64, 3) and image.max() > 100
