"""The lighting gate: was each light where its technique needs it while the camera filmed?

Computed from the flight alone (no render): the camera's and each light's positions over time,
each light's aim and intensity where known, the OoI target and normal of every segment, the
formation's requested role angles and illuminances, and the obstacle map for the line of sight.
The result, one :class:`~.gate_types.SegmentHeld` per path segment, is ``lighting_held`` in
metrics.json (``SegmentHeld.to_json()``), one line per segment of ``lightcrew run``
(``SegmentHeld.line()``) and the light verdict of ``lightcrew check``
(:func:`.gate_mission.unexplained_losses`).

This module is the pure gate (:func:`lighting_gate`). Its types live in :mod:`.gate_types`,
the per-sample measures (angles, photometry, line of sight) in :mod:`.gate_measures`, the
gate of a mission and the in-run recorder in :mod:`.gate_mission`, the gate of a finished run
folder in :mod:`.gate_folder`.

Definitions (docs/outputs.md, "Lighting gate"):

* **Filming window** of a segment ``[t_start, t_end)`` (:func:`.gate_types.filming_window`):
  ``[t_start + settle, t_end)`` with ``settle = min(settle_s, 0.5 · (t_end − t_start))``
  (``settle_s`` = 10 s by default: the formation flies to the new geometry first). It always
  covers at least half of the segment and contains the segment's scoring instant
  (``lighting_frames.scoring_times`` settles ``min(10 s, 0.4 · duration)``). The last segment
  ends at the end of the final hold (:func:`.gate_mission.gate_segments` extends it by
  ``hold_s``: the camera keeps filming its OoI).
* **Signed role angle** χ of a light: the horizontal angle at the OoI target ``o`` from the
  direction to the camera ``c`` to the direction to the light ``p``, counter-clockwise about the
  world up (+z) axis, ``χ = atan2(((c − o) × (p − o))·ẑ, (c − o)·(p − o))`` on the horizontal
  components; χ > 0 is the camera's right (``lightcrew.controllers.formation``: key −45°,
  fill +45°, side ±90°, back 180°). The **angle error** is ``wrap(χ − χ_requested)`` in
  (−180°, 180°]: positive means the light has moved counter-clockwise about the target, seen
  from above; for a light on the camera's side of the target (key, fill, side) that is towards
  the camera's right, for a back light (beyond the target) towards the camera's left.
* A light **lights** its role at a sample when all four hold: ``|angle error| ≤
  angle_tolerance_deg`` (15°); its distance to the target lies in the segment's
  ``[light_distance_min_m, light_distance_max_m]`` widened by ``distance_tolerance`` (25 %),
  measured as the formation places it (from the target raised by ``light_height_offset_m`` for
  key, fill and side lights: the plain lamp-to-target distance when it is 0); the straight
  segment from the lamp to the target enters no obstacle of the map (:func:`rays_blocked`); and
  the modelled illuminance ``E = I · cosⁿφ · max(cos θ, 0) / d²`` (the renderer's and the
  formation's inverse-square spot model, :mod:`lightcrew.photometry`) is at least
  ``min_lux_share`` (½) of the role's planned illuminance (key, side, back: ``target_lux``; fill:
  ``target_lux / key_fill_ratio``). ``I`` is the mission's ``intensity_cd`` with dimming off;
  with dimming, what the dimmer sets when it meters at the target (:func:`modelled_intensities_cd`:
  each light its planned lux, all dimmed by one factor when one would need more than
  ``intensity_cd``); the intensities recorded in flight with ``GateParams.recorded_intensity``.
* ``lit_fraction``: share of the window's samples in which some light flying the role lights
  it (per-sample roles: a follower may take over a lost teammate's key; a follower out of the
  formation flies none). ``shot_lost``: any role below ``min_lit_fraction`` (0.8), or a segment
  with no sample in its window (the run ended before it).

World frame ENU, metres, seconds; angles in radians in code, degrees in the JSON fields named
``_deg``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lightcrew.controllers.light_dome import scheduled_positions
from lightcrew.controllers.obstacle_map import ObstacleMap
from lightcrew.evaluation.gate_measures import (
    modelled_intensities_cd,
    rays_blocked,
    signed_role_angle_rad,
    spot_gains_lux_per_cd,
    wrap_rad,
)
from lightcrew.evaluation.gate_types import (
    FaultSpan,
    FlightSeries,
    GateParams,
    GateSegment,
    RoleHeld,
    RoleRequest,
    SegmentHeld,
    SpotPhotometry,
)
from lightcrew.mission.loader import LEADER


def lighting_gate(
    segments: Sequence[GateSegment],
    flight: FlightSeries,
    obstacle_map: ObstacleMap,
    photometry: SpotPhotometry,
    params: GateParams | None = None,
    faults: Sequence[FaultSpan] = (),
) -> tuple[SegmentHeld, ...]:
    """The gate per segment (module doc). Pure: same inputs, same result.

    ``faults``: injected faults that may explain a loss. A failing role's loss is explained by a
    fault active (from ``t_start_s`` to ``t_end_s + fault_recovery_s``) at one of its unlit
    window samples, on the leader, on every UAV (``uav`` None), or on a light involved with the
    role: the light whose own role it is, a light that flew it in the window, or a light whose
    role the role's own light flew instead (a role change). The reason then names the fault;
    ``shot_lost`` stays true. The caller passes only the faults that may excuse a shot (e.g. not
    ``localisation_noise``: :func:`.gate_mission.fault_spans` leaves it out).
    """
    params = params or GateParams()
    return tuple(
        _gate_segment(s, flight, obstacle_map, photometry, params, faults) for s in segments
    )


def _gate_segment(
    segment: GateSegment,
    flight: FlightSeries,
    obstacle_map: ObstacleMap,
    photometry: SpotPhotometry,
    params: GateParams,
    faults: Sequence[FaultSpan],
) -> SegmentHeld:
    start, end = segment.window(params.settle_s if segment.settle_s is None else segment.settle_s)
    time = flight.time_s
    last = math.isclose(end, float(time[-1]), abs_tol=1e-9) if len(time) else False
    inside = (time >= start - 1e-9) & ((time < end - 1e-9) | last & (time <= end + 1e-9))
    rows = np.flatnonzero(inside)
    W, L = rows.size, len(flight.lights)
    period = float(flight.sample_period_s)
    if W == 0:
        roles = {r.role: RoleHeld(r.role, None, None, None, None, 0.0) for r in segment.roles}
        reason = f"not flown: no sample in the filming window [{start:g}, {end:g}) s"
        return SegmentHeld(
            segment.index,
            segment.ooi,
            segment.technique,
            dict(roles),
            True,
            reason,
            (start, end),
            0,
        )
    target = segment.target_m
    camera = flight.camera_m[rows]
    role_of = flight.roles[rows]  # (W, L)
    requests = {r.role: r for r in segment.roles}
    # Per light and sample: geometry, line of sight, illuminance.
    position = np.stack([x.position_m[rows] for x in flight.lights], axis=1)  # (W, L, 3)
    finite = np.all(np.isfinite(position), axis=-1)
    position = np.where(finite[..., None], position, target + 1e3)
    chi = signed_role_angle_rad(camera[:, None, :], target, position)  # (W, L)
    ignored, near_only = _own_ooi_masks(obstacle_map, segment, params.target_geom_tolerance_m)
    blocked, blocker = rays_blocked(
        obstacle_map,
        position.reshape(-1, 3),
        target,
        ignored,
        near_only,
        params.ooi_ignore_radius_m,
        params.target_margin_m,
    )
    blocked, blocker = blocked.reshape(W, L), blocker.reshape(W, L)
    gains = np.stack(
        [
            spot_gains_lux_per_cd(
                position[:, j],
                None if x.direction is None else x.direction[rows],
                target,
                segment.normal,
                photometry,
            )
            for j, x in enumerate(flight.lights)
        ],
        axis=1,
    )
    planned = np.zeros((W, L))  # the lux each light's role asks for (0: flies none here)
    for request in segment.roles:
        planned[role_of == request.role] = request.planned_lux
    active = (planned > 0) & finite
    intensity = modelled_intensities_cd(planned, gains, active, photometry, params.hold_ratio)
    for j, x in enumerate(flight.lights):
        if params.recorded_intensity and x.intensity_cd is not None:  # where finite
            known = np.isfinite(x.intensity_cd[rows])
            intensity[known, j] = x.intensity_cd[rows][known]
    lux = intensity * gains
    low = segment.light_distance_min_m * (1.0 - params.distance_tolerance)
    high = segment.light_distance_max_m * (1.0 + params.distance_tolerance)
    tolerance = math.radians(params.angle_tolerance_deg)

    held: dict[str, RoleHeld] = {}
    failing_roles: list[tuple[str, RoleHeld, np.ndarray, set[str]]] = []
    for request in segment.roles:
        flies = (role_of == request.role) & finite  # (W, L)
        origin = target + np.array([0.0, 0.0, request.height_offset_m])
        distance = np.linalg.norm(position - origin, axis=-1)  # as the formation measures it
        error = wrap_rad(chi - request.angle_rad)
        in_bounds = (distance >= low) & (distance <= high)
        if request.places:  # a light schedule: the place due at each time (RoleRequest)
            due = scheduled_positions(request.places, time[rows]) - target  # (W, 3)
            here = position - target
            distance = np.linalg.norm(here, axis=-1)
            wanted = np.linalg.norm(due, axis=-1)[:, None]
            cos = np.einsum("wlc,wc->wl", here, due) / np.maximum(distance * wanted, 1e-12)
            error = np.arccos(np.clip(cos, -1.0, 1.0))
            in_bounds = np.abs(distance - wanted) <= params.distance_tolerance * wanted
        ok = {
            "angle": np.abs(error) <= tolerance,
            "distance": in_bounds,
            "clear": ~blocked,
            "illuminance": lux >= params.min_lux_share * request.planned_lux,
        }
        lit_each = flies & ok["angle"] & ok["distance"] & ok["clear"] & ok["illuminance"]
        # The light standing for the role at each sample: a lit one, else the first that flies it.
        chosen = np.where(lit_each.any(1), lit_each.argmax(1), flies.argmax(1))
        flown = flies.any(1)
        pick = np.arange(W)
        lit = lit_each.any(1)
        sample_error = np.degrees(error[pick, chosen])[flown]
        failing = {"flown": float(np.mean(~flown))}
        for name, values in ok.items():
            failing[name] = float(np.mean(flown & ~values[pick, chosen]))
        blocked_here = flown & blocked[pick, chosen]
        hits = blocker[pick, chosen][blocked_here]
        blocker_name = None
        if hits.size:
            counts = {}
            for index in hits:
                body = obstacle_map.obstacles[int(index)].body
                counts[body] = counts.get(body, 0) + 1
            blocker_name = max(counts, key=counts.get)
        detail = {}
        chosen_lux = lux[pick, chosen]
        for values, key, figure in (
            (ok["angle"], "angle_error_deg", np.degrees(error[pick, chosen])),
            (ok["distance"], "distance_m", distance[pick, chosen]),
            (ok["illuminance"], "lux", chosen_lux),
            (ok["illuminance"], "lux_at_max", photometry.max_cd * gains[pick, chosen]),
        ):
            bad = flown & ~values[pick, chosen]
            if bad.any():
                detail[key] = float(np.median(figure[bad]))
        role_held = RoleHeld(
            role=request.role,
            lit_fraction=float(np.mean(lit)),
            angle_error_median_deg=_median(sample_error),
            angle_error_p90_deg=_percentile(np.abs(sample_error), 90),
            distance_median_m=_median(distance[pick, chosen][flown]),
            blocked_s=float(np.count_nonzero(blocked_here)) * period,
            samples=W,
            failing=dict(failing),
            blocker=blocker_name,
            flown_by=tuple(flight.lights[j].name for j in range(L) if flies[:, j].any()),
            illuminance_median_lux=_median(chosen_lux[flown]),
            failing_detail=dict(detail),
        )
        held[request.role] = role_held
        if role_held.lit_fraction < params.min_lit_fraction:
            involved = _involved_lights(request.role, flight, rows)
            failing_roles.append((request.role, role_held, time[rows][~lit], involved))
    reasons, labels, explained_all = [], [], bool(failing_roles)
    for role, role_held, unlit_times, involved in failing_roles:
        text = _role_reason(role_held, requests[role], segment, params)
        explaining = _explaining_faults(faults, unlit_times, involved, params.fault_recovery_s)
        if explaining:
            text += ", explained by fault " + ", ".join(f.label for f in explaining)
            labels += [f.label for f in explaining if f.label not in labels]
        else:
            explained_all = False
        reasons.append(text)
    lost = bool(failing_roles)
    return SegmentHeld(
        segment=segment.index,
        ooi=segment.ooi,
        technique=segment.technique,
        roles=dict(held),
        shot_lost=lost,
        shot_lost_reason="; ".join(reasons) if lost else None,
        window_s=(start, end),
        samples=W,
        explained_by=tuple(labels),
        explained=lost and explained_all,
    )


def _own_ooi_masks(
    obstacle_map: ObstacleMap, segment: GateSegment, tolerance_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(ignored everywhere, ignored near the target), (n,) bool: the OoI's geoms that hold the
    target (within ``tolerance_m`` of it) and the OoI's other geoms."""
    n = len(obstacle_map)
    own = np.array([o.body == segment.ooi_body for o in obstacle_map.obstacles], dtype=bool)
    if n == 0:
        return own, own
    at_target = obstacle_map.distances(segment.target_m[None])[0] <= tolerance_m
    return own & at_target, own & ~at_target


