"""Flight metrics of a closed-loop run: safety, view intrusion, tracking and lighting geometry.

:class:`FlightMetrics` is fed by the runner: contact events every physics tick, a
:class:`MetricsSample` at the metrics rate (taken by
:class:`~lightcrew.evaluation.flight_sampler.FlightSampler`: exact geom distances, the frustum
test, tracking and lighting geometry), the follower pixel counts of each video frame.
:meth:`FlightMetrics.summary` reduces them with the pure functions below to a
:class:`FlightSummary`, the flight fields of ``metrics.json`` (docs/outputs.md). World frame
ENU, metres, seconds; angles in the summary are degrees.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lightcrew.evaluation.geom_probes import ContactEvent

# ----------------------------------------------------------------------------- pure functions


def wrap_rad(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to [-pi, pi), rad."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def rmse(errors: np.ndarray) -> float:
    """Root mean square of ``errors`` (any shape); nan for none."""
    e = np.asarray(errors, dtype=float)
    return float(np.sqrt(np.mean(e * e))) if e.size else math.nan


def tracking_rmse_m(actual_m: np.ndarray, desired_m: np.ndarray) -> float:
    """RMS distance between positions (T, 3) and their desired positions (T, 3), m."""
    return rmse(np.linalg.norm(np.asarray(actual_m) - np.asarray(desired_m), axis=-1))


def heading_rmse_deg(actual_rad: np.ndarray, desired_rad: np.ndarray) -> float:
    """RMS of the shortest angular difference between headings (T,), degrees."""
    return math.degrees(rmse(wrap_rad(np.asarray(actual_rad) - np.asarray(desired_rad))))


def intrusion_time_s(inside: np.ndarray, sample_period_s: float) -> float:
    """Time spent in view: number of samples flagged ``inside`` times the sample period, s."""
    return float(np.count_nonzero(inside)) * float(sample_period_s)


def signed_light_angle_rad(
    camera_m: np.ndarray, target_m: np.ndarray, light_m: np.ndarray
) -> np.ndarray:
    """Horizontal angle from the target→camera direction to the target→light direction, rad.

    Positive counter-clockwise seen from above; the convention of
    :func:`lightcrew.controllers.formation.role_angle_rad` (key −45°, fill +45° in three-point
    lighting). Shapes broadcast over leading axes, (..., 3) → (...).
    """
    a = np.asarray(camera_m, dtype=float) - np.asarray(target_m, dtype=float)
    b = np.asarray(light_m, dtype=float) - np.asarray(target_m, dtype=float)
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.arctan2(cross, dot)


def spot_illuminance_lux(
    light_m: np.ndarray,
    light_dir: np.ndarray,
    target_m: np.ndarray,
    normal: np.ndarray,
    intensity_cd: float,
    exponent: float,
    cutoff_rad: float,
) -> np.ndarray:
    """Illuminance a spotlight gives at the target, E = I·cos^n(off-axis)·cos(incidence)/d², lux.

    MuJoCo's shading model with ``attenuation="0 0 1"`` (``lightcrew/photometry.py``); shadows are
    ignored. ``light_dir``: unit optical axis of the spot (..., 3); ``normal``: surface normal.
    """
    to_target = np.asarray(target_m, float) - np.asarray(light_m, float)
    d = np.linalg.norm(to_target, axis=-1)
    unit = to_target / np.maximum(d, 1e-9)[..., None]
    off_axis = np.arccos(np.clip(np.sum(unit * np.asarray(light_dir, float), -1), -1.0, 1.0))
    spot = np.where(off_axis <= cutoff_rad, np.cos(off_axis) ** exponent, 0.0)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    incidence = np.maximum(np.sum(-unit * n, axis=-1), 0.0)
    return intensity_cd * spot * incidence / np.maximum(d, 1e-9) ** 2


def percentile_or_nan(values: Sequence[float], q: float) -> float:
    """The q-th percentile of ``values``; nan if empty."""
    return float(np.percentile(values, q)) if len(values) else math.nan


def _finite_or_none(value: float, digits: int = 6) -> float | None:
    return round(float(value), digits) if value is not None and math.isfinite(value) else None


# ----------------------------------------------------------------------------- samples


@dataclass(frozen=True)
class MetricsSample:
    """What the runner measures at one metrics tick ``time_s``.

    clearance_m: (U,) exact distance of each UAV's collision geoms to the static scene, m.
    separation_m: smallest distance between the collision geoms of two different UAVs, m.
    frustum_m: per follower, signed distance of its collision geoms to the camera view, m
        (<= 0: in the shot).
    leader_m / expert_m: leader position and the expert path point at ``time_s``, (3,), m.
    camera_yaw_rad / desired_yaw_rad: camera optical-axis heading and the bearing from the
        camera to the current OoI target, rad.
    fc_error_m: (U,) distance of each UAV to its current position setpoint, m.
    segment: index of the active path segment.
    light_angle_rad / light_distance_m / illuminance_lux: per follower role, at the OoI target.
    """

    time_s: float
    clearance_m: np.ndarray
    separation_m: float
    frustum_m: Mapping[str, float]
    leader_m: np.ndarray
    expert_m: np.ndarray
    camera_yaw_rad: float
    desired_yaw_rad: float
    fc_error_m: np.ndarray
    segment: int
    light_angle_rad: Mapping[str, float]
    light_distance_m: Mapping[str, float]
    illuminance_lux: Mapping[str, float]


@dataclass(frozen=True)
class SegmentInfo:
    """A path segment for the lighting summary: OoI, technique and each role's requested angle."""

    ooi: str
    technique: str
    t_start_s: float
    t_end_s: float
    requested_angle_rad: Mapping[str, float]


