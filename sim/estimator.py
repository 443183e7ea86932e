"""State estimate of every UAV: the simulator's truth plus optional seeded noise, bias and latency.

What a PX4 EKF would hand the controllers, modelled by its errors rather than re-implemented:

- position and velocity (an external localisation: motion capture, UWB or visual odometry):
  white noise, a constant bias drawn per UAV at reset, a random-walk drift, and a latency;
- attitude and body rates (the IMU): white noise and a constant gyro bias, no latency.

The default :class:`EstimatorNoise` is all zero: the estimate is the truth, bit for bit. With noise,
the same seed gives the same estimate sequence (``numpy.random.Generator`` seeded per estimator).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import NamedTuple

import mujoco
import numpy as np

from lightcrew.sim.fleet import UavHandle


class UavState(NamedTuple):
    """One UAV's estimated state at ``time_s``.

    - ``time_s``: simulated time of the estimate, s.
    - ``position_m``: body origin in the world (ENU), m, (3,).
    - ``velocity_m_s``: body origin's velocity in the world (ENU), m/s, (3,).
    - ``quaternion``: attitude, body FLU to world ENU, (w, x, y, z).
    - ``body_rates_rad_s``: angular velocity in body axes (FLU), rad/s, (3,).
    - ``gimbal_yaw_rad`` / ``gimbal_pitch_rad``: gimbal joint angles (encoders), rad.
    """

    time_s: float
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    body_rates_rad_s: tuple[float, float, float]
    gimbal_yaw_rad: float
    gimbal_pitch_rad: float


@dataclass(frozen=True)
class EstimatorNoise:
    """Error model of one UAV's estimate (all zero: the truth). Standard deviations per axis."""

    position_std_m: float = 0.0
    """White noise on position, m."""
    velocity_std_m_s: float = 0.0
    """White noise on velocity, m/s."""
    position_bias_std_m: float = 0.0
    """Spread of a constant position bias drawn per UAV at reset, m."""
    position_drift_m_sqrt_s: float = 0.0
    """Random-walk density of a drifting position bias, m/√s."""
    attitude_std_rad: float = 0.0
    """White noise on attitude (a small random rotation about each body axis), rad."""
    gyro_std_rad_s: float = 0.0
    """White noise on body rates, rad/s."""
    gyro_bias_std_rad_s: float = 0.0
    """Spread of a constant gyro bias drawn per UAV at reset, rad/s."""
    latency_s: float = 0.0
    """Delay of position and velocity, s (a multiple of the physics step)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"EstimatorNoise.{f.name} must be finite and >= 0, got {value}")

    @property
    def noiseless(self) -> bool:
        """True when every field is zero (the estimate is the truth)."""
        return all(getattr(self, f.name) == 0 for f in fields(self))


class _Channel:
    """Noise state of one UAV: its model, biases, drift and latency buffer."""

    def __init__(self, noise: EstimatorNoise, latency_ticks: int) -> None:
        self.noise = noise
        self.latency_ticks = latency_ticks
        self.position_bias = [0.0, 0.0, 0.0]
        self.gyro_bias = [0.0, 0.0, 0.0]
        self.buffer: deque[tuple[tuple[float, ...], tuple[float, ...]]] = deque(
            maxlen=latency_ticks + 1
        )


class StateEstimator:
    """Estimates of all UAVs of a fleet, refreshed every physics step by the loop owner.

    ``noise`` is one :class:`EstimatorNoise` for every UAV or a mapping from UAV name to one
    (UAVs not named are noiseless). ``seed`` seeds the generator; :meth:`reset` redraws biases.
    """

    def __init__(
        self,
        uavs: Sequence[UavHandle],
        timestep_s: float,
        noise: EstimatorNoise | Mapping[str, EstimatorNoise] = EstimatorNoise(),
        seed: int = 0,
    ) -> None:
        self.uavs = tuple(uavs)
        self.timestep_s = timestep_s
        names = {u.name for u in self.uavs}
        if isinstance(noise, EstimatorNoise):
            per_uav = {u.name: noise for u in self.uavs}
        else:
            unknown = set(noise) - names
            if unknown:
                raise ValueError(f"noise given for unknown UAVs {sorted(unknown)}")
            per_uav = {u.name: noise.get(u.name, EstimatorNoise()) for u in self.uavs}
        self._channels: list[_Channel | None] = []
        for u in self.uavs:
            n = per_uav[u.name]
            ticks = round(n.latency_s / timestep_s)
            if abs(ticks * timestep_s - n.latency_s) > 1e-9:
                raise ValueError(
                    f"UAV {u.name}: latency_s {n.latency_s} is not a multiple of the physics "
                    f"step {timestep_s} s"
                )
            self._channels.append(None if n.noiseless else _Channel(n, ticks))
        self.seed = seed
        self._rng = np.random.default_rng(seed)
        self.states: list[UavState] = []
        """The latest estimate of each UAV, in fleet order."""

    def set_noise(self, name: str, noise: EstimatorNoise) -> None:
        """Give UAV ``name`` a new error model from now on (a fault): fresh biases drawn from the
        estimator's generator, an empty latency buffer."""
        index = next((i for i, u in enumerate(self.uavs) if u.name == name), None)
        if index is None:
            raise ValueError(f"no UAV {name!r} in the estimator")
        ticks = round(noise.latency_s / self.timestep_s)
        if noise.noiseless:
            self._channels[index] = None
            return
        channel = _Channel(noise, ticks)
        channel.position_bias = (self._rng.standard_normal(3) * noise.position_bias_std_m).tolist()
        channel.gyro_bias = (self._rng.standard_normal(3) * noise.gyro_bias_std_rad_s).tolist()
        self._channels[index] = channel

    def reset(self, data: mujoco.MjData, seed: int | None = None) -> None:
        """Restart the generator (``seed`` or the constructor's), redraw biases, refill buffers."""
        if seed is not None:
            self.seed = seed
        self._rng = np.random.default_rng(self.seed)
        for c in self._channels:
            if c is None:
                continue
            c.position_bias = (self._rng.standard_normal(3) * c.noise.position_bias_std_m).tolist()
            c.gyro_bias = (self._rng.standard_normal(3) * c.noise.gyro_bias_std_rad_s).tolist()
            c.buffer.clear()
        self.states = []
        self.update(data)

    def update(self, data: mujoco.MjData) -> list[UavState]:
        """Read the truth from ``data``, apply each UAV's error model, return the estimates."""
        qpos = data.qpos.tolist()
        qvel = data.qvel.tolist()
        t = data.time
        states = []
        for u, channel in zip(self.uavs, self._channels, strict=True):
            a, v = u.qpos_adr, u.qvel_adr
            state = UavState(
                t,
                (qpos[a], qpos[a + 1], qpos[a + 2]),
                (qvel[v], qvel[v + 1], qvel[v + 2]),
                (qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]),
                (qvel[v + 3], qvel[v + 4], qvel[v + 5]),
                qpos[u.gimbal_yaw_qpos_adr],
                qpos[u.gimbal_pitch_qpos_adr],
            )
            states.append(state if channel is None else self._corrupt(state, channel))
        self.states = states
        return states

    def _corrupt(self, truth: UavState, c: _Channel) -> UavState:
        n = c.noise
        c.buffer.append((truth.position_m, truth.velocity_m_s))
        position, velocity = c.buffer[0]  # the oldest: latency_ticks old once the buffer is full
        # One draw per update, always 15 numbers, so that streams stay aligned whatever is zero:
        # position 0:3, velocity 3:6, attitude 6:9, gyro 9:12, drift 12:15.
        r = self._rng.standard_normal(15).tolist()
        if n.position_drift_m_sqrt_s:
            step = n.position_drift_m_sqrt_s * math.sqrt(self.timestep_s)
            c.position_bias = [b + step * e for b, e in zip(c.position_bias, r[12:15], strict=True)]
        pb, gb = c.position_bias, c.gyro_bias
        sp, sv, sa, sg = n.position_std_m, n.velocity_std_m_s, n.attitude_std_rad, n.gyro_std_rad_s
        w, x, y, z = truth.quaternion
        # Small body-frame rotation δ = (ex, ey, ez): q ⊗ (1, δ/2), renormalised.
        ex, ey, ez = 0.5 * sa * r[6], 0.5 * sa * r[7], 0.5 * sa * r[8]
        qw = w - x * ex - y * ey - z * ez
        qx = x + w * ex + y * ez - z * ey
        qy = y + w * ey + z * ex - x * ez
        qz = z + w * ez + x * ey - y * ex
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        rates = truth.body_rates_rad_s
        return truth._replace(
            position_m=tuple(p + b + sp * e for p, b, e in zip(position, pb, r[0:3], strict=True)),
            velocity_m_s=tuple(v + sv * e for v, e in zip(velocity, r[3:6], strict=True)),
            quaternion=(qw / norm, qx / norm, qy / norm, qz / norm),
            body_rates_rad_s=tuple(
                g + b + sg * e for g, b, e in zip(rates, gb, r[9:12], strict=True)
            ),
        )
