"""Speed and optimality of the formation MPC in a receding-horizon loop through a cluttered church.

    python benchmarks/mpc_speed.py --json FILE [--steps 300] [--warm-cache]
        [--reference-steps 8] [--ipopt-steps 8]

Flies the bundled Saint Nicholas tour (27 convex obstacles from ``ObstacleMap.from_model``,
walls included) with the MPC's own arc model as the plant, for 1 leader + 2 followers and for
1 + 6, with each backend. Every solve of the fast backend is checked against the converged
IPOPT optimum of the same problem (same parameters; IPOPT warm-started both from the same warm
start and from the fast solution, the lower cost counts). The problems are kept (parameters
copied) and re-solved after the loop: IPOPT runs between steps would evict the loop's code and
data from the CPU caches, which an onboard control loop does not suffer (``--interleave``
re-solves within the loop, as session 2 did, to show the difference).

Per configuration and backend it reports ``step_ms_*`` (solver time of all problems of all UAVs
in one control step), ``glue_ms_median`` (the rest of the step's Python work), ``subopt_p95``
(relative excess cost over the optimum, costs floored at 1e-3), ``violations`` (returned plans
closer than r_a to an obstacle, exact map distances, or to a teammate's plan, or within d_a of
the camera's view pyramid) and solve statuses. Cold compile times are measured in a fresh cache
folder unless ``--warm-cache``.

So that the benchmark finishes in minutes on a 2-core machine (the full reference took more than
25 minutes of CPU), the fast loop runs all ``--steps`` steps, but the IPOPT reference re-solves
the problems of a fixed sample of ``--reference-steps`` steps spread evenly over the loop (the
same steps every run), and the IPOPT backend's own loop flies the first ``--ipopt-steps`` steps;
``reference`` in the JSON names both (0: every step, as before). It prints the machine (CPU, load
at start) and its own wall time, also written as ``wall_s``.
"""

from __future__ import annotations

import os

# One BLAS thread, as a control loop runs: on the shared 2-core machine OpenBLAS's spinning
# worker threads doubled the slow-step count (p95) of the tiny (≤ 27×9) array operations.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from machine_info import cpu_model  # benchmarks/machine_info.py, beside this script

from lightcrew.controllers import codegen_cache
from lightcrew.controllers.formation_mpc import (
    FormationMPC,
    FormationSetup,
    SolverSetup,
    advance_states,
)
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.plans import UAVState
from lightcrew.controllers.reference import reference_from_mission
from lightcrew.controllers.view_pyramid import half_angles_rad, signed_distance
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import default_mission

CONFIGURATIONS = {
    "uavs_3": (("key", "fill"), (0.0, 0.0)),
    "uavs_7": (("key", "fill", "back", "key", "fill", "back"), (0.0, 0.0, 0.0, 2.5, 2.5, 2.5)),
}
COST_FLOOR = 1e-3


def _machine() -> str:
    model = cpu_model()
    return (
        f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
        f"load average at start {os.getloadavg()[0]:.2f}"
    )


def _start_states(mpc: FormationMPC, start: np.ndarray, obstacles: ObstacleMap) -> dict:
    """Leader at the path start; followers on a ring around it, clear of obstacles and the view."""
    states = {"leader": UAVState(start.copy(), 0.0, 0.0)}
    half_h, half_v = half_angles_rad()
    target = mpc.reference.ooi_targets(np.array([0.0]))[0]
    yaw = math.atan2(target[1] - start[1], target[0] - start[0])
    states["leader"] = UAVState(start.copy(), yaw, yaw)
    placed = [start]
    for name in mpc.followers:
        for radius in (2.6, 3.4, 4.2, 5.0, 6.0):
            angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
            candidates = start + radius * np.stack([np.cos(angles), np.sin(angles), 0 * angles], -1)
            clear = obstacles.signed_distance(candidates) > mpc.params.r_s_m
            spaced = np.min([np.linalg.norm(candidates - p, axis=1) for p in placed], 0) > 2.6
            view = signed_distance(candidates, start, yaw, 0.0, half_h, half_v) > mpc.params.d_s_m
            ok = np.flatnonzero(clear & spaced & view)
            if ok.size:
                chosen = candidates[ok[0]]
                break
        else:
            raise RuntimeError(f"no free start position for {name}")
        placed.append(chosen)
        states[name] = UAVState(chosen, yaw, yaw)
    return states


