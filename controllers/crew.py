"""What each UAV knows of its teammates: the plan exchange and the crew's health (docs/faults.md).

The paper's UAVs share their latest plans every control step (method.md §6). Here the
exchange is a shared medium that can lose or delay one sender's plans (a ``plan_drop`` fault)
and add noise to the positions received (``localisation_noise``'s ``neighbour_std_m``).

:class:`CrewMonitor` decides, at every control step, which members the others can still rely
on. A member is *lost* (treated as a static obstacle at its observed position: a hover plan
there, re-placed every step) when

- its latest received plan is older than ``plan_timeout_s`` (``plan_timeout``: a stopped,
  dropped-out or silent member), or
- its observed position is farther than ``off_plan_m`` from where that plan puts it now
  (``off_plan``: a member that stopped dead, lost its setpoints or was blown off course).

A lost member rejoins when its plans are fresh again and it is back on them. The verdicts are
kept in the crew's :class:`~lightcrew.controllers.crew_status.CrewStatus` (``lost``, with a
:class:`~lightcrew.controllers.crew_status.CrewEvent` for every change). World frame ENU,
metres, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from lightcrew.controllers.crew_status import CrewEvent, CrewStatus
from lightcrew.controllers.plans import Plan, UAVState, hover_plan

PLAN_TIMEOUT_PERIODS = 2.5
"""A plan older than this many control periods means its sender went silent (two missed)."""
OFF_PLAN_M = 0.75
"""Observed position this far from the member's own plan: it is not flying it, m."""
REJOIN_FRACTION = 0.5
"""A lost member rejoins once it is within this share of ``off_plan_m`` of a fresh plan."""


@dataclass(frozen=True)
class LinkFault:
    """One sender's outgoing plans: lost with ``probability`` and delayed by ``latency_s``
    from ``start_s`` until ``end_s``."""

    start_s: float
    end_s: float
    probability: float = 1.0
    latency_s: float = 0.0


class PlanExchange:
    """The plans each UAV has published, as its teammates receive them.

    ``rng`` draws the lost messages and the neighbour noise (passed explicitly: determinism).
    """

    def __init__(self, names: Sequence[str], rng: np.random.Generator) -> None:
        self.names = tuple(names)
        self._rng = rng
        self._inbox: dict[str, list[tuple[float, Plan]]] = {n: [] for n in self.names}
        self._links: dict[str, LinkFault] = {}
        self.neighbour_std_m = 0.0
        """Standard deviation of the noise on every received plan's position, m."""
        self.dropped = dict.fromkeys(self.names, 0)

    def raise_neighbour_noise(self, std_m: float) -> None:
        """Received positions get at least ``std_m`` of noise from now on, m."""
        self.neighbour_std_m = max(self.neighbour_std_m, std_m)

    def set_link_fault(self, name: str, fault: LinkFault | None) -> None:
        if fault is None:
            self._links.pop(name, None)
        else:
            self._links[name] = fault

    def publish(self, plan: Plan, time_s: float) -> bool:
        """Send ``plan`` at ``time_s``; False when the message is lost."""
        arrival = time_s
        link = self._links.get(plan.uav)
        if link is not None and link.start_s <= time_s < link.end_s:
            if link.probability >= 1.0 or self._rng.random() < link.probability:
                self.dropped[plan.uav] += 1
                return False
            arrival = time_s + link.latency_s
        self._inbox[plan.uav].append((arrival, plan))
        return True

    def latest(self, name: str, time_s: float) -> Plan | None:
        """The newest plan of ``name`` that has arrived by ``time_s`` (None: none yet)."""
        inbox = self._inbox[name]
        arrived = [i for i, (t, _) in enumerate(inbox) if t <= time_s + 1e-9]
        if not arrived:
            return None
        # The latest plan; of two with the same start, the one published last (a reset's hover
        # plan and the first solved plan both start at the first step's time).
        newest = max(arrived, key=lambda i: (inbox[i][1].start_time_s, i))
        plan = inbox[newest][1]
        # Keep the newest arrived and everything still in flight.
        self._inbox[name] = [
            item for i, item in enumerate(inbox) if i == newest or item[0] > time_s + 1e-9
        ]
        return plan

    def noisy(self, plan: Plan) -> Plan:
        """``plan`` as received with neighbour noise on its start position."""
        if self.neighbour_std_m <= 0.0:
            return plan
        pose = plan.start_pose.copy()
        pose[:3] += self._rng.standard_normal(3) * self.neighbour_std_m
        return replace(plan, start_pose=pose)


