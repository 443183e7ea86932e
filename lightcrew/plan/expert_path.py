"""An expert mission's numbers as the repair reads them, and the path being edited
(``lightcrew plan --from``, :mod:`.repair`).

:func:`read_expert` reads a mission file as the loader does (the same section readers, so a
malformed field is the same MissionError) but without the checks against the scene that the
repair exists to fix. :class:`EditablePath` holds the waypoints being repaired with their
origins and the reasons for each change; a stretch or a wait moves every later time (waypoints,
segment bounds, faults) by one monotone warp, so segments keep tiling the path. Seconds, metres.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lightcrew.controllers.params import MPCParams
from lightcrew.mission.schema import TableReader, read_toml
from lightcrew.mission.sections import (
    TOP_LEVEL_KEYS,
    read_faults,
    read_formation,
    read_mpc_params,
    read_segments,
    read_waypoints,
    resolve_scene,
)
from lightcrew.mission.types import Formation, Segment
from lightcrew.sim.scene import SceneInfo, load_scene


@dataclass(frozen=True, eq=False)
class ExpertMission:
    """The expert mission's numbers as read (times (M,) s, positions (M, 3) m, segments, the
    faults' times, s), its formation, limits, scene and compiled model."""

    file: Path
    scene: SceneInfo
    model: object
    times_s: np.ndarray
    positions_m: np.ndarray
    segments: tuple[Segment, ...]
    formation: Formation
    mpc: MPCParams
    fault_times_s: tuple[float, ...]


def read_expert(file: str | Path) -> ExpertMission:
    """The mission's numbers, read as the loader reads them (MissionError for a malformed file)
    but without the checks against the scene that the repair exists to fix."""
    file = Path(file)
    root = TableReader(read_toml(file), file, "")
    root.check_keys(TOP_LEVEL_KEYS)
    if not root.has("mission"):
        raise root.error("mission", "missing", "add a [mission] table with name and scene")
    header = root.subtable("mission")
    times, positions = read_waypoints(root)
    formation = read_formation(root)
    segments = read_segments(root, times, formation)
    mpc = read_mpc_params(root)
    hold_s = header.number("hold_s", default=0.0, minimum=0.0, unit="s")
    faults = read_faults(root, formation, float(times[-1]) + hold_s)
    scene, model = load_scene(resolve_scene(header, header.string("scene")))
    return ExpertMission(
        file, scene, model, times, positions, segments, formation, mpc,
        tuple(float(f.t_s) for f in faults),
    )  # fmt: skip


class EditablePath:
    """The path being repaired: waypoints with their origins and the notes on each, the
    segments' and faults' times; stretches move every later time."""

    def __init__(self, expert: ExpertMission) -> None:
        self.times = [float(t) for t in expert.times_s]
        self.points = [np.array(p, dtype=float) for p in expert.positions_m]
        self.origin: list[int | None] = list(range(len(self.times)))
        self.why: list[list[str]] = [[] for _ in self.times]
        self.bounds = [[s.t_start_s, s.t_end_s] for s in expert.segments]
        self.settle: list[float | None] = [s.settle_s for s in expert.segments]
        self.segment_why: list[list[str]] = [[] for _ in expert.segments]
        self.faults = list(expert.fault_times_s)

    def stretch_leg(self, k: int, new_dt: float) -> None:
        """Leg k → k+1 takes ``new_dt`` s: later times shift, those inside scale."""
        t0, t1 = self.times[k], self.times[k + 1]
        shift = new_dt - (t1 - t0)

        def warp(t: float) -> float:
            if t <= t0:
                return t
            if t >= t1:
                return t + shift
            return t0 + (t - t0) * new_dt / (t1 - t0)

        self._warp(warp, k + 1)

    def wait(self, t: float, wait_s: float, why: str) -> None:
        """The leader holds its position at ``t`` for ``wait_s`` s (two waypoints there)."""
        here = self.position_at(t)
        k = int(np.searchsorted(self.times, t - 1e-9))  # first waypoint at or after t
        if k < len(self.times) and abs(self.times[k] - t) < 1e-9:
            insert_at = k + 1  # a waypoint at t: its copy after the wait
        else:
            self.times.insert(k, t)
            self.points.insert(k, here)
            self.origin.insert(k, None)
            self.why.insert(k, [why])
            insert_at = k + 1

        def warp(x: float) -> float:
            return x if x <= t + 1e-9 else x + wait_s

        self._warp(warp, insert_at)
        self.times.insert(insert_at, t + wait_s)
        self.points.insert(insert_at, here.copy())
        self.origin.insert(insert_at, None)
        self.why.insert(insert_at, [why])

    def _warp(self, warp, first_waypoint: int) -> None:
        self.times = self.times[:first_waypoint] + [warp(t) for t in self.times[first_waypoint:]]
        self.bounds = [[warp(a), warp(b)] for a, b in self.bounds]
        self.faults = [warp(t) for t in self.faults]

    def position_at(self, t: float) -> np.ndarray:
        points = np.array(self.points)
        return np.array([np.interp(t, self.times, points[:, a]) for a in range(3)])

    def segment(self, i: int, segments: tuple[Segment, ...]) -> Segment:
        a, b = self.bounds[i]
        return dataclasses.replace(segments[i], t_start_s=a, t_end_s=b, settle_s=self.settle[i])


def round_up(x: float, step: float = 0.1) -> float:
    """``x`` rounded up to a multiple of ``step`` (0.1 s: the times a repair writes)."""
    return math.ceil(x / step - 1e-9) * step