def _violations(result, mpc: FormationMPC, obstacles: ObstacleMap) -> int:
    p = mpc.params
    half_h, half_v = half_angles_rad()
    count = 0
    plans = result.plans
    leader = plans["leader"]
    for name, plan in plans.items():
        bad = obstacles.signed_distance(plan.positions_m).min() < p.r_a_m - 1e-6
        for other, other_plan in plans.items():
            if other != name:
                gaps = np.linalg.norm(
                    plan.positions_m[:, None] - other_plan.positions_m[None], axis=-1
                )
                bad |= gaps.min() < p.r_a_m - 1e-6
        if name != "leader":
            s = signed_distance(plan.positions_m, leader.positions_m, leader.gimbal_yaw_rad,
                                leader.gimbal_pitch_rad, half_h, half_v)  # fmt: skip
            bad |= s.min() < p.d_a_m - 1e-6
        count += int(bad)
    return count


def _suboptimality(calls) -> list[tuple[str, float]]:
    values = []
    for solver, x0, p, lbx, ubx, outcome in calls:
        if outcome.status == "fallback_shifted":
            continue
        costs = []
        for start in (x0, outcome.x):
            reference = solver.ipopt.solve(start, p, lbx, ubx)
            if reference.success:
                terms, _ = solver.functions.evaluate(reference.x, p)
                costs.append(float(terms.sum()))
        if costs:
            optimum = min(costs)
            excess = max(0.0, outcome.cost - optimum) / max(optimum, COST_FLOOR)
            values.append((solver.problem.kind, excess))
    return values


def reference_steps(steps: int, sample: int) -> list[int]:
    """The fixed, evenly spread sample of ``sample`` step indices of ``steps`` (0: all)."""
    if sample <= 0 or sample >= steps:
        return list(range(steps))
    return sorted({int(k + 0.5) for k in np.linspace(0, steps - 1, sample)})