def aligned(plan: Plan, time_s: float) -> Plan:
    """``plan`` shifted to start at (about) ``time_s``: whole arcs dropped, last input held."""
    steps = math.floor((time_s - plan.start_time_s) / plan.step_s + 1e-9)
    if steps <= 0:
        return plan
    return plan.shifted(min(steps, plan.horizon_steps))


def expected_position(plan: Plan, time_s: float) -> np.ndarray:
    """Where ``plan`` puts its UAV at ``time_s`` (linear between transition points), m."""
    # The transition points are step_s apart: index arithmetic instead of np.interp (3 calls).
    progress = (time_s - plan.start_time_s) / plan.step_s
    if progress <= 0.0:
        return plan.start_pose[:3].copy()
    positions = plan.positions_m
    k = math.floor(progress)
    if k >= len(positions):
        return positions[-1].copy()
    before = plan.start_pose[:3] if k == 0 else positions[k - 1]
    return before + (progress - k) * (positions[k] - before)


class CrewMonitor:
    """Which members of ``crew`` the team can rely on (see the module docstring)."""

    def __init__(
        self,
        crew: CrewStatus,
        control_period_s: float,
        horizon_steps: int,
        step_s: float,
        *,
        plan_timeout_s: float | None = None,
        off_plan_m: float = OFF_PLAN_M,
    ) -> None:
        self.crew = crew
        self.names = crew.names
        self.plan_timeout_s = (
            PLAN_TIMEOUT_PERIODS * control_period_s if plan_timeout_s is None else plan_timeout_s
        )
        self.off_plan_m = off_plan_m
        self.horizon_steps = horizon_steps
        self.step_s = step_s

    @property
    def lost(self) -> dict[str, str]:
        """Lost members and why (``plan_timeout`` or ``off_plan``): the crew's."""
        return self.crew.lost

    @property
    def events(self) -> list[CrewEvent]:
        """The crew's timeline (detections, reactions)."""
        return self.crew.events

    def team_view(
        self, exchange: PlanExchange, time_s: float, states: Mapping[str, UAVState]
    ) -> dict[str, Plan]:
        """Every member's plan as the team sees it now; updates the crew's ``lost`` (events)."""
        view: dict[str, Plan] = {}
        lost = self.crew.lost
        for name in self.names:
            received = exchange.latest(name, time_s)
            state = states[name]
            verdict = self._verdict(received, state, time_s)
            if name in lost:
                if verdict is None and self._back_on_plan(received, state, time_s):
                    self.crew.rejoin(name, time_s)
            elif verdict is not None:
                self.crew.lose(name, time_s, *verdict)
            if name in lost or received is None:
                view[name] = exchange.noisy(
                    hover_plan(name, time_s, state, self.horizon_steps, self.step_s)
                )
            else:
                view[name] = exchange.noisy(aligned(received, time_s))
        return view

    def _verdict(self, plan: Plan | None, state: UAVState, time_s: float):
        if plan is None:
            return None  # nothing published yet (the first step): no verdict
        age = time_s - plan.start_time_s
        if age > self.plan_timeout_s:
            return "plan_timeout", f"latest plan {age:.2f} s old (> {self.plan_timeout_s:.2f} s)"
        miss = float(np.linalg.norm(state.position_m - expected_position(plan, time_s)))
        if miss > self.off_plan_m:
            return "off_plan", f"{miss:.2f} m from its own plan (> {self.off_plan_m:.2f} m)"
        return None

    def _back_on_plan(self, plan: Plan | None, state: UAVState, time_s: float) -> bool:
        if plan is None:
            return False
        miss = float(np.linalg.norm(state.position_m - expected_position(plan, time_s)))
        return miss < REJOIN_FRACTION * self.off_plan_m
