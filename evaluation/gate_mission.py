"""The lighting gate of a mission (:mod:`.lighting_gate`): its segments, optics, thresholds and
faults as the gate reads them, the gate of a flight of the mission, the verdict ``lightcrew
check`` fails on (:func:`unexplained_losses`), and the recorder that collects the gate's samples
in a run (:class:`GateRecorder`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from lightcrew.controllers.formation import role_angle_rad, role_illuminance_lux
from lightcrew.controllers.light_dome import scheduled_index
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation.gate_types import (
    FaultSpan,
    FlightSeries,
    GateParams,
    GateSegment,
    LightTrack,
    RoleRequest,
    SegmentHeld,
    SpotPhotometry,
    reason_explained,
)
from lightcrew.evaluation.lighting_gate import lighting_gate
from lightcrew.mission.loader import Mission
from lightcrew.mission.types import Fault
from lightcrew.sim.scene import SceneInfo

NOT_EXPLAINING_KINDS = frozenset({"localisation_noise"})
"""Fault kinds that never explain a lost shot: the operating condition, not an incident."""


# ----------------------------------------------------------------------------- from a mission


def gate_params(mission: Mission, **overrides: float) -> GateParams:
    """The gate's parameters for ``mission``: the mission's ``angle_tolerance_deg`` and
    ``min_lit_fraction`` where it has them (read by name from the mission, its formation or a
    ``mission.gate`` section, whichever the loader gives them), the defaults otherwise; keyword
    ``overrides`` win."""
    values: dict[str, float] = {}
    for name in ("angle_tolerance_deg", "min_lit_fraction"):
        for holder in (mission, mission.formation, getattr(mission, "gate", None)):
            if getattr(holder, name, None) is not None:
                values[name] = float(getattr(holder, name))
    values.update(overrides)
    return GateParams(**values)


def gate_segments(mission: Mission, scene: SceneInfo) -> tuple[GateSegment, ...]:
    """The mission's segments as the gate reads them: OoI target and normal from the scene, each
    role of ``formation.followers`` with its angle and planned illuminance; the last segment
    extended through ``hold_s``."""
    formation = mission.formation
    out = []
    count = len(mission.segments)
    for index, s in enumerate(mission.segments):
        ooi = scene.ooi(s.ooi)
        scheduled = scheduled_index(s.technique, formation.followers) if s.light_places else None
        roles = tuple(
            RoleRequest(
                role,
                role_angle_rad(role, s.technique, formation.geometry),
                role_illuminance_lux(role, s.target_lux, s.key_fill_ratio),
                0.0 if role == "back" else formation.geometry.light_height_offset_m,
                s.light_places if j == scheduled else (),
            )
            for j, role in enumerate(formation.followers)
        )
        end = s.t_end_s + (mission.hold_s if index == count - 1 else 0.0)
        out.append(
            GateSegment(
                index,
                s.t_start_s,
                end,
                ooi.name,
                ooi.body,
                s.technique,
                ooi.target_m,
                ooi.normal,
                s.light_distance_min_m,
                s.light_distance_max_m,
                roles,
                s.settle_s,
            )
        )
    return tuple(out)


def spot_photometry(mission: Mission) -> SpotPhotometry:
    """The mission's spotlight optics and dimming."""
    f = mission.formation
    return SpotPhotometry(
        float(f.intensity_cd), math.radians(f.cutoff_deg), float(f.exponent), bool(f.dimming)
    )


def fault_spans(
    faults: Iterable[Fault | Mapping[str, Any]], excluded: Iterable[str] = NOT_EXPLAINING_KINDS
) -> tuple[FaultSpan, ...]:
    """Fault spans from mission faults (:class:`~lightcrew.mission.types.Fault`) or metrics.json
    ``faults.listed`` entries: ``duration_s`` where the kind has one (inf: for good), else for
    good (``land``, ``drop_out``, ``motor_loss``, ``map_perturbation``, ``localisation_noise``);
    kinds in ``excluded`` left out."""
    excluded = set(excluded)
    out = []
    for fault in faults:
        if isinstance(fault, Mapping):
            kind, uav, t_s = fault["kind"], fault.get("uav"), float(fault["t_s"])
            params = fault.get("params") or {}
        else:
            kind, uav, t_s, params = fault.kind, fault.uav, float(fault.t_s), fault.params
        if kind in excluded:
            continue
        duration = params.get("duration_s", math.inf)
        duration = math.inf if duration is None else float(duration)  # "inf" reads as inf too
        out.append(FaultSpan(kind, uav, t_s, t_s + duration))
    return tuple(out)