@dataclass
class FlightMetrics:
    """Accumulates a run's samples; :meth:`summary` gives the metrics.json flight fields."""

    uav_names: tuple[str, ...]
    follower_roles: tuple[str, ...]
    sample_period_s: float
    segments: tuple[SegmentInfo, ...]
    samples: list[MetricsSample] = field(default_factory=list)
    contacts: list[ContactEvent] = field(default_factory=list)
    frame_follower_px: list[tuple[float, int, int]] = field(default_factory=list)
    """(time, segment index, follower pixels) of each video frame's segmentation render."""
    video_frame_period_s: float | None = None

    def add(self, sample: MetricsSample) -> None:
        self.samples.append(sample)

    def add_contacts(self, events: Sequence[ContactEvent]) -> None:
        self.contacts.extend(events)

    def add_frame(self, time_s: float, segment: int, follower_px: int) -> None:
        self.frame_follower_px.append((float(time_s), int(segment), int(follower_px)))

    # -- reductions --------------------------------------------------------------------------
    def intrusion_samples(self) -> np.ndarray:
        """Per sample: True when any follower's geoms touch the camera view."""
        return np.array(
            [min(s.frustum_m.values(), default=math.inf) <= 0.0 for s in self.samples], dtype=bool
        )

    def summary(self) -> FlightSummary:
        """The flight fields of metrics.json (docs/outputs.md), rounded."""
        s = self.samples
        clearance = (
            np.array([x.clearance_m for x in s]) if s else np.zeros((0, len(self.uav_names)))
        )
        frustum_time = intrusion_time_s(self.intrusion_samples(), self.sample_period_s)
        video_time = None
        if self.video_frame_period_s is not None:
            frames_in = np.array([px > 0 for _, _, px in self.frame_follower_px], dtype=bool)
            video_time = intrusion_time_s(frames_in, self.video_frame_period_s)
        fc_error = np.array([x.fc_error_m for x in s]) if s else np.zeros((0, len(self.uav_names)))
        # A UAV held or lost has no setpoint (NaN): what is not flying is left out.
        fc_error = fc_error[np.isfinite(fc_error)]
        return FlightSummary(
            collisions=len(self.contacts),
            collision_events=tuple(
                replace(e, time_s=round(e.time_s, 4), distance_m=round(e.distance_m, 5))
                for e in self.contacts[:20]
            ),
            min_clearance_m=_finite_or_none(clearance.min()) if clearance.size else None,
            min_clearance_by_uav_m={
                name: _finite_or_none(clearance[:, i].min()) if clearance.size else None
                for i, name in enumerate(self.uav_names)
            },
            min_separation_m=_finite_or_none(min((x.separation_m for x in s), default=math.nan)),
            fov_intrusion_s=round(max(frustum_time, video_time or 0.0), 6),
            fov_intrusion_frustum_s=round(frustum_time, 6),
            fov_intrusion_video_s=None if video_time is None else round(video_time, 6),
            min_frustum_distance_m={
                role: _finite_or_none(min((x.frustum_m[role] for x in s), default=math.nan))
                for role in self.follower_roles
            },
            tracking_rmse_m=_finite_or_none(
                tracking_rmse_m(
                    np.array([x.leader_m for x in s]), np.array([x.expert_m for x in s])
                )
                if s
                else math.nan
            ),
            heading_rmse_deg=_finite_or_none(
                heading_rmse_deg(
                    np.array([x.camera_yaw_rad for x in s]),
                    np.array([x.desired_yaw_rad for x in s]),
                )
                if s
                else math.nan
            ),
            fc_tracking_error_m=TrackingError(
                rmse=_finite_or_none(rmse(fc_error)) if fc_error.size else None,
                p95=_finite_or_none(np.percentile(fc_error, 95)) if fc_error.size else None,
                max=_finite_or_none(fc_error.max()) if fc_error.size else None,
            ),
            lighting=self.lighting(),
        )

    def lighting(self) -> tuple[SegmentGeometry, ...]:
        """One entry per path segment: medians over its samples (see docs/outputs.md)."""
        entries = []
        for index, seg in enumerate(self.segments):
            inside = [x for x in self.samples if x.segment == index]
            angle_error, distance, lux = {}, {}, {}
            for role in self.follower_roles:
                if not inside:
                    angle_error[role] = distance[role] = lux[role] = None
                    continue
                achieved = np.array([x.light_angle_rad[role] for x in inside])
                error = np.degrees(np.abs(wrap_rad(achieved - seg.requested_angle_rad[role])))
                angle_error[role] = _finite_or_none(np.median(error), 3)
                distance[role] = _finite_or_none(
                    np.median([x.light_distance_m[role] for x in inside]), 3
                )
                lux[role] = _finite_or_none(np.median([x.illuminance_lux[role] for x in inside]), 2)
            frames = [px for _, k, px in self.frame_follower_px if k == index]
            entries.append(
                SegmentGeometry(
                    ooi=seg.ooi,
                    technique=seg.technique,
                    t_start_s=seg.t_start_s,
                    t_end_s=seg.t_end_s,
                    light_angle_error_deg=angle_error,
                    light_distance_m=distance,
                    illuminance_lux=lux,
                    followers_in_frame_px=max(frames) if frames else None,
                )
            )
        return tuple(entries)


