"""A safety filter below the MPC: the last line of defence between a plan and the church.

At the setpoint link's rate (100 Hz) each UAV's :class:`TrajectorySetpoint` passes through
:meth:`SafetyFilter.filter` before it reaches the flight controller. Modelled on PX4's Collision
Prevention (``CP_DIST``, ``CP_DELAY``, ``CP_GUIDE_ANG``), on the exact obstacle map and the
airframe's hull reach:

* **Clearance** ``d`` is the distance from the UAV's *reach sphere* (the ball of radius
  ``hull_reach_m`` about the body origin, which holds every collision geom at any attitude and
  gimbal angle) to an obstacle: ``d = sdf(p) − hull_reach_m`` with ``sdf`` the exact signed
  distance of :class:`ObstacleMap` (negative inside). Between two UAVs
  ``d = |p_i − p_j| − 2·hull_reach_m``. The true hull clearance is never smaller than ``d``,
  so "``d`` never below the margin" is a statement about the hull.
* **Speed towards** every obstacle and teammate whose clearance is below ``look_ahead_m`` is
  limited: with ``s = d − d_min`` (``min_clearance_m``, ``team_min_clearance_m``), ``u`` the
  measured closing speed (a pair: both UAVs' velocities), ``a`` = ``brake_accel_m_s2`` and
  ``t_d`` = ``delay_s``::

      V(s)    = a·(sqrt(t_d² + 2 s / a) − t_d)        # stop within s after t_d, then at a
      V_px4   = sqrt(2 a · max(0, s − max(u, 0)·t_d)) # PX4 CP with CP_DELAY
      allowed = min(V(s), V_px4)        (s ≥ 0);      −min(escape_speed_m_s, −s / t_d)  (s < 0)

  ``V`` is the fixed point of PX4's law (``V = sqrt(2a(s − V t_d))``), so ``allowed`` is
  ``V(s)`` whenever the UAV is not faster than it and PX4's law when it is. It is also a
  control barrier function ``ḣ ≥ −V(h)`` with ``V'(0) = 1/t_d``: near the margin the rule is
  the linear CBF ``ḣ ≥ −h / t_d``. A pair's ``allowed`` uses ``2a`` (both UAVs brake) and
  each UAV of the pair may close at half of it.
  Inside the margin (``s < 0``) the UAV must move away, at most at ``escape_speed_m_s``.
* **What is limited** is the velocity the flight controller will fly: PX4's position loop
  commands ``v_sp = v_ff + K_p (p_sp − p)`` (``position_gain_*_1_s`` = ``mpc_xy_p``,
  ``mpc_z_p``), clipped to its speed limits. When the clipped ``v_sp`` breaks a limit, the
  filter projects the unclipped one onto ``{v : −n_j·v ≤ allowed_j}`` for every constraint
  ``j`` (the closest point: only components towards obstacles are removed, the tangential ones
  stay — sliding along a wall is allowed, as ``CP_GUIDE_ANG`` lets PX4 slide), scales the
  result uniformly into the speed limits, and writes it back into the setpoint so that the
  flight controller's own ``v_sp`` is exactly that velocity: the change along the normals
  first moves the **position setpoint back along the normal**, by at most the distance the
  setpoint leads the UAV in that direction (so the P-term no longer pulls towards the
  obstacle), the rest comes off the velocity feed-forward; the scaling goes into the
  feed-forward.
* **Acceleration feed-forward** towards an obstacle whose speed limit binds is replaced by the
  limit's own rate of change, ``−V'(s)·max(u, 0)`` (a braking feed-forward along the normal),
  so the velocity loop tracks the braking curve instead of lagging behind it. A UAV that
  already closes faster than its limit while its command keeps it (it drifts on: PX4's
  velocity loop alone brakes with a 0.55 s time constant) also gets the excess taken out within
  ``t_d``: ``− min((u_own − allowed)/t_d, a)`` more; only the acceleration changes then.

A setpoint that needs no change is returned as the same object; :class:`Intervention` records
what changed, :class:`InterventionLog` counts interventions and merges consecutive ones into
events for ``metrics.json``. Plain floats (no NumPy on 3-vectors); the obstacle search is a
compiled kernel (:mod:`lightcrew.controllers.safety_geometry`).

**Guarantee.** ``d ≥ d_min`` to every static obstacle and teammate at all times, if (A1) the
UAV enters the look-ahead closing no faster than ``V`` (``look_ahead_m`` is checked at
construction to cover the stopping distance at the flight controller's top speed, and for a
pair at ``max_closing_speed_m_s``); (A2) its closed loop makes the closing speed follow the
filtered command with at most ``delay_s`` of lag and at least ``brake_accel_m_s2`` of
deceleration along the normal (``V`` is the speed from which a UAV that reacts ``delay_s`` late
and then brakes at that rate stops at the margin, and riding ``V`` down asks for
``V'·V < brake_accel_m_s2``); (A3) the state estimate is the truth — the filter sees what the
flight controller sees, so ``d_min`` must cover the localisation error; (A4) obstacles are
static (the map's) and both UAVs of a pair run the filter (each takes half, each brakes).
Not covered: acceleration-only setpoints (passed through: no velocity loop to limit) and
constraints that contradict each other (a gap narrower than both margins: the projection then
only comes as close as it can, ``Intervention.feasible`` False).
``tests/test_safety_filter.py`` checks it in closed loop, to 1e-9 m, for a plant that brakes at
exactly ``brake_accel_m_s2`` and for a PX4-like one (velocity P 1.8, 30° tilt, 0.2 s lag).

One piece (over 400 lines): the limit law, the projection onto the safe velocities and the
write-back into the setpoint are one computation per call; the records and the log follow it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from itertools import combinations
from typing import NamedTuple

from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.controllers.safety_geometry import ObstacleDistances
from lightcrew.sim.setpoints import TrajectorySetpoint

Vec3 = tuple[float, float, float]

_TOLERANCE_M_S = 1e-9  # a speed within this of its limit is at the limit
_MAX_SUBSET_CANDIDATES = 6  # constraints tried as active sets (most violated first)


@dataclass(frozen=True)
class SafetyFilterParams:
    """Parameters of :class:`SafetyFilter`. SI units, in the names.

    - ``min_clearance_m``: kept between the reach sphere and the static scene (``d_min``), m.
    - ``team_min_clearance_m``: kept between two UAVs' reach spheres, m.
    - ``brake_accel_m_s2``: the deceleration the braking law assumes (``a``); keep it below
      what the flight controller delivers (tilt limit: g·tan 30° = 5.7 m/s²).
    - ``delay_s``: response delay of the closed loop (``t_d``, PX4 ``CP_DELAY``): the time
      from a setpoint to the braking it asks for (velocity loop, attitude, motors), s.
    - ``look_ahead_m``: obstacles and teammates closer than this (clearance ``d``) are
      constrained (PX4 ``CP_DIST`` is the margin, this is the sensor range), m. It must cover
      the stopping distance of a UAV at the flight controller's top speed towards an obstacle
      and of a pair closing at ``max_closing_speed_m_s`` (checked here).
    - ``max_closing_speed_m_s``: the fastest two UAVs close on each other when they come
      within the look-ahead, m/s (3: both at the MPC's 1.5 m/s, head-on). A pair brakes at
      ``2 · brake_accel_m_s2`` (both brake), each UAV taking half of the allowed speed.
    - ``escape_speed_m_s``: the fastest the filter moves a UAV out of its margin, m/s.
    - ``position_gain_xy_1_s`` / ``position_gain_z_1_s``: the flight controller's position
      P gains (``mpc_xy_p``, ``mpc_z_p``), 1/s.
    - ``xy_speed_max_m_s``, ``z_speed_max_up_m_s``, ``z_speed_max_down_m_s``: its velocity
      setpoint limits (``mpc_xy_vel_max``, ``mpc_z_vel_max_up`` / ``_dn``), m/s.
    """

    min_clearance_m: float = 0.10
    team_min_clearance_m: float = 0.10
    brake_accel_m_s2: float = 2.0
    delay_s: float = 0.3
    look_ahead_m: float = 2.5
    max_closing_speed_m_s: float = 3.0
    escape_speed_m_s: float = 0.2
    position_gain_xy_1_s: float = 0.95
    position_gain_z_1_s: float = 1.0
    xy_speed_max_m_s: float = 2.0
    z_speed_max_up_m_s: float = 1.0
    z_speed_max_down_m_s: float = 1.0

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                problems.append(f"{f.name} must be a number, got {value!r}")
            elif not math.isfinite(value):
                problems.append(f"{f.name} must be finite, got {value!r}")
            elif value < 0.0 or (value == 0.0 and f.name not in _MAY_BE_ZERO):
                problems.append(f"{f.name} must be > 0, got {value!r}")
        if not problems:
            top = math.hypot(
                self.xy_speed_max_m_s, max(self.z_speed_max_up_m_s, self.z_speed_max_down_m_s)
            )
            for what, margin, needed in (
                (f"a UAV at its top speed ({top:.2f} m/s) needs", self.min_clearance_m,
                 self.stopping_distance_m(top)),
                (f"a pair closing at max_closing_speed_m_s = {self.max_closing_speed_m_s} m/s "
                 "needs", self.team_min_clearance_m,
                 self.stopping_distance_m(self.max_closing_speed_m_s, pair=True)),
            ):  # fmt: skip
                if self.look_ahead_m < margin + needed:
                    problems.append(
                        f"look_ahead_m = {self.look_ahead_m} m is too short: {what} "
                        f"{margin + needed:.3f} m (margin + stopping distance); raise "
                        "look_ahead_m or brake_accel_m_s2, or lower delay_s or the speeds"
                    )
        if problems:
            raise ValueError("SafetyFilterParams: " + "; ".join(problems))

    @classmethod
    def for_flight_controller(cls, fc_params, **overrides: float) -> SafetyFilterParams:
        """Gains and speed limits copied from a flight controller's parameters (any object with
        PX4's ``mpc_xy_p``, ``mpc_z_p``, ``mpc_xy_vel_max``, ``mpc_z_vel_max_up`` / ``_dn``),
        the rest from ``overrides`` or the defaults."""
        values = {
            "position_gain_xy_1_s": float(fc_params.mpc_xy_p),
            "position_gain_z_1_s": float(fc_params.mpc_z_p),
            "xy_speed_max_m_s": float(fc_params.mpc_xy_vel_max),
            "z_speed_max_up_m_s": float(fc_params.mpc_z_vel_max_up),
            "z_speed_max_down_m_s": float(fc_params.mpc_z_vel_max_dn),
        }
        values.update(overrides)
        return cls(**values)

    def stopping_distance_m(self, speed_m_s: float, pair: bool = False) -> float:
        """Distance to stop from closing at ``speed_m_s`` after ``delay_s``, braking at
        ``brake_accel_m_s2`` (a pair: twice that, both brake), m (``V`` is its inverse)."""
        u = max(0.0, speed_m_s)
        a = self.brake_accel_m_s2 * (2.0 if pair else 1.0)
        return u * self.delay_s + u * u / (2.0 * a)

    def allowed_closing_speed_m_s(
        self, margin_excess_m: float, closing_m_s: float = 0.0, pair: bool = False
    ) -> float:
        """Closing speed allowed ``margin_excess_m`` (``s = d − d_min``) from the margin while
        closing at ``closing_m_s``, m/s (negative: the UAV must move away). ``pair``: of two
        UAVs together (each may take half)."""
        a = self.brake_accel_m_s2 * (2.0 if pair else 1.0)
        return _allowed(margin_excess_m, closing_m_s, a, self.delay_s, self.escape_speed_m_s)


_MAY_BE_ZERO = frozenset({"min_clearance_m", "team_min_clearance_m", "escape_speed_m_s"})


def _allowed(s: float, u: float, a: float, td: float, escape: float) -> float:
    if s >= 0.0:
        v = a * (math.sqrt(td * td + 2.0 * s / a) - td)
        if u > 0.0:
            rest = s - u * td
            px4 = math.sqrt(2.0 * a * rest) if rest > 0.0 else 0.0
            if px4 < v:
                v = px4
        return v
    return -min(escape, -s / td)


class Limit(NamedTuple):
    """One constraint that bound a filtered setpoint.

    ``name``: the obstacle's geom name, ``uav:<name>`` for a teammate, ``interior:<face>``;
    ``kind``: ``"obstacle" | "teammate" | "interior"``; ``clearance_m``: ``d`` now (reach
    sphere to obstacle, or between reach spheres; body origin for the interior box), m;
    ``closing_commanded_m_s`` / ``closing_allowed_m_s``: the flight controller's velocity
    setpoint towards it before / the limit (this UAV's share), m/s.
    """

    name: str
    kind: str
    clearance_m: float
    closing_commanded_m_s: float
    closing_allowed_m_s: float


class Intervention(NamedTuple):
    """What :meth:`SafetyFilter.filter` changed in one setpoint of one UAV.

    ``speed_removed_m_s``: |velocity setpoint the flight controller would have flown − the one
    it flies now|, m/s; ``position_shift_m``: how far the position setpoint moved, m;
    ``acceleration_removed_m_s2``: |change of the acceleration feed-forward|, m/s²;
    ``feasible``: False when the constraints contradict each other (squeezed between two
    margins): the setpoint then comes as close to all of them as the projection got.
    """

    time_s: float
    uav: str
    limits: tuple[Limit, ...]
    speed_removed_m_s: float
    position_shift_m: float
    acceleration_removed_m_s2: float
    feasible: bool = True

    @property
    def near(self) -> tuple[str, ...]:
        """Names of the constraints that bound."""
        return tuple(limit.name for limit in self.limits)

    @property
    def min_clearance_m(self) -> float:
        """Smallest clearance among the binding constraints, m."""
        return min((limit.clearance_m for limit in self.limits), default=math.inf)

    def detail(self) -> str:
        """One line for an event."""
        parts = [
            f"{limit.name} at {limit.clearance_m:.2f} m: closing "
            f"{limit.closing_commanded_m_s:.2f} -> {limit.closing_allowed_m_s:.2f} m/s"
            for limit in self.limits
        ]
        text = f"removed {self.speed_removed_m_s:.2f} m/s ({'; '.join(parts)})"
        if self.position_shift_m > 0.0:
            text += f", setpoint moved {self.position_shift_m:.2f} m back"
        if not self.feasible:
            text += ", constraints contradict"
        return text


class Filtered(NamedTuple):
    """The setpoint to submit and what the filter did (None: nothing, the input itself)."""

    setpoint: TrajectorySetpoint
    intervention: Intervention | None


Neighbour = tuple[str, Sequence[float], Sequence[float]]
"""(name, position m, velocity m/s) of a teammate, world frame (its estimated state)."""


class SafetyFilter:
    """The filter for one scene and airframe; :meth:`filter` is pure (no state between calls).

    ``obstacles``: the scene's :class:`ObstacleMap` (or its packed :class:`ObstacleDistances`;
    None: no static obstacles). ``hull_reach_m``: farthest point of the UAV's collision geoms
    from its body origin, m (0.3956 for the bundled x500: a rotor guard's bounding sphere;
    ``lightcrew.sim.airframe.hull_reach_m()`` reads it from the assets). ``interior_m``: the
    scene's flyable box ``((x, y, z)_min, (x, y, z)_max)`` bounding **body origins** (the scene
    convention; its faces are constraints with margin 0, the floor and vault among them), or
    None.
    """

    def __init__(
        self,
        obstacles: ObstacleMap | ObstacleDistances | None,
        *,
        hull_reach_m: float,
        params: SafetyFilterParams | None = None,
        interior_m: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> None:
        if not (math.isfinite(hull_reach_m) and hull_reach_m >= 0.0):
            raise ValueError(f"hull_reach_m must be finite and >= 0, got {hull_reach_m!r}")
        self.params = params if params is not None else SafetyFilterParams()
        if obstacles is None:
            obstacles = ObstacleMap.from_obstacles([])
        if isinstance(obstacles, ObstacleMap):
            obstacles = ObstacleDistances(obstacles)
        self.obstacles: ObstacleDistances = obstacles
        self.hull_reach_m = float(hull_reach_m)
        self.interior_m: tuple[Vec3, Vec3] | None = None
        if interior_m is not None:
            low = _finite3("interior_m[0]", "interior", interior_m[0])
            high = _finite3("interior_m[1]", "interior", interior_m[1])
            if not all(lo < hi for lo, hi in zip(low, high, strict=True)):
                raise ValueError(f"interior_m needs min < max on every axis, got {interior_m!r}")
            self.interior_m = (low, high)
        p = self.params
        self._k = (
            p.min_clearance_m, p.team_min_clearance_m, p.brake_accel_m_s2, p.delay_s,
            p.look_ahead_m, p.escape_speed_m_s, p.position_gain_xy_1_s, p.position_gain_z_1_s,
            p.xy_speed_max_m_s, p.z_speed_max_up_m_s, p.z_speed_max_down_m_s,
        )  # fmt: skip
        self._threshold_m = p.look_ahead_m + self.hull_reach_m

    # --- queries ------------------------------------------------------------------------------

    def clearance_m(self, position_m: Sequence[float]) -> float:
        """Static clearance ``d`` of a body origin: reach sphere to the nearest obstacle, m
        (inf without obstacles; the interior box is not included)."""
        x, y, z = _finite3("position_m", "clearance_m", position_m)
        hits = self.obstacles.near(x, y, z, math.inf)
        return min((h[1] for h in hits), default=math.inf) - self.hull_reach_m

    def commanded_velocity_m_s(
        self, setpoint: TrajectorySetpoint, position_m: Sequence[float]
    ) -> Vec3 | None:
        """The velocity setpoint the flight controller derives from ``setpoint`` at
        ``position_m`` (feed-forward + P on the position error, clipped to its limits), m/s;
        None for an acceleration-only setpoint."""
        x, y, z = _finite3("position_m", "commanded_velocity_m_s", position_m)
        v = _fc_velocity(setpoint, x, y, z, self._k)
        return None if v is None else v[0]

    # --- the filter ---------------------------------------------------------------------------

    def filter(
        self,
        time_s: float,
        uav: str,
        position_m: Sequence[float],
        velocity_m_s: Sequence[float],
        setpoint: TrajectorySetpoint,
        teammates: Iterable[Neighbour] = (),
    ) -> Filtered:
        """The setpoint ``uav`` may fly from its estimated ``position_m`` (m) and
        ``velocity_m_s`` (m/s), given its teammates' estimated states. Raises ValueError on a
        non-finite state."""
        (
            d_min, d_team, a, td, look_ahead, escape, kxy, kz, vxy_max, vz_up, vz_dn,
        ) = self._k  # fmt: skip
        x, y, z = _finite3("position_m", uav, position_m)
        vx, vy, vz = _finite3("velocity_m_s", uav, velocity_m_s)
        reach = self.hull_reach_m
        a_pair = 2.0 * a
        # Constraints: (name or obstacle index, kind, closing direction (−normal), clearance,
        # s = clearance − margin, measured closing speed u, share of the allowed speed, the
        # deceleration it assumes: a pair brakes with both UAVs).
        found: list[tuple] = []
        for index, sdf, gx, gy, gz in self.obstacles.near(x, y, z, self._threshold_m):
            clearance = sdf - reach
            found.append(
                (index, "obstacle", -gx, -gy, -gz, clearance,
                 clearance - d_min, -(gx * vx + gy * vy + gz * vz), 1.0, a)
            )  # fmt: skip
        for name, q, w in teammates:
            qx, qy, qz = _finite3("teammate position_m", f"{uav} (teammate {name})", q)
            dx, dy, dz = x - qx, y - qy, z - qz
            distance = math.sqrt(dx * dx + dy * dy + dz * dz)
            clearance = distance - 2.0 * reach
            if clearance > look_ahead:
                continue
            wx, wy, wz = _finite3("teammate velocity_m_s", f"{uav} (teammate {name})", w)
            if distance > 1e-9:
                nx, ny, nz = dx / distance, dy / distance, dz / distance
            else:  # same point: separate vertically, by name order
                nx, ny, nz = (0.0, 0.0, 1.0) if uav < name else (0.0, 0.0, -1.0)
            closing = -(nx * (vx - wx) + ny * (vy - wy) + nz * (vz - wz))
            found.append(
                (f"uav:{name}", "teammate", -nx, -ny, -nz, clearance, clearance - d_team,
                 closing, 0.5, a_pair)
            )  # fmt: skip
        if self.interior_m is not None:
            (x0, y0, z0), (x1, y1, z1) = self.interior_m
            for face, gap, cx, cy, cz, u in (
                ("x_min", x - x0, -1.0, 0.0, 0.0, -vx),
                ("x_max", x1 - x, 1.0, 0.0, 0.0, vx),
                ("y_min", y - y0, 0.0, -1.0, 0.0, -vy),
                ("y_max", y1 - y, 0.0, 1.0, 0.0, vy),
                ("z_min", z - z0, 0.0, 0.0, -1.0, -vz),
                ("z_max", z1 - z, 0.0, 0.0, 1.0, vz),
            ):
                if gap <= look_ahead:
                    found.append((f"interior:{face}", "interior", cx, cy, cz, gap, gap, u, 1.0, a))
        if not found:
            return Filtered(setpoint, None)
        commanded = _fc_velocity(setpoint, x, y, z, self._k)
        if commanded is None:  # acceleration only: no velocity loop to limit
            return Filtered(setpoint, None)
        (cvx, cvy, cvz), (fx, fy, fz), (px_, py_, pz_), (rawx, rawy, rawz) = commanded
        # The limits that can matter. With every bound >= 0 the origin is feasible, so the
        # projection moves the command by at most r = |command|: a limit whose bound exceeds
        # its closing component by more than r, and the UAV's own closing speed, can neither
        # be broken nor become active. The bound exceeds X when s − max(u, 0)·t_d covers the
        # stopping distance of X / share, tested without a square root.
        r = math.sqrt(rawx * rawx + rawy * rawy + rawz * rawz)
        kept: list[tuple] = []
        rows: list[Vec3] = []
        bounds: list[float] = []
        skipped: list[tuple] = []
        violated = overspeed = False
        for c in found:
            _, _, ax, ay, az, _, s, u, share, brake = c
            own = ax * vx + ay * vy + az * vz
            if s >= 0.0:
                x_needed = max(ax * rawx + ay * rawy + az * rawz + r, own) / share
                if x_needed <= 0.0 or s - (u if u > 0.0 else 0.0) * td >= x_needed * (
                    td + x_needed / (2.0 * brake)
                ):
                    skipped.append(c)
                    continue
            bound = share * _allowed(s, u, brake, td, escape)
            kept.append(c)
            rows.append((ax, ay, az))
            bounds.append(bound)
            if ax * cvx + ay * cvy + az * cvz > bound + _TOLERANCE_M_S:
                violated = True
            elif own > bound + _TOLERANCE_M_S:
                overspeed = True
        if not (violated or overspeed):
            return Filtered(setpoint, None)
        if skipped and min(bounds) < 0.0:  # inside a margin: the origin is not feasible
            for c in skipped:
                kept.append(c)
                rows.append((c[2], c[3], c[4]))
                bounds.append(c[8] * _allowed(c[6], c[7], c[9], td, escape))
        position, velocity = setpoint.position_m, setpoint.velocity_m_s
        feasible = True
        sx, sy, sz = cvx, cvy, cvz
        shift_x = shift_y = shift_z = 0.0
        if violated:
            # Project what the position loop asks for before its clip (so that a large pull
            # into the obstacle does not eat the tangential speed in the clip), then scale the
            # result uniformly into the speed limits (which keeps every limit that is >= 0).
            (qx, qy, qz), feasible = _project((rawx, rawy, rawz), rows, bounds)
            scale = 1.0
            h = math.hypot(qx, qy)
            if h > vxy_max:
                scale = vxy_max / h
            if qz * scale > vz_up:
                scale = vz_up / qz
            elif qz * scale < -vz_dn:
                scale = -vz_dn / qz
            sx, sy, sz = qx * scale, qy * scale, qz * scale
            # Written back so that the flight controller's velocity setpoint is exactly
            # (sx, sy, sz) and its own clip a no-op: the scaling goes into the feed-forward; the
            # change along the normals first moves the position setpoint back, by at most the
            # P-term's lead in that direction, the rest comes off the feed-forward.
            dx, dy, dz = qx - rawx, qy - rawy, qz - rawz
            ff_x, ff_y, ff_z = fx + (sx - qx), fy + (sy - qy), fz + (sz - qz)
            change = math.sqrt(dx * dx + dy * dy + dz * dz)
            taken = 0.0
            if position is not None and change > 0.0:
                lead = -(dx * px_ + dy * py_ + dz * pz_) / change  # P-term against the change
                if lead > 0.0:
                    taken = min(change, lead) / change
            shift_x, shift_y, shift_z = taken * dx, taken * dy, taken * dz
            rest = 1.0 - taken
            if rest > 0.0:
                ff_x, ff_y, ff_z = ff_x + rest * dx, ff_y + rest * dy, ff_z + rest * dz
            if velocity is not None or ff_x or ff_y or ff_z:
                velocity = (ff_x, ff_y, ff_z)
        # Acceleration feed-forward along the limits that bind (the command broke them or is
        # at them) or that the UAV already flies faster than: at most the limit's own rate of
        # change. When the command itself keeps every limit but the UAV is still too fast (it
        # drifts on, its velocity loop braking at its own slow rate), also the excess taken out
        # within t_d (at most a more). Not while the command is being limited: there the
        # velocity loop brakes on the limited command, and the extra feed-forward, a velocity
        # gain behind the attitude lag, made the real cascade overshoot by 2-3 mm.
        limits = []
        acc_rows: list[Vec3] = []
        acc_bounds: list[float] = []
        for (name, kind, ax, ay, az, clearance, s, u, share, brake), bound in zip(
            kept, bounds, strict=True
        ):
            excess = ax * vx + ay * vy + az * vz - bound
            commanded = ax * cvx + ay * cvy + az * cvz
            if (
                ax * sx + ay * sy + az * sz < bound - 1e-6
                and commanded <= bound + _TOLERANCE_M_S
                and excess <= _TOLERANCE_M_S
            ):
                continue  # neither broken by the command, nor at its limit, nor overspeed
            if kind == "obstacle":
                name = self.obstacles.names[name]  # an index until here
            limits.append(Limit(name, kind, clearance, commanded, bound))
            slope = 1.0 / math.sqrt(td * td + 2.0 * max(s, 0.0) / brake)
            extra = min(excess / td, brake) if excess > 0.0 and not violated else 0.0
            acc_rows.append((ax, ay, az))
            acc_bounds.append(-share * slope * max(u, 0.0) - extra)
        acceleration = setpoint.acceleration_m_s2
        acc_removed = 0.0
        if acc_rows:
            a0 = acceleration if acceleration is not None else (0.0, 0.0, 0.0)
            a1, _ = _project(a0, acc_rows, acc_bounds)
            if a1 is not a0:
                acc_removed = math.dist(a0, a1)
                acceleration = a1
        if not violated and acc_removed == 0.0:
            return Filtered(setpoint, None)  # too fast, but already braking hard enough
        new_position = position
        shift = 0.0
        if position is not None and (shift_x or shift_y or shift_z):
            px, py, pz = position
            new_position = (px + shift_x / kxy, py + shift_y / kxy, pz + shift_z / kz)
            shift = math.dist(position, new_position)
        filtered = TrajectorySetpoint(
            position_m=new_position,
            velocity_m_s=velocity,
            acceleration_m_s2=acceleration,
            yaw_rad=setpoint.yaw_rad,
            yaw_rate_rad_s=setpoint.yaw_rate_rad_s,
        )
        removed = math.sqrt((sx - cvx) ** 2 + (sy - cvy) ** 2 + (sz - cvz) ** 2)
        record = Intervention(
            float(time_s), uav, tuple(limits), removed, shift, acc_removed, feasible
        )
        return Filtered(filtered, record)

    def filter_fleet(
        self,
        time_s: float,
        states: Mapping[str, tuple[Sequence[float], Sequence[float]]],
        setpoints: Mapping[str, TrajectorySetpoint],
    ) -> dict[str, Filtered]:
        """:meth:`filter` for every UAV in ``setpoints``; ``states`` maps every UAV of the
        fleet (the ones without a setpoint too: they are still teammates) to its estimated
        (position m, velocity m/s)."""
        out = {}
        for uav, setpoint in setpoints.items():
            position, velocity = states[uav]
            others = [(name, p, v) for name, (p, v) in states.items() if name != uav]
            out[uav] = self.filter(time_s, uav, position, velocity, setpoint, others)
        return out


def _finite3(field_name: str, owner: str, value: Sequence[float]) -> Vec3:
    try:
        x, y, z = value
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"safety filter, {owner}: {field_name} must be three numbers, got {value!r}"
        ) from error
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(
            f"safety filter, {owner}: {field_name} must be finite, got {value!r} "
            "(a lost estimate cannot be filtered: hold or land the UAV instead)"
        )
    return x, y, z


def _fc_velocity(setpoint: TrajectorySetpoint, x: float, y: float, z: float, k: tuple):
    """(clipped velocity setpoint, feed-forward, P-term, unclipped) of the flight controller's
    position loop, or None without position and velocity."""
    kxy, kz, vxy_max, vz_up, vz_dn = k[6], k[7], k[8], k[9], k[10]
    position, velocity = setpoint.position_m, setpoint.velocity_m_s
    if position is None and velocity is None:
        return None
    fx, fy, fz = velocity if velocity is not None else (0.0, 0.0, 0.0)
    if position is not None:
        px = kxy * (position[0] - x)
        py = kxy * (position[1] - y)
        pz = kz * (position[2] - z)
    else:
        px = py = pz = 0.0
    rx, ry, rz = fx + px, fy + py, fz + pz
    cx, cy = rx, ry
    h = math.hypot(rx, ry)
    if h > vxy_max:
        cx, cy = rx * vxy_max / h, ry * vxy_max / h
    cz = max(-vz_dn, min(vz_up, rz))
    return (cx, cy, cz), (fx, fy, fz), (px, py, pz), (rx, ry, rz)


# --- the projection: closest point of a few halfspaces {y : r_j·y <= b_j}, r_j unit -----------


def _dot(r: Vec3, v: Sequence[float]) -> float:
    return r[0] * v[0] + r[1] * v[1] + r[2] * v[2]


def _feasible(y: Vec3, rows: Sequence[Vec3], bounds: Sequence[float], tol: float) -> bool:
    for r, b in zip(rows, bounds, strict=True):
        if r[0] * y[0] + r[1] * y[1] + r[2] * y[2] > b + tol:
            return False
    return True


def _project(x: Sequence[float], rows: Sequence[Vec3], bounds: Sequence[float]):
    """(closest point, feasible). The exact projection by active sets of at most three rows
    (KKT: λ ≥ 0 and feasible ⇒ optimal), most violated rows first; Dykstra's iteration for
    degenerate cases. ``x`` itself (the same object) when it is feasible."""
    x0, x1, x2 = x
    if len(rows) == 1:
        (r0, r1, r2), b = rows[0], bounds[0]
        excess = r0 * x0 + r1 * x1 + r2 * x2 - b
        if excess <= _TOLERANCE_M_S:
            return x, True
        return (x0 - excess * r0, x1 - excess * r1, x2 - excess * r2), True
    slack = [r[0] * x0 + r[1] * x1 + r[2] * x2 - b for r, b in zip(rows, bounds, strict=True)]
    worst = max(slack)
    if worst <= _TOLERANCE_M_S:
        return x, True
    # The common case: the projection on the most violated limit alone keeps the others.
    r0, r1, r2 = rows[slack.index(worst)]
    y = (x0 - worst * r0, x1 - worst * r1, x2 - worst * r2)
    if _feasible(y, rows, bounds, 1e-9):
        return y, True
    order = sorted(range(len(rows)), key=slack.__getitem__, reverse=True)
    order = order[:_MAX_SUBSET_CANDIDATES]
    for size in (1, 2, 3):
        for subset in combinations(order, size):
            y = _active_set_point(x0, x1, x2, subset, rows, bounds)
            if y is not None and _feasible(y, rows, bounds, 1e-9):
                return y, True
    return _dykstra(x, rows, bounds)


def _active_set_point(x0, x1, x2, subset, rows, bounds):
    """Projection of x onto the intersection of the subset's planes, None if a multiplier is
    negative or the rows are (nearly) dependent."""
    if len(subset) == 1:
        (i,) = subset
        r = rows[i]
        lam = r[0] * x0 + r[1] * x1 + r[2] * x2 - bounds[i]
        if lam < 0.0:
            return None
        return (x0 - lam * r[0], x1 - lam * r[1], x2 - lam * r[2])
    if len(subset) == 2:
        i, j = subset
        r, q = rows[i], rows[j]
        g = _dot(r, q)
        det = 1.0 - g * g
        if det < 1e-10:
            return None
        ri = r[0] * x0 + r[1] * x1 + r[2] * x2 - bounds[i]
        rj = q[0] * x0 + q[1] * x1 + q[2] * x2 - bounds[j]
        li, lj = (ri - g * rj) / det, (rj - g * ri) / det
        if li < -1e-12 or lj < -1e-12:
            return None
        return (
            x0 - li * r[0] - lj * q[0],
            x1 - li * r[1] - lj * q[1],
            x2 - li * r[2] - lj * q[2],
        )
    i, j, k = subset
    r1, r2, r3 = rows[i], rows[j], rows[k]
    c23 = _cross(r2, r3)
    det = _dot(r1, c23)
    if abs(det) < 1e-5:
        return None
    c31, c12 = _cross(r3, r1), _cross(r1, r2)
    b1, b2, b3 = bounds[i], bounds[j], bounds[k]
    y = tuple((b1 * c23[m] + b2 * c31[m] + b3 * c12[m]) / det for m in range(3))
    e = (x0 - y[0], x1 - y[1], x2 - y[2])
    if _dot(c23, e) / det < -1e-12 or _dot(c31, e) / det < -1e-12 or _dot(c12, e) / det < -1e-12:
        return None
    return y


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dykstra(x: Sequence[float], rows: Sequence[Vec3], bounds: Sequence[float], sweeps=500):
    y = list(x)
    increments = [[0.0, 0.0, 0.0] for _ in rows]
    for _ in range(sweeps):
        for r, b, inc in zip(rows, bounds, increments, strict=True):
            z = [y[m] + inc[m] for m in range(3)]
            excess = _dot(r, z) - b
            new = [z[m] - max(excess, 0.0) * r[m] for m in range(3)]
            for m in range(3):
                inc[m] = z[m] - new[m]
            y = new
        if _feasible(tuple(y), rows, bounds, 1e-9):
            break
    result = (y[0], y[1], y[2])
    return result, _feasible(result, rows, bounds, 1e-6)


# --- counting and events -----------------------------------------------------------------------


@dataclass
class Episode:
    """Consecutive interventions on one UAV (no gap longer than the log's ``gap_s``)."""

    uav: str
    start_s: float
    end_s: float
    ticks: int = 1
    near: list[str] = field(default_factory=list)
    min_clearance_m: float = math.inf
    max_speed_removed_m_s: float = 0.0
    max_position_shift_m: float = 0.0
    infeasible_ticks: int = 0

    def detail(self) -> str:
        text = (
            f"safety filter for {self.end_s - self.start_s:.2f} s ({self.ticks} setpoints) near "
            f"{', '.join(self.near)}: removed up to {self.max_speed_removed_m_s:.2f} m/s, "
            f"clearance down to {self.min_clearance_m:.3f} m"
        )
        if self.max_position_shift_m > 0.0:
            text += f", setpoint moved up to {self.max_position_shift_m:.2f} m"
        if self.infeasible_ticks:
            text += f", {self.infeasible_ticks} setpoints with contradicting limits"
        return text

    def as_dict(self) -> dict[str, object]:
        """The event as ``metrics.json`` writes events (``RunEvent.as_dict``'s keys)."""
        return {
            "t": round(self.start_s, 3),
            "uav": self.uav,
            "kind": "safety_filter",
            "detail": self.detail(),
        }


class InterventionLog:
    """Counts of interventions per UAV and their episodes (events). ``gap_s``: interventions
    on one UAV less than this apart belong to one episode (default: 1.5 setpoint periods)."""

    def __init__(self, gap_s: float = 0.015) -> None:
        self.gap_s = float(gap_s)
        self.counts: dict[str, int] = {}
        self.episodes: list[Episode] = []
        self._open: dict[str, Episode] = {}

    def record(self, intervention: Intervention | None) -> None:
        """Add one filter result's intervention (None is ignored)."""
        if intervention is None:
            return
        uav, t = intervention.uav, intervention.time_s
        self.counts[uav] = self.counts.get(uav, 0) + 1
        episode = self._open.get(uav)
        if episode is None or t - episode.end_s > self.gap_s:
            episode = Episode(uav, t, t, ticks=0)
            self._open[uav] = episode
            self.episodes.append(episode)
        episode.end_s = t
        episode.ticks += 1
        for name in intervention.near:
            if name not in episode.near:
                episode.near.append(name)
        episode.min_clearance_m = min(episode.min_clearance_m, intervention.min_clearance_m)
        episode.max_speed_removed_m_s = max(
            episode.max_speed_removed_m_s, intervention.speed_removed_m_s
        )
        episode.max_position_shift_m = max(
            episode.max_position_shift_m, intervention.position_shift_m
        )
        if not intervention.feasible:
            episode.infeasible_ticks += 1

    def record_all(self, results: Mapping[str, Filtered] | Iterable[Filtered]) -> None:
        """:meth:`record` for each of :meth:`SafetyFilter.filter_fleet`'s results."""
        values = results.values() if isinstance(results, Mapping) else results
        for result in values:
            self.record(result.intervention)

    def events(self) -> list[dict[str, object]]:
        """One event per episode, ``{"t", "uav", "kind": "safety_filter", "detail"}``."""
        return [episode.as_dict() for episode in self.episodes]

    def summary(self, uavs: Iterable[str] = ()) -> dict[str, object]:
        """For ``metrics.json``: setpoints changed and episodes per UAV (``uavs`` listed with
        0 too), the most speed removed and the closest clearance seen while intervening."""
        names = list(dict.fromkeys([*uavs, *self.counts]))
        episodes = {name: 0 for name in names}
        removed = {name: 0.0 for name in names}
        closest: dict[str, float | None] = {name: None for name in names}
        for e in self.episodes:
            episodes[e.uav] += 1
            removed[e.uav] = max(removed[e.uav], e.max_speed_removed_m_s)
            previous = closest[e.uav]
            closest[e.uav] = (
                e.min_clearance_m if previous is None else min(previous, e.min_clearance_m)
            )
        return {
            "setpoints_changed": {name: self.counts.get(name, 0) for name in names},
            "episodes": episodes,
            "max_speed_removed_m_s": {k: round(v, 3) for k, v in removed.items()},
            "min_clearance_while_active_m": {
                k: (None if v is None else round(v, 3)) for k, v in closest.items()
            },
        }
