"""The lighting gate's typed inputs and outputs; the gate and its definitions (filming window,
role angles, the four conditions): :mod:`.lighting_gate` and docs/outputs.md, "Lighting gate".

Inputs: thresholds (:class:`GateParams`), what a segment asks of each role (:class:`RoleRequest`,
:class:`GateSegment`), the sampled flight (:class:`LightTrack`, :class:`FlightSeries`), the
spotlights' optics (:class:`SpotPhotometry`), injected faults (:class:`FaultSpan`). Outputs: the
verdict per role and segment (:class:`RoleHeld`, :class:`SegmentHeld`: ``to_json()`` is the
``lighting_held`` entry of metrics.json). World frame ENU, metres, seconds; angles in radians in
code, degrees in the JSON fields named ``_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lightcrew.mission.types import DEFAULT_SETTLE_S  # skipped after a segment starts, s

DEFAULT_ANGLE_TOLERANCE_DEG = 15.0
DEFAULT_MIN_LIT_FRACTION = 0.8
DEFAULT_MIN_LUX_SHARE = 0.5
"""A light lights its role with at least this share of the role's planned illuminance."""

CONDITIONS = ("flown", "angle", "distance", "clear", "illuminance")


# ----------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class GateParams:
    """Thresholds of the gate (:mod:`.lighting_gate`).

    angle_tolerance_deg: largest |signed angle error| that still lights the role, deg.
    min_lit_fraction: a role below this share of its window loses the shot.
    settle_s: settle time after a segment's start, s (at most half the segment).
    min_lux_share: least share of the role's planned illuminance.
    distance_tolerance: relative slack on the segment's distance bounds: a light lights its role
        within ``[min · (1 − tol), max · (1 + tol)]`` (0.25; see docs/outputs.md).
    target_margin_m: the line of sight is tested up to this far from the target, m (the surface
        the target sits on is not an obstruction).
    target_geom_tolerance_m: geoms of the OoI's own body within this of the target hold it and
        are ignored along the whole line (a light behind them is behind the OoI's surface:
        the illuminance test, cos θ ≤ 0, catches it), m.
    ooi_ignore_radius_m: the OoI's other geoms are ignored within this of the target, m.
    fault_recovery_s: a fault explains losses until this long after it ends, s.
    recorded_intensity: use the intensities the flight recorded (``LightTrack.intensity_cd``)
        where it has them; default off: the dimmer modelled at the target
        (:func:`.gate_measures.modelled_intensities_cd`), so that the gate reads where the
        lights are, not how the dimmer metered (it balances the key:fill ratio over the OoI's
        visible faces, which moves a fill's lux at the target point: ci_short's statue fill got
        a segment median of 35 lux there for 75 planned), and a run and its folder give the
        same figures.
    hold_ratio: model the dimmer's common factor (a light that would need more than
        ``intensity_cd`` dims every light, as in flight); off: each light is judged at the most
        it alone can give, so a loss names only the light that is too far.
    """

    angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG
    min_lit_fraction: float = DEFAULT_MIN_LIT_FRACTION
    settle_s: float = DEFAULT_SETTLE_S
    min_lux_share: float = DEFAULT_MIN_LUX_SHARE
    distance_tolerance: float = 0.25
    target_margin_m: float = 0.05
    target_geom_tolerance_m: float = 0.05
    ooi_ignore_radius_m: float = 0.5
    fault_recovery_s: float = DEFAULT_SETTLE_S
    recorded_intensity: bool = False
    hold_ratio: bool = True

    def __post_init__(self) -> None:
        checks = (
            (0.0 < self.angle_tolerance_deg <= 180.0, "angle_tolerance_deg in (0, 180]"),
            (0.0 <= self.min_lit_fraction <= 1.0, "min_lit_fraction in [0, 1]"),
            (self.settle_s >= 0.0, "settle_s >= 0"),
            (self.min_lux_share >= 0.0, "min_lux_share >= 0"),
            (0.0 <= self.distance_tolerance < 1.0, "distance_tolerance in [0, 1)"),
            (self.target_margin_m >= 0.0, "target_margin_m >= 0"),
            (self.fault_recovery_s >= 0.0, "fault_recovery_s >= 0"),
        )
        for ok, what in checks:
            if not ok:
                raise ValueError(f"GateParams: need {what}")


