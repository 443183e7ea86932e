"""The results of a batch: one table row per run, a summary and its plots (docs/batch.md).

Rows are the run's spec columns (``run_id``, ``spec.*``), its batch ``status`` (``finished`` /
``failed``) and ``error``, and its metrics.json flattened generically: nested tables become
dotted columns (``mpc.failures``), arrays of tables indexed ones (``lighting[0].quality``),
arrays of scalars one JSON text column. A metrics field added later simply adds a column.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

SUMMARY_SCHEMA_VERSION = 1
GROUP_COLUMNS = ("spec.mission", "spec.faults", "spec.parameters")


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Flatten a metrics.json document into ``{dotted column: scalar}``."""
    out: dict[str, Any] = {}
    if isinstance(value, Mapping):
        for key, item in value.items():
            out.update(flatten(item, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
        for index, item in enumerate(value):
            out.update(flatten(item, f"{prefix}[{index}]"))
    elif isinstance(value, list):
        out[prefix] = json.dumps(value)
    else:
        out[prefix] = value
    return out


def row(spec_columns: Mapping[str, Any], status: str, error: str | None, metrics) -> dict:
    """One results row: spec columns, status and error, then the flattened metrics."""
    return {**spec_columns, "status": status, "error": error, **flatten(metrics or {})}


def _uniform(column: pd.Series) -> pd.Series:
    """Mixed value types in one column (a number in one run, text in another) become text."""
    kinds = {
        type(v) for v in column if v is not None and not (isinstance(v, float) and np.isnan(v))
    }
    if len(kinds) <= 1 or kinds <= {int, float}:
        return column
    return column.map(lambda v: None if v is None else str(v))


def results_frame(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """The results table, one row per run in spec order, types made Parquet-safe."""
    frame = pd.DataFrame(list(rows))
    for name in frame.columns:
        if frame[name].dtype == object:
            frame[name] = _uniform(frame[name])
    return frame


def _atomic(path: Path, write) -> Path:
    temporary = path.with_name(f".{path.name}.tmp")
    write(temporary)
    os.replace(temporary, path)
    return path


def write_results(frame: pd.DataFrame, out_dir: Path) -> list[Path]:
    """``results.parquet`` and ``results.csv`` in ``out_dir``, each written atomically."""
    return [
        _atomic(out_dir / "results.parquet", lambda p: frame.to_parquet(p, index=False)),
        _atomic(out_dir / "results.csv", lambda p: frame.to_csv(p, index=False)),
    ]


def _finite(values: Iterable[Any]) -> list[float]:
    out = []
    for value in values:
        if isinstance(value, bool) or value is None:
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            continue
        if math.isfinite(number):
            out.append(number)
    return out


def distribution(values: Iterable[Any]) -> dict[str, float | int | None]:
    """``count``, ``min``, ``p25``, ``median``, ``p75``, ``max``, ``mean`` of the finite values."""
    data = _finite(values)
    if not data:
        return dict.fromkeys(("min", "p25", "median", "p75", "max", "mean"), None) | {"count": 0}
    q = np.quantile(data, [0.0, 0.25, 0.5, 0.75, 1.0])
    stats = dict(zip(("min", "p25", "median", "p75", "max"), map(float, q), strict=True))
    return {"count": len(data), **stats, "mean": float(np.mean(data))}


def quality_columns(frame: pd.DataFrame) -> list[str]:
    """Columns holding a segment's overall light quality (``lighting[k].quality``)."""
    return [c for c in frame.columns if c.startswith("lighting[") and c.endswith("].quality")]


def run_quality(frame: pd.DataFrame) -> pd.Series:
    """Mean overall light quality (0-1) of each run's scored segments (NaN: none scored)."""
    columns = quality_columns(frame)
    if not columns:
        return pd.Series(np.nan, index=frame.index)
    return frame[columns].apply(pd.to_numeric, errors="coerce").mean(axis=1, skipna=True)


def _success(frame: pd.DataFrame) -> pd.Series:
    completed = frame["completed"] if "completed" in frame else pd.Series(False, frame.index)
    flown = completed.fillna(False).astype(bool)
    if "exit_status" in frame:  # a batch's duration_s: flown as asked
        flown |= frame["exit_status"] == "cut_short"
    return (frame["status"] == "finished") & flown


def _group_summary(frame: pd.DataFrame) -> dict[str, Any]:
    finished = frame[frame["status"] == "finished"]
    clearance = finished.get("min_clearance_m", pd.Series(dtype=float))
    worst = finished.assign(_c=pd.to_numeric(clearance, errors="coerce")).nsmallest(3, "_c")
    statuses = finished.get("exit_status", pd.Series(dtype=object))
    return {
        "runs": len(frame),
        "finished": len(finished),
        "failed": int((frame["status"] == "failed").sum()),
        "completed": int(_success(frame).sum()),
        "success_rate": float(_success(frame).mean()) if len(frame) else None,
        "exit_status": {str(k): int(v) for k, v in statuses.value_counts().items()},
        "min_clearance_m": distribution(clearance),
        "min_origin_clearance_m": distribution(finished.get("min_origin_clearance_m", [])),
        "worst_clearance_runs": [
            {"run_id": r["run_id"], "min_clearance_m": r["_c"]}
            for _, r in worst.iterrows()
            if not pd.isna(r["_c"])
        ],
        "collisions": int(sum(_finite(finished.get("collisions", [])))),
        "lighting_quality": distribution(run_quality(finished)),
        "segment_quality": distribution(
            finished[quality_columns(finished)].to_numpy().ravel()
            if quality_columns(finished)
            else []
        ),
    }


def summarize(frame: pd.DataFrame, name: str) -> dict[str, Any]:
    """summary.json: totals, then the same per (mission, fault set, parameter set) group."""
    groups = []
    for keys, part in frame.groupby(list(GROUP_COLUMNS), sort=False, dropna=False):
        groups.append({**dict(zip(GROUP_COLUMNS, keys, strict=True)), **_group_summary(part)})
    failures = [
        {"run_id": r["run_id"], "error": r["error"]}
        for _, r in frame[frame["status"] == "failed"].iterrows()
    ]
    return {
        "schema_version": SUMMARY_SCHEMA_VERSION,
        "batch": name,
        **_group_summary(frame),
        "failures": failures,
        "groups": groups,
    }


def write_summary(summary: Mapping[str, Any], out_dir: Path) -> Path:
    def write(path: Path) -> None:
        with open(path, "w", encoding="utf-8") as stream:
            json.dump(summary, stream, indent=2, default=str)
            stream.write("\n")

    return _atomic(out_dir / "summary.json", write)


def _label(group: Mapping[str, Any]) -> str:
    mission = Path(str(group["spec.mission"])).stem
    return f"{mission}\n{group['spec.faults']}, {group['spec.parameters']}"


def write_plots(frame: pd.DataFrame, summary: Mapping[str, Any], out_dir: Path) -> list[Path]:
    """plots/success_rates.png, plots/clearances.png, plots/lighting_quality.png (per group)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = out_dir / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    groups = summary["groups"]
    labels = [_label(g) for g in groups]
    written = []

    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups)), 3.5))
    rates = [g["success_rate"] or 0.0 for g in groups]
    ax.bar(range(len(groups)), rates, color="tab:green")
    for i, g in enumerate(groups):
        ax.text(i, rates[i], f"{g['completed']}/{g['runs']}", ha="center", va="bottom")
    ax.set(xticks=range(len(groups)), ylim=(0, 1.1), ylabel="completed runs (share)")
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_title("success rate (completed, no failure) per group")
    fig.tight_layout()
    written.append(_save(fig, folder / "success_rates.png"))

    finished = frame[frame["status"] == "finished"]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups)), 3.5))
    for i, g in enumerate(groups):
        part = finished
        for column in GROUP_COLUMNS:
            part = part[part[column] == g[column]]
        for offset, column, color, what in (
            (-0.1, "min_clearance_m", "tab:blue", "geoms to the scene"),
            (0.1, "min_origin_clearance_m", "tab:orange", "body origins to the map"),
        ):
            values = _finite(part.get(column, []))
            label = what if i == 0 else None
            ax.scatter([i + offset] * len(values), values, color=color, zorder=3, label=label)
        r_a = _finite(part.get("r_a_m", []))
        if r_a:
            label = "r_a (bounds the origins)" if i == 0 else None
            ax.hlines(min(r_a), i - 0.4, i + 0.4, color="tab:red", label=label)
    ax.set(xticks=range(len(groups)), ylabel="min clearance, m")
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_title("worst clearance of each run")
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.tight_layout()
    written.append(_save(fig, folder / "clearances.png"))

    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups)), 3.5))
    quality = run_quality(finished)
    data = []
    for g in groups:
        mask = np.ones(len(finished), dtype=bool)
        for column in GROUP_COLUMNS:
            mask &= (finished[column] == g[column]).to_numpy()
        data.append(_finite(quality[mask]))
    if any(data):
        ax.boxplot([d if d else [np.nan] for d in data], positions=range(len(groups)))
        for i, values in enumerate(data):
            ax.scatter([i] * len(values), values, color="tab:blue", s=12, zorder=3)
    else:
        ax.text(0.5, 0.5, "no scored segment", ha="center", transform=ax.transAxes)
    ax.set(xticks=range(len(groups)), ylim=(0, 1), ylabel="mean light quality of a run (0-1)")
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_title("lighting score distribution")
    fig.tight_layout()
    written.append(_save(fig, folder / "lighting_quality.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
