"""The loop owner: one object steps physics, the state estimate, every flight controller and any
periodic task (the MPC, logging, rendering) at declared rates.

Order within one physics tick k (time t = k·dt):

1. the estimator reads the truth and produces every UAV's :class:`UavState`;
2. tasks due at tick k run (they read estimates and submit setpoints);
3. on an inner tick, each flight controller runs (its outer loop first on an outer tick) and the
   UAVs' actuator commands are written to ``data.ctrl`` (held until the next inner tick);
4. ``mj_step``.

Every rate must divide the physics rate (and the position loop the rate loop) exactly: checked at
construction, ValueError otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import mujoco

from lightcrew.sim.estimator import EstimatorNoise, StateEstimator, UavState
from lightcrew.sim.fc_params import FlightControllerParams
from lightcrew.sim.fleet import Fleet
from lightcrew.sim.flight_controller import FlightController
from lightcrew.sim.setpoints import GimbalSetpoint, Setpoint

SetpointSource = Callable[[str, float], tuple[Setpoint | None, GimbalSetpoint | None]]
"""``source(uav_name, time_s) -> (setpoint or None, gimbal setpoint or None)``."""


def _ratio(fast_hz: float, slow_hz: float, what: str) -> int:
    ratio = fast_hz / slow_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ValueError(f"{what}: {fast_hz:g} Hz / {slow_hz:g} Hz = {ratio:g} is not an integer")
    return n


@dataclass(frozen=True)
class Rates:
    """Declared loop rates, Hz: physics, the inner (attitude + body-rate + allocation) loop, and
    the outer (position + velocity + thrust vector + gimbal) loop. PX4 runs its rate loop at the
    gyro rate (400 Hz by default) and its position loop at about 100 Hz."""

    physics_hz: float = 500.0
    rate_loop_hz: float = 500.0
    position_loop_hz: float = 100.0

    def __post_init__(self) -> None:
        for name in ("physics_hz", "rate_loop_hz", "position_loop_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Rates.{name} must be finite and > 0, got {value}")
        _ratio(self.physics_hz, self.rate_loop_hz, "physics_hz / rate_loop_hz")
        _ratio(self.rate_loop_hz, self.position_loop_hz, "rate_loop_hz / position_loop_hz")

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_hz


@dataclass(frozen=True)
class Task:
    """A callback run every ``every_ticks`` physics ticks from tick ``first_tick`` on."""

    name: str
    every_ticks: int
    first_tick: int
    callback: Callable[[Simulation], None]


class Simulation:
    """Owns the model, data, estimator and flight controllers of a :class:`Fleet`.

    ``fc_params``: one :class:`FlightControllerParams` for all UAVs, or a mapping from UAV name to
    one (unnamed UAVs get the defaults). ``noise`` and ``seed`` configure the state estimate.
    Call :meth:`reset` before stepping.
    """

    def __init__(
        self,
        fleet: Fleet,
        rates: Rates = Rates(),
        fc_params: FlightControllerParams | Mapping[str, FlightControllerParams] | None = None,
        noise: EstimatorNoise | Mapping[str, EstimatorNoise] = EstimatorNoise(),  # noqa: B008
        seed: int = 0,
    ) -> None:
        self.fleet = fleet
        self.model = fleet.model
        self.rates = rates
        if not math.isclose(self.model.opt.timestep, rates.physics_dt_s, rel_tol=1e-12):
            raise ValueError(
                f"the model's timestep {self.model.opt.timestep} s does not match physics_hz "
                f"{rates.physics_hz}: build the fleet with the same physics_hz"
            )
        self.data = fleet.data
        self.dt = rates.physics_dt_s
        self._ticks_per_inner = _ratio(rates.physics_hz, rates.rate_loop_hz, "physics / rate loop")
        self._ticks_per_outer = self._ticks_per_inner * _ratio(
            rates.rate_loop_hz, rates.position_loop_hz, "rate loop / position loop"
        )
        names = {u.name for u in fleet.uavs}
        if isinstance(fc_params, Mapping):
            unknown = set(fc_params) - names
            if unknown:
                raise ValueError(f"fc_params given for unknown UAVs {sorted(unknown)}")
        self.controllers = tuple(
            FlightController(
                u.airframe,
                fc_params.get(u.name) if isinstance(fc_params, Mapping) else fc_params,
                outer_dt_s=1.0 / rates.position_loop_hz,
                inner_dt_s=1.0 / rates.rate_loop_hz,
                name=u.name,
            )
            for u in fleet.uavs
        )
        self._by_name = {u.name: i for i, u in enumerate(fleet.uavs)}
        self.estimator = StateEstimator(fleet.uavs, self.dt, noise, seed)
        self._tasks: list[Task] = []
        self.tick = 0
        """Physics steps taken since :meth:`reset`."""

    # --------------------------------------------------------------------------- set-up

    def every(
        self, period_s: float, callback: Callable[[Simulation], None], name: str = ""
    ) -> Task:
        """Run ``callback(sim)`` every ``period_s`` (a multiple of the physics step), starting with
        the current tick. Tasks run in the order they were added."""
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"task {name!r}: period_s must be > 0, got {period_s}")
        ticks = _ratio(period_s, self.dt, f"task {name!r} period / physics step")
        task = Task(name or getattr(callback, "__name__", "task"), ticks, self.tick, callback)
        self._tasks.append(task)
        return task

    def stream_setpoints(self, source: SetpointSource, uavs: Sequence[str] | None = None) -> Task:
        """The hook for a planner: at every outer-loop tick (``position_loop_hz``), call
        ``source(name, time_s)`` for each UAV in ``uavs`` (default: all) and submit what it
        returns, a ``(Setpoint | None, GimbalSetpoint | None)`` pair (None: nothing new).
        ``controllers.setpoint_link.SetpointLink.setpoints`` has this signature."""
        targets = [(name, self.controller(name)) for name in (uavs or self._by_name)]

        def pull(sim: Simulation) -> None:
            t = sim.time_s
            for name, fc in targets:
                setpoint, gimbal = source(name, t)
                if setpoint is not None:
                    fc.submit(setpoint)
                if gimbal is not None:
                    fc.submit_gimbal(gimbal)

        # First call on the next outer tick, so that it runs just before each outer loop.
        first = -(-self.tick // self._ticks_per_outer) * self._ticks_per_outer
        task = Task("setpoints", self._ticks_per_outer, first, pull)
        self._tasks.append(task)
        return task

    def remove(self, task: Task) -> None:
        """Stop running ``task``."""
        self._tasks.remove(task)

    def reset(self, airborne: bool = True, seed: int | None = None) -> None:
        """Every UAV at its start pose (hovering and armed in HOLD, or on the ground disarmed),
        integrators cleared, the estimator reseeded (``seed`` or the constructor's), time 0.
        Tasks stay registered and restart their count at tick 0."""
        self.fleet.reset(self.data, airborne)
        self.tick = 0
        self._tasks = [Task(t.name, t.every_ticks, 0, t.callback) for t in self._tasks]
        self.estimator.reset(self.data, seed)
        for fc, state in zip(self.controllers, self.estimator.states, strict=True):
            fc.reset(state, armed=airborne)

    # --------------------------------------------------------------------------- access

    @property
    def time_s(self) -> float:
        """Simulated time, s (exactly tick · dt)."""
        return self.tick * self.dt

    def controller(self, name: str) -> FlightController:
        """The flight controller of UAV ``name``."""
        return self.controllers[self._index(name)]

    def state(self, name: str) -> UavState:
        """The latest state estimate of UAV ``name``."""
        return self.estimator.states[self._index(name)]

    def _index(self, name: str) -> int:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no UAV {name!r}; the fleet has {sorted(self._by_name)}") from None

    # --------------------------------------------------------------------------- stepping

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        model, data = self.model, self.data
        estimator, controllers, tasks = self.estimator, self.controllers, self._tasks
        per_inner, per_outer = self._ticks_per_inner, self._ticks_per_outer
        ctrl = self.fleet.actuator_slice
        dt = self.dt
        mj_step = mujoco.mj_step
        for _ in range(n):
            k = self.tick
            data.time = t = k * dt
            states = estimator.update(data)
            for fc in controllers:
                fc.now_s = t
            for task in tasks:
                if (k - task.first_tick) % task.every_ticks == 0:
                    task.callback(self)
            if k % per_inner == 0:
                outer = k % per_outer == 0
                command: list[float] = []
                for fc, state in zip(controllers, states, strict=True):
                    command += fc.update(state, outer)
                data.ctrl[ctrl] = command
            mj_step(model, data)
            self.tick = k + 1

    def run(self, duration_s: float) -> None:
        """Advance by ``duration_s`` (rounded to whole physics steps)."""
        self.step(max(0, round(duration_s / self.dt)))

    def states(self) -> list[UavState]:
        """The latest estimates of all UAVs, fleet order."""
        return self.estimator.states


__all__ = ["Rates", "SetpointSource", "Simulation", "Task", "UavState"]
