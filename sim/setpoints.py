"""The offboard interface of the flight controller: typed setpoints with units, like PX4's.

Frames: world ENU (x east, y north, z up), body FLU (x forward, y left, z up), yaw counter-clockwise
from east. PX4 itself works in NED/FRD; :func:`enu_from_ned` and :func:`yaw_enu_from_ned` convert a
PX4 setpoint's fields. A field left ``None`` is "not controlled", as a NaN is in PX4's
``TrajectorySetpoint``.

Which levels of the ladder exist (the MRS UAV system's hardware API has the same rungs):

- :class:`TrajectorySetpoint`: position, velocity and acceleration feed-forward, yaw, yaw rate;
- :class:`AttitudeSetpoint`: attitude quaternion and collective thrust;
- :class:`RatesSetpoint`: body rates and collective thrust;
- :class:`GimbalSetpoint`: the payload's optical axis, angle or rate per axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]


def _vec3(name: str, value: object) -> Vec3 | None:
    if value is None:
        return None
    try:
        x, y, z = value  # type: ignore[misc]
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be three numbers or None, got {value!r}") from error
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} must be finite (use None for 'not controlled'), got {value!r}")
    return (x, y, z)


def _scalar(name: str, value: object, minimum: float | None = None) -> float | None:
    if value is None:
        return None
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite (use None for 'not controlled'), got {value!r}")
    if minimum is not None and number < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {number}")
    return number


@dataclass(frozen=True)
class TrajectorySetpoint:
    """PX4's ``TrajectorySetpoint`` in ENU; each field may be ``None`` (not controlled).

    - ``position_m``: position of the body origin, m, (3,).
    - ``velocity_m_s``: velocity, m/s, (3,): the position loop's feed-forward, or the velocity
      setpoint when ``position_m`` is None.
    - ``acceleration_m_s2``: acceleration feed-forward, m/s², (3,).
    - ``yaw_rad``: heading, rad, counter-clockwise from east.
    - ``yaw_rate_rad_s``: yaw rate about world z, rad/s: feed-forward, or integrated into the yaw
      setpoint when ``yaw_rad`` is None. With neither, the heading is held.

    At least one of position, velocity and acceleration must be given.
    """

    position_m: Vec3 | None = None
    velocity_m_s: Vec3 | None = None
    acceleration_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "position_m", _vec3("position_m", self.position_m))
        set_(self, "velocity_m_s", _vec3("velocity_m_s", self.velocity_m_s))
        set_(self, "acceleration_m_s2", _vec3("acceleration_m_s2", self.acceleration_m_s2))
        set_(self, "yaw_rad", _scalar("yaw_rad", self.yaw_rad))
        set_(self, "yaw_rate_rad_s", _scalar("yaw_rate_rad_s", self.yaw_rate_rad_s))
        if self.position_m is None and self.velocity_m_s is None and self.acceleration_m_s2 is None:
            raise ValueError("a TrajectorySetpoint needs a position, a velocity or an acceleration")


@dataclass(frozen=True)
class AttitudeSetpoint:
    """Attitude and collective thrust (PX4's ``VehicleAttitudeSetpoint``).

    - ``quaternion``: body FLU to world ENU, (w, x, y, z), normalised here.
    - ``thrust_n``: collective thrust along body z, N (>= 0).
    - ``yaw_rate_rad_s``: optional yaw-rate feed-forward about world z, rad/s.
    """

    quaternion: tuple[float, float, float, float]
    thrust_n: float
    yaw_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        try:
            w, x, y, z = (float(v) for v in self.quaternion)
        except (TypeError, ValueError) as error:
            raise ValueError(f"quaternion must be four numbers, got {self.quaternion!r}") from error
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not math.isfinite(norm) or norm < 1e-9:
            raise ValueError(f"quaternion must be finite and non-zero, got {self.quaternion!r}")
        object.__setattr__(self, "quaternion", (w / norm, x / norm, y / norm, z / norm))
        object.__setattr__(self, "thrust_n", _scalar("thrust_n", self.thrust_n, 0.0))
        object.__setattr__(self, "yaw_rate_rad_s", _scalar("yaw_rate_rad_s", self.yaw_rate_rad_s))


@dataclass(frozen=True)
class RatesSetpoint:
    """Body rates and collective thrust (PX4's ``VehicleRatesSetpoint``).

    - ``body_rates_rad_s``: roll, pitch and yaw rate about body x, y, z (FLU), rad/s, (3,).
    - ``thrust_n``: collective thrust along body z, N (>= 0).
    """

    body_rates_rad_s: Vec3
    thrust_n: float

    def __post_init__(self) -> None:
        rates = _vec3("body_rates_rad_s", self.body_rates_rad_s)
        if rates is None:
            raise ValueError("body_rates_rad_s is required")
        object.__setattr__(self, "body_rates_rad_s", rates)
        object.__setattr__(self, "thrust_n", _scalar("thrust_n", self.thrust_n, 0.0))


@dataclass(frozen=True)
class GimbalSetpoint:
    """Where the payload (camera or spotlight) points: its optical axis in the world.

    - ``yaw_rad``: heading of the optical axis, rad, counter-clockwise from east (world frame:
      the gimbal compensates the UAV's own yaw and tilt).
    - ``pitch_rad``: elevation of the optical axis above the horizon, rad (negative looks down).
    - ``yaw_rate_rad_s`` / ``pitch_rate_rad_s``: used when the matching angle is None: the target
      moves at that rate, rad/s.

    Angle targets are approached at no more than the gimbal's rate limits
    (``FlightControllerParams.gimbal_*_rate_max_rad_s``); rates are clamped to them. An axis with
    neither angle nor rate holds its current target.
    """

    yaw_rad: float | None = None
    pitch_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    pitch_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("yaw_rad", "pitch_rad", "yaw_rate_rad_s", "pitch_rate_rad_s"):
            object.__setattr__(self, name, _scalar(name, getattr(self, name)))


Setpoint = TrajectorySetpoint | AttitudeSetpoint | RatesSetpoint


def enu_from_ned(vector: Vec3) -> Vec3:
    """A NED vector (north, east, down) in ENU (east, north, up); the map is its own inverse."""
    north, east, down = vector
    return (east, north, -down)


def yaw_enu_from_ned(yaw_ned_rad: float) -> float:
    """PX4 heading (clockwise from north) as ENU yaw (counter-clockwise from east), wrapped."""
    return wrap_angle(math.pi / 2 - yaw_ned_rad)


def wrap_angle(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi), rad."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi
