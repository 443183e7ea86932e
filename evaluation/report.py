"""HTML reports restorers open in a browser: ``report.html`` in a run folder and in a batch
folder (issue 20; the files they read: docs/outputs.md, docs/batch.md).

:func:`write_run_report` builds the page of one run from the files in its folder only
(``metrics.json``, ``trajectories/``, ``plots/*.png``, ``lighting/*.png``, ``preview.mp4``,
``overview.mp4``); :func:`write_batch_report` builds the page of a batch from its results table,
``summary.json`` and plots, and writes the report of every run of the batch that has none.
Both work on folders written before the report existed (``lightcrew report DIR``).

The pages are self-contained (inline CSS and a few lines of inline JavaScript, relative links
to the folder's own files, no network) and escape every value (Jinja2 autoescape). Derived
images (each segment's frame cut out of its contact sheet, the batch's plots) go to
``report_files/`` beside the page.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lightcrew.evaluation.report_batch import (
    batch_rows,
    batch_verdict,
    choices,
    read_summary,
    write_batch_plots,
)
from lightcrew.evaluation.report_common import (
    REPORT_FILES,
    REPORT_NAME,
    build_machine,
    number,
    render,
    write_atomic,
)
from lightcrew.evaluation.report_run import run_context

__all__ = [
    "REPORT_NAME",
    "is_batch_folder",
    "is_run_folder",
    "render_batch_report",
    "render_run_report",
    "write_batch_report",
    "write_run_report",
]

BATCH_PLOTS = (
    (
        "plots/success_rates.png",
        "Share of completed runs per (mission, fault set, parameter set) group",
    ),
    ("plots/clearances.png", "Worst clearance of each run per group, r_a as a red line"),
    ("plots/lighting_quality.png", "Mean light quality of each run per group"),
)


def is_run_folder(path: Path) -> bool:
    return (path / "metrics.json").is_file()


def is_batch_folder(path: Path) -> bool:
    return (path / "results.parquet").is_file() or (path / "results.csv").is_file()


def render_run_report(run_dir: Path) -> str:
    """The HTML of ``run_dir``'s report (writes its derived frames into ``report_files/``)."""
    return render("run.html.j2", **run_context(Path(run_dir)))


def write_run_report(run_dir: Path) -> Path:
    """Write ``run_dir/report.html`` from the files in ``run_dir``; returns its path.

    Raises ``ValueError`` naming the file when ``run_dir`` has no readable metrics.json.
    """
    run_dir = Path(run_dir)
    return write_atomic(run_dir / REPORT_NAME, render_run_report(run_dir))


def _groups(summary: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for group in summary.get("groups") or []:
        if not isinstance(group, dict):
            continue
        clearance = (
            group.get("min_clearance_m") if isinstance(group.get("min_clearance_m"), dict) else {}
        )
        quality = (
            group.get("lighting_quality") if isinstance(group.get("lighting_quality"), dict) else {}
        )
        out.append(
            {
                "mission": Path(str(group.get("spec.mission"))).stem,
                "faults": group.get("spec.faults"),
                "parameters": group.get("spec.parameters"),
                "runs": group.get("runs"),
                "completed": group.get("completed"),
                "failed": group.get("failed"),
                "collisions": group.get("collisions"),
                "min_clearance": number(clearance.get("min")),
                "quality": number(quality.get("median")),
            }
        )
    return out


def render_batch_report(batch_dir: Path, *, run_reports: bool = True) -> str:
    """The HTML of ``batch_dir``'s report; with ``run_reports``, first writes
    ``runs/<id>/report.html`` for every finished run that has none."""
    batch_dir = Path(batch_dir)
    rows = batch_rows(batch_dir)
    for row in rows:
        run_dir = batch_dir / "runs" / row.run_id
        report = run_dir / REPORT_NAME
        if run_reports and not report.is_file() and is_run_folder(run_dir):
            try:
                write_run_report(run_dir)
            except ValueError:
                continue  # an unreadable metrics.json: the row stays without a link
        if report.is_file():
            row.report = f"runs/{row.run_id}/{REPORT_NAME}"
    summary = read_summary(batch_dir)
    plots = write_batch_plots(rows, batch_dir / REPORT_FILES)
    plots += [
        {"file": name, "title": title}
        for name, title in BATCH_PLOTS
        if (batch_dir / name).is_file()
    ]
    files = [
        name
        for name in ("results.csv", "results.parquet", "summary.json")
        if (batch_dir / name).is_file()
    ]
    return render(
        "batch.html.j2",
        title=f"Batch {summary.get('batch') or batch_dir.name}",
        folder=batch_dir.name,
        rows=rows,
        verdict=batch_verdict(rows),
        choices=choices(rows),
        plots=plots,
        groups=_groups(summary),
        failures=summary.get("failures")
        or [{"run_id": r.run_id, "error": r.error} for r in rows if r.status == "failed"],
        files=files,
        built_with=build_machine(),
    )


def write_batch_report(batch_dir: Path) -> Path:
    """Write ``batch_dir/report.html`` (and each run's missing report); returns its path.

    Raises ``ValueError`` naming the folder when it holds no readable results table.
    """
    batch_dir = Path(batch_dir)
    return write_atomic(batch_dir / REPORT_NAME, render_batch_report(batch_dir))
