"""Build and query times of the global route graph (controllers/route_graph.py) per bundled scene.

    python benchmarks/route_speed.py --json FILE [--queries 40] [--clearances 0.6 1.0 2.0]
        [--scenes NAME ...] [--passage]

For each bundled scene (saint_nicholas, sternberk, mosaic_wall): the distance field's cold build
(no disk cache), its reload from the disk cache, and for each clearance the graph's cold build
(edge checks, components) and reload; then ``--queries`` routes between random free points
whose straight segment is blocked (a fixed numpy Generator, so the same pairs each run), the
median / p95 / max query time, the nodes A* expanded and the polyline's vertices; the share of
random free pairs whose straight line is already clear; with ``--passage``, one
``passage_clearance`` bisection per graph (about eight graph builds).
The disk cache lives in a temporary folder (``LIGHTCREW_CACHE_DIR``), so the user's is untouched.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import lightcrew  # noqa: F401 - sets MUJOCO_GL before mujoco is imported
from lightcrew.controllers import route_graph as rg
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.sim.scene import load_scene

SCENES = ("saint_nicholas", "sternberk", "mosaic_wall")


def _pairs(graph: rg.RouteGraph, count: int, rng: np.random.Generator):
    """``count`` pairs of free points whose straight segment is blocked, and the share of
    random free pairs that needed no route."""
    field = graph.field
    blocked: list[tuple[np.ndarray, np.ndarray]] = []
    tried = straight = 0
    if graph.free_count == 0:
        return blocked, 0.0
    for _ in range(50 * count):  # batches of 64 random points
        if len(blocked) >= count:
            break
        points = rng.uniform(field.low_m, field.high_m, (64, 3))
        points = points[graph.is_free(points)]
        for a, b in zip(points[0::2], points[1::2], strict=False):
            tried += 1
            if graph.line_is_clear(a, b):
                straight += 1
            elif len(blocked) < count:
                blocked.append((a, b))
    return blocked, straight / max(tried, 1)


def _ms(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    return {
        "median_ms": round(1000 * statistics.median(ordered), 2),
        "p95_ms": round(1000 * ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))], 2),
        "max_ms": round(1000 * ordered[-1], 2),
    }


def time_scene(
    name: str, clearances: list[float], queries: int, passage: bool
) -> dict[str, object]:
    scene, model = load_scene(name)
    obstacle_map = ObstacleMap.from_model(model)
    low = scene.interior_min_m + np.array([0.0, 0.0, rg.HEIGHT_MARGIN_M])
    high = scene.interior_max_m - np.array([0.0, 0.0, rg.HEIGHT_MARGIN_M])
    rg.clear_caches()
    start = time.perf_counter()
    field = rg.distance_field(obstacle_map, low, high)  # cold: builds and writes the cache
    field_s = time.perf_counter() - start
    rg.clear_caches()
    start = time.perf_counter()
    rg.distance_field(obstacle_map, low, high)
    field_reload_s = time.perf_counter() - start
    out: dict[str, object] = {
        "scene": name,
        "obstacles": len(obstacle_map),
        "grid": list(field.shape),
        "nodes": field.node_count,
        "spacing_m": [round(float(s), 4) for s in field.spacing_m],
        "field_build_s": round(field_s, 3),
        "field_reload_s": round(field_reload_s, 3),
        "graphs": [],
    }
    for clearance in clearances:
        start = time.perf_counter()
        cold = rg.RouteGraph(field, clearance)  # cold: edge checks and components
        graph_s = time.perf_counter() - start
        rg.route_graph(obstacle_map, low, high, clearance)  # writes the disk cache
        rg.clear_caches()
        start = time.perf_counter()
        graph = rg.route_graph(obstacle_map, low, high, clearance)  # field and graph from disk
        reload_s = time.perf_counter() - start
        rng = np.random.default_rng(0)
        pairs, straight_share = _pairs(graph, queries, rng)
        times, expanded, vertices, unreachable = [], [], [], 0
        for a, b in pairs:
            start = time.perf_counter()
            route = graph.route(a, b)
            times.append(time.perf_counter() - start)
            if route is None:
                unreachable += 1
                continue
            expanded.append(route.expanded)
            vertices.append(len(route.points_m))
        entry: dict[str, object] = {
            "clearance_m": clearance,
            "graph_build_s": round(graph_s, 3),
            "graph_reload_s": round(reload_s, 3),
            "free_nodes": graph.free_count,
            "edges_checked_exactly": cold.edges_checked,
            "components": graph.component_count,
            "straight_line_share": round(straight_share, 3),
            "blocked_queries": len(pairs),
            "unreachable": unreachable,
            "route": _ms(times) if times else None,
            "expanded_median": int(statistics.median(expanded)) if expanded else None,
            "vertices_median": statistics.median(vertices) if vertices else None,
        }
        if pairs and passage:
            start = time.perf_counter()
            passage = graph.passage_clearance(*pairs[0])
            entry["passage_s"] = round(time.perf_counter() - start, 2)
            entry["passage_clearance_m"] = (
                None if passage is None else round(passage.clearance_m, 3)
            )
        out["graphs"].append(entry)  # type: ignore[union-attr]
        print(json.dumps({"scene": name, **entry}))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--queries", type=int, default=40)
    parser.add_argument("--clearances", type=float, nargs="+", default=[0.6, 1.0, 2.0])
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    parser.add_argument(
        "--passage", action="store_true", help="also time one passage_clearance per graph"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["LIGHTCREW_CACHE_DIR"] = cache
        compiled = rg.search_kernel_ready()  # built now, not inside the first timed graph
        scenes = [
            time_scene(name, args.clearances, args.queries, args.passage) for name in args.scenes
        ]
    results = {
        "scenes": scenes,
        "resolution_m": rg.RESOLUTION_M,
        "cap_m": rg.FIELD_CAP_M,
        "queries": args.queries,
        "compiled_search": compiled,
        "machine": (
            f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, load average {os.getloadavg()[0]:.1f}"
        ),
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
