"""Hostile input (issue 7, part 4): random and mutated mission files, scene references and CLI
arguments give only clear errors (exit 2, one line ``lightcrew <cmd>: error: ... Fix: ...``)
or success (exit 0) -- never a traceback, never a hang.

The mutations start from the bundled ``ci_short.toml``. The scene is compiled once per test
session (``load_scene`` cached) so that a ``lightcrew validate`` costs milliseconds; a few
examples at the end go through the real, uncached path and a subprocess. No test flies: the
``run``/``check``/``preview``/``batch`` properties only ever get missions that cannot load.
"""

from __future__ import annotations

import copy
import functools
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, currently_in_test_context, event, given, settings
from hypothesis import strategies as st
from hypothesis_tiers import examples

from lightcrew import cli
from lightcrew.mission import loader as mission_module
from lightcrew.mission.sections import FORMATION_KEYS, MISSION_KEYS
from lightcrew.paths import scenes_dir
from lightcrew.sim.scene import load_scene

BASE_FILE = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
BASE_TEXT = BASE_FILE.read_text()
BASE = tomllib.loads(BASE_TEXT)

COMMON = settings(
    deadline=5000,  # ms per example: a hang fails the example
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,  # same examples every run: CI stays reproducible and its time stable
)


@pytest.fixture
def cached_scene(monkeypatch: pytest.MonkeyPatch) -> None:
    """Compile each scene once for the whole module (validate only reads the model)."""
    monkeypatch.setattr(mission_module, "load_scene", _cached_load_scene)


@functools.cache
def _cached_load_scene(path: Path):
    return load_scene(path)


# --- a tiny TOML writer: every table inline, so any nesting of values serialises -------------


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_dumps(table: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in table.items())


def test_writer_round_trips_the_base_mission() -> None:
    assert tomllib.loads(toml_dumps(BASE)) == BASE


# --- the property's check of a CLI outcome ------------------------------------------------------


def assert_clear_outcome(rc: int, err: str, command: str) -> None:
    """Exit 0, or exit 2 with exactly one line ``lightcrew <cmd>: error: ... Fix: ...``."""
    assert "Traceback" not in err, err
    assert "internal error" not in err, err
    assert rc in (0, 2), (rc, err)
    if currently_in_test_context():  # --hypothesis-show-statistics: which fields failed
        event(f"exit {rc}" + (": " + err.split(": ")[3][:30] if err.count(": ") > 3 else ""))
    if rc == 0:
        assert "Warning" not in err, err  # no numpy/python warning noise on a valid mission
        return
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"lightcrew {command}: error: "), err
    assert "Fix: " in lines[0], err
    assert lines[0].split("error: ", 1)[1].count(": ") >= 1, err  # where: problem


def run_cli(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str]:
    capsys.readouterr()
    rc = cli.main(argv)
    return rc, capsys.readouterr().err


def assert_argparse_or_clear(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    """As :func:`assert_clear_outcome`; argparse's own usage errors (exit 2) also pass."""
    capsys.readouterr()
    try:
        rc = cli.main(argv)
    except SystemExit as stop:
        err = capsys.readouterr().err
        assert stop.code == 2, err
        assert "Traceback" not in err
        assert err.strip().splitlines()[-1].startswith(f"lightcrew {argv[0]}: error: "), err
        return
    assert rc != 0, argv  # every mission given here is broken: nothing may fly
    assert_clear_outcome(rc, capsys.readouterr().err, argv[0])


# --- hostile values and mutations of the parsed mission --------------------------------------

HOSTILE_SCALARS = st.sampled_from(
    [
        math.nan,
        math.inf,
        -math.inf,
        10**400,
        -(10**400),
        2**63,
        1e308,
        -1e308,
        1e-308,
        -1.0,
        -7,
        0,
        0.0,
        "",
        "abc",
        "nan",
        "\u00e9\u4e2d\U0001f600",
        "a\u0000b",
        "x" * 300,
        True,
        False,
    ]
)
HOSTILE = st.recursive(
    HOSTILE_SCALARS | st.floats() | st.integers(),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.sampled_from(["a", "t_s", "kind", "x y"]), inner, max_size=3)
    ),
    max_leaves=6,
)
KEY_NAMES = st.sampled_from(
    ["t_s", "position_m", "ooi", "technique", "scene", "name", "seed", "alpha", "r_a_m", "zz", ""]
)


def _containers(table: Any, path: tuple = ()) -> list[tuple]:
    """Paths (key/index tuples) of every dict or list inside ``table``, itself included."""
    out = [path]
    items = table.items() if isinstance(table, dict) else enumerate(table)
    for key, value in items:
        if isinstance(value, dict | list):
            out += _containers(value, (*path, key))
    return out


