"""Batch runs (issue 8): spec expansion, overrides, both backends, resume, failures, reruns."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from lightcrew.batch.results import flatten, results_frame, row, summarize
from lightcrew.batch.runner import run_batch
from lightcrew.batch.spec import BatchSpecError, load_batch_spec
from lightcrew.batch.task import FAILED, FINISHED, run_task
from lightcrew.cli import main
from lightcrew.errors import MissionError
from lightcrew.evaluation.metrics_json import read_metrics, without_wall_clock
from lightcrew.mission.overrides import apply_overrides, load_mission_with_overrides
from lightcrew.paths import scenes_dir

CI_SHORT = scenes_dir() / "saint_nicholas" / "missions" / "ci_short.toml"

# 4 runs of 2 simulated seconds each (~2 s wall in a warm worker): 2 seeds x with/without a fault.
SPEC_4 = f"""
[batch]
name = "test4"
duration_s = 2.0
scoring = false

[grid]
missions = ["{CI_SHORT}"]
seeds = [0, 1]
faults = ["none", "fill_stop"]

[[faults.fill_stop]]
kind = "follower_stop"
uav = "fill"
t_s = 1.0
params = {{ duration_s = 5.0 }}
"""


def _write(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _metrics(out: Path, run_id: str) -> dict:
    return without_wall_clock(read_metrics(out / "runs" / run_id / "metrics.json"))


@pytest.fixture(scope="module")
def local_batch(tmp_path_factory):
    """The 4-run spec flown on the local pool with 2 workers."""
    folder = tmp_path_factory.mktemp("batch_local")
    spec = load_batch_spec(_write(folder, SPEC_4))
    result = run_batch(spec, folder / "out", workers=2, backend="local", progress=False)
    return spec, result


# -- spec and overrides (no flight) --------------------------------------------------------------
def test_overrides_set_nested_fields_create_tables_and_index_arrays():
    table = {"mission": {"name": "m"}, "segment": [{"ooi": "a"}, {"ooi": "b"}]}
    out = apply_overrides(
        table, {"mpc.alpha": 2.0, "segment[1].target_lux": 80.0, "mission.hold_s": 1}, "m.toml"
    )
    assert out["mpc"] == {"alpha": 2.0}
    assert out["segment"][1] == {"ooi": "b", "target_lux": 80.0}
    assert out["mission"] == {"name": "m", "hold_s": 1}
    assert "mpc" not in table and "target_lux" not in table["segment"][1]  # input untouched
    with pytest.raises(MissionError, match=r"segment\[5\].*2 \[\[segment\]\] entries"):
        apply_overrides(table, {"segment[5].ooi": "c"}, "m.toml")
    with pytest.raises(MissionError, match="not a table"):
        apply_overrides(table, {"mission.name.first": "x"}, "m.toml")


def test_overrides_reach_the_mission_and_bad_ones_get_the_loaders_error():
    mission, _, _ = load_mission_with_overrides(
        CI_SHORT, {"mpc.alpha": 2.0, "limits.r_a_m": 1.2, "formation.intensity_cd": 3000}
    )
    assert mission.mpc.alpha == 2.0
    assert mission.mpc.r_a_m == pytest.approx(1.2)
    assert mission.formation.intensity_cd == 3000.0
    with pytest.raises(MissionError) as error:
        load_mission_with_overrides(CI_SHORT, {"limits.r_a_m": 2.5})
    assert error.value.field == "limits.r_a_m"
    assert "override 'limits.r_a_m'" in str(error.value) and "Fix:" in str(error.value)
    with pytest.raises(MissionError, match=r"mpc\.alfa.*did you mean 'alpha'"):
        load_mission_with_overrides(CI_SHORT, {"mpc.alfa": 2.0})


def test_fault_axis_sets_the_missions_fault_list(tmp_path):
    spec = load_batch_spec(_write(tmp_path, SPEC_4))
    assert [t.run_id for t in spec.tasks] == [
        "ci_short-s0-fnone-pdefault",
        "ci_short-s0-ffill_stop-pdefault",
        "ci_short-s1-fnone-pdefault",
        "ci_short-s1-ffill_stop-pdefault",
    ]
    with_fault = spec.task("ci_short-s1-ffill_stop-pdefault")
    mission, _, _ = load_mission_with_overrides(with_fault.mission_path, with_fault.overrides)
    assert [(f.kind, f.uav, f.t_s, dict(f.params)) for f in mission.faults] == [
        ("follower_stop", "fill", 1.0, {"duration_s": 5.0})
    ]
    without = spec.task("ci_short-s0-fnone-pdefault")
    assert load_mission_with_overrides(without.mission_path, without.overrides)[0].faults == ()


def test_mission_plus_set_adds_to_the_missions_own_faults():
    spec = load_batch_spec(scenes_dir() / "batches" / "monte_carlo.toml")
    assert len(spec.tasks) == 6 * 20
    failure = next(t for t in spec.tasks if "follower_failure" in t.run_id)
    mission, _, _ = load_mission_with_overrides(failure.mission_path, failure.overrides)
    assert [f.kind for f in mission.faults] == ["follower_stop", "localisation_noise"]
    short = next(t for t in spec.tasks if t.run_id.startswith("ci_short"))
    mission, _, _ = load_mission_with_overrides(short.mission_path, short.overrides)
    assert [f.kind for f in mission.faults] == ["localisation_noise"]
    assert mission.faults[0].params["position_std_m"] == 0.01


def test_bundled_smoke_spec_is_four_runs():
    spec = load_batch_spec(scenes_dir() / "batches" / "smoke.toml")
    assert len(spec.tasks) == 4
    assert {(t.seed, t.fault_set) for t in spec.tasks} == {
        (0, "none"),
        (0, "fill_stop"),
        (1, "none"),
        (1, "fill_stop"),
    }
    assert all(Path(t.mission_path).samefile(CI_SHORT) for t in spec.tasks)


@pytest.mark.parametrize(
    ("addition", "field"),
    [
        ('[grid]\nmissions = ["{m}"]\nfaults = ["nope"]\n', "grid.faults"),
        ('[grid]\nmissions = ["missing.toml"]\n', "grid.missions[0]"),
        ('[grid]\nmissions = ["{m}"]\nseeds = [-1]\n', "grid.seeds"),
        ('[batch]\nvidoe = true\n[grid]\nmissions = ["{m}"]\n', "batch.vidoe"),
        ('[batch]\nvideo = {{ width = 321 }}\n[grid]\nmissions = ["{m}"]\n', "batch.video"),
        ('[batch]\nvideo = {{ fsp = 2.0 }}\n[grid]\nmissions = ["{m}"]\n', "batch.video.fsp"),
        ('[[run]]\nmission = "{m}"\nseed = [1, 2]\n', "run[0].seed"),
    ],
)
def test_bad_spec_names_the_field(tmp_path, addition, field):
    path = _write(tmp_path, addition.format(m=CI_SHORT))
    with pytest.raises(BatchSpecError) as error:
        load_batch_spec(path)
    assert error.value.field == field and error.value.file == str(path)


def test_flatten_and_summary_are_generic():
    metrics = {
        "mpc": {"failures": 2, "by_status": {"ok": 5}},
        "lighting": [{"quality": 0.5}, {"quality": None}],
        "outputs": ["a", "b"],
        "new_score": {"x": 1.0},
    }
    flat = flatten(metrics)
    assert flat["mpc.by_status.ok"] == 5 and flat["new_score.x"] == 1.0
    assert flat["lighting[0].quality"] == 0.5 and json.loads(flat["outputs"]) == ["a", "b"]
    spec = {"run_id": "r", "spec.mission": "m", "spec.faults": "none", "spec.parameters": "p"}
    rows = [
        row(
            {**spec, "run_id": "a"},
            FINISHED,
            None,
            {**metrics, "completed": True, "min_clearance_m": 0.7, "exit_status": "completed"},
        ),
        row(
            {**spec, "run_id": "b"},
            FINISHED,
            None,
            {
                "completed": False,
                "min_clearance_m": 0.2,
                "exit_status": "collision",
                "lighting": [{"quality": 0.9}],
            },
        ),
        row({**spec, "run_id": "c"}, FAILED, "boom", None),
    ]
    summary = summarize(results_frame(rows), "t")
    assert (summary["runs"], summary["completed"], summary["failed"]) == (3, 1, 1)
    assert summary["success_rate"] == pytest.approx(1 / 3)
    assert summary["worst_clearance_runs"][0] == {"run_id": "b", "min_clearance_m": 0.2}
    assert summary["lighting_quality"]["count"] == 2
    assert summary["lighting_quality"]["median"] == pytest.approx(0.7)
    assert summary["failures"] == [{"run_id": "c", "error": "boom"}]


# -- flights -------------------------------------------------------------------------------------
@pytest.mark.slow
def test_local_batch_writes_rows_summary_and_plots(local_batch):
    spec, result = local_batch
    out = result.out_dir
    assert (result.flown, result.skipped, result.failed) == (4, 0, 0)
    for name in ("results.parquet", "results.csv", "summary.json"):
        assert (out / name).is_file()
    for name in ("success_rates.png", "clearances.png", "lighting_quality.png"):
        assert (out / "plots" / name).stat().st_size > 1000
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["run_id"]) == [t.run_id for t in spec.tasks]
    assert set(table["status"]) == {FINISHED}
    assert list(table["spec.seed"]) == [0, 0, 1, 1] and list(table["seed"]) == [0, 0, 1, 1]
    assert table["sim_time_s"].tolist() == pytest.approx([2.0] * 4)
    assert len(pd.read_csv(out / "results.csv")) == 4
    listed = table["faults.listed[0].kind"].tolist()
    assert listed[1] == listed[3] == "follower_stop" and pd.isna(listed[0])
    assert not list((out / "runs").glob(".tmp-*"))


@pytest.mark.slow
def test_ray_backend_gives_the_same_results(local_batch, tmp_path):
    spec, local = local_batch
    result = run_batch(spec, tmp_path / "ray", workers=2, backend="ray", progress=False)
    assert (result.flown, result.failed) == (4, 0)
    for task in spec.tasks:
        assert _metrics(tmp_path / "ray", task.run_id) == _metrics(local.out_dir, task.run_id)
    ray_table = pd.read_parquet(tmp_path / "ray" / "results.parquet")
    local_table = pd.read_parquet(local.out_dir / "results.parquet")
    assert list(ray_table.columns) == list(local_table.columns)


@pytest.mark.slow
def test_any_row_rerun_alone_gives_the_same_metrics(local_batch, tmp_path):
    spec, local = local_batch
    task = spec.task("ci_short-s1-ffill_stop-pdefault")
    outcome = run_task(task, tmp_path / "runs")  # in this process, alone
    assert outcome.status == FINISHED
    assert _metrics(tmp_path, task.run_id) == _metrics(local.out_dir, task.run_id)
    assert main(["batch", str(spec.file), "--list"]) == 0


@pytest.mark.slow
def test_interrupted_batch_resumes_without_recomputing(tmp_path):
    spec = load_batch_spec(_write(tmp_path, SPEC_4))
    out = tmp_path / "out"
    seen = []

    def interrupt_after_two(outcome):
        seen.append(outcome.run_id)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(spec, out, workers=1, progress=False, on_outcome=interrupt_after_two)
    done = sorted(p.parent.name for p in (out / "runs").glob("*/metrics.json"))
    assert done == sorted(seen)
    status = pd.read_parquet(out / "results.parquet").set_index("run_id")["status"]
    assert sorted(status[status == FINISHED].index) == done  # the others: marked interrupted
    assert set(status.drop(done)) == {"interrupted"} and len(status) == 4
    stamps = {r: (out / "runs" / r / "metrics.json").stat().st_mtime_ns for r in done}

    flown = []
    result = run_batch(spec, out, workers=2, progress=False, on_outcome=flown.append)
    assert (result.skipped, result.flown) == (2, 2)
    assert sorted(o.run_id for o in flown) == sorted(set(spec_ids(spec)) - set(done))
    assert {r: (out / "runs" / r / "metrics.json").stat().st_mtime_ns for r in done} == stamps
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["run_id"]) == spec_ids(spec) and set(table["status"]) == {FINISHED}


def spec_ids(spec) -> list[str]:
    return [t.run_id for t in spec.tasks]


@pytest.mark.slow
def test_failing_run_is_recorded_while_the_others_complete(tmp_path):
    text = f"""
