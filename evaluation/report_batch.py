"""The page of a batch, read from its folder only (docs/batch.md: ``results.parquet`` or
``results.csv``, ``summary.json``, ``plots/*.png``, ``runs/<run_id>/``).

:func:`batch_rows` reads the results table into one :class:`BatchRow` per run (shots lit and
lost from the flattened ``lighting[k].*`` and ``lighting_held[k].*`` columns);
:func:`write_batch_plots` draws what a reviewer asks first (the lit-segment rate and the
minimum clearance by fault kind and parameter set) into ``report_files/``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lightcrew.evaluation.report_common import MISSING, REPORT_FILES, number

LIGHTING_COLUMN = re.compile(r"^(lighting|lighting_held)\[(\d+)\]\.(\w+)$")
FAULT_KIND_COLUMN = re.compile(r"^faults\.listed\[(\d+)\]\.kind$")
NO_FAULT = "none"


@dataclass
class BatchRow:
    """One run of the batch as its table row shows it."""

    run_id: str
    mission: str
    mission_name: str
    seed: str
    faults: str
    fault_kinds: str
    parameters: str
    overrides: str
    status: str
    error: str | None
    exit_status: str
    collisions: float | None
    min_clearance_m: float | None
    min_origin_clearance_m: float | None
    r_a_m: float | None
    fov_intrusion_s: float | None
    sim_time_s: float | None
    segments: int
    lit: int
    lost: int
    unscored: int
    quality: float | None
    lost_reasons: list[str] = field(default_factory=list)
    report: str | None = None
    failure: str | None = None

    @property
    def failed_shots(self) -> bool:
        return self.lost > 0

    @property
    def safe(self) -> bool:
        return (
            self.status == "finished"
            and not self.collisions
            and not self.fov_intrusion_s
            and self.exit_status not in ("collision", "nan", "fly_away")
        )


def _cell(record: Mapping[str, Any], key: str) -> Any:
    value = record.get(key)
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _text(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return MISSING
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _true(value: Any) -> bool:
    if isinstance(value, str):
        return value.strip().lower() == "true"
    return value is True or (isinstance(value, (int, float)) and value == 1)


def read_results(batch_dir: Path):
    """The results table (``results.parquet``, else ``results.csv``) as a pandas frame."""
    import pandas as pd

    parquet, csv = batch_dir / "results.parquet", batch_dir / "results.csv"
    try:
        if parquet.is_file():
            return pd.read_parquet(parquet)
        if csv.is_file():
            return pd.read_csv(csv)
    except Exception as error:  # pyarrow and pandas raise many kinds for a damaged file
        raise ValueError(f"{batch_dir}: unreadable results table: {error}") from error
    raise ValueError(f"{batch_dir}: no results.parquet or results.csv: not a batch folder")


def read_summary(batch_dir: Path) -> dict[str, Any]:
    path = batch_dir / "summary.json"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return document if isinstance(document, dict) else {}


def _row(record: Mapping[str, Any], batch_dir: Path) -> BatchRow:
    segments: dict[int, dict[str, dict[str, Any]]] = {}
    kinds: dict[int, str] = {}
    for key in record:
        match = LIGHTING_COLUMN.match(str(key))
        if match:
            source, index, name = match.group(1), int(match.group(2)), match.group(3)
            segments.setdefault(index, {}).setdefault(source, {})[name] = _cell(record, key)
            continue
        match = FAULT_KIND_COLUMN.match(str(key))
        if match and _cell(record, key) is not None:
            kinds[int(match.group(1))] = str(record[key])
    lit = lost = unscored = count = 0
    reasons: list[str] = []
    qualities = []
    for index in sorted(segments):
        lighting = segments[index].get("lighting", {})
        held = segments[index].get("lighting_held", {})
        present = any(v is not None for v in lighting.values()) or any(
            v is not None for v in held.values()
        )
        if not present:
            continue
        count += 1
        quality = number(lighting.get("quality"))
        if quality is not None:
            qualities.append(quality)
        is_lost = False
        for source in (lighting, held):
            if _true(source.get("shot_lost")):
                is_lost = True
                reason = source.get("shot_lost_reason") or "shot lost"
                text = f"{lighting.get('ooi') or held.get('ooi') or index}: {reason}"
                if text not in reasons:
                    reasons.append(text)
        held_present = any(v is not None for v in held.values())
        if is_lost:
            lost += 1
        elif quality is not None or held_present:
            lit += 1
        else:
            unscored += 1
    run_id = _text(record.get("run_id"))
    run_dir = batch_dir / "runs" / run_id
    mission_path = _cell(record, "spec.mission") or _cell(record, "mission_file") or MISSING
    status = _text(record.get("status"))
    failure = run_dir / "failure.json"
    return BatchRow(
        run_id=run_id,
        mission=Path(str(mission_path)).stem,
        mission_name=_text(record.get("mission")),
        seed=_text(
            _cell(record, "spec.seed")
            if _cell(record, "spec.seed") is not None
            else record.get("seed")
        ),
        faults=_text(record.get("spec.faults")),
        fault_kinds="+".join(kinds[k] for k in sorted(kinds)) or NO_FAULT,
        parameters=_text(record.get("spec.parameters")),
        overrides=_text(record.get("spec.overrides")) if _cell(record, "spec.overrides") else "",
        status=status,
        error=_cell(record, "error"),
        exit_status=_text(record.get("exit_status")),
        collisions=number(_cell(record, "collisions")),
        min_clearance_m=number(_cell(record, "min_clearance_m")),
        min_origin_clearance_m=number(_cell(record, "min_origin_clearance_m")),
        r_a_m=number(_cell(record, "r_a_m")),
        fov_intrusion_s=number(_cell(record, "fov_intrusion_s")),
        sim_time_s=number(_cell(record, "sim_time_s")),
        segments=count,
        lit=lit,
        lost=lost,
        unscored=unscored,
        quality=sum(qualities) / len(qualities) if qualities else None,
        lost_reasons=reasons,
        failure=f"runs/{run_id}/failure.json" if failure.is_file() else None,
    )


def batch_rows(batch_dir: Path) -> list[BatchRow]:
    """One row per run of the results table, in its order."""
    frame = read_results(batch_dir)
    return [_row(record, batch_dir) for record in frame.to_dict("records")]


def _groups(rows: Sequence[BatchRow]) -> tuple[list[str], list[str]]:
    kinds = sorted({r.fault_kinds for r in rows}, key=lambda k: (k != NO_FAULT, k))
    parameters = sorted({r.parameters for r in rows}, key=lambda p: (p != "default", p))
    return kinds, parameters


def write_batch_plots(rows: Sequence[BatchRow], folder: Path) -> list[dict[str, str]]:
    """``lit_rate.png`` and ``min_clearance.png`` in ``folder`` (by fault kind and parameter
    set); returns ``{"file", "title"}`` per plot, paths relative to the folder's parent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    finished = [r for r in rows if r.status == "finished"]
    if not finished:
        return []
    folder.mkdir(parents=True, exist_ok=True)
    kinds, parameters = _groups(finished)
    width = 0.8 / max(len(parameters), 1)
    written = []

    fig, ax = plt.subplots(
        figsize=(max(5.0, 1.3 * len(kinds) * max(1, len(parameters)) ** 0.5 + 2), 3.6)
    )
    for j, parameter in enumerate(parameters):
        for i, kind in enumerate(kinds):
            part = [r for r in finished if r.fault_kinds == kind and r.parameters == parameter]
            total = sum(r.segments for r in part)
            if not total:
                continue
            lit = sum(r.lit for r in part)
            x = i - 0.4 + width * (j + 0.5)
            ax.bar(x, lit / total, width * 0.9, color=f"C{j}", label=parameter if i == 0 else None)
            ax.text(x, lit / total + 0.02, f"{lit}/{total}", ha="center", va="bottom", fontsize=8)
    ax.set(xticks=range(len(kinds)), ylim=(0, 1.15), ylabel="segments lit (share)")
    ax.set_xticklabels(kinds, fontsize=8)
    ax.set_xlabel("fault kind(s) of the run")
    ax.set_title("lit-segment rate", fontsize=10)
    ax.legend(title="parameters", fontsize=8, title_fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(folder / "lit_rate.png", dpi=100)
    plt.close(fig)
    written.append(
        {
            "file": f"{REPORT_FILES}/lit_rate.png",
            "title": "Lit-segment rate by fault kind and parameter set (lit / segments above each "
            "bar)",
        }
    )

    fig, ax = plt.subplots(
        figsize=(max(5.0, 1.3 * len(kinds) * max(1, len(parameters)) ** 0.5 + 2), 3.6)
    )
    r_a = [r.r_a_m for r in finished if r.r_a_m is not None]
    for j, parameter in enumerate(parameters):
        for i, kind in enumerate(kinds):
            part = [r for r in finished if r.fault_kinds == kind and r.parameters == parameter]
            values = [r.min_clearance_m for r in part if r.min_clearance_m is not None]
            x = i - 0.4 + width * (j + 0.5)
            if values:
                ax.scatter(
                    [x] * len(values),
                    values,
                    color=f"C{j}",
                    zorder=3,
                    label=parameter if i == 0 else None,
                )
    if r_a:
        ax.axhline(min(r_a), color="tab:red", linestyle="--", label=f"r_a {min(r_a):g} m")
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set(xticks=range(len(kinds)), ylabel="min clearance to the scene, m")
    ax.set_xticklabels(kinds, fontsize=8)
    ax.set_xlabel("fault kind(s) of the run")
    ax.set_title("minimum clearance of each run", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "min_clearance.png", dpi=100)
    plt.close(fig)
    written.append(
        {
            "file": f"{REPORT_FILES}/min_clearance.png",
            "title": "Minimum clearance (collision geoms to the scene) of each run, the "
            "mission's r_a dashed",
        }
    )
    return written


def batch_verdict(rows: Sequence[BatchRow]) -> dict[str, Any]:
    finished = [r for r in rows if r.status == "finished"]
    failed = [r for r in rows if r.status != "finished"]
    completed = [r for r in finished if r.exit_status == "completed"]
    unsafe = [r for r in finished if not r.safe]
    collisions = int(sum(r.collisions or 0 for r in finished))
    intrusions = [r for r in finished if r.fov_intrusion_s]
    clearances = [r.min_clearance_m for r in finished if r.min_clearance_m is not None]
    segments = sum(r.segments for r in finished)
    lit = sum(r.lit for r in finished)
    lost = sum(r.lost for r in finished)
    runs_lost = sum(1 for r in finished if r.lost)
    parts = [
        f"{len(rows)} runs: {len(finished)} finished, {len(failed)} failed, "
        f"{len(completed)} completed",
    ]
    if unsafe:
        parts.append(
            f"NOT SAFE in {len(unsafe)} run{'s' if len(unsafe) != 1 else ''}: {collisions} "
            f"collision{'s' if collisions != 1 else ''}, {len(intrusions)} with a follower in view"
        )
    else:
        parts.append("safe: no collision, no follower in the camera's view")
    if clearances:
        parts[-1] += f" (min clearance {min(clearances):.2f} m)"
    shots = f"{lit} of {segments} shots lit"
    if lost:
        shots += f", {lost} lost in {runs_lost} run{'s' if runs_lost != 1 else ''}"
    parts.append(shots)
    return {
        "sentence": "; ".join(parts) + ".",
        "good": not failed and not unsafe and not lost and len(completed) == len(rows),
        "bad": bool(failed or unsafe or lost),
    }


def choices(rows: Sequence[BatchRow]) -> dict[str, list[str]]:
    """The values each filter offers."""

    def values(name: str) -> list[str]:
        seen = sorted({getattr(r, name) for r in rows}, key=lambda v: (len(v), v))
        return seen

    kinds = sorted({k for r in rows for k in r.fault_kinds.split("+")})
    return {
        "mission": values("mission"),
        "seed": values("seed"),
        "faults": values("faults"),
        "kind": kinds,
        "parameters": values("parameters"),
    }
