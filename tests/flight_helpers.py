"""Helpers shared by the flight tests: build a small fleet, stream setpoints, record the truth."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lightcrew.sim.attitude import tilt_of, yaw_of
from lightcrew.sim.fleet import Fleet, UavSpec
from lightcrew.sim.flight_controller import Mode
from lightcrew.sim.loop import Simulation
from lightcrew.sim.setpoints import Setpoint


def make_sim(*specs: UavSpec, airborne: bool = True, **kwargs: object) -> Simulation:
    """A Simulation of ``specs`` (default: one camera UAV at 2 m) in the empty hall, reset."""
    sim = Simulation(Fleet.build(specs or (UavSpec("uav", "camera", (0.0, 0.0, 2.0)),)), **kwargs)
    sim.reset(airborne=airborne)
    return sim


def go_offboard(
    sim: Simulation, name: str, setpoint: Callable[[float], Setpoint | None], period_s: float = 0.02
) -> None:
    """Stream ``setpoint(t)`` to UAV ``name`` every ``period_s`` (None: send nothing) and switch it
    to offboard once the stream runs."""

    def stream(s: Simulation) -> None:
        sp = setpoint(s.time_s)
        if sp is not None:
            s.controller(name).submit(sp)

    sim.every(period_s, stream, f"stream {name}")
    sim.step(1)
    assert sim.controller(name).request_mode(Mode.OFFBOARD, sim.state(name))


class Trace:
    """The true state of one UAV at every physics tick from now on (arrays after ``.done()``)."""

    def __init__(self, sim: Simulation, name: str) -> None:
        self._uav = uav = sim.fleet.uav(name)
        self._rows: list[tuple[float, ...]] = []
        a, v = uav.qpos_adr, uav.qvel_adr

        def record(s: Simulation) -> None:
            qpos, qvel = s.data.qpos, s.data.qvel
            self._rows.append((s.time_s, *qpos[a : a + 7], *qvel[v : v + 6]))

        sim.every(sim.dt, record, f"trace {name}")

    @property
    def t(self) -> np.ndarray:
        return np.array([r[0] for r in self._rows])

    @property
    def position(self) -> np.ndarray:
        return np.array([r[1:4] for r in self._rows])

    @property
    def quaternion(self) -> np.ndarray:
        return np.array([r[4:8] for r in self._rows])

    @property
    def velocity(self) -> np.ndarray:
        return np.array([r[8:11] for r in self._rows])

    @property
    def body_rates(self) -> np.ndarray:
        return np.array([r[11:14] for r in self._rows])

    @property
    def tilt_deg(self) -> np.ndarray:
        return np.degrees([tilt_of(tuple(r[4:8])) for r in self._rows])

    @property
    def yaw(self) -> np.ndarray:
        return np.unwrap([yaw_of(tuple(r[4:8])) for r in self._rows])

    def roll_pitch_deg(self) -> np.ndarray:
        """Roll and pitch (ZYX Euler angles), degrees, (n, 2)."""
        q = self.quaternion
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
        return np.degrees(np.stack([roll, pitch], axis=1))


def first_time(t: np.ndarray, condition: np.ndarray) -> float:
    """First time at which ``condition`` holds (inf if never)."""
    hits = np.flatnonzero(condition)
    return float(t[hits[0]]) if hits.size else math.inf


def last_time(t: np.ndarray, condition: np.ndarray) -> float:
    """Last time at which ``condition`` holds (-inf if never)."""
    hits = np.flatnonzero(condition)
    return float(t[hits[-1]]) if hits.size else -math.inf