def _involved_lights(role: str, flight: FlightSeries, rows: np.ndarray) -> set[str]:
    """Lights whose faults may explain ``role``'s loss (see :func:`lighting_gate`)."""
    names = [x.name for x in flight.lights]
    roles = flight.roles[rows]
    involved = {role} if role in names else set()
    for j, name in enumerate(names):
        flown = {r for r in roles[:, j] if r is not None}
        if role in flown:
            involved.add(name)
        if name == role:  # the role's own light flew others' roles instead
            involved |= {r for r in flown if r in names}
    return involved


def _explaining_faults(
    faults: Sequence[FaultSpan], unlit_times: np.ndarray, involved: set[str], recovery_s: float
) -> list[FaultSpan]:
    out = []
    for fault in faults:
        if fault.uav not in (None, LEADER) and fault.uav not in involved:
            continue
        until = fault.t_end_s + recovery_s
        if np.any((unlit_times >= fault.t_start_s - 1e-9) & (unlit_times <= until)):
            out.append(fault)
    return out


def _role_reason(
    held: RoleHeld, request: RoleRequest, segment: GateSegment, params: GateParams
) -> str:
    """E.g. ``key: lit 42 % < 80 % (blocked 12.5 s, behind obstacle_pier_nw; ...)``."""
    lit = held.lit_fraction or 0.0
    head = f"{held.role}: lit {100 * lit:.0f} % < {100 * params.min_lit_fraction:.0f} %"
    detail = held.failing_detail
    parts: list[tuple[float, str]] = []
    share = held.failing
    if share.get("flown", 0) > 0:
        parts.append((share["flown"], f"no light flies it in {100 * share['flown']:.0f} %"))
    if share.get("clear", 0) > 0:
        behind = f", behind {held.blocker}" if held.blocker else ""
        parts.append((share["clear"], f"blocked {held.blocked_s:.1f} s{behind}"))
    if share.get("distance", 0) > 0:
        parts.append(
            (
                share["distance"],
                f"{detail.get('distance_m', math.nan):.1f} m from the target, outside "
                f"[{segment.light_distance_min_m:g}, {segment.light_distance_max_m:g}] m "
                f"± {100 * params.distance_tolerance:.0f} % in {100 * share['distance']:.0f} %",
            )
        )
    if share.get("angle", 0) > 0:
        parts.append(
            (
                share["angle"],
                f"angle {detail.get('angle_error_deg', math.nan):+.0f}° off "
                f"(> ±{params.angle_tolerance_deg:g}°) in {100 * share['angle']:.0f} %",
            )
        )
    if share.get("illuminance", 0) > 0:
        need = params.min_lux_share * request.planned_lux
        dimmed = ""
        if detail.get("lux_at_max", 0.0) >= need > detail.get("lux", 0.0):
            dimmed = f", dimmed with the other lights: {detail['lux_at_max']:.0f} lux at full power"
        parts.append(
            (
                share["illuminance"],
                f"{detail.get('lux', math.nan):.0f} lux < {need:.0f} lux{dimmed} "
                f"in {100 * share['illuminance']:.0f} %",
            )
        )
    parts.sort(key=lambda p: -p[0])
    return head + (" (" + "; ".join(text for _, text in parts) + ")" if parts else "")


def _median(values: np.ndarray) -> float | None:
    return float(np.median(values)) if np.size(values) else None


def _percentile(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if np.size(values) else None


__all__ = [
    "lighting_gate",
]
