"""The command line: help, error printing, bundled file lookup."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lightcrew import cli, paths
from lightcrew.errors import InputError


def test_help_lists_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMAND_MODULES:
        assert name in out


def test_console_script_runs() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "lightcrew.cli", "--help"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "usage: lightcrew" in result.stdout


def test_input_error_is_printed_without_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def failing_handler(args: object) -> int:
        raise InputError("mission.toml", "path[2].t_s", "times must increase", "make t_s > 4.0")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser.set_defaults(handler=failing_handler)
    parser._subparsers._group_actions[0].choices["info"].set_defaults(handler=failing_handler)
    status = cli.main(["info"])
    err = capsys.readouterr().err
    assert status == 2
    assert "mission.toml: path[2].t_s: times must increase. Fix: make t_s > 4.0" in err
    assert "Traceback" not in err


def test_bundled_folders_resolve() -> None:
    assert (paths.assets_dir() / "__init__.py").is_file()
    assert (paths.scenes_dir() / "__init__.py").is_file()
    with pytest.raises(ValueError, match="unknown airframe variant"):
        paths.quadrotor_xml("tricopter")
