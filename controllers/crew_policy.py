"""The crew's reactions to faults, as the formation MPC applies them (docs/faults.md).

- :func:`takeover_roles`: the lost-role policy (a fill light takes over a lost key light);
- :class:`FailureBrake`: failed position solves keep the shifted previous plan; after
  :data:`BRAKE_AFTER_FAILURES` in a row the UAV brakes to hover where it is;
- :class:`InjectedFailures`: a ``solver_failure`` fault makes one member's solves fail.

Each records its reactions in the crew's :class:`~lightcrew.controllers.crew_status.CrewStatus`.
"""

from __future__ import annotations

from dataclasses import replace

from lightcrew.controllers.crew_status import CrewStatus
from lightcrew.controllers.plans import Plan, UAVState, hover_plan

BRAKE_AFTER_FAILURES = 2
"""Consecutive failed position solves (shifted previous plan kept) before braking to hover."""


def takeover_roles(crew: CrewStatus) -> tuple[str, ...]:
    """The lost-role policy: when no active follower flies the key light, the first active
    fill light takes it (the key models the OoI; the fill only softens its shadows)."""
    roles = list(crew.base_roles)
    active = [j for j, name in enumerate(crew.followers) if not crew.out_of_formation(name)]
    if active and not any(roles[j] == "key" for j in active) and "key" in crew.base_roles:
        fills = [j for j in active if roles[j] == "fill"]
        if fills:
            roles[fills[0]] = "key"
    return tuple(roles)


class FailureBrake:
    """Counts each member's failed position solves in a row and brakes it after
    :data:`BRAKE_AFTER_FAILURES` (the flight controller brakes to the hover setpoint)."""

    def __init__(self, crew: CrewStatus, horizon_steps: int, step_s: float) -> None:
        self.crew = crew
        self.horizon_steps = horizon_steps
        self.step_s = step_s
        self._streak = dict.fromkeys(crew.names, 0)

    def reset(self, name: str) -> None:
        """Forget ``name``'s failures (its MPC restarts)."""
        self._streak[name] = 0

    def after_solve(
        self, name: str, plan: Plan, failed: bool, state: UAVState, time_s: float
    ) -> Plan:
        """The plan ``name`` flies after a position solve that ``failed`` (kept the shifted
        previous plan) or not: ``plan``, or after too many failures a hover plan at ``state``."""
        if not failed:
            if self._streak[name] >= BRAKE_AFTER_FAILURES:
                self.crew.record(time_s, name, "mpc_recovered", "solves succeed")
            self._streak[name] = 0
            return plan
        self._streak[name] += 1
        if self._streak[name] < BRAKE_AFTER_FAILURES:
            return plan
        if self._streak[name] == BRAKE_AFTER_FAILURES:
            self.crew.record(
                time_s, name, "brake", f"{BRAKE_AFTER_FAILURES} failed solves in a row"
            )
        braked = hover_plan(name, time_s, state, self.horizon_steps, self.step_s)
        return replace(braked, gimbal_rates_rad_s=plan.gimbal_rates_rad_s)


class InjectedFailures:
    """Members whose position solves are made to fail until a time (``solver_failure``)."""

    def __init__(self, crew: CrewStatus) -> None:
        self.crew = crew
        self.until: dict[str, tuple[float, str]] = {}
        """name → (end s, mode: "fail" or "timeout")."""

    def force(self, name: str, until_s: float, mode: str, time_s: float) -> None:
        """Make ``name``'s position solves fail (``mode`` "fail" or "timeout") until ``until_s``."""
        self.until[name] = (until_s, mode)
        self.crew.record(time_s, name, f"solver_{mode}", f"injected until t = {until_s:.2f} s")

    def active(self, name: str, time_s: float) -> str | None:
        """The failure mode forced on ``name`` at ``time_s``, None when its solves run."""
        entry = self.until.get(name)
        if entry is None:
            return None
        until_s, mode = entry
        if time_s >= until_s:
            del self.until[name]
            self.crew.record(time_s, name, "solver_restored", "injected failure ended")
            return None
        return mode
