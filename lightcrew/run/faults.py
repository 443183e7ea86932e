"""Inject a mission's faults into a closed-loop run, and keep the run's event timeline.

:class:`FaultInjector` is called by the runner at the flight controllers' outer rate (100 Hz):
each fault starts at the first tick at or after its ``t_s`` and, where it has a duration, ends
``duration_s`` later. What each kind does (docs/faults.md):

- ``follower_stop``: the follower's MPC halts and its flight controller holds (hovers where it
  stopped); after ``duration_s`` the MPC restarts from hover and offboard is requested again;
- ``drop_out``: MPC halted and the setpoint stream cut: the flight controller's setpoint-loss
  failsafe holds, then lands;
- ``land``: MPC halted, LAND requested;
- ``setpoint_loss``: the stream to the flight controller is cut (the MPC still plans); when it
  comes back offboard is requested again if the failsafe is still holding;
- ``plan_drop``: the exchange loses (``probability``) or delays (``latency_s``) its plans;
- ``localisation_noise``: a new estimator error model (one UAV or all), and noise on the
  teammates' positions received (``neighbour_std_m``);
- ``map_perturbation``: the MPC plans on a map whose obstacles and OoI targets are shifted;
- ``gust``: a world force on the UAV's body (``data.xfrc_applied``) for ``duration_s``;
- ``motor_loss``: one rotor's thrust gain scaled by ``1 - thrust_loss``;
- ``solver_failure``: the UAV's position solves fail (or time out) for ``duration_s``.

Every start and end, and every reaction of the crew and the flight controllers, is a
:class:`RunEvent` (``events`` in metrics.json). UAVs are named as everywhere: ``leader`` and
the follower roles.

The injector acts on narrow interfaces, one per thing a fault changes: the crew's
:class:`~lightcrew.controllers.crew_status.CrewStatus` (who is halted), the MPC as a
:class:`Planner`, the plan exchange as a :class:`PlanLink`, each flight controller as a
:class:`ModeSwitch`, the fleet as a :class:`Plant` (forces, rotor thrust: the fleet owns every
write to the model) and the estimator as a :class:`NoiseModel`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from lightcrew.controllers.crew import LinkFault
from lightcrew.controllers.crew_status import CrewStatus
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.plans import UAVState
from lightcrew.controllers.reference import MissionReference
from lightcrew.mission.types import Fault
from lightcrew.sim.estimator import EstimatorNoise
from lightcrew.sim.flight_controller import Mode


class Planner(Protocol):
    """What faults change in the formation MPC (:class:`~lightcrew.controllers.formation_mpc.
    FormationMPC`)."""

    @property
    def reference(self) -> MissionReference: ...

    def resume(self, name: str, time_s: float, state: UAVState) -> None: ...

    def force_failures(self, name: str, until_s: float, mode: str, time_s: float) -> None: ...

    def perceive(
        self, obstacle_map: ObstacleMap, reference: MissionReference, time_s: float, why: str
    ) -> None: ...


class PlanLink(Protocol):
    """The plan exchange (:class:`~lightcrew.controllers.crew.PlanExchange`)."""

    def set_link_fault(self, name: str, fault: LinkFault | None) -> None: ...

    def raise_neighbour_noise(self, std_m: float) -> None: ...


class ModeSwitch(Protocol):
    """One flight controller's commander (:class:`~lightcrew.sim.flight_controller.
    FlightController`)."""

    @property
    def mode(self) -> Mode: ...

    def request_mode(self, mode: Mode, state) -> bool: ...


class Plant(Protocol):
    """The airframes in the physics (:class:`~lightcrew.sim.fleet.Fleet`)."""

    def add_force(self, name: str, force_n) -> None: ...

    def scale_rotor_thrust(self, name: str, motor: int, factor: float) -> None: ...


class NoiseModel(Protocol):
    """The state estimator (:class:`~lightcrew.sim.estimator.StateEstimator`)."""

    def set_noise(self, name: str, noise: EstimatorNoise) -> None: ...


@dataclass(frozen=True)
class RunEvent:
    """Something that happened during a run: ``kind`` to ``uav`` (None: the world) at ``t_s``."""

    t_s: float
    uav: str | None
    kind: str
    detail: str

    def as_dict(self) -> dict[str, object]:
        return {"t": round(self.t_s, 3), "uav": self.uav, "kind": self.kind, "detail": self.detail}


@dataclass(frozen=True)
class _Action:
    t_s: float
    fault: Fault
    start: bool


class FaultInjector:
    """Applies ``faults`` to one run of ``crew`` (UAV names and halted members: the crew's).
    ``flight_controllers``: one per UAV name. ``rng`` draws map perturbations;
    ``to_mpc_state`` turns an estimate into the MPC's :class:`UAVState`."""

    def __init__(
        self,
        faults: Sequence[Fault],
        *,
        crew: CrewStatus,
        planner: Planner,
        link: PlanLink,
        obstacle_map: ObstacleMap,
        flight_controllers: Mapping[str, ModeSwitch],
        plant: Plant,
        estimator: NoiseModel,
        rng: np.random.Generator,
        to_mpc_state: Callable[[object], UAVState],
    ) -> None:
        self.crew = crew
        self.planner = planner
        self.link = link
        self.obstacle_map = obstacle_map
        self.names = crew.names
        self.controllers = {name: flight_controllers[name] for name in self.names}
        self.plant = plant
        self.estimator = estimator
        self.rng = rng
        actions = []
        for fault in faults:
            actions.append(_Action(fault.t_s, fault, True))
            duration = fault.params.get("duration_s")
            if duration is not None and math.isfinite(duration):
                actions.append(_Action(fault.t_s + duration, fault, False))
        # Stable: starts before ends at the same time, mission order otherwise.
        self._pending = sorted(actions, key=lambda a: (a.t_s, not a.start))
        self.events: list[RunEvent] = []
        self.cut_streams: set[str] = set()
        """UAVs whose flight controller receives no setpoints (the runner skips them)."""
        self.await_plan: set[str] = set()
        """UAVs to put back in offboard once their MPC has published a plan again."""
        self.injected = 0
        self._resuming: set[str] = set()
        self._to_mpc_state = to_mpc_state

    @property
    def idle(self) -> bool:
        return not self._pending

    # -- the 100 Hz tick ---------------------------------------------------------------------
    def update(self, t_s: float, states) -> None:
        """Start and end the faults due by ``t_s``; ``states``: estimates in fleet order."""
        by_name = dict(zip(self.names, states, strict=True))
        while self._pending and self._pending[0].t_s <= t_s + 1e-9:
            action = self._pending.pop(0)
            if action.start:
                self.injected += 1
                self._start(action.fault, t_s, by_name)
            else:
                self._end(action.fault, t_s, by_name)

    def after_control(self) -> None:
        """After an MPC step: members waiting for a plan get their setpoint stream back."""
        self.cut_streams -= self.await_plan
        self._resuming |= self.await_plan
        self.await_plan.clear()

    def after_stream(self, t_s: float, states) -> None:
        """After the setpoints went out: put the members that got theirs back in offboard."""
        if not self._resuming:
            return
        by_name = dict(zip(self.names, states, strict=True))
        for name in sorted(self._resuming):
            fc = self.controllers[name]
            if fc.mode is Mode.HOLD and fc.request_mode(Mode.OFFBOARD, by_name[name]):
                self._event(t_s, name, "offboard_resumed", "setpoints flowing again")
            elif fc.mode in (Mode.LAND, Mode.DISARMED):
                self.crew.halt(name, t_s, "its flight controller is landing: the member stays out")
                self.cut_streams.add(name)
        self._resuming.clear()

    def watch_modes(self, t_s: float) -> None:
        """A member whose flight controller left offboard (a failsafe, an emergency) stops
        planning: its plans would describe a flight it does not fly. Call once offboard began."""
        for name, fc in self.controllers.items():
            if name in self.crew.halted or name in self._resuming or name in self.await_plan:
                continue
            if fc.mode in (Mode.LAND, Mode.DISARMED):
                # A landing (e.g. the failure detector's): it will not come back; stop streaming.
                self.halt(name, t_s, f"its flight controller left offboard ({fc.mode.value})")
            elif fc.mode is not Mode.OFFBOARD:
                self.crew.halt(name, t_s, f"its flight controller left offboard ({fc.mode.value})")

    # -- starts and ends ---------------------------------------------------------------------
    def _start(self, fault: Fault, t_s: float, states) -> None:
        kind, uav, params = fault.kind, fault.uav, fault.params
        self._event(t_s, uav, f"fault_{kind}", _describe(params))
        if kind == "follower_stop":
            self.halt(uav, t_s, "follower_stop")
            self.controllers[uav].request_mode(Mode.HOLD, states[uav])
        elif kind == "drop_out":
            self.halt(uav, t_s, "drop_out")
        elif kind == "land":
            self.halt(uav, t_s, "land")
            self.controllers[uav].request_mode(Mode.LAND, states[uav])
        elif kind == "setpoint_loss":
            self.cut_streams.add(uav)
        elif kind == "plan_drop":
            link = LinkFault(t_s, t_s + params["duration_s"], params["probability"],
                             params["latency_s"])  # fmt: skip
            self.link.set_link_fault(uav, link)
        elif kind == "localisation_noise":
            noise = EstimatorNoise(
                position_std_m=params["position_std_m"],
                velocity_std_m_s=params["velocity_std_m_s"],
                position_bias_std_m=params["position_bias_std_m"],
                position_drift_m_sqrt_s=params["position_drift_m_sqrt_s"],
            )
            for name in [uav] if uav else self.names:
                self.estimator.set_noise(name, noise)
            self.link.raise_neighbour_noise(params["neighbour_std_m"])
        elif kind == "map_perturbation":
            perceived = self.obstacle_map.perturbed(self.rng, params["obstacle_sigma_m"])
            reference = _perturbed_reference(
                self.planner.reference, self.rng, params["ooi_sigma_m"]
            )
            self.planner.perceive(perceived, reference, t_s, _describe(params))
        elif kind == "gust":
            force = np.asarray(params["force_n"], dtype=float)
            for name in [uav] if uav else self.names:
                self.plant.add_force(name, force)
        elif kind == "motor_loss":
            factor = 1.0 - params["thrust_loss"]
            self.plant.scale_rotor_thrust(uav, int(params["motor"]), factor)
        elif kind == "solver_failure":
            self.planner.force_failures(uav, t_s + params["duration_s"], params["mode"], t_s)

    def _end(self, fault: Fault, t_s: float, states) -> None:
        kind, uav, params = fault.kind, fault.uav, fault.params
        self._event(t_s, uav, f"fault_{kind}_end", f"after {params['duration_s']:g} s")
        if kind == "follower_stop":
            self._resume(uav, t_s, states)
        elif kind == "setpoint_loss":
            if uav in self.crew.halted and self.controllers[uav].mode is Mode.HOLD:
                self._resume(uav, t_s, states)
            elif uav not in self.crew.halted:
                self.await_plan.add(uav)
        elif kind == "plan_drop":
            self.link.set_link_fault(uav, None)
        elif kind == "gust":
            force = np.asarray(params["force_n"], dtype=float)
            for name in [uav] if uav else self.names:
                self.plant.add_force(name, -force)

    def _resume(self, uav: str, t_s: float, states) -> None:
        """Restart a halted member's MPC; its stream and offboard come back after the next
        control step has planned for it."""
        self.planner.resume(uav, t_s, self._to_mpc_state(states[uav]))
        self.await_plan.add(uav)

    def halt(self, uav: str, t_s: float, why: str) -> None:
        """Stop ``uav``'s MPC (it no longer plans or publishes) and cut its setpoint stream."""
        self.crew.halt(uav, t_s, why)
        self.cut_streams.add(uav)

    def _event(self, t_s: float, uav: str | None, kind: str, detail: str) -> None:
        self.events.append(RunEvent(t_s, uav, kind, detail))


def _describe(params) -> str:
    parts = []
    for key, value in params.items():
        if isinstance(value, tuple):
            value = "[" + ", ".join(f"{v:g}" for v in value) + "]"
        elif isinstance(value, float):
            value = f"{value:g}"
        parts.append(f"{key}={value}")
    return ", ".join(parts)


def _perturbed_reference(
    reference: MissionReference, rng: np.random.Generator, sigma_m: float
) -> MissionReference:
    """The reference with every segment's OoI target moved by N(0, sigma_m) per axis."""
    if sigma_m <= 0.0:
        return reference
    moved: dict[tuple, np.ndarray] = {}
    segments = []
    for segment in reference.segments:
        key = tuple(np.round(segment.ooi_target_m, 9))
        if key not in moved:  # one OoI filmed twice moves once
            moved[key] = segment.ooi_target_m + rng.standard_normal(3) * sigma_m
        segments.append(replace(segment, ooi_target_m=moved[key]))
    return replace(reference, segments=tuple(segments))
