"""Who flies in the formation now: the one owner of the crew's state (docs/faults.md).

:class:`CrewStatus` holds, for one crew, which members are *halted* (their onboard MPC stopped:
an injected fault, an emergency, a flight controller that left offboard), which are *lost*
(the team no longer relies on their plans: :class:`~lightcrew.controllers.crew.CrewMonitor`
decides), and the roles the followers fly now (a follower may take over a lost key light:
:mod:`lightcrew.controllers.crew_policy`). The formation MPC, the fault injector and the
runner all read and change this one object; every change is a :class:`CrewEvent`.

UAV names: one set everywhere (missions, fleet, MPC, outputs): :data:`LEADER` for the camera
UAV and each follower by its role (``key``, ``fill``...), see :func:`uav_names`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

LEADER = "leader"
"""Name of the camera UAV; followers are named by their role (:func:`uav_names`)."""


def uav_names(follower_roles: Sequence[str]) -> tuple[str, ...]:
    """The crew's UAV names in fleet order: :data:`LEADER`, then each follower by its role.

    A role flown by several followers (benchmarks; missions give each light its own role)
    names the second ``<role>_2``, the third ``<role>_3``, and so on."""
    names = [LEADER]
    seen: dict[str, int] = {}
    for role in follower_roles:
        seen[role] = seen.get(role, 0) + 1
        names.append(role if seen[role] == 1 else f"{role}_{seen[role]}")
    return tuple(names)


@dataclass(frozen=True)
class CrewEvent:
    """A detection or a reaction: ``kind`` happened to ``uav`` at ``t_s``."""

    t_s: float
    uav: str
    kind: str
    detail: str


class CrewStatus:
    """The state of one crew: :data:`LEADER` and ``len(follower_roles)`` lights.

    - :attr:`halted`: members whose onboard MPC has stopped (no solves, no plans) and why;
    - :attr:`lost`: members the team no longer relies on and why (``plan_timeout``,
      ``off_plan``); the others see them as a static obstacle;
    - :attr:`roles`: the role each follower flies now (:attr:`base_roles` at the start);
    - :attr:`events`: every change, in time order, plus the crew's other reactions
      (``brake``, ``solver_*``, ``map_changed``).
    """

    def __init__(self, follower_roles: Sequence[str]) -> None:
        self.base_roles = tuple(follower_roles)
        self.names = uav_names(self.base_roles)
        self.followers = self.names[1:]
        self.roles = self.base_roles
        """Roles flown now, one per follower (a follower may take over a lost key light)."""
        self.halted: dict[str, str] = {}
        self.lost: dict[str, str] = {}
        self.events: list[CrewEvent] = []

    # -- reading ---------------------------------------------------------------------------------
    def out_of_formation(self, name: str) -> bool:
        """Halted or lost: the member flies no role in the formation."""
        return name in self.halted or name in self.lost

    def flown_roles(self) -> tuple[str | None, ...]:
        """The role each follower flies now, None for one out of the formation."""
        return tuple(
            None if self.out_of_formation(name) else role
            for name, role in zip(self.followers, self.roles, strict=True)
        )

    # -- changing --------------------------------------------------------------------------------
    def record(self, time_s: float, name: str, kind: str, detail: str) -> None:
        """Add a reaction to the crew's timeline."""
        self.events.append(CrewEvent(time_s, name, kind, detail))

    def halt(self, name: str, time_s: float, why: str) -> None:
        """``name``'s onboard MPC stops: it neither solves nor publishes until :meth:`resume`."""
        self.halted[name] = why
        self.record(time_s, name, "mpc_halted", why)

    def resume(self, name: str, time_s: float) -> bool:
        """``name``'s MPC plans again; False (nothing changes) when it was not halted."""
        if name not in self.halted:
            return False
        del self.halted[name]
        self.record(time_s, name, "mpc_resumed", "planning again from hover")
        return True

    def lose(self, name: str, time_s: float, reason: str, detail: str) -> None:
        """The team stops relying on ``name`` (``reason``: ``plan_timeout`` or ``off_plan``)."""
        self.lost[name] = reason
        self.record(time_s, name, f"lost_{reason}", detail)

    def rejoin(self, name: str, time_s: float) -> None:
        """A lost member flies fresh plans again."""
        del self.lost[name]
        self.record(time_s, name, "rejoined", "fresh plans, flying them again")

    def set_roles(self, roles: Sequence[str], time_s: float) -> bool:
        """The followers fly ``roles`` from now on; True when that changed anything."""
        roles = tuple(roles)
        if roles == self.roles:
            return False
        for name, old, new in zip(self.followers, self.roles, roles, strict=True):
            if old != new:
                self.record(time_s, name, "role_change", f"{old} → {new}")
        self.roles = roles
        return True