@dataclass(frozen=True)
class RoleRequest:
    """What the technique asks of one role in a segment: its role angle χ (rad, > 0 camera's
    right), its planned illuminance at the OoI target (lux), and the height above the target of
    the point its distance is measured from (the formation's ``light_height_offset_m`` for key,
    fill and side lights, 0 for the back light), m."""

    role: str
    angle_rad: float
    planned_lux: float
    height_offset_m: float = 0.0
    places: tuple = ()
    """A light schedule's timed places (``light_dome.DomePlace``; an RTI dome, a multi-azimuth
    rake): the role is then held where the light's direction from the target is within the
    angle tolerance of the schedule's place at each time and its distance within the distance
    tolerance of that place's (not the role angle and the segment's bounds)."""


@dataclass(frozen=True, eq=False)
class GateSegment:
    """One path segment as the gate reads it.

    index: position in the mission's segment list. t_start_s, t_end_s: the segment, s (the last
    one through the final hold). ooi / ooi_body: OoI id and body name (``ooi_<id>``).
    target_m, normal: OoI target point (3,), m, and unit outward normal (3,), world.
    light_distance_min_m / max_m: the segment's distance bounds, m.
    roles: one :class:`RoleRequest` per role the formation flies.
    """

    index: int
    t_start_s: float
    t_end_s: float
    ooi: str
    ooi_body: str
    technique: str
    target_m: np.ndarray
    normal: np.ndarray
    light_distance_min_m: float
    light_distance_max_m: float
    roles: tuple[RoleRequest, ...]
    settle_s: float | None = None
    """The segment's own settle time, s (the mission's ``settle_s``); None: the gate's."""

    def __post_init__(self) -> None:
        if not self.t_end_s > self.t_start_s:
            raise ValueError(f"segment {self.index}: t_end_s must exceed t_start_s")
        normal = np.asarray(self.normal, dtype=float).reshape(3)
        object.__setattr__(self, "target_m", np.asarray(self.target_m, dtype=float).reshape(3))
        object.__setattr__(self, "normal", normal / np.linalg.norm(normal))
        if len({r.role for r in self.roles}) != len(self.roles):
            raise ValueError(f"segment {self.index}: roles must be unique")

    def window(self, settle_s: float = DEFAULT_SETTLE_S) -> tuple[float, float]:
        """The filming window, s (:func:`filming_window`)."""
        return filming_window(self.t_start_s, self.t_end_s, settle_s)


@dataclass(frozen=True, eq=False)
class LightTrack:
    """One light UAV's lamp over the samples: ``name`` (fleet name, its base role),
    ``position_m`` (T, 3) world, m; ``direction`` (T, 3) unit optical axis (None: aimed at the
    target); ``intensity_cd`` (T,) on-axis intensity set in flight, cd (None: modelled)."""

    name: str
    position_m: np.ndarray
    direction: np.ndarray | None = None
    intensity_cd: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", np.asarray(self.position_m, float).reshape(-1, 3))
        count = len(self.position_m)
        if self.direction is not None:
            direction = np.asarray(self.direction, float).reshape(-1, 3)
            norm = np.linalg.norm(direction, axis=-1, keepdims=True)
            object.__setattr__(self, "direction", direction / np.where(norm > 0, norm, 1.0))
            if len(direction) != count:
                raise ValueError(f"light {self.name}: one direction per position")
        if self.intensity_cd is not None:
            intensity = np.asarray(self.intensity_cd, float).reshape(-1)
            object.__setattr__(self, "intensity_cd", intensity)
            if len(intensity) != count:
                raise ValueError(f"light {self.name}: one intensity per position")