def _get(table: Any, path: tuple) -> Any:
    for key in path:
        table = table[key]
    return table


@st.composite
def mutated_missions(draw: st.DrawFn) -> dict[str, Any]:
    table = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        node = _get(table, draw(st.sampled_from(_containers(table))))
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        op = draw(st.sampled_from(["delete", "retype", "insert", "duplicate", "reorder", "times"]))
        if op == "delete" and keys:
            del node[draw(st.sampled_from(keys))]
        elif op == "retype" and keys:
            node[draw(st.sampled_from(keys))] = draw(HOSTILE)
        elif op == "insert":
            if isinstance(node, dict):
                node[draw(KEY_NAMES)] = draw(HOSTILE)
            else:
                node.insert(draw(st.integers(0, len(node))), draw(HOSTILE))
        elif op == "duplicate" and keys:
            key = draw(st.sampled_from(keys))
            if isinstance(node, dict):
                node[draw(KEY_NAMES)] = copy.deepcopy(node[key])
            else:
                node.append(copy.deepcopy(node[key]))
        elif op == "reorder" and isinstance(node, list):
            node[:] = draw(st.permutations(node))
        elif op == "times":  # shuffle the waypoint times (or a segment's bounds)
            times = [w["t_s"] for w in table.get("path", []) if isinstance(w, dict) and "t_s" in w]
            for w, t in zip(table.get("path", []), draw(st.permutations(times)), strict=False):
                if isinstance(w, dict):
                    w["t_s"] = t
    return table


@settings(COMMON, max_examples=examples(150))
@given(table=mutated_missions())
def test_mutated_missions_give_clear_errors(
    table: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str], cached_scene: None
) -> None:
    path = tmp_path / "mutated.toml"
    path.write_text(toml_dumps(table), encoding="utf-8")
    rc, err = run_cli(capsys, ["validate", str(path)])
    assert_clear_outcome(rc, err, "validate")


MISSION_FIELDS = {
    "mission": list(MISSION_KEYS),
    "formation": list(FORMATION_KEYS),
    "limits": ["r_a_m", "r_s_m", "v_max_m_s", "w_max_m_s", "curvature_max_1_m"],
    "mpc": ["horizon_steps", "applied_steps", "step_s", "alpha", "accel_max_m_s2"],
}
EXTREME_NUMBERS = st.sampled_from(
    [1e308, -1e308, 1e-308, 5e-324, 10**400, 2**63, 0, -1, 1e15, 1e-15, math.nan, math.inf]
)


@settings(COMMON, max_examples=examples(100))
@given(
    section=st.sampled_from(sorted(MISSION_FIELDS)),
    data=st.data(),
    value=EXTREME_NUMBERS | st.floats(allow_nan=True, allow_infinity=True),
)
def test_extreme_numbers_in_every_section(
    section: str,
    data: st.DataObject,
    value: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    cached_scene: None,
) -> None:
    table = copy.deepcopy(BASE)
    key = data.draw(st.sampled_from(MISSION_FIELDS[section]))
    table.setdefault(section, {})[key] = value
    path = tmp_path / "extreme.toml"
    path.write_text(toml_dumps(table), encoding="utf-8")
    rc, err = run_cli(capsys, ["validate", str(path)])
    assert_clear_outcome(rc, err, "validate")


@settings(COMMON, max_examples=examples(80))
@given(
    where=st.sampled_from(["path", "segment"]),
    index=st.integers(0, 5),
    key=st.sampled_from(["t_s", "position_m", "t_start_s", "t_end_s", "target_lux", "ooi"]),
    value=HOSTILE | EXTREME_NUMBERS | st.lists(EXTREME_NUMBERS, min_size=3, max_size=3),
)
def test_hostile_waypoint_and_segment_fields(
    where: str,
    index: int,
    key: str,
    value: Any,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    cached_scene: None,
) -> None:
    table = copy.deepcopy(BASE)
    blocks = table[where]
    blocks[index % len(blocks)][key] = value
    path = tmp_path / "fields.toml"
    path.write_text(toml_dumps(table), encoding="utf-8")
    rc, err = run_cli(capsys, ["validate", str(path)])
    assert_clear_outcome(rc, err, "validate")


