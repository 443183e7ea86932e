"""Cost of the safety filter per UAV per call (it runs at 100 Hz per UAV), in a church.

    python benchmarks/safety_filter_speed.py [--json FILE] [--calls 10000]

The map is Saint Nicholas's 27 obstacles (boxes, capsules, cylinders, the chandelier's
ellipsoid and the font's mesh) plus a 3-part wrought-iron grille (0.05 m thick) across the nave:
30 obstacles. Each case calls :meth:`SafetyFilter.filter` ``--calls`` times with the same input,
the cases interleaved (they share the machine's load), and reports the median and p95 of the
per-call wall time and the CPU time per call (this thread's, over batches of 50: robust to a
shared machine), in µs:

- ``clear``: nothing within the look-ahead (the setpoint passes untouched);
- ``near_no_change``: a wall and a pier within the look-ahead, flying past them (limits
  evaluated, none binds: untouched);
- ``grille_braking``: 0.5 m from the grille, plan at 1.5 m/s through it (position, velocity,
  acceleration changed);
- ``gap_and_teammate``: in the 2 m gap between a pier and the scaffold, flying diagonally
  towards the scaffold and a teammate: two limits bind at once;
- ``fleet_of_3_per_uav``: :meth:`SafetyFilter.filter_fleet` for three UAVs near the grille,
  divided by three;
- ``grille_braking_numpy``: ``grille_braking`` with the NumPy distances (no compiler), fewer calls;
- ``reference_setpoint``: constructing one ``TrajectorySetpoint`` (its validation), and
  ``reference_sum_range_1000``: ``sum(range(1000))`` (~6-10 µs on a quiet desktop), for scale:
  the ratios to these travel between hosts better than the µs do.

Prints a table and, with ``--json``, writes the figures with the machine and its load average.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from machine_info import cpu_model  # benchmarks/machine_info.py, beside this script

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco is imported elsewhere
from lightcrew.controllers.obstacle_map import ConvexObstacle, ObstacleMap
from lightcrew.controllers.safety_filter import SafetyFilter
from lightcrew.controllers.safety_geometry import ObstacleDistances
from lightcrew.paths import scenes_dir
from lightcrew.sim.setpoints import TrajectorySetpoint

REACH_M = 0.3956  # the bundled x500 (lightcrew.sim.airframe.hull_reach_m())
GRILLE_X_M = -8.0  # across the nave's west part, between the pews and the west piers


def church_map() -> ObstacleMap:
    model = mujoco.MjModel.from_xml_path(str(scenes_dir() / "saint_nicholas" / "scene.xml"))
    base = ObstacleMap.from_model(model)
    grille = [
        ConvexObstacle(
            f"grille_{k}",
            "obstacle_grille",
            "box",
            np.array([GRILLE_X_M, y, 1.5]),
            np.eye(3),
            np.array([0.025, 1.4, 1.5]),
        )
        for k, y in enumerate((-3.2, 0.0, 3.2))
    ]
    return ObstacleMap.from_obstacles([*base.obstacles, *grille])


def time_interleaved(calls: dict, counts: dict[str, int], rounds: int = 20) -> dict[str, dict]:
    """Time every call of each case, the cases interleaved in ``rounds`` so that they share the
    machine's load: the median and p95 of the per-call wall time (``perf_counter_ns``) and the
    median over batches of 50 calls of the CPU time of this thread per call (``thread_time_ns``:
    what the call costs, without the waits of a shared machine), µs."""
    for call in calls.values():  # warm up
        for _ in range(100):
            call()
    wall: dict[str, list[int]] = {name: [] for name in calls}
    cpu: dict[str, list[float]] = {name: [] for name in calls}
    clock, cpu_clock, batch = time.perf_counter_ns, time.thread_time_ns, 50
    for _ in range(rounds):
        for name, call in calls.items():
            samples = wall[name]
            left = max(1, counts[name] // rounds)
            while left > 0:
                k = min(batch, left)
                cpu_start = cpu_clock()
                for _ in range(k):
                    start = clock()
                    call()
                    samples.append(clock() - start)
                cpu[name].append((cpu_clock() - cpu_start) / k)
                left -= k
    out = {}
    for name, values in wall.items():
        values.sort()
        out[name] = {
            "median_us": round(statistics.median(values) / 1000.0, 2),
            "p95_us": round(values[int(0.95 * (len(values) - 1))] / 1000.0, 2),
            "cpu_us": round(statistics.median(cpu[name]) / 1000.0, 2),
            "calls": len(values),
        }
    return out


def cases(count: int) -> dict[str, dict[str, object]]:
    obstacle_map = church_map()
    f = SafetyFilter(obstacle_map, hull_reach_m=REACH_M)
    plain = SafetyFilter(ObstacleDistances(obstacle_map, use_kernel=False), hull_reach_m=REACH_M)
    x_grille = GRILLE_X_M + 0.025 + REACH_M + 0.5  # 0.5 m of clearance, east of the grille
    braking = TrajectorySetpoint(
        position_m=(x_grille - 0.2, 0.3, 1.5), velocity_m_s=(-1.5, 0.0, 0.0),
        acceleration_m_s2=(-0.3, 0.0, 0.0), yaw_rad=3.1,
    )  # fmt: skip
    past = TrajectorySetpoint(position_m=(0.0, -7.5, 3.0), velocity_m_s=(1.2, 0.0, 0.0))
    clear = TrajectorySetpoint(position_m=(1.5, 0.0, 3.0), velocity_m_s=(1.5, 0.0, 0.0))
    # Between the north-east pier (x <= 6.84) and the scaffold (x >= 8.95), a teammate north.
    gap_p = (7.9, 4.5, 3.0)
    gap = TrajectorySetpoint(velocity_m_s=(1.5, 0.8, 0.0))
    teammate = [("fill", (7.9, 5.6, 3.0), (0.0, 0.0, 0.0))]
    fleet_states = {
        "leader": ((x_grille, 0.3, 1.5), (-1.0, 0.0, 0.0)),
        "key": ((x_grille + 0.2, 1.4, 2.0), (-1.0, 0.0, 0.0)),
        "fill": ((x_grille + 0.2, -1.0, 2.0), (-1.0, 0.0, 0.0)),
    }
    fleet_setpoints = {name: braking for name in fleet_states}
    p_grille, v_grille = (x_grille, 0.3, 1.5), (-1.0, 0.0, 0.0)
    runs = {
        "clear": lambda: f.filter(0.0, "uav", (1.0, 0.0, 3.0), (1.5, 0.0, 0.0), clear),
        "near_no_change": lambda: f.filter(0.0, "uav", (0.0, -8.0, 3.0), (1.2, 0, 0), past),
        "grille_braking": lambda: f.filter(0.0, "uav", p_grille, v_grille, braking),
        "gap_and_teammate": lambda: f.filter(0.0, "uav", gap_p, (1.0, 0.3, 0.0), gap, teammate),
        "fleet_of_3_per_uav": lambda: f.filter_fleet(0.0, fleet_states, fleet_setpoints),
        "grille_braking_numpy": lambda: plain.filter(0.0, "uav", p_grille, v_grille, braking),
        "reference_setpoint": lambda: TrajectorySetpoint(
            position_m=(1.0, 2.0, 3.0), velocity_m_s=(1.0, 0.0, 0.0), acceleration_m_s2=(0, 0, 0)
        ),
        "reference_sum_range_1000": lambda: sum(range(1000)),
    }
    checks = {
        "clear": runs["clear"]().intervention is None,
        "near_no_change": runs["near_no_change"]().intervention is None
        and len(f.obstacles.near(0.0, -8.0, 3.0, f.params.look_ahead_m + REACH_M)) >= 1,
        "grille_braking": runs["grille_braking"]().intervention is not None,
        "gap_and_teammate": len(runs["gap_and_teammate"]().intervention.limits) == 2,
        "fleet_of_3_per_uav": all(r.intervention for r in runs["fleet_of_3_per_uav"]().values()),
    }
    counts = {name: (max(count // 50, 100) if name.endswith("_numpy") else count) for name in runs}
    out: dict[str, dict[str, object]] = time_interleaved(runs, counts)
    for name, figures in out.items():
        if name == "fleet_of_3_per_uav":
            for key in ("median_us", "p95_us", "cpu_us"):
                figures[key] = round(figures[key] / 3, 2)
        figures["as_described"] = checks.get(name, True)
    out["_map"] = {"obstacles": len(obstacle_map), "compiled_kernel": f.obstacles.compiled}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument("--calls", type=int, default=10_000)
    args = parser.parse_args()
    load_before = os.getloadavg()
    results = cases(args.calls)
    load_after = os.getloadavg()
    print(f"{'case':<24} {'median µs':>10} {'p95 µs':>8} {'CPU µs':>8} {'calls':>7}")
    for name, figures in results.items():
        if name.startswith("_"):
            continue
        flag = "" if figures["as_described"] else "  (NOT as described)"
        print(
            f"{name:<24} {figures['median_us']:>10.2f} {figures['p95_us']:>8.2f} "
            f"{figures['cpu_us']:>8.2f} {figures['calls']:>7}{flag}"
        )
    print(f"{results['_map']['obstacles']} obstacles, compiled kernel: "
          f"{results['_map']['compiled_kernel']}; load average {load_before[0]:.1f} -> "
          f"{load_after[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    if args.json:
        cpu = cpu_model()
        payload = {
            "benchmark": "safety_filter_speed",
            "cases": {k: v for k, v in results.items() if not k.startswith("_")},
            "map": results["_map"],
            "machine": {
                "cpu": cpu,
                "cores": os.cpu_count(),
                "python": platform.python_version(),
                "load_average_before": [round(x, 2) for x in load_before],
                "load_average_after": [round(x, 2) for x in load_after],
            },
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
