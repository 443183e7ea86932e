"""Churches nobody tuned for, kept as fixtures (tests/data/churches/, from
tools/scenegen/random_church.py seed 0, churches 1 and 2): a hall with column rows and a screen,
and a narrow chapel with a grille and a gate. The generator still writes them byte for byte; the
missions validate (planned starts included); the chapel flies its first shot collision-free,
out of the camera's view, with the hull clearance above the documented margin."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from lightcrew.controllers.safety_filter import SafetyFilterParams
from lightcrew.mission.loader import load_mission
from lightcrew.run.config import RunConfig
from lightcrew.run.runner import run_mission

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "data" / "churches"
CHURCHES = {"church_0_01": (0, 1), "church_0_02": (0, 2)}


@pytest.mark.parametrize("name", sorted(CHURCHES))
def test_the_generator_still_writes_the_fixture(name: str, tmp_path: Path) -> None:
    sys.path.insert(0, str(REPO / "tools"))
    try:
        from scenegen.random_church import write_church
    finally:
        sys.path.remove(str(REPO / "tools"))
    seed, index = CHURCHES[name]
    write_church(tmp_path, seed, index)
    for part in ("scene.xml", "missions/tour.toml"):
        fresh = (tmp_path / name / part).read_text()
        assert fresh == (FIXTURES / name / part).read_text(), (
            f"tools/scenegen/random_church.py no longer writes {name}/{part}: regenerate the "
            "fixture (write_church(Path('tests/data/churches'), seed, index)) if that is intended"
        )


@pytest.mark.parametrize("name", sorted(CHURCHES))
def test_the_fixture_missions_are_valid(name: str) -> None:
    mission = load_mission(FIXTURES / name / "missions" / "tour.toml")
    assert len(mission.segments) >= 3
    assert {s.technique for s in mission.segments} == {"three_point", "side_light"}


@pytest.mark.slow
def test_the_narrow_chapel_flies_its_first_shot_without_touching_anything(tmp_path: Path) -> None:
    mission = FIXTURES / "church_0_02" / "missions" / "tour.toml"
    run_mission(
        mission,
        RunConfig(
            out_dir=tmp_path / "run", video=None, progress=False, scoring=False, duration_s=26.0
        ),
    )
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["exit_status"] == "cut_short"
    assert metrics["collisions"] == 0
    assert metrics["fov_intrusion_s"] == 0.0
    # The safety filter keeps each reach sphere d_min from the scene (docs/flight.md); the
    # true hull clearance is never smaller than the reach sphere's.
    assert metrics["min_clearance_m"] >= SafetyFilterParams().min_clearance_m - 0.02
