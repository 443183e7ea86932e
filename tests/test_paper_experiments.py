"""The paper's experiments as docs/paper.md reproduces them (Saska et al. 2017, Sec. IV).

- the follower failure: the fill light stops dead on the route of the leader and of the key
  (``follower_failure_short.toml``), who must pass it between r_a and r_s (one slow flight);
- Fig. 3: ``plots/cost.png`` draws the whole cost of each position problem with its terms;
- eq. (4): the followers' κ term summed over the teammates (default) or of the nearest one;
- every command docs/paper.md gives parses and names files that exist.
"""

from __future__ import annotations

import math
import re
import shlex
from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from lightcrew.cli import build_parser
from lightcrew.controllers.problems import FAR_AWAY_M, follower_position_problem
from lightcrew.controllers.view_pyramid import half_angles_rad
from lightcrew.evaluation.plots import TERM_GROUPS, CostSeries, cost_series, plot_costs
from lightcrew.mission.loader import load_mission
from lightcrew.paths import scenes_dir
from lightcrew.run.config import RunConfig
from lightcrew.run.runner import run_mission

ROOT = Path(__file__).parents[1]
FAILURE_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "follower_failure_short.toml"
PAPER_DOC = ROOT / "docs" / "paper.md"


def _positions(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[["t_s", "x_m", "y_m", "z_m"]].set_index("t_s")


@pytest.mark.slow
def test_stopped_fill_is_passed_between_r_a_and_r_s(tmp_path: Path) -> None:
    """After the fill stops, an active UAV passes it within r_s but outside r_a (body
    origins), both the leader's and the key's plans react to it, nobody collides and the key
    keeps lighting the pulpit alone."""
    mission = load_mission(FAILURE_SHORT)
    (stop,) = [f for f in mission.faults if f.kind == "follower_stop"]
    assert stop.uav == "fill"
    config = RunConfig(out_dir=tmp_path, progress=False, scoring=False, video=None)
    metrics = run_mission(FAILURE_SHORT, config).metrics
    assert metrics.exit_status == "completed", metrics.exit_reason
    assert metrics.flight.collisions == 0
    tables = {
        name: pd.read_parquet(tmp_path / "trajectories" / f"{name}.parquet")
        for name in ("leader", "key", "fill")
    }
    fill = _positions(tables["fill"])
    closest = {}
    for name in ("leader", "key"):
        own = _positions(tables[name])
        after = own.index[(own.index > stop.t_s) & own.index.isin(fill.index)]
        gaps = np.linalg.norm(own.loc[after].to_numpy() - fill.loc[after].to_numpy(), axis=1)
        closest[name] = float(gaps.min())
    r_a, r_s = mission.mpc.r_a_m, mission.mpc.r_s_m
    assert all(d > r_a for d in closest.values()), closest
    assert min(closest.values()) < r_s, closest
    # The stopped fill did not move (it hovers where it stopped).
    stopped = fill.loc[fill.index > stop.t_s + 2.0].to_numpy()
    assert np.ptp(stopped, axis=0).max() < 0.3
    events = [(e.uav, e.kind) for e in metrics.events]
    detected = [e for e in metrics.events if e.uav == "fill" and e.kind.startswith("lost_")]
    assert detected and stop.t_s < detected[0].t_s <= stop.t_s + 2.0
    assert ("leader", "avoiding_lost") in events and ("key", "avoiding_lost") in events
    assert not any(kind == "role_change" for _, kind in events)  # the key stays the key
    key = tables["key"]
    flying = key[key["t_s"] > stop.t_s + 2.0]
    assert (flying["solve_status"] == "ok").mean() > 0.9
    # Fig. 3: the key's team term rises while it passes the stopped fill.
    series = cost_series(key)
    team = series.terms[TERM_GROUPS["team"]]
    assert team[series.times_s < stop.t_s].max(initial=0.0) < team.max()
    assert (tmp_path / "plots" / "cost.png").stat().st_size > 10_000


def test_cost_series_is_the_whole_cost_once_per_solve() -> None:
    table = pd.DataFrame(
        {
            "t_s": [0.0, 0.1, 0.2, 0.5, 0.6],
            "plan_t0_s": [np.nan, 0.0, 0.0, 0.5, 0.5],
            "cost_total": [np.nan, 3.0, 3.0, 6.0, 6.0],
            "cost_formation": [np.nan, 1.0, 1.0, 2.0, 2.0],
            "cost_smooth_speed": [np.nan, 0.5, 0.5, 1.0, 1.0],
            "cost_smooth_ascent": [np.nan, 0.5, 0.5, 1.0, 1.0],
            "cost_team": [np.nan, 1.0, 1.0, 2.0, 2.0],
        }
    )
    series = cost_series(table)
    np.testing.assert_array_equal(series.times_s, [0.0, 0.5])
    np.testing.assert_allclose(series.total, [3.0, 6.0])  # = cost_total
    np.testing.assert_allclose(series.terms[TERM_GROUPS["smooth_speed"]], [1.0, 2.0])
    assert set(series.terms) == {TERM_GROUPS[t] for t in ("formation", "smooth_speed", "team")}


def test_cost_plot_draws_one_panel_per_uav(tmp_path: Path) -> None:
    t = np.arange(0.0, 10.0, 0.5)
    terms = {TERM_GROUPS["path"]: 1.0 + 0.0 * t, TERM_GROUPS["team"]: np.where(t > 5, 2.0, 0.0)}
    series = cost_series(pd.DataFrame())  # a UAV without solves gets no panel
    assert len(series.times_s) == 0
    costs = {"leader": CostSeries(t, terms), "key": CostSeries(t, terms), "fill": series}
    one = plot_costs(tmp_path / "one.png", {"leader": costs["leader"]}, switches=[(5.0, "→ b")])
    two = plot_costs(tmp_path / "two.png", costs, events=[(6.0, "fill: lost_plan_timeout")])
    with Image.open(one) as a, Image.open(two) as b:
        assert b.size[1] > a.size[1]  # two panels are taller than one


def _team_cost(kappa_of_nearest: bool) -> float:
    problem = follower_position_problem(2, 2, 0, kappa_of_nearest)
    half_h, half_v = half_angles_rad(90.0, 4 / 3)
    values = {
        "pose0": [0, 0, 1.5, 0], "u_prev": [1.0, 0.0, 0.0], "step_s": 0.5, "obstacles": [],
        # Two teammates' plans: one 1.5-1.58 m from p(1), p(2); one 1.68-1.6 m.
        "others": [[[0.5, 1.5, 1.5]] * 2, [[1.0, -1.6, 1.5]] * 2],
        "desired_position": [[0.5, 0.0, 1.5], [1.0, 0.0, 1.5]],
        "camera_position": [[FAR_AWAY_M, 0.0, 1.5]] * 2, "camera_yaw": [0.0, 0.0],
        "camera_pitch": [0.0, 0.0], "camera_yaw_intended": [0.0, 0.0],
        "half_h": half_h, "half_v": half_v,
        "vartheta": 1.5, "iota1": 0.5, "iota2": 0.5, "iota3": 0.1, "kappa": 0.1, "lam": 0.1,
        "mu": 0.1, "r_s": 2.0, "r_a": 1.0, "d_s": 1.0, "d_a": 0.3,
        "z_min": 0.0, "z_max": 10.0, "accel_max": 10.0, "lateral_accel_max": 10.0,
    }  # fmt: skip
    p = np.zeros(problem.layout.size)
    for name, value in values.items():
        if np.size(value):
            problem.layout.pack(p, name, value)
    function = ca.Function("f", [problem.x, problem.p], [problem.term_costs()])
    terms = function(np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0]), p).full().ravel()
    return float(dict(zip(problem.term_names, terms, strict=True))["team"])


