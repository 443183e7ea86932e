"""Guidance above the paper's MPC: reachable references for a crew in a church full of piers.

The paper's four problems (``../shared/method.md`` §4) track references: the leader the
experts' path, each follower its desired place from the formation geometry (§5). They are local
optimisers: a follower whose place lies behind a pier, or a leader whose expert path runs into a
column, has no gradient that leads round the obstacle, and hovers in front of it while every
solve reports "ok". This module is what a real system adds (docs/mpc.md, "Beyond the paper"):

1. **Place repair** (followers). When the desired place at the end of the horizon is not clear
   by ``place_clearance_m`` of every obstacle, lies outside the flyable box, or has no line of
   sight to the OoI target, the nearest place that has all three is searched on the same
   geometry — the role angle turned by up to ``angle_search_deg``, the distance scaled, the
   height shifted — and the whole horizon of desired places is moved by that offset. The angle
   stays within the lighting gate's tolerance, so a repaired place still lights the object.
2. **Routes** (everyone). When the straight line from a UAV to its (repaired) reference is not
   clear by the route clearance (r_a), the reference is replaced by points along the shortest
   clear route (:mod:`lightcrew.controllers.route_graph`, A* on the scene's free space), one
   per transition point at the guidance speed: a reachable intermediate reference. The MPC's
   own hard constraints and costs are unchanged; only the reference it tracks moves.

Each change of guidance (a repair or a route starting or ending) is a crew event (``rerouted``,
``route_done``, ``place_repaired``, ``place_restored``) so the run's timeline shows it.
Deterministic (no randomness); a UAV whose line is clear gets its reference unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lightcrew.controllers.route_graph import RouteError, RouteGraph


@dataclass(frozen=True)
class GuidanceParams:
    """Guidance settings (module doc). Distances in m, angles in degrees, speeds in m/s."""

    speed_m_s: float = 1.2
    """Speed along a route at which the reference moves ahead of the UAV."""
    place_clearances_m: tuple[float, ...] = (2.0, 1.5, 1.1)
    """A light's place keeps this much from every obstacle (body origin), m: the first level
    at which a place is found wins (the MPC's barrier distance r_s first, where it does not push
    the light off its place, then closer, down to just outside the hard limit r_a)."""
    angle_search_deg: tuple[float, ...] = (0.0, 4.0, -4.0, 8.0, -8.0, 12.0, -12.0)
    distance_scales: tuple[float, ...] = (1.0, 0.85, 1.15, 0.7, 1.3)
    height_shifts_m: tuple[float, ...] = (0.0, 0.5, -0.5, 1.0)
    sight_skip_m: float = 0.6
    """The last part of the line of sight before the OoI target that is not tested (the
    object's own body), m."""
    sight_clearance_m: float = 0.05
    """A line of sight clears every obstacle by at least this, m."""


@dataclass
class _State:
    routed: bool = False
    repaired: bool = False
    last_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))


