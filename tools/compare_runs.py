"""Compare two run folders (or two folders of run folders): metrics.json with the wall-clock
fields left out, and every trajectory table exactly.

    python tools/compare_runs.py BEFORE AFTER

Prints one line per run and exits 1 when anything differs. Used to show that a refactoring
leaves the bundled missions' outputs unchanged (the same mission and seed on the same host).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import pandas as pd

WALL_CLOCK_KEYS = {"started_utc", "wall_time_s", "realtime_factor", "timing"}
"""Fields that measure the machine, not the flight."""
WALL_CLOCK_SUFFIXES = ("_wall_s", "_ms", "solve_time_s")
WALL_CLOCK_INFIXES = ("_ms_",)


def _strip(value: object, key: str = "") -> object:
    if isinstance(value, dict):
        return {
            k: _strip(v, k)
            for k, v in value.items()
            if k not in WALL_CLOCK_KEYS
            and not k.endswith(WALL_CLOCK_SUFFIXES)
            and not any(i in k for i in WALL_CLOCK_INFIXES)
        }
    if isinstance(value, list):
        return [_strip(v, key) for v in value]
    return value


def _differences(a: object, b: object, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'after' if k in b else 'before'}")
            else:
                out += _differences(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items before, {len(b)} after"]
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in _differences(x, y, f"{where}[{i}]")
        ]
    same = a == b or (
        isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    )
    return [] if same else [f"{where}: {a!r} before, {b!r} after"]


def compare_run(before: Path, after: Path) -> list[str]:
    """Differences between two run folders (empty: equal)."""
    metrics = [json.loads((d / "metrics.json").read_text()) for d in (before, after)]
    found = _differences(*(_strip(m) for m in metrics))
    tables = sorted(p.relative_to(before) for p in (before / "trajectories").glob("*"))
    after_tables = sorted(p.relative_to(after) for p in (after / "trajectories").glob("*"))
    if tables != after_tables:
        found.append(f"trajectory files: {tables} before, {after_tables} after")
    for rel in tables:
        if rel not in after_tables:
            continue
        read = pd.read_parquet if rel.suffix == ".parquet" else pd.read_csv
        a, b = read(before / rel), read(after / rel)
        if list(a.columns) != list(b.columns) or a.shape != b.shape:
            found.append(f"{rel}: shape/columns differ")
        elif not a.equals(b):
            worst = (a.select_dtypes("number") - b.select_dtypes("number")).abs().max().max()
            found.append(f"{rel}: values differ (max |diff| {worst:.3g})")
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    pairs = (
        [(args.before, args.after)]
        if (args.before / "metrics.json").exists()
        else [
            (d, args.after / d.name)
            for d in sorted(args.before.iterdir())
            if (d / "metrics.json").exists()
        ]
    )
    failed = 0
    for before, after in pairs:
        if not (after / "metrics.json").exists():
            print(f"{before.name}: MISSING in {after.parent}")
            failed += 1
            continue
        found = compare_run(before, after)
        failed += bool(found)
        print(f"{before.name}: {'equal' if not found else f'{len(found)} differences'}")
        for line in found[:20]:
            print("   ", line)
    print(f"{len(pairs) - failed} of {len(pairs)} runs equal")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