@settings(COMMON, max_examples=examples(150))
@given(data=st.data())
def test_truncated_and_corrupted_text(
    data: st.DataObject, tmp_path: Path, capsys: pytest.CaptureFixture[str], cached_scene: None
) -> None:
    raw = BASE_TEXT.encode()
    kind = data.draw(st.sampled_from(["truncate", "inject", "overwrite", "garbage"]))
    if kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    elif kind == "inject":
        at = data.draw(st.integers(0, len(raw)))
        raw = raw[:at] + data.draw(st.binary(min_size=1, max_size=12)) + raw[at:]
    elif kind == "overwrite":
        at = data.draw(st.integers(0, len(raw) - 1))
        chunk = data.draw(st.binary(min_size=1, max_size=8))
        raw = raw[:at] + chunk + raw[at + len(chunk) :]
    else:
        raw = data.draw(st.binary(max_size=300))
    path = tmp_path / "corrupt.toml"
    path.write_bytes(raw)
    rc, err = run_cli(capsys, ["validate", str(path)])
    assert_clear_outcome(rc, err, "validate")


# --- scene references ----------------------------------------------------------------------


def _scene_refs(tmp: Path) -> list[str]:
    (tmp / "junk.xml").write_bytes(b"\x00\xff\xfe garbage \x89PNG")
    (tmp / "empty.xml").write_bytes(b"")
    (tmp / "plain.xml").write_text("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    (tmp / "folder").mkdir(exist_ok=True)
    return [
        "no_such_scene",
        "../no/such/scene.xml",
        "/dev/null",
        "/",
        str(tmp),
        "folder",
        "junk.xml",
        "empty.xml",
        "plain.xml",
        "mission.toml",  # the mission file itself
        str(BASE_FILE),
        "",
        ".",
        "a\u0000b",
        "x" * 400,
        "x/" * 3000,
        "saint_nicholas/../saint_nicholas",
        "\u4e2d\u6587",
        "~/scene.xml",
    ]


@settings(COMMON, max_examples=examples(40))
@given(choice=st.integers(0, 18), name=st.text(max_size=40))
def test_bad_scene_references(
    choice: int, name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], cached_scene: None
) -> None:
    refs = _scene_refs(tmp_path)
    table = copy.deepcopy(BASE)
    table["mission"]["scene"] = refs[choice % len(refs)] if choice < len(refs) else name
    path = tmp_path / "mission.toml"
    path.write_text(toml_dumps(table), encoding="utf-8")
    rc, err = run_cli(capsys, ["validate", str(path)])
    assert_clear_outcome(rc, err, "validate")


# --- mission paths and CLI arguments of every command (nothing flies) ----------------------