[batch]
duration_s = 1.0
scoring = false

[[run]]
mission = "{CI_SHORT}"
seed = 0

[[run]]
mission = "{CI_SHORT}"
seed = 0
overrides = {{ "limits.r_a_m" = 2.5 }}
"""
    spec = load_batch_spec(_write(tmp_path, text))
    out = tmp_path / "out"
    assert main(["batch", str(spec.file), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    table = pd.read_parquet(out / "results.parquet").set_index("run_id")
    good, bad = (t.run_id for t in spec.tasks)
    assert table.loc[good, "status"] == FINISHED and table.loc[good, "exit_status"] == "cut_short"
    assert table.loc[bad, "status"] == FAILED
    assert "limits.r_a_m" in table.loc[bad, "error"] and "r_s_m" in table.loc[bad, "error"]
    assert not (out / "runs" / bad / "metrics.json").exists()
    failure = json.loads((out / "runs" / bad / "failure.json").read_text())
    assert "limits.r_a_m" in failure["error"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failures"][0]["run_id"] == bad and summary["completed"] == 1


def test_documented_example_spec_loads(tmp_path):
    text = (Path(__file__).parents[1] / "docs" / "batch.md").read_text(encoding="utf-8")
    example = text.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = load_batch_spec(_write(tmp_path, example))
    assert len(spec.tasks) == 2 * 3 * 2 * 2 + 1
    assert spec.settings.video is None and spec.settings.duration_s == 20.0
    fast = spec.task("ci_short-s2-ffill_stop-pfast")
    mission, _, _ = load_mission_with_overrides(fast.mission_path, fast.overrides)
    assert (mission.mpc.alpha, mission.mpc.v_max_m_s, len(mission.faults)) == (2.0, 2.0, 2)
    assert mission.path.segments[0].target_lux == 100.0
    assert spec.tasks[-1].run_id == "side_light-s7-fnone-pfast-run0"


def test_unquoted_dotted_keys_set_one_field(tmp_path):
    text = f"""
[parameters.p]
mpc.alpha = 2.0
formation = {{ intensity_cd = 3000.0 }}

[[run]]
mission = "{CI_SHORT}"
parameters = "p"
"""
    (task,) = load_batch_spec(_write(tmp_path, text)).tasks
    assert task.overrides == {"mpc.alpha": 2.0, "formation.intensity_cd": 3000.0}
    mission, _, _ = load_mission_with_overrides(task.mission_path, task.overrides)
    assert mission.formation.followers == ("key", "fill")  # the rest of [formation] kept
    assert (mission.mpc.alpha, mission.formation.intensity_cd) == (2.0, 3000.0)