# ----------------------------------------------------------------------------- the summary


@dataclass(frozen=True)
class TrackingError:
    """Distance of the UAVs to their position setpoints over all samples (RMS, 95th percentile,
    largest), m; None without samples."""

    rmse: float | None
    p95: float | None
    max: float | None


@dataclass(frozen=True)
class SegmentGeometry:
    """The flown lighting geometry of one path segment: per follower role, the median over the
    segment's samples of the light-angle error (deg), the light's distance to the OoI target (m)
    and the illuminance there (lux), None without samples; the most follower pixels in one of
    the segment's video frames (None without video)."""

    ooi: str
    technique: str
    t_start_s: float
    t_end_s: float
    light_angle_error_deg: Mapping[str, float | None]
    light_distance_m: Mapping[str, float | None]
    illuminance_lux: Mapping[str, float | None]
    followers_in_frame_px: int | None


@dataclass(frozen=True)
class FlightSummary:
    """The flight fields of metrics.json (docs/outputs.md), rounded as written; None where
    undefined (no samples, non-finite).

    ``collisions`` counts every contact, ``collision_events`` holds the first 20 (time to
    0.1 ms, distance to 10 µm). Clearances and separations are between collision geoms, m;
    ``fov_intrusion_s`` is the larger of the frustum test's and the video's intrusion time, s.
    """

    collisions: int
    collision_events: tuple[ContactEvent, ...]
    min_clearance_m: float | None
    min_clearance_by_uav_m: Mapping[str, float | None]
    min_separation_m: float | None
    fov_intrusion_s: float
    fov_intrusion_frustum_s: float
    fov_intrusion_video_s: float | None
    min_frustum_distance_m: Mapping[str, float | None]
    tracking_rmse_m: float | None
    heading_rmse_deg: float | None
    fc_tracking_error_m: TrackingError
    lighting: tuple[SegmentGeometry, ...]
