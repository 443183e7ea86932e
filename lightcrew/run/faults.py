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
:class:`RunEvent` (``events`` in metrics.json). UAVs are named as in missions: ``leader`` and
the follower roles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from lightcrew.controllers.crew import LinkFault
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.plans import UAVState
from lightcrew.controllers.reference import MissionReference
from lightcrew.controllers.step import FormationMPC
from lightcrew.mission.types import Fault
from lightcrew.sim.estimator import EstimatorNoise
from lightcrew.sim.fleet import UavHandle
from lightcrew.sim.flight_controller import FlightController, Mode

MOTORS = 4
"""Rotor actuators come first in each UAV's actuator block (motor1..4)."""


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
    """Applies ``faults`` to one run. ``fleet_names`` / ``mpc_names``: the same UAVs in the
    same order, named as in missions and as in the MPC. ``rng`` draws map perturbations;
    ``to_mpc_state`` turns an estimate into the MPC's :class:`UAVState`."""

    def __init__(
        self,
        faults: Sequence[Fault],
        *,
        mpc: FormationMPC,
        obstacle_map: ObstacleMap,
        controllers: Sequence[FlightController],
        uavs: Sequence[UavHandle],
        fleet_names: Sequence[str],
        mpc_names: Sequence[str],
        estimator,
        model: mujoco.MjModel,
        rng: np.random.Generator,
        to_mpc_state: Callable[[object], UAVState],
    ) -> None:
        self.mpc = mpc
        self.obstacle_map = obstacle_map
        self.controllers = dict(zip(fleet_names, controllers, strict=True))
        self.uavs = dict(zip(fleet_names, uavs, strict=True))
        self.fleet_names = tuple(fleet_names)
        self.to_mpc = dict(zip(fleet_names, mpc_names, strict=True))
        self.to_fleet = dict(zip(mpc_names, fleet_names, strict=True))
        self.estimator = estimator
        self.model = model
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
        self.halted: set[str] = set()
        self.injected = 0
        self._resuming: set[str] = set()
        self._to_mpc_state = to_mpc_state

    @property
    def idle(self) -> bool:
        return not self._pending

    # -- the 100 Hz tick ---------------------------------------------------------------------
    def update(self, t_s: float, data: mujoco.MjData, states) -> None:
        """Start and end the faults due by ``t_s``; ``states``: estimates in fleet order."""
        by_name = dict(zip(self.fleet_names, states, strict=True))
        while self._pending and self._pending[0].t_s <= t_s + 1e-9:
            action = self._pending.pop(0)
            if action.start:
                self.injected += 1
                self._start(action.fault, t_s, data, by_name)
            else:
                self._end(action.fault, t_s, data, by_name)

    def after_control(self) -> None:
        """After an MPC step: members waiting for a plan get their setpoint stream back."""
        self.cut_streams -= self.await_plan
        self._resuming |= self.await_plan
        self.await_plan.clear()

    def after_stream(self, t_s: float, states) -> None:
        """After the setpoints went out: put the members that got theirs back in offboard."""
        if not self._resuming:
            return
        by_name = dict(zip(self.fleet_names, states, strict=True))
        for name in sorted(self._resuming):
            fc = self.controllers[name]
            if fc.mode is Mode.HOLD and fc.request_mode(Mode.OFFBOARD, by_name[name]):
                self._event(t_s, name, "offboard_resumed", "setpoints flowing again")
            elif fc.mode in (Mode.LAND, Mode.DISARMED):
                self._halt(name, t_s, "its flight controller is landing: the member stays out")
                self.cut_streams.add(name)
        self._resuming.clear()

    def watch_modes(self, t_s: float) -> None:
        """A member whose flight controller left offboard (a failsafe, an emergency) stops
        planning: its plans would describe a flight it does not fly. Call once offboard began."""
        for name, fc in self.controllers.items():
            if name in self.halted or name in self._resuming or name in self.await_plan:
                continue
            if fc.mode is not Mode.OFFBOARD:
                self._halt(name, t_s, f"its flight controller left offboard ({fc.mode.value})")

    # -- starts and ends ---------------------------------------------------------------------
    def _start(self, fault: Fault, t_s: float, data, states) -> None:
        kind, uav, params = fault.kind, fault.uav, fault.params
        self._event(t_s, uav, f"fault_{kind}", _describe(params))
        if kind == "follower_stop":
            self._halt(uav, t_s, "follower_stop")
            self.cut_streams.add(uav)
            self.controllers[uav].request_mode(Mode.HOLD, states[uav])
        elif kind == "drop_out":
            self._halt(uav, t_s, "drop_out")
            self.cut_streams.add(uav)
        elif kind == "land":
            self._halt(uav, t_s, "land")
            self.cut_streams.add(uav)
            self.controllers[uav].request_mode(Mode.LAND, states[uav])
        elif kind == "setpoint_loss":
            self.cut_streams.add(uav)
        elif kind == "plan_drop":
            link = LinkFault(t_s, t_s + params["duration_s"], params["probability"],
                             params["latency_s"])  # fmt: skip
            self.mpc.exchange.set_link_fault(self.to_mpc[uav], link)
        elif kind == "localisation_noise":
            noise = EstimatorNoise(
                position_std_m=params["position_std_m"],
                velocity_std_m_s=params["velocity_std_m_s"],
                position_bias_std_m=params["position_bias_std_m"],
                position_drift_m_sqrt_s=params["position_drift_m_sqrt_s"],
            )
            for name in [uav] if uav else self.fleet_names:
                self.estimator.set_noise(name, noise)
            self.mpc.exchange.neighbour_std_m = max(
                self.mpc.exchange.neighbour_std_m, params["neighbour_std_m"]
            )
        elif kind == "map_perturbation":
            perceived = self.obstacle_map.perturbed(self.rng, params["obstacle_sigma_m"])
            reference = _perturbed_reference(self.mpc.reference, self.rng, params["ooi_sigma_m"])
            self.mpc.perceive(perceived, reference, t_s, _describe(params))
        elif kind == "gust":
            force = np.asarray(params["force_n"], dtype=float)
            for name in [uav] if uav else self.fleet_names:
                body = self.uavs[name].body_id
                data.xfrc_applied[body, :3] += force
        elif kind == "motor_loss":
            actuator = self.uavs[uav].actuator_adr + int(params["motor"]) - 1
            self.model.actuator_gainprm[actuator, 0] *= 1.0 - params["thrust_loss"]
        elif kind == "solver_failure":
            self.mpc.force_failures(
                self.to_mpc[uav], t_s + params["duration_s"], params["mode"], t_s
            )

    def _end(self, fault: Fault, t_s: float, data, states) -> None:
        kind, uav, params = fault.kind, fault.uav, fault.params
        self._event(t_s, uav, f"fault_{kind}_end", f"after {params['duration_s']:g} s")
        if kind == "follower_stop":
            self._resume(uav, t_s, states)
        elif kind == "setpoint_loss":
            if uav in self.halted and self.controllers[uav].mode is Mode.HOLD:
                self._resume(uav, t_s, states)
            elif uav not in self.halted:
                self.await_plan.add(uav)
        elif kind == "plan_drop":
            self.mpc.exchange.set_link_fault(self.to_mpc[uav], None)
        elif kind == "gust":
            force = np.asarray(params["force_n"], dtype=float)
            for name in [uav] if uav else self.fleet_names:
                data.xfrc_applied[self.uavs[name].body_id, :3] -= force

    def _resume(self, uav: str, t_s: float, states) -> None:
        """Restart a halted member's MPC; its stream and offboard come back after the next
        control step has planned for it."""
        self.mpc.resume(self.to_mpc[uav], t_s, self._to_mpc_state(states[uav]))
        self.halted.discard(uav)
        self.await_plan.add(uav)

    def halt(self, uav: str, t_s: float, why: str) -> None:
        """Stop ``uav``'s MPC (it no longer plans or publishes) and cut its setpoint stream."""
        self._halt(uav, t_s, why)
        self.cut_streams.add(uav)

    def _halt(self, uav: str, t_s: float, why: str) -> None:
        self.halted.add(uav)
        self.mpc.halt(self.to_mpc[uav], t_s, why)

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
