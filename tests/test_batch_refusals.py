"""Batch requests refused before any run flies (issue 17): a spec's video and time settings get
the command line's ranges and message (one rule: lightcrew.mission.limits.out_of_range), and a
Ray cluster that asks for a token is exit 2 naming the address and the fix."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.batch.spec import BatchSpecError, load_batch_spec
from lightcrew.mission.limits import SPEC_FIELD_OPTIONS, out_of_range
from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
SMOKE = scenes_dir() / "batches" / "smoke.toml"


def _spec(folder: Path, batch: str) -> Path:
    path = folder / "spec.toml"
    path.write_text(
        f'[batch]\nname = "ranges"\nscoring = false\n{batch}\n\n'
        f'[grid]\nmissions = ["{CI_SHORT}"]\n',
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize(
    ("batch", "field", "key", "value"),
    [
        ("video = { width = 100000 }", "batch.video.width", "width", 100000),
        ("video = { height = 2 }", "batch.video.height", "height", 2),
        ("video = { fps = 1e9 }", "batch.video.fps", "fps", 1e9),
        ("video = { fps = nan }", "batch.video.fps", "fps", float("nan")),
        ("video = { max_frames = 10000000 }", "batch.video.max_frames", "max_frames", 10**7),
        ("duration_s = 1e6", "batch.duration_s", "duration_s", 1e6),
        ("timeout_s = 1e-6", "batch.timeout_s", "timeout_s", 1e-6),
    ],
)
def test_a_spec_setting_out_of_range_gets_the_options_range_and_message(
    tmp_path: Path, batch: str, field: str, key: str, value: float
) -> None:
    spec = _spec(tmp_path, batch)
    with pytest.raises(BatchSpecError) as refused:
        load_batch_spec(spec)
    error = refused.value
    problem, fix = out_of_range(SPEC_FIELD_OPTIONS[key], value, name=key)
    assert (error.file, error.field, error.problem, error.fix) == (str(spec), field, problem, fix)
    cli_problem, _ = out_of_range(SPEC_FIELD_OPTIONS[key], value)
    assert problem == cli_problem  # the same range and words as the command line's
    assert fix.startswith(f"give {key} within ") and f"e.g. {key} = " in fix


def test_the_cli_prints_it_as_one_line_with_exit_2(tmp_path: Path, capsys) -> None:
    spec = _spec(tmp_path, "video = { width = 100000 }")
    assert cli.main(["batch", str(spec), "--out", str(tmp_path / "out"), "--list"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"lightcrew batch: error: {spec}: batch.video.width: 100000 is outside 16..7680 px "
        "(8K UHD is the widest H.264 video). Fix: give width within 16..7680 px, e.g. "
        "width = 1280"
    )


def test_settings_inside_the_ranges_load(tmp_path: Path) -> None:
    video = "video = { width = 7680, height = 16, fps = 0.1, max_frames = 1 }"
    spec = load_batch_spec(_spec(tmp_path, f"duration_s = 3600\n{video}"))
    assert spec.settings.video.width == 7680 and spec.settings.duration_s == 3600


def test_a_ray_cluster_asking_for_a_token_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    ray = pytest.importorskip("ray")
    exceptions = pytest.importorskip("ray.exceptions")
    if not hasattr(exceptions, "AuthenticationError"):
        pytest.skip("this Ray has no token authentication")

    def refuse(*args, **kwargs):
        raise exceptions.AuthenticationError("Token authentication is enabled ...")

    monkeypatch.setattr(ray, "init", refuse)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    with socket.socket() as cluster:  # something answers the TCP connection, as a head would
        cluster.bind(("127.0.0.1", 0))
        cluster.listen()
        address = f"127.0.0.1:{cluster.getsockname()[1]}"
        argv = ["batch", str(SMOKE), "--out", str(tmp_path / "out"), "--backend", "ray"]
        assert cli.main([*argv, "--address", address, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"--address: the Ray cluster at '{address}' refused this client" in err
    assert "ray get-auth-token" in err and "Traceback" not in err
