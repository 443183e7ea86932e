"""Batch throughput: runs per hour with 1 and 2 local workers, and Ray's overhead over local.

One batch (the bundled smoke spec by default: ci_short, 2 seeds x with/without a fault, light
scoring on, no video) is flown from scratch three times into fresh folders: local backend with
1 worker, local with 2, Ray with 2 (``ray.init`` on this machine). Wall time counts everything a
user waits for: worker start-up (imports, scene compiles), the runs, the results table, summary
and plots; Ray's includes starting and stopping its local cluster.

    python benchmarks/batch_speed.py --json FILE [--spec SPEC.toml] [--duration S] [--no-scoring]

writes ``{"local_1": {"wall_s", "runs", "runs_per_hour"}, "local_2": {...}, "ray_2": {...},
"scaling_2_over_1": R, "ray_overhead_s": ..., "ray_overhead_pct": ..., "load_before": ...,
"machine": ...}``. ``cores_used`` (local only: the workers' CPU seconds / wall seconds) shows
how much of the machine the batch got: below the worker count, other processes held the CPUs.
``--duration`` flies only the first S simulated seconds of each run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import sys
import tempfile
import time
from pathlib import Path

from lightcrew.batch.runner import run_batch
from lightcrew.batch.spec import load_batch_spec
from lightcrew.paths import scenes_dir


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(spec, out: Path, workers: int, backend: str) -> dict:
    cpu_before = _children_cpu_s()
    started = time.perf_counter()
    result = run_batch(spec, out, workers=workers, backend=backend, progress=False)
    wall_s = time.perf_counter() - started
    # Pool workers are reaped by the end of run_batch, so their CPU time is counted; Ray's
    # workers belong to its raylet, not to this process (null).
    cpu_s = _children_cpu_s() - cpu_before if backend == "local" else None
    runs = len(result.outcomes)
    if result.failed or result.skipped:
        raise RuntimeError(f"{backend}/{workers}: {result.failed} failed, {result.skipped} skipped")
    return {
        "backend": backend,
        "workers": workers,
        "runs": runs,
        "wall_s": round(wall_s, 2),
        "runs_per_hour": round(3600.0 * runs / wall_s, 1),
        "mean_task_wall_s": round(sum(o.wall_s for o in result.outcomes) / runs, 2),
        "workers_cpu_s": None if cpu_s is None else round(cpu_s, 2),
        "cores_used": None if cpu_s is None else round(cpu_s / wall_s, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--spec", type=Path, default=scenes_dir() / "batches" / "smoke.toml")
    parser.add_argument("--duration", type=float, default=None, help="simulated s per run")
    parser.add_argument(
        "--no-scoring", action="store_true", help="fly without light scoring (no GL renders)"
    )
    args = parser.parse_args(argv)

    spec = load_batch_spec(args.spec)
    if args.duration is not None or args.no_scoring:
        settings = dataclasses.replace(
            spec.settings,
            duration_s=args.duration or spec.settings.duration_s,
            scoring=spec.settings.scoring and not args.no_scoring,
        )
        tasks = tuple(dataclasses.replace(t, settings=settings) for t in spec.tasks)
        spec = dataclasses.replace(spec, settings=settings, tasks=tasks)
    load_before = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory(prefix="batch_speed_") as scratch:
        for key, workers, backend in (("local_1", 1, "local"), ("local_2", 2, "local"),
                                      ("ray_2", 2, "ray")):  # fmt: skip
            results[key] = _timed(spec, Path(scratch) / key, workers, backend)
            print(key, results[key], file=sys.stderr, flush=True)
    overhead_s = results["ray_2"]["wall_s"] - results["local_2"]["wall_s"]
    report = {
        **results,
        "spec": str(args.spec),
        "duration_s": args.duration,
        "scoring": spec.settings.scoring,
        "scaling_2_over_1": round(
            results["local_2"]["runs_per_hour"] / results["local_1"]["runs_per_hour"], 2
        ),
        "ray_overhead_s": round(overhead_s, 2),
        "ray_overhead_pct": round(100.0 * overhead_s / results["local_2"]["wall_s"], 1),
        "load_before": [round(x, 2) for x in load_before],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
