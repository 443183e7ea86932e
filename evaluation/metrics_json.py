"""The ``metrics.json`` contract of a run (docs/outputs.md), written atomically.

Every field except :data:`WALL_CLOCK_FIELDS` is a deterministic function of the mission and the
seed; :func:`without_wall_clock` strips those for comparisons. Writing goes to a temporary file
in the same folder, then ``os.replace``: a reader never sees a half-written file, even after
Ctrl-C.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 1

REQUIRED_FIELDS = (
    "mission",
    "seed",
    "exit_status",
    "completed",
    "sim_time_s",
    "wall_time_s",
    "realtime_factor",
    "collisions",
    "min_clearance_m",
    "min_separation_m",
    "fov_intrusion_s",
    "tracking_rmse_m",
    "heading_rmse_deg",
    "mpc",
    "lighting",
)
MPC_FIELDS = ("solve_ms_median", "solve_ms_p95", "step_ms_median", "failures")
LIGHTING_FIELDS = (
    "ooi",
    "technique",
    "light_angle_error_deg",
    "light_distance_m",
    "illuminance_lux",
    "followers_in_frame_px",
)

WALL_CLOCK_FIELDS = (
    "wall_time_s",
    "realtime_factor",
    "timing",
    "mpc.solve_ms_median",
    "mpc.solve_ms_p95",
    "mpc.step_ms_median",
    "mpc.step_ms_max",
    "started_utc",
)
"""Fields that depend on the machine's speed, not on the mission and seed (dotted = nested)."""


def jsonable(value: Any) -> Any:
    """``value`` as JSON data: mappings (keys as text) and lists, NaN and infinities as None,
    tuples as lists, NumPy scalars as Python numbers. The one conversion of metrics.json
    (:func:`lightcrew.run.results.to_json` and :func:`write_metrics` use it)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return jsonable(value.item())
    return value


def validate(metrics: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first missing contract field."""
    for name in REQUIRED_FIELDS:
        if name not in metrics:
            raise ValueError(f"metrics.json: missing field {name!r}")
    for name in MPC_FIELDS:
        if name not in metrics["mpc"]:
            raise ValueError(f"metrics.json: missing field 'mpc.{name}'")
    for index, entry in enumerate(metrics["lighting"]):
        for name in LIGHTING_FIELDS:
            if name not in entry:
                raise ValueError(f"metrics.json: missing field 'lighting[{index}].{name}'")


def write_metrics(path: Path, metrics: Mapping[str, Any]) -> Path:
    """Validate and write ``metrics`` as JSON (NaN/inf as null), atomically; returns ``path``."""
    document = jsonable({"schema_version": SCHEMA_VERSION, **metrics})
    validate(document)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp")
    with open(temporary, "w", encoding="utf-8") as stream:
        json.dump(document, stream, indent=2, allow_nan=False)
        stream.write("\n")
    os.replace(temporary, path)
    return path


def read_metrics(path: Path) -> dict[str, Any]:
    """Load a metrics.json."""
    with open(path, encoding="utf-8") as stream:
        return json.load(stream)


def without_wall_clock(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``metrics`` without :data:`WALL_CLOCK_FIELDS` (for determinism checks)."""
    out = json.loads(json.dumps(metrics))
    for dotted in WALL_CLOCK_FIELDS:
        *parents, leaf = dotted.split(".")
        node = out
        for key in parents:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    return out
