"""Simulation speed: 3 and 7 UAVs hovering and manoeuvring under their flight controllers.

No rendering, no MPC: physics at 500 Hz, the estimator every step, each UAV's Pixhawk-like
flight controller (rate loop 500 Hz, position loop 100 Hz), and a 50 Hz task that streams
trajectory setpoints, in the bundled empty hall. The UAVs stand on a ring of radius 4.5 m; every
other one holds position, the rest fly horizontal circles of radius 1 m at 1 m/s with velocity
and acceleration feed-forward, yawing along their path, while their gimbals sweep.

    python benchmarks/sim_speed.py --json FILE [--seconds 20] [--repeats 5]

writes ``{"uavs_3": {"realtime_factor": R3, ...}, "uavs_7": {...}, "machine": "..."}``: simulated
seconds per wall-clock second, the median of ``--repeats`` runs (the spread is reported too).
Targets on the project's 2-core machine: R3 >= 30, R7 >= 10.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import mujoco

from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

RING_M = 4.5
RADIUS_M = 1.0
SPEED_M_S = 1.0


def build(n_uavs: int) -> Simulation:
    specs = [
        UavSpec(
            "leader" if i == 0 else f"light{i}",
            "camera" if i == 0 else "light",
            (
                RING_M * math.cos(2 * math.pi * i / n_uavs),
                RING_M * math.sin(2 * math.pi * i / n_uavs),
                2.0,
            ),
        )
        for i in range(n_uavs)
    ]
    sim = Simulation(Fleet.build(specs))
    sim.reset()
    omega = SPEED_M_S / RADIUS_M
    centres = [u.spec.position_m for u in sim.fleet.uavs]

    def stream(s: Simulation) -> None:
        t = s.time_s
        c, sn = math.cos(omega * t), math.sin(omega * t)
        for i, fc in enumerate(s.controllers):
            x0, y0, z0 = centres[i]
            if i % 2 == 0:  # hold
                fc.submit(TrajectorySetpoint(position_m=(x0, y0, z0), yaw_rad=0.0))
                continue
            fc.submit(
                TrajectorySetpoint(
                    position_m=(x0 + RADIUS_M * (c - 1.0), y0 + RADIUS_M * sn, z0),
                    velocity_m_s=(-SPEED_M_S * sn, SPEED_M_S * c, 0.0),
                    acceleration_m_s2=(-SPEED_M_S * omega * c, -SPEED_M_S * omega * sn, 0.0),
                    yaw_rad=omega * t + math.pi / 2,
                    yaw_rate_rad_s=omega,
                )
            )
            fc.submit_gimbal(GimbalSetpoint(yaw_rad=-omega * t, pitch_rad=-0.3 * sn))

    sim.every(0.02, stream, "setpoints")
    sim.step(1)
    for fc, state in zip(sim.controllers, sim.states(), strict=True):
        if not fc.request_mode(Mode.OFFBOARD, state):
            raise RuntimeError(f"{fc.name}: offboard refused")
    return sim


def measure(n_uavs: int, seconds: float, repeats: int) -> dict[str, object]:
    factors = []
    for _ in range(repeats):
        sim = build(n_uavs)
        sim.run(1.0)  # warm up
        start = time.perf_counter()
        sim.run(seconds)
        wall = time.perf_counter() - start
        factors.append(seconds / wall)
        if any(fc.mode is not Mode.OFFBOARD for fc in sim.controllers):
            raise RuntimeError("a UAV left offboard mode during the benchmark")
    return {
        "realtime_factor": round(statistics.median(factors), 2),
        "realtime_factor_min": round(min(factors), 2),
        "realtime_factor_max": round(max(factors), 2),
        "physics_steps_per_s": round(statistics.median(factors) * 500),
        "simulated_s_per_run": seconds,
        "runs": repeats,
    }


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (
        f"{cpu}, {cores} cores, Python {platform.python_version()}, mujoco {mujoco.__version__}, "
        f"{platform.system()} {platform.release()}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the results to this file")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per fleet size (median)")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.repeats < 1:
        parser.error("--seconds must be > 0 and --repeats >= 1")
    results: dict[str, object] = {}
    for n in (3, 7):
        results[f"uavs_{n}"] = measure(n, args.seconds, args.repeats)
        print(f"{n} UAVs: {results[f'uavs_{n}']}", file=sys.stderr)
    results["machine"] = machine()
    text = json.dumps(results, indent=2)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