@dataclass(frozen=True, eq=False)
class FlightSeries:
    """The sampled flight: ``time_s`` (T,) increasing, s; the camera position ``camera_m``
    (T, 3), m; the lights; ``roles`` (T, L) the role each light flies at each sample (None: out of
    the formation; default: each light flies its own name throughout); ``sample_period_s``
    (default: the median spacing of ``time_s``, else 0.1 s)."""

    time_s: np.ndarray
    camera_m: np.ndarray
    lights: tuple[LightTrack, ...]
    roles: np.ndarray | None = None
    sample_period_s: float | None = None

    def __post_init__(self) -> None:
        time = np.asarray(self.time_s, dtype=float).reshape(-1)
        object.__setattr__(self, "time_s", time)
        object.__setattr__(self, "camera_m", np.asarray(self.camera_m, float).reshape(-1, 3))
        object.__setattr__(self, "lights", tuple(self.lights))
        if len(self.camera_m) != len(time) or any(
            len(x.position_m) != len(time) for x in self.lights
        ):
            raise ValueError("FlightSeries: one camera and one light position per time")
        if np.any(np.diff(time) < 0):
            raise ValueError("FlightSeries: time_s must be increasing")
        if self.roles is None:
            roles = np.empty((len(time), len(self.lights)), dtype=object)
            for j, light in enumerate(self.lights):
                roles[:, j] = light.name
        else:
            roles = np.asarray(self.roles, dtype=object).reshape(len(time), len(self.lights))
        object.__setattr__(self, "roles", roles)
        if self.sample_period_s is None:
            period = round(float(np.median(np.diff(time))), 9) if len(time) > 1 else 0.1
            object.__setattr__(self, "sample_period_s", period)


@dataclass(frozen=True)
class SpotPhotometry:
    """The spotlights' optics: maximum (or fixed) on-axis intensity ``max_cd`` (cd), half-angle
    ``cutoff_rad``, falloff ``exponent`` (cosⁿ), and whether the dimmer sets intensities."""

    max_cd: float
    cutoff_rad: float
    exponent: float
    dimming: bool = True


@dataclass(frozen=True)
class FaultSpan:
    """An injected fault: ``kind`` on ``uav`` (fleet name, ``leader``, or None: every UAV / the
    world) from ``t_start_s`` to ``t_end_s`` (inf: for good), s."""

    kind: str
    uav: str | None
    t_start_s: float
    t_end_s: float = math.inf

    @property
    def label(self) -> str:
        who = f":{self.uav}" if self.uav else ""
        return f"{self.kind}{who}@{self.t_start_s:g} s"


# ----------------------------------------------------------------------------- outputs


@dataclass(frozen=True)
class RoleHeld:
    """How one role was held over a segment's filming window (:mod:`.lighting_gate`).

    lit_fraction: share of the window's samples lit (None: no sample in the window).
    angle_error_median_deg: median signed angle error, deg; angle_error_p90_deg: 90th
    percentile of |error|, deg; distance_median_m: median lamp-to-target distance, m (all three
    over the samples a light flew the role; None when none did). blocked_s: time in the window
    with the line of sight blocked, s. failing: share of the window's samples failing each
    condition (``flown``, ``angle``, ``distance``, ``clear``, ``illuminance``). blocker: the
    body that blocked most often. flown_by: the lights that flew the role in the window.
    illuminance_median_lux: median modelled illuminance, lux.
    """

    role: str
    lit_fraction: float | None
    angle_error_median_deg: float | None
    angle_error_p90_deg: float | None
    distance_median_m: float | None
    blocked_s: float
    samples: int = 0
    failing: Mapping[str, float] = field(default_factory=dict)
    blocker: str | None = None
    flown_by: tuple[str, ...] = ()
    illuminance_median_lux: float | None = None
    failing_detail: Mapping[str, float] = field(default_factory=dict)
    """Medians over the samples failing each condition: ``angle_error_deg`` (angle),
    ``distance_m`` (distance), ``lux`` and ``lux_at_max`` (illuminance; the latter at the
    maximum intensity)."""

    def to_json(self) -> dict[str, Any]:
        return {
            "lit_fraction": _rounded(self.lit_fraction, 4),
            "angle_error_median_deg": _rounded(self.angle_error_median_deg, 2),
            "angle_error_p90_deg": _rounded(self.angle_error_p90_deg, 2),
            "distance_median_m": _rounded(self.distance_median_m, 3),
            "blocked_s": _rounded(self.blocked_s, 3),
        }