def lighting_gate_for_mission(
    mission: Mission,
    scene: SceneInfo,
    flight: FlightSeries,
    obstacle_map: ObstacleMap,
    faults: Iterable[Fault | Mapping[str, Any]] | None = None,
    params: GateParams | None = None,
) -> tuple[SegmentHeld, ...]:
    """:func:`lighting_gate` with the segments, optics and parameters of ``mission``; ``faults``
    default to the mission's (pass the run's list when ``--fault`` added some)."""
    return lighting_gate(
        gate_segments(mission, scene),
        flight,
        obstacle_map,
        spot_photometry(mission),
        params or gate_params(mission),
        fault_spans(mission.faults if faults is None else faults),
    )


def unexplained_losses(entries: Iterable[SegmentHeld | Mapping[str, Any]]) -> list[str]:
    """Reasons of the lost shots no injected fault explains (``lightcrew check`` fails on any).
    Takes :class:`SegmentHeld` or its JSON (a JSON entry's loss counts as explained when its
    reason says ``explained by fault`` for every failing role)."""
    out = []
    for entry in entries:
        if isinstance(entry, SegmentHeld):
            lost, explained, reason = entry.shot_lost, entry.explained, entry.shot_lost_reason
        else:
            lost, reason = bool(entry.get("shot_lost")), entry.get("shot_lost_reason")
            explained = reason_explained(reason)
        if lost and not explained:
            label = entry.segment if isinstance(entry, SegmentHeld) else entry.get("segment")
            ooi = entry.ooi if isinstance(entry, SegmentHeld) else entry.get("ooi")
            out.append(f"segment {label} {ooi}: {reason}")
    return out


# ----------------------------------------------------------------------------- in a run


class GateRecorder:
    """Collects the gate's samples in a run (at the metrics rate): call :meth:`add` with the
    camera position (``data.cam_xpos``), each light's ``data.light_xpos``, ``light_xdir``, its
    intensity (``candela_from_diffuse(model.light_diffuse[id][0])``) and the role it flies now
    (None when out of the formation); :meth:`series` gives the :class:`FlightSeries`."""

    def __init__(self, light_names: Sequence[str]) -> None:
        self.light_names = tuple(light_names)
        self._time: list[float] = []
        self._camera: list[np.ndarray] = []
        self._position: list[np.ndarray] = []
        self._direction: list[np.ndarray] = []
        self._intensity: list[np.ndarray] = []
        self._roles: list[tuple[str | None, ...]] = []

    def add(
        self,
        t_s: float,
        camera_m: np.ndarray,
        light_m: np.ndarray,
        light_dir: np.ndarray,
        intensity_cd: Sequence[float] | None,
        roles: Sequence[str | None] | None = None,
    ) -> None:
        L = len(self.light_names)
        self._time.append(float(t_s))
        self._camera.append(np.array(camera_m, dtype=float).reshape(3))
        self._position.append(np.array(light_m, dtype=float).reshape(L, 3))
        self._direction.append(np.array(light_dir, dtype=float).reshape(L, 3))
        self._intensity.append(
            np.full(L, np.nan) if intensity_cd is None else np.array(intensity_cd, float).reshape(L)
        )  # NaN: not known, modelled
        self._roles.append(tuple(self.light_names if roles is None else roles))

    def series(self, sample_period_s: float | None = None) -> FlightSeries:
        T, L = len(self._time), len(self.light_names)
        positions = np.array(self._position).reshape(T, L, 3)
        directions = np.array(self._direction).reshape(T, L, 3)
        intensity = np.array(self._intensity).reshape(T, L)
        roles = np.empty((T, L), dtype=object)
        for t, row in enumerate(self._roles):
            roles[t, :] = row
        lights = tuple(
            LightTrack(
                name,
                positions[:, j],
                directions[:, j],
                None if np.isnan(intensity[:, j]).all() else intensity[:, j],
            )
            for j, name in enumerate(self.light_names)
        )
        camera = np.array(self._camera).reshape(T, 3)
        return FlightSeries(np.array(self._time), camera, lights, roles, sample_period_s)


__all__ = [
    "NOT_EXPLAINING_KINDS",
    "GateRecorder",
    "fault_spans",
    "gate_params",
    "gate_segments",
    "lighting_gate_for_mission",
    "spot_photometry",
    "unexplained_losses",
]
