"""``lightcrew report DIR``: (re)build ``DIR/report.html`` from a run or batch folder.

A run folder holds ``metrics.json``; a batch folder holds ``results.parquet`` or
``results.csv`` (and ``runs/``): its report also writes the report of every run that has none.
The page is built from the folder's files only, so it works on folders of earlier versions.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def folder_path(text: str) -> Path:
    """argparse ``type`` of the folder argument: refuses an empty path (it would be the current
    folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path: give a run or batch folder")
    return Path(text)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write DIR/report.html, a page to open in a browser, from a run or batch folder",
        description=(
            "Write DIR/report.html from the files in DIR: a run folder (metrics.json, plots, "
            "contact sheets, videos) or a batch folder (results table, summary, runs/; the "
            "missing run reports are written too). Open it in any browser; it needs no network."
        ),
    )
    parser.add_argument("dir", type=folder_path, help="run folder or batch folder")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lightcrew.errors import InputError
    from lightcrew.evaluation.report import (
        is_batch_folder,
        is_run_folder,
        write_batch_report,
        write_run_report,
    )

    folder: Path = args.dir
    if not folder.is_dir():
        raise InputError(
            folder, None, "no such folder", "give the --out folder of a lightcrew run or batch"
        )
    try:
        if is_run_folder(folder):
            path = write_run_report(folder)
        elif is_batch_folder(folder):
            path = write_batch_report(folder)
        else:
            raise InputError(
                folder,
                None,
                "neither a run folder (no metrics.json) nor a batch folder (no results.parquet "
                "or results.csv)",
                "give the --out folder of a lightcrew run or batch",
            )
    except ValueError as error:
        raise InputError(
            folder, None, str(error), "rerun the run or batch that wrote this folder"
        ) from error
    except PermissionError as error:
        raise InputError(
            folder, None, f"cannot write the report: {error}", "give a folder you can write to"
        ) from error
    print(f"report: {path}")
    return 0