@dataclass(frozen=True)
class SegmentHeld:
    """The gate's verdict on one segment; :meth:`to_json` is its ``lighting_held`` entry.

    window_s: the filming window (start, end), s. explained_by: labels of the injected faults
    that explain the loss (:func:`.lighting_gate.lighting_gate`); ``explained`` is true when
    every failing role is explained by one of them.
    """

    segment: int
    ooi: str
    technique: str
    roles: Mapping[str, RoleHeld]
    shot_lost: bool
    shot_lost_reason: str | None
    window_s: tuple[float, float] = (0.0, 0.0)
    samples: int = 0
    explained_by: tuple[str, ...] = ()
    explained: bool = False

    def to_json(self) -> dict[str, Any]:
        """``{"segment", "ooi", "technique", "roles": {ROLE: {...}}, "shot_lost",
        "shot_lost_reason"}`` (JSON-ready, NaN as None)."""
        return {
            "segment": self.segment,
            "ooi": self.ooi,
            "technique": self.technique,
            "roles": {role: held.to_json() for role, held in self.roles.items()},
            "shot_lost": self.shot_lost,
            "shot_lost_reason": self.shot_lost_reason,
        }

    @classmethod
    def from_json(cls, entry: Mapping[str, Any]) -> SegmentHeld:
        """An entry of metrics.json's ``lighting_held`` back as a :class:`SegmentHeld` (the
        fields :meth:`to_json` writes; ``explained`` read from the reason, which says
        ``explained by fault`` for each failing role a fault explains)."""
        roles = {
            role: RoleHeld(
                role,
                values.get("lit_fraction"),
                values.get("angle_error_median_deg"),
                values.get("angle_error_p90_deg"),
                values.get("distance_median_m"),
                values.get("blocked_s") or 0.0,
            )
            for role, values in (entry.get("roles") or {}).items()
        }
        reason = entry.get("shot_lost_reason")
        lost = bool(entry.get("shot_lost"))
        return cls(
            segment=int(entry["segment"]),
            ooi=str(entry["ooi"]),
            technique=str(entry["technique"]),
            roles=dict(roles),
            shot_lost=lost,
            shot_lost_reason=reason,
            explained=lost and reason_explained(reason),
        )

    def line(self) -> str:
        """One line for ``lightcrew run``: lit %, signed median angle error, median distance."""
        parts = []
        for role, held in self.roles.items():
            if held.lit_fraction is None:
                parts.append(f"{role} -")
                continue
            angle = _fmt(held.angle_error_median_deg, "+.0f", "°")
            distance = _fmt(held.distance_median_m, ".1f", " m")
            parts.append(f"{role} {100 * held.lit_fraction:.0f} % lit, {angle}, {distance}")
        verdict = "ok"
        if self.shot_lost:
            verdict = "LOST (explained by a fault)" if self.explained else "LOST"
        return f"segment {self.segment} {self.ooi}: " + "; ".join(parts) + f" — {verdict}"


# ----------------------------------------------------------------------------- window


def filming_window(
    t_start_s: float, t_end_s: float, settle_s: float = DEFAULT_SETTLE_S
) -> tuple[float, float]:
    """``[t_start + min(settle_s, 0.5·duration), t_end)``, s: at least half of the segment."""
    if not t_end_s > t_start_s or settle_s < 0:
        raise ValueError("need t_end_s > t_start_s and settle_s >= 0")
    settle = min(float(settle_s), 0.5 * (t_end_s - t_start_s))
    return float(t_start_s) + settle, float(t_end_s)


# ----------------------------------------------------------------------------- helpers


def reason_explained(reason: str | None) -> bool:
    """Whether every failing role of a ``shot_lost_reason`` is explained by a fault."""
    parts = [p for p in (reason or "").split("; ") if p]
    return bool(parts) and all("explained by fault" in p for p in parts)


def _rounded(value: float | None, digits: int) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)


def _fmt(value: float | None, spec: str, unit: str) -> str:
    return "-" if value is None else f"{value:{spec}}{unit}"


__all__ = [
    "CONDITIONS",
    "DEFAULT_ANGLE_TOLERANCE_DEG",
    "DEFAULT_MIN_LIT_FRACTION",
    "DEFAULT_MIN_LUX_SHARE",
    "DEFAULT_SETTLE_S",
    "FaultSpan",
    "FlightSeries",
    "GateParams",
    "GateSegment",
    "LightTrack",
    "RoleHeld",
    "RoleRequest",
    "SegmentHeld",
    "SpotPhotometry",
    "filming_window",
    "reason_explained",
]
