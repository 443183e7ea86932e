"""Simulation speed: 3 and 7 UAVs under their flight controllers, and the Saint Nicholas tour.

No rendering, no MPC: physics at 500 Hz, the estimator every step, each UAV's Pixhawk-like
flight controller (rate loop 500 Hz, position loop 100 Hz), and a 50 Hz task that streams
trajectory setpoints, in the bundled empty hall. The UAVs stand on a ring of radius 4.5 m; every
other one holds position, the rest fly horizontal circles of radius 1 m at 1 m/s with velocity
and acceleration feed-forward, yawing along their path, while their gimbals sweep.

    python benchmarks/sim_speed.py --json FILE [--seconds 20] [--repeats 5] [--tour-repeats 1]
                                   [--tour-only]

writes ``{"uavs_3": {"realtime_factor": R3, ...}, "uavs_7": {...}, "tour": {...}, "machine":
"..."}``: simulated seconds per wall-clock second, the median of ``--repeats`` runs (the spread is
reported too). Targets on the project's 2-core machine: R3 >= 30, R7 >= 10.

``tour``: the default mission (``lightcrew run --no-video --no-scoring``: MPC, setpoint link,
flight controllers, physics, contacts and the 10 Hz metrics, no video, no light scoring), the
median of ``--tour-repeats`` whole runs (0: skipped): its real-time factor (issue 5 asks >= 20),
the median run's ``metrics.json`` ``timing`` (tasks timed by the runner, physics from a short
calibration of ``mj_step`` after the flight, ``flight_control_s`` the rest), and
``split_measured_s``: one more run with every task, ``mj_step``, the estimator and the flight
controllers timed where they run (the timers add about 1 % to that run, which is not counted in
the real-time factor). The 1-minute load average before and after is recorded: the machine is
shared and the figures move with it.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
from machine_info import cpu_model  # benchmarks/machine_info.py, beside this script

from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import GimbalSetpoint, TrajectorySetpoint

if TYPE_CHECKING:
    from lightcrew.run.results import RunMetrics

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


TOUR_SPLIT = (
    "physics_s",
    "flight_control_s",
    "mpc_s",
    "setpoint_link_s",
    "metrics_s",
    "logging_s",
    "contacts_s",
)


def fly_tour() -> RunMetrics:
    """One run of the default mission without video or scoring; its metrics."""
    from lightcrew.paths import default_mission
    from lightcrew.run.config import RunConfig
    from lightcrew.run.runner import run_mission

    with tempfile.TemporaryDirectory() as out:
        config = RunConfig(out_dir=Path(out), video=None, scoring=False, progress=False)
        result = run_mission(default_mission(), config)
    if not result.completed:
        raise RuntimeError(f"the tour did not complete: {result.exit_status} {result.reason}")
    return result.metrics


def measured_split() -> dict[str, float]:
    """One tour with timers around every task, ``mj_step``, the estimator and the flight
    controllers: seconds of the loop spent in each, and the rest (the loop itself), s."""
    from lightcrew.sim.estimator import StateEstimator
    from lightcrew.sim.flight_controller import FlightController

    spent: dict[str, float] = collections.defaultdict(float)

    def timed(key, function):
        def wrapper(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - started

        return wrapper

    every = Simulation.every

    def every_timed(self, period_s, callback, name=""):
        name = name or getattr(callback, "__name__", "task")
        return every(self, period_s, timed(f"task {name}", callback), name)

    patches = [
        (mujoco, "mj_step", timed("physics (mj_step)", mujoco.mj_step)),
        (StateEstimator, "update", timed("estimator", StateEstimator.update)),
        (FlightController, "update", timed("flight controllers", FlightController.update)),
        (Simulation, "every", every_timed),
    ]
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    try:
        for owner, name, replacement in patches:
            setattr(owner, name, replacement)
        metrics = fly_tour()
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)
    loop_s = metrics.timing.loop_s
    split = {key: round(value, 3) for key, value in sorted(spent.items(), key=lambda kv: -kv[1])}
    split["loop itself (rest)"] = round(loop_s - sum(spent.values()), 3)
    split["loop_s"] = round(loop_s, 3)
    return split


def measure_tour(repeats: int) -> dict[str, object]:
    """The default mission without video or scoring, ``repeats`` times: the median run's figures."""
    load_before = os.getloadavg()[0]
    runs = [fly_tour() for _ in range(repeats)]
    runs.sort(key=lambda m: m.realtime_factor or 0.0)
    median = runs[len(runs) // 2]
    timing = median.timing
    split = {key: getattr(timing, key) for key in TOUR_SPLIT}
    return {
        "mission": median.mission,
        "realtime_factor": median.realtime_factor,
        "realtime_factor_min": runs[0].realtime_factor,
        "realtime_factor_max": runs[-1].realtime_factor,
        "sim_time_s": median.sim_time_s,
        "loop_s": round(timing.loop_s, 3),
        "split_s": {key: round(value, 3) for key, value in split.items()},
        "other_tasks_s": round(timing.loop_s - sum(split.values()), 3),
        "collisions": median.flight.collisions,
        "min_clearance_m": median.flight.min_clearance_m,
        "tracking_rmse_m": median.flight.tracking_rmse_m,
        "runs": repeats,
        "split_measured_s": measured_split(),
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }


def machine() -> str:
    cpu = cpu_model()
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
    parser.add_argument(
        "--tour-repeats", type=int, default=1, help="whole tours without video (median; 0: none)"
    )
    parser.add_argument("--tour-only", action="store_true", help="skip the 3- and 7-UAV figures")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.repeats < 1 or args.tour_repeats < 0:
        parser.error("--seconds must be > 0, --repeats >= 1 and --tour-repeats >= 0")
    results: dict[str, object] = {}
    for n in () if args.tour_only else (3, 7):
        results[f"uavs_{n}"] = measure(n, args.seconds, args.repeats)
        print(f"{n} UAVs: {results[f'uavs_{n}']}", file=sys.stderr)
    if args.tour_repeats:
        results["tour"] = measure_tour(args.tour_repeats)
        print(f"tour: {results['tour']}", file=sys.stderr)
    results["machine"] = machine()
    text = json.dumps(results, indent=2)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