class FormationGuide:
    """Place repair and routes for one crew (module doc).

    ``graph``: the scene's route graph at the route clearance (the MPC's r_a, body origins);
    ``box_low_m``/``box_high_m``: where body origins may be (the interior inside its height
    margins); ``step_s``: the MPC's Δt (one reference point per transition point);
    ``wide_graph``: optionally the same at a larger clearance (halfway to r_s), whose routes are
    taken first: a route that hugs an obstacle at r_a runs where the MPC's barrier pushes back
    from r_s down, and a light led along it can stall against the barrier.
    """

    def __init__(
        self,
        graph: RouteGraph,
        box_low_m: np.ndarray,
        box_high_m: np.ndarray,
        step_s: float,
        params: GuidanceParams | None = None,
        wide_graph: RouteGraph | None = None,
    ) -> None:
        self.graph = graph
        self.wide_graph = wide_graph
        self.low = np.asarray(box_low_m, dtype=float)
        self.high = np.asarray(box_high_m, dtype=float)
        self.step_s = float(step_s)
        self.params = params or GuidanceParams()
        self._states: dict[str, _State] = {}
        self.events: list[tuple[float, str, str, str]] = []
        """(time_s, uav, kind, detail) of every change of guidance, in time order."""
        self._candidates = self._candidate_table()

    def _state(self, name: str) -> _State:
        return self._states.setdefault(name, _State())

    def _event(self, time_s: float, name: str, kind: str, detail: str) -> None:
        self.events.append((float(time_s), name, kind, detail))

    # -- place repair ----------------------------------------------------------------------------
    def _candidate_table(self) -> np.ndarray:
        """(K, 3) rows (turn rad, scale, height shift m) in order of preference."""
        p = self.params
        rows = [
            (math.radians(a), s, h)
            for a in p.angle_search_deg
            for s in p.distance_scales
            for h in p.height_shifts_m
        ]
        rows.sort(key=lambda r: abs(r[0]) / math.radians(15.0) + abs(r[1] - 1.0) + abs(r[2]) / 2)
        return np.array(rows)

    def _inside(self, points: np.ndarray) -> np.ndarray:
        return np.all((points >= self.low) & (points <= self.high), axis=-1)

    def _sighted(self, places: np.ndarray, target_m: np.ndarray) -> np.ndarray:
        rel = target_m - places
        length = np.linalg.norm(rel, axis=1)
        keep = np.maximum(length - self.params.sight_skip_m, 0.0)
        ends = places + rel * (keep / np.maximum(length, 1e-9))[:, None]
        return self.graph.lines_are_clear(places, ends, self.params.sight_clearance_m)

    def place_ok(
        self, places: np.ndarray, target_m: np.ndarray, clearance_m: float | None = None
    ) -> np.ndarray:
        """Which of ``places`` (K, 3) are usable light places for ``target_m`` (module doc),
        clear by ``clearance_m`` (default: the first, largest level)."""
        places = np.atleast_2d(places)
        if clearance_m is None:
            clearance_m = self.params.place_clearances_m[0]
        ok = self._inside(places)
        ok &= self.graph.distance(places) >= clearance_m
        if ok.any():
            ok[ok] &= self._sighted(places[ok], target_m)
        return ok

    def repair_place(self, place_m: np.ndarray, target_m: np.ndarray) -> np.ndarray | None:
        """The preferred usable place near ``place_m`` on the same geometry round
        ``target_m``, (3,); ``place_m`` itself when usable; None when none is."""
        place = np.asarray(place_m, dtype=float)
        target = np.asarray(target_m, dtype=float)
        rel = place - target
        turn, scale, shift = self._candidates.T
        c, s = np.cos(turn), np.sin(turn)
        x = (c * rel[0] - s * rel[1]) * scale
        y = (s * rel[0] + c * rel[1]) * scale
        z = rel[2] * scale + shift
        candidates = target + np.stack([x, y, z], axis=1)
        for clearance in self.params.place_clearances_m:
            ok = self.place_ok(candidates, target, clearance)
            if ok.any():
                return candidates[int(np.argmax(ok))]
        return None

    # -- references --------------------------------------------------------------------------
    def follower_reference(
        self,
        name: str,
        position_m: np.ndarray,
        desired_m: np.ndarray,
        target_m: np.ndarray,
        time_s: float,
        repair: bool = True,
    ) -> np.ndarray:
        """The reference (N, 3) for follower ``name`` at ``position_m`` whose formation asks
        ``desired_m`` (N, 3) while lighting ``target_m`` (3,): repaired (unless ``repair`` is
        False: a raking light's grazing angle is the shot, it is never turned), then routed."""
        state = self._state(name)
        desired = np.asarray(desired_m, dtype=float)
        goal = desired[-1]
        if not repair or self.place_ok(goal[None], target_m)[0]:
            if state.repaired:
                state.repaired = False
                self._event(time_s, name, "place_restored", "its formation place is usable again")
        else:
            repaired = self.repair_place(goal, target_m)
            if repaired is not None:
                offset = repaired - goal
                desired = desired + offset
                if not state.repaired or np.linalg.norm(offset - state.last_offset) > 1.0:
                    self._event(
                        time_s,
                        name,
                        "place_repaired",
                        f"formation place blocked; moved {np.linalg.norm(offset):.1f} m to "
                        f"({repaired[0]:.1f}, {repaired[1]:.1f}, {repaired[2]:.1f})",
                    )
                state.repaired, state.last_offset = True, offset
        return self._routed(name, position_m, desired, time_s)

    def leader_reference(
        self, position_m: np.ndarray, expert_m: np.ndarray, time_s: float, name: str = "leader"
    ) -> np.ndarray:
        """The reference (N, 3) for the leader at ``position_m`` along the expert path points
        ``expert_m`` (N, 3): the path itself where the way there is clear, else routed."""
        return self._routed(name, position_m, np.asarray(expert_m, dtype=float), time_s)

    def _routed(
        self, name: str, position_m: np.ndarray, reference: np.ndarray, time_s: float
    ) -> np.ndarray:
        state = self._state(name)
        position = np.asarray(position_m, dtype=float)
        goal = reference[-1]
        starts = np.vstack([position, position])
        ends = np.vstack([reference[0], goal])
        # Blocked means an obstacle between: a UAV (or a reference) already inside the margin,
        # as a raking light hugging its wall is, is not rerouted for being there.
        ends_clearance = float(np.min(self.graph.distance(np.vstack([position, goal]))))
        line_clearance = max(min(self.graph.clearance_m, ends_clearance - 0.05), 0.02)
        clear = self.graph.lines_are_clear(starts, ends, line_clearance)
        if bool(np.all(clear)):
            if state.routed:
                state.routed = False
                self._event(
                    time_s, name, "route_done", "the straight way to its reference is clear"
                )
            return reference
        if float(self.graph.distance(goal[None])[0]) < self.params.sight_clearance_m:
            # The reference ends inside an obstacle (an infeasible expert waypoint): aim for the
            # last reference point that is clear, if any.
            free = np.flatnonzero(self.graph.distance(reference) >= self.graph.clearance_m)
            if free.size == 0:
                return reference
            goal = reference[free[-1]]
        route = None
        for graph in (self.wide_graph, self.graph):
            if graph is None or route is not None:
                continue
            try:
                route = graph.route(position, goal, relax_ends=True)
            except RouteError:
                route = None
        if route is None:
            return reference  # no way round: the MPC's own avoidance does what it can
        if not state.routed:
            state.routed = True
            self._event(
                time_s,
                name,
                "rerouted",
                f"straight way blocked; route of {route.length_m:.1f} m with "
                f"{len(route.points_m) - 2} turns",
            )
        ahead = self.params.speed_m_s * self.step_s * np.arange(1, len(reference) + 1)
        return np.array([route.point_at(s) for s in ahead])


__all__ = ["FormationGuide", "GuidanceParams"]