def _broken_missions(tmp: Path) -> list[str]:
    (tmp / "empty.toml").write_bytes(b"")
    (tmp / "binary.toml").write_bytes(bytes(range(256)))
    (tmp / "dir.toml").mkdir(exist_ok=True)
    (tmp / "half.toml").write_text(BASE_TEXT[: len(BASE_TEXT) // 2])
    return [
        str(tmp / "missing.toml"),
        str(tmp / "empty.toml"),
        str(tmp / "binary.toml"),
        str(tmp / "dir.toml"),
        str(tmp / "half.toml"),
        str(tmp),
        "/dev/null",
        "",
        "a\u0000b.toml",
        "x" * 5000,
    ]


NUMBER_ARGS = st.sampled_from(
    ["nan", "inf", "-inf", "-1", "0", "-0", "1e400", "1" + "0" * 400, "abc", "", "0x10", "1.5"]
)


@settings(COMMON, max_examples=examples(100))
@given(
    command=st.sampled_from(["validate", "run", "check", "preview", "batch"]),
    mission=st.integers(0, 9),
    options=st.lists(
        st.tuples(
            st.sampled_from(
                [
                    "--seed",
                    "--seeds",
                    "--duration",
                    "--timeout",
                    "--fps",
                    "--width",
                    "--height",
                    "--max-frames",
                    "--workers",
                ]
            ),
            NUMBER_ARGS,
        ),
        max_size=3,
    ),
)
def test_cli_arguments_of_every_command(
    command: str,
    mission: int,
    options: list[tuple[str, str]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    accepted = {
        "validate": set(),
        "run": {
            "--seed",
            "--duration",
            "--timeout",
            "--fps",
            "--width",
            "--height",
            "--max-frames",
        },
        "check": {"--seeds", "--duration", "--timeout", "--workers"},
        "preview": {"--fps", "--width", "--height", "--max-frames"},
        "batch": {"--workers"},
    }[command]
    argv = [command, _broken_missions(tmp_path)[mission]]
    for flag, value in options:
        if flag in accepted:
            argv += [f"{flag}={value}"]  # "=" so that "-1" is a value, not an option
    if command in ("run", "check", "preview"):
        argv += ["--out", str(tmp_path / "out")]
    if command == "run":
        argv += ["--no-video", "--no-scoring", "--quiet"]
    assert_argparse_or_clear(capsys, argv)


@pytest.mark.parametrize("command", ["validate", "run", "check", "preview", "batch"])
def test_an_empty_path_is_a_usage_error(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``Path("")`` is the current folder: ``lightcrew run ""`` once flew the default mission."""
    argv = [command, ""]
    if command in ("run", "check", "preview"):
        argv += ["--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    assert stop.value.code == 2
    assert "empty path" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


VALID_FAULT_SPECS = [
    "follower_stop:fill@20",
    "gust:leader@10,force_n=0;3;0,duration_s=2",
    "plan_drop:key@5,probability=0.5,latency_s=0.3",
    "localisation_noise@0,position_std_m=0.02,neighbour_std_m=0.05",
    "motor_loss:key@12,motor=2,thrust_loss=0.3",
    "solver_failure:leader@16,duration_s=2,mode=timeout",
]
FAULT_MUTATIONS = st.sampled_from(
    ["", "@", ":", ",", "=", ";", "nan", "inf", "-1", "1e400", "\x00", "leader", "back", "x=1"]
)


@st.composite
def fault_specs(draw) -> str:
    """A valid --fault text with random pieces replaced, inserted or cut, or random text."""
    if draw(st.booleans()):
        return draw(st.text(max_size=40))
    text = draw(st.sampled_from(VALID_FAULT_SPECS))
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 6)))
        text = text[:i] + draw(FAULT_MUTATIONS) + text[j:]
    return text


@settings(COMMON, max_examples=examples(150))
@given(spec=fault_specs())
def test_fault_specs_give_clear_errors(spec: str, cached_scene: None) -> None:
    from lightcrew.errors import MissionError
    from lightcrew.mission.overrides import load_mission_with_faults

    mission_path = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"
    try:
        mission = load_mission_with_faults(mission_path, [spec])[0]
    except MissionError as error:
        assert error.field and error.fix, error
        assert "--fault" in str(error) or "fault[" in (error.field or ""), error
        return
    (fault,) = mission.faults
    assert all(v == v for v in fault.params.values() if isinstance(v, float))  # no NaN got in


@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_fault_flag_stops_before_flying(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = str(scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml")
    argv = [command, mission, "--out", str(tmp_path / "out"), "--fault", "gust@5,force_n=1;2"]
    rc, err = run_cli(capsys, argv)
    assert rc == 2
    assert_clear_outcome(rc, err, command)
    assert "--fault" in err and "force_n" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# --- the uncached path, subprocesses and the last line of defence ---------------------------


def test_uncached_validate_of_bad_scenes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for ref in ("junk.xml", "empty.xml", "plain.xml", "folder", "x" * 400, "a\u0000b"):
        table = copy.deepcopy(BASE)
        table["mission"]["scene"] = ref
        path = tmp_path / "mission.toml"
        path.write_text(toml_dumps(table), encoding="utf-8")
        _scene_refs(tmp_path)
        rc, err = run_cli(capsys, ["validate", str(path)])
        assert rc == 2
        assert_clear_outcome(rc, err, "validate")


@pytest.mark.parametrize(
    "argv",
    [
        ["validate", "{binary}"],
        ["run", "{binary}", "--seed=-1"],
        ["check", "{missing}", "--duration=nan"],
    ],
)
def test_subprocess_gives_one_line_and_exit_2(tmp_path: Path, argv: list[str]) -> None:
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 4)
    files = {"binary": str(tmp_path / "binary.toml"), "missing": str(tmp_path / "missing.toml")}
    argv = [a.format(**files) for a in argv]
    env = {k: v for k, v in os.environ.items() if k != "LIGHTCREW_DEBUG"}
    done = subprocess.run(
        [sys.executable, "-m", "lightcrew.cli", *argv, "--out", str(tmp_path / "o")]
        if argv[0] != "validate"
        else [sys.executable, "-m", "lightcrew.cli", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=tmp_path,
    )
    assert_clear_outcome(done.returncode, done.stderr, argv[0])
    assert done.returncode == 2


def test_unexpected_exception_exits_3_with_a_short_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from lightcrew.commands import validate

    def broken(path: str):
        raise ZeroDivisionError("boom\nsecond line")

    monkeypatch.setattr(validate, "summary", broken)
    monkeypatch.delenv("LIGHTCREW_DEBUG", raising=False)
    rc, err = run_cli(capsys, ["validate", str(BASE_FILE)])
    assert rc == cli.BUG_EXIT_CODE == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "internal error: ZeroDivisionError: boom second line" in lines[0]
    assert "report" in lines[0] and "LIGHTCREW_DEBUG=1" in lines[0]

    monkeypatch.setenv("LIGHTCREW_DEBUG", "1")
    rc, err = run_cli(capsys, ["validate", str(BASE_FILE)])
    assert rc == 3
    assert "Traceback" in err and "ZeroDivisionError" in err
