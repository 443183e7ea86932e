"""Absurd numeric options (issue 17) are usage errors naming the flag, its documented range
(lightcrew.mission.limits.OPTION_RANGES) and a fix, before anything loads or flies."""

from __future__ import annotations

from pathlib import Path

import pytest

from lightcrew import cli
from lightcrew.mission.limits import OPTION_RANGES
from lightcrew.paths import scenes_dir

CI_SHORT = str(scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml")


@pytest.mark.parametrize(
    ("command", "flag", "value"),
    [
        ("run", "--width", "100000"),
        ("run", "--height", "-1"),
        ("run", "--fps", "0"),
        ("run", "--fps", "nan"),
        ("run", "--max-frames", "10000000000"),
        ("run", "--duration", "inf"),
        ("run", "--timeout", "-5"),
        ("preview", "--width", "100000"),
        ("preview", "--fps", "inf"),
        ("check", "--duration", "nan"),
        ("check", "--timeout", "0"),
    ],
)
def test_an_out_of_range_option_names_the_flag_its_range_and_a_fix(
    command: str, flag: str, value: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    assert cli.main([command, CI_SHORT, "--out", str(out), f"{flag}={value}"]) == 2
    err = capsys.readouterr().err.strip()
    limit = OPTION_RANGES[flag]
    assert len(err.splitlines()) == 1, err  # one line, as every input error
    assert err.startswith(f"lightcrew {command}: error: {flag}: {float(value):g} is outside ")
    assert f"{limit.minimum:g}..{limit.maximum:g} {limit.unit} ({limit.why})" in err
    assert f"Fix: give {flag} within" in err
    assert not out.exists()  # nothing flown, nothing written


def test_values_inside_the_ranges_are_kept(tmp_path: Path, capsys) -> None:
    # In range: the run goes on to its next check (here a missing mission file), not refused.
    argv = ["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "out")]
    argv += ["--width", "7680", "--fps", "0.1", "--duration", "0.5", "--max-frames", "1"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "missing.toml" in err and "is outside" not in err
