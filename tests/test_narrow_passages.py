"""Narrow-passage fixtures (tests/data/narrow, tools/scenegen/narrow_passages.py), validate's
warning for openings the crew cannot pass (controllers/passages.py), and one noisy flight
through the chapel gate of issue 22."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.passages import narrow_openings
from lightcrew.mission.loader import load_mission
from lightcrew.mission.overrides import load_mission_with_overrides
from lightcrew.sim.airframe import hull_reach_m
from lightcrew.sim.scene import load_scene

REPO = Path(__file__).resolve().parents[1]
NARROW = REPO / "tests" / "data" / "narrow"
sys.path.insert(0, str(REPO / "tools"))

from scenegen.narrow_passages import (  # noqa: E402
    FIXTURES,
    NOISE,
    Fixture,
    write_all,
    write_fixture,
)

DEFAULT_MARGINS = {"limits.r_a_m": 1.0, "limits.r_s_m": 2.0}


def _openings(warnings) -> list[str]:
    return [w for w in warnings if "passes an opening" in w]


def test_committed_fixtures_are_what_the_generator_writes(tmp_path: Path) -> None:
    write_all(tmp_path)
    generated = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    committed = sorted(p.relative_to(NARROW) for p in NARROW.rglob("*") if p.is_file())
    assert generated == committed
    for relative in generated:
        assert (tmp_path / relative).read_bytes() == (NARROW / relative).read_bytes(), relative


@pytest.mark.parametrize("fixture", FIXTURES, ids=lambda f: f.name)
def test_fixtures_follow_the_convention_and_validate_without_an_opening_warning(
    fixture: Fixture,
) -> None:
    info, model = load_scene(NARROW / fixture.name / "scene.xml")
    assert [o.name for o in info.oois] == ["altarpiece"]
    for mission_file in sorted((NARROW / fixture.name / "missions").glob("*.toml")):
        mission = load_mission(mission_file)
        assert _openings(mission.warnings) == [], mission_file
        duration = mission.path.times_s[-1] + mission.hold_s
        assert 20.0 <= duration <= 30.0
        assert [s.technique for s in mission.path.segments] == ["three_point"]
    if fixture.kind == "gate":  # the gate really is that wide, in a grille that thin
        world = ObstacleMap.from_model(model)
        grille = [o for o in world.obstacles if o.body.startswith("obstacle_grille")]
        assert len(grille) == 2
        assert all(min(o.size_m) * 2 == pytest.approx(fixture.thickness_m) for o in grille)
        assert 0.05 <= fixture.thickness_m <= 0.1
        assert world.signed_distance(np.array([[0.0, 0.0, 1.6]]))[0] == pytest.approx(
            fixture.width_m / 2
        )


@pytest.mark.parametrize(
    "fixture", [f for f in FIXTURES if f.r_a_m is not None], ids=lambda f: f.name
)
def test_at_the_default_margins_validate_names_the_opening_and_the_margin(
    fixture: Fixture,
) -> None:
    mission_file = NARROW / fixture.name / "missions" / f"{fixture.name}_v0_6.toml"
    mission, _, _ = load_mission_with_overrides(mission_file, DEFAULT_MARGINS)
    (warning,) = _openings(mission.warnings)
    width = float(re.search(r"about ([0-9.]+) m wide", warning).group(1))
    assert width == pytest.approx(fixture.width_m, abs=0.06)
    kind = "grille" if fixture.kind == "gate" else "pilaster"
    assert f"obstacle_{kind}_north" in warning and f"obstacle_{kind}_south" in warning
    limit = float(re.search(r"lower limits.r_a_m to at most ([0-9.]+) m", warning).group(1))
    assert fixture.r_a_m <= limit + 1e-9  # the fixture's own margin is what the fix asks
    assert limit == pytest.approx(fixture.width_m / 2 - 0.1, abs=0.04)
    # ... and with that margin the warning is gone
    lowered = {"limits.r_a_m": limit, "limits.r_s_m": limit + 0.3}
    mission, _, _ = load_mission_with_overrides(mission_file, lowered)
    assert _openings(mission.warnings) == []


def test_a_lamp_over_the_path_is_no_opening_the_crew_can_go_round() -> None:
    mission, _, _ = load_mission_with_overrides(
        NARROW / "low_lamp" / "missions" / "low_lamp_v0_6.toml", DEFAULT_MARGINS
    )
    assert _openings(mission.warnings) == []
    assert any("obstacle_lamp, within r_a_m" in w for w in mission.warnings)


def test_a_gate_no_uav_can_pass_says_so(tmp_path: Path) -> None:
    (mission_file, _) = write_fixture(
        tmp_path, Fixture("gate_1_0", "a 1.0 m gate", 0.45, "gate", 1.0, 0.05)
    )
    (warning,) = _openings(load_mission(mission_file).warnings)
    assert "about 1.00 m wide" in warning
    assert "no UAV passes it" in warning and "route the path through a wider one" in warning


def test_corners_and_bundled_missions_have_no_opening_warning() -> None:
    for mission_file in (
        REPO / "tests" / "data" / "tiny_mission.toml",  # starts 1 m from a corner
        REPO / "scenes" / "saint_nicholas" / "missions" / "ci_short.toml",
    ):
        assert _openings(load_mission(mission_file).warnings) == [], mission_file


def test_narrow_openings_measures_the_gate_in_its_cross_section() -> None:
    _, model = load_scene(NARROW / "gate_1_6" / "scene.xml")
    world = ObstacleMap.from_model(model)
    path = np.array([[-2.0, 0.3, 1.6], [2.0, 0.3, 1.6]])  # off the gate's centre line
    (opening,) = narrow_openings(path, world, threshold_m=1.1, free_m=hull_reach_m())
    assert opening.leg == 0 and opening.fraction == pytest.approx(0.5, abs=0.03)
    assert opening.width_m == pytest.approx(1.6, abs=0.06)  # the gate, not the path's 0.5 m
    assert opening.bounded_by == ("obstacle_grille_north", "obstacle_grille_south")
    far = np.array([[-2.0, 0.0, 1.6], [-1.5, 0.0, 1.6]])
    assert narrow_openings(far, world, threshold_m=1.1, free_m=hull_reach_m()) == []


@pytest.mark.slow
def test_the_crew_passes_the_chapel_gate_at_1_5_m_s_under_noise(tmp_path: Path) -> None:
    """Issue 22's chapel: a 1.6 m gate in a 0.1 m grille, r_a 0.6 m, at 1.5 m/s, noisy."""
    import pandas as pd

    from lightcrew.run.config import RunConfig
    from lightcrew.run.runner import MissionRun

    mission_file = NARROW / "gate_1_6" / "missions" / "gate_1_6_v1_5.toml"
    mission, scene, model = load_mission_with_overrides(mission_file, {"fault": [NOISE]})
    config = RunConfig(
        out_dir=tmp_path / "run", seed=0, video=None, scoring=False, plots=False, progress=False
    )
    result = MissionRun(mission, scene, model, config).run()
    metrics = result.metrics
    assert result.completed
    assert metrics.flight.collisions == 0
    # The documented hull margins (the safety filter's 0.1 m), and no episode below them.
    assert metrics.flight.min_clearance_m >= 0.1
    assert metrics.flight.min_separation_m >= 0.1
    assert not [e for e in metrics.events if e.kind == "margin_undercut"]
    assert sum(metrics.safety_filter["setpoints_changed"].values()) > 0
    for uav in ("leader", "key", "fill"):  # all three went through the gate, one by one
        track = pd.read_parquet(tmp_path / "run" / "trajectories" / f"{uav}.parquet")
        assert track["x_m"].iloc[0] < -1.0 and track["x_m"].iloc[-1] > 0.5, uav