def test_kappa_sums_over_teammates_or_takes_the_nearest_as_eq_4() -> None:
    def barrier(d: float) -> float:
        return ((d - 2.0) / (d - 1.0)) ** 2

    # p(1) = (0.5, 0, 1.5), p(2) = (1, 0, 1.5): distances to each teammate's nearest plan point.
    first = [1.5, math.hypot(0.5, 1.6)]
    second = [math.hypot(0.5, 1.5), 1.6]
    summed = 0.1 / 2 * sum(barrier(d) for d in first + second)
    nearest = 0.1 / 2 * (barrier(min(first)) + barrier(min(second)))
    assert _team_cost(False) == pytest.approx(summed)
    assert _team_cost(True) == pytest.approx(nearest)
    assert nearest < summed


def _doc_commands() -> list[str]:
    text = PAPER_DOC.read_text()
    blocks = re.findall(r"```(?:bash|sh)\n(.*?)```", text, flags=re.S)
    lines = [line.strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def test_every_command_in_docs_paper_parses_and_names_existing_files() -> None:
    commands = _doc_commands()
    assert len(commands) >= 4
    parser = build_parser()
    for command in commands:
        argv = shlex.split(command)
        if argv[0] == "lightcrew":
            parser.parse_args(argv[1:])  # exits (SystemExit) on a bad command line
            paths = [a for a in argv[2:] if a.endswith(".toml")]
        else:
            assert argv[:1] == ["python"], command
            paths = [argv[1]]
        for path in paths:
            assert (ROOT / path).is_file(), f"{command}: {path} does not exist"
    for mission in {a for c in commands for a in shlex.split(c) if a.endswith(".toml")}:
        if "/missions/" in mission:
            load_mission(ROOT / mission)  # a valid mission, not only a file