def run(
    config: str,
    backend: str,
    steps: int,
    check_optimality: bool,
    interleave: bool = False,
    checked_steps: list[int] | None = None,
) -> dict:
    mission, scene, model = load_mission_and_scene(default_mission())
    obstacles = ObstacleMap.from_model(model)
    reference = reference_from_mission(mission.path, scene)
    roles, offsets = CONFIGURATIONS[config]
    started = time.perf_counter()
    compiles_before = len(codegen_cache.COMPILE_LOG)
    formation = FormationSetup(
        roles, intensity_cd=mission.formation.intensity_cd, distance_offsets_m=offsets
    )
    mpc = FormationMPC(mission.mpc, obstacles, reference, formation, SolverSetup(backend=backend))
    build_s = time.perf_counter() - started
    compiles = codegen_cache.COMPILE_LOG[compiles_before:]
    states = _start_states(mpc, mission.path.positions_m[0], obstacles)
    mpc.reset(0.0, states)
    mpc.solve_log = []
    step_ms, glue_ms, subopt, pending, violations = [], [], [], [], 0
    statuses: dict[str, int] = {}
    relaxed = 0
    checked = set(range(steps) if checked_steps is None else checked_steps)
    try:
        for k in range(steps):
            mpc.solve_log.clear()
            result = mpc.step(k * mpc.params.control_period_s, states)
            calls = list(mpc.solve_log)
            step_ms.append(result.solver_time_ms)
            glue_ms.append(result.glue_time_ms)
            violations += _violations(result, mpc, obstacles)
            for solve in result.solves:
                statuses[solve.status] = statuses.get(solve.status, 0) + 1
                relaxed += solve.relaxed_m > 0
            if check_optimality and k in checked and interleave:
                subopt += _suboptimality(calls)
            elif check_optimality and k in checked:
                pending += calls  # re-solved after the loop
            states = advance_states(result.plans, mpc.params.applied_steps)
    finally:
        mpc.solve_log = None
    subopt += _suboptimality(pending)
    step = np.asarray(step_ms)
    report = {
        "step_ms_median": float(np.median(step)),
        "step_ms_p95": float(np.percentile(step, 95)),
        "glue_ms_median": float(np.median(glue_ms)),
        "step_plus_glue_ms_median": float(np.median(step + np.asarray(glue_ms))),
        "violations": violations,
        "statuses": statuses,
        "relaxed_solves": int(relaxed),
        "solver_exceptions": mpc.counters.exceptions,
        "steps": steps,
        "build_s": build_s,
        "cold_compile_s": max((c.compile_s for c in compiles), default=0.0),
        "compiled": [
            {
                "name": c.name,
                "compile_s": c.compile_s,
                "cached": c.cached,
                "code_kB": c.code_bytes // 1000,
            }
            for c in compiles
        ],
    }
    if subopt:
        values = np.array([v for _, v in subopt])
        report["subopt_p95"] = float(np.percentile(values, 95))
        report["subopt_max"] = float(values.max())
        report["subopt_mean"] = float(values.mean())
        report["subopt_solves_checked"] = len(values)
        for kind in sorted({k for k, _ in subopt}):
            of_kind = np.array([v for k, v in subopt if k == kind])
            report[f"subopt_p95_{kind}"] = float(np.percentile(of_kind, 95))
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=Path, required=True, help="where to write the results")
    parser.add_argument("--steps", type=int, default=300, help="control steps per run")
    parser.add_argument("--warm-cache", action="store_true", help="reuse compiled problems")
    parser.add_argument(
        "--interleave", action="store_true", help="re-solve with IPOPT between steps (cold caches)"
    )
    parser.add_argument(
        "--reference-steps",
        type=int,
        default=8,
        help="steps whose solves IPOPT re-solves for the optimality check (0: all)",
    )
    parser.add_argument(
        "--ipopt-steps", type=int, default=8, help="steps of the IPOPT backend's loop (0: --steps)"
    )
    args = parser.parse_args()
    started = time.perf_counter()
    checked = reference_steps(args.steps, args.reference_steps)
    ipopt_steps = args.steps if args.ipopt_steps <= 0 else min(args.ipopt_steps, args.steps)
    with tempfile.TemporaryDirectory() as cold_cache:
        if not args.warm_cache:
            os.environ["LIGHTCREW_CACHE_DIR"] = cold_cache
        results: dict = {"machine": _machine(), "optimality_checks_interleaved": args.interleave}
        print(f"machine: {results['machine']}", flush=True)
        results["reference"] = {
            "optimality_steps": checked,
            "ipopt_backend_steps": ipopt_steps,
            "note": "subopt_* from IPOPT re-solves of the fast backend's solves at these steps "
            "only (a fixed sample); the ipopt backend flies the first ipopt_backend_steps steps",
        }
        for config in CONFIGURATIONS:
            results[config] = {}
            for backend in ("fast", "ipopt"):
                steps = args.steps if backend == "fast" else ipopt_steps
                print(f"{config} {backend}: {steps} steps ...", flush=True)
                results[config][backend] = run(
                    config, backend, steps, backend == "fast", args.interleave, checked
                )
                print(json.dumps(results[config][backend], indent=1), flush=True)
            fast, ipopt = results[config]["fast"], results[config]["ipopt"]
            results[config]["ipopt_over_fast_step_ms_median"] = (
                ipopt["step_ms_median"] / fast["step_ms_median"]
            )
    results["wall_s"] = round(time.perf_counter() - started, 1)
    args.json.write_text(json.dumps(results, indent=2))
    print(f"wall {results['wall_s']} s; wrote {args.json}")


if __name__ == "__main__":
    main()
