"""The page of one run, read from its folder only (docs/outputs.md: ``metrics.json``,
``trajectories/``, ``plots/*.png``, ``lighting/segment_<k>_<ooi>.png``, ``preview.mp4``,
``overview.mp4``), so it also works on folders written before the report existed.

:func:`run_context` turns the folder into the template's context: the verdict sentence, one
:class:`SegmentRow` per path segment, the video timeline, the events, the mission's parameters
and the versions. The frame of each scored segment is cut out of its contact sheet (the sheet's
first panel) into ``report_files/frame_<k>.png``.

One piece (over 400 lines): the run page's sections read the same run folder and share its
formatting helpers; the templates hold the markup.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lightcrew.evaluation.report_common import (
    FAILED_MARK,
    MISSING,
    REPORT_FILES,
    build_machine,
    flat_items,
    fmt,
    fmt_pct,
    number,
)

ROUTINE_START_S = 1.0
"""``fc_armed`` and ``fc_mode`` events up to this time are the start-up routine (arming, hold,
offboard requested): collapsed under one line on the page."""

UNSAFE_EXITS = ("collision", "nan", "fly_away")
DETECTIONS = frozenset(
    ("lost_plan_timeout", "lost_off_plan", "solver_fail", "solver_timeout", "fc_failsafe")
)
REACTIONS = frozenset(
    (
        "mpc_halted",
        "mpc_resumed",
        "offboard_resumed",
        "rejoined",
        "role_change",
        "solver_restored",
        "brake",
        "mpc_recovered",
        "map_changed",
        "emergency_land",
    )
)
MODE_CHANGES = frozenset(("fc_mode", "fc_armed", "fc_landed", "fc_disarmed", "touchdown"))
CATEGORY_MARK = {
    "fault": "F",
    "detection": "D",
    "reaction": "R",
    "mode": "M",
    "collision": "C",
    "other": "E",
}
CATEGORY_LABEL = {
    "fault": "fault",
    "detection": "detection",
    "reaction": "reaction",
    "mode": "mode change",
    "collision": "collision",
    "other": "event",
}
FLIGHT_TIME_FILES = ("environment.json", "versions.json")
"""Files a run may carry with the versions and machine it was flown on (shown when present)."""

TIMELINE_WIDTH = 1000.0
TIMELINE_LEFT = 16.0
TIMELINE_RIGHT = 24.0
EVENT_TOP = 68.0
EVENT_LANE_H = 13.0
EVENT_LANES = 4
EVENT_GAP = 11.0


def event_category(kind: str) -> str:
    if kind.startswith("fault_"):
        return "fault"
    if kind in DETECTIONS:
        return "detection"
    if kind in REACTIONS:
        return "reaction"
    if kind in MODE_CHANGES:
        return "mode"
    return "other"


def is_routine(event: Mapping[str, Any]) -> bool:
    t = number(event.get("t"))
    return str(event.get("kind")) in ("fc_armed", "fc_mode") and (t is None or t <= ROUTINE_START_S)


@dataclass
class RoleRow:
    """One follower role in one segment: the flight's medians and, when computed, the gate's."""

    role: str
    angle_error_deg: float | None = None
    distance_m: float | None = None
    illuminance_lux: float | None = None
    render_angle_error_deg: float | None = None
    lit_fraction: float | None = None
    held_angle_median_deg: float | None = None
    held_angle_p90_deg: float | None = None
    held_distance_median_m: float | None = None
    blocked_s: float | None = None


@dataclass
class SegmentRow:
    """One path segment as the page shows it (``status``: ``lit``, ``lost``, ``unscored``,
    ``not_flown``)."""

    index: int
    ooi: str
    technique: str
    t_start_s: float | None
    t_end_s: float | None
    status: str
    status_text: str
    reasons: list[str] = field(default_factory=list)
    roles: list[RoleRow] = field(default_factory=list)
    held_computed: bool = False
    scored: bool = False
    times_s: list[float] = field(default_factory=list)
    quality: float | None = None
    illuminance_mean_lux: float | None = None
    target_lux: float | None = None
    key_fill_ratio: float | None = None
    key_fill_ratio_requested: float | None = None
    exposure_mean: float | None = None
    clipped_pct: float | None = None
    crushed_pct: float | None = None
    drone_in_frame_px: float | None = None
    followers_in_frame_px: float | None = None
    ooi_in_frame_px: float | None = None
    dose_lux_h: float | None = None
    dose_limit_lux_h: float | None = None
    grazing_angle_deg: float | None = None
    relief_recall: float | None = None
    relief_precision: float | None = None
    sheet: str | None = None
    frame: str | None = None

    @property
    def failed(self) -> bool:
        return self.status == "lost"

    @property
    def dose_over_limit(self) -> bool:
        return (
            self.dose_lux_h is not None
            and self.dose_limit_lux_h is not None
            and self.dose_lux_h > self.dose_limit_lux_h
        )

    @property
    def lux_share(self) -> float | None:
        if self.illuminance_mean_lux is None or not self.target_lux:
            return None
        return self.illuminance_mean_lux / self.target_lux


def read_metrics(run_dir: Path) -> dict[str, Any]:
    """The run's metrics.json (a ``ValueError`` naming the file when missing or unreadable)."""
    path = run_dir / "metrics.json"
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as error:
        raise ValueError(f"{path}: no metrics.json: not a run folder") from error
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable: {error}") from error
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a JSON object")
    return document


def _mapping(value: Any) -> Mapping[str, Any]:
    return value if isinstance(value, Mapping) else {}


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _sheet_for(run_dir: Path, index: int) -> Path | None:
    matches = sorted((run_dir / "lighting").glob(f"segment_{index:02d}_*.png"))
    return matches[0] if matches else None


def _run_of(mask: np.ndarray) -> tuple[int, int] | None:
    """First and last index of the longest run of True in a 1-D mask."""
    best: tuple[int, int] | None = None
    start = None
    for i, flag in enumerate([*mask.tolist(), False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if best is None or i - start > best[1] - best[0] + 1:
                best = (start, i - 1)
            start = None
    return best


def crop_frame(sheet: Path, out: Path) -> Path | None:
    """Cut the first panel (the camera's frame) out of a contact sheet into ``out``.

    The panel is found as the widest block of columns in the sheet's left quarter that are
    mostly non-white (an image with its axes frame); None when nothing frame-like is found.
    """
    from PIL import Image

    try:
        with Image.open(sheet) as image:
            pixels = np.asarray(image.convert("RGB"))
    except (OSError, ValueError):
        return None
    width = pixels.shape[1]
    left = pixels[:, : max(width // 4, 1)]
    ink = (left < 245).any(axis=2)
    columns = _run_of(ink.mean(axis=0) > 0.35)
    if columns is None:
        return None
    x0, x1 = columns
    rows = _run_of(ink[:, x0 : x1 + 1].mean(axis=1) > 0.9)
    if rows is None:
        return None
    y0, y1 = rows
    # Inside the axes' 1-px frame.
    x0, x1, y0, y1 = x0 + 1, x1 - 1, y0 + 1, y1 - 1
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if w < 16 or h < 16 or not 0.8 <= w / h <= 2.5:
        return None
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(pixels[y0 : y1 + 1, x0 : x1 + 1])).save(out)
    return out


def _roles(entry: Mapping[str, Any], held: Mapping[str, Any] | None) -> list[RoleRow]:
    names: list[str] = []
    for key in ("light_angle_error_deg", "light_distance_m", "illuminance_lux"):
        names += [str(n) for n in _mapping(entry.get(key)) if str(n) not in names]
    held_roles = _mapping(_mapping(held).get("roles"))
    names += [str(n) for n in held_roles if str(n) not in names]
    render_errors = {
        str(a.get("role")): number(a.get("error_deg"))
        for a in _list(entry.get("light_angles"))
        if isinstance(a, Mapping)
    }
    rows = []
    for name in names:
        h = _mapping(held_roles.get(name))
        rows.append(
            RoleRow(
                role=name,
                angle_error_deg=number(_mapping(entry.get("light_angle_error_deg")).get(name)),
                distance_m=number(_mapping(entry.get("light_distance_m")).get(name)),
                illuminance_lux=number(_mapping(entry.get("illuminance_lux")).get(name)),
                render_angle_error_deg=render_errors.get(name),
                lit_fraction=number(h.get("lit_fraction")),
                held_angle_median_deg=number(h.get("angle_error_median_deg")),
                held_angle_p90_deg=number(h.get("angle_error_p90_deg")),
                held_distance_median_m=number(h.get("distance_median_m")),
                blocked_s=number(h.get("blocked_s")),
            )
        )
    return rows


def segment_rows(
    run_dir: Path, metrics: Mapping[str, Any], *, crop: bool = True
) -> list[SegmentRow]:
    """One row per path segment: ``lighting`` joined with ``lighting_held`` by segment index."""
    lighting = [e for e in _list(metrics.get("lighting")) if isinstance(e, Mapping)]
    held_list = metrics.get("lighting_held")
    held_by_index: dict[int, Mapping[str, Any]] = {}
    for position, entry in enumerate(_list(held_list)):
        if isinstance(entry, Mapping):
            index = number(entry.get("segment"))
            held_by_index[int(index) if index is not None else position] = entry
    entries: dict[int, Mapping[str, Any]] = {}
    for position, entry in enumerate(lighting):
        index = number(entry.get("segment"))
        entries[int(index) if index is not None else position] = entry
    for index, held in held_by_index.items():
        entries.setdefault(index, {"ooi": held.get("ooi"), "technique": held.get("technique")})
    sim_time = number(metrics.get("sim_time_s"))
    rows = []
    for index in sorted(entries):
        entry = entries[index]
        held = held_by_index.get(index)
        scored = number(entry.get("quality")) is not None
        reasons = []
        lost = False
        if entry.get("shot_lost") is True:
            lost = True
            reasons.append(str(entry.get("shot_lost_reason") or "shot lost"))
        if held is not None and held.get("shot_lost") is True:
            lost = True
            reason = str(held.get("shot_lost_reason") or "light not held")
            if reason not in reasons:
                reasons.append(f"light hold: {reason}")
        t_start, t_end = number(entry.get("t_start_s")), number(entry.get("t_end_s"))
        if lost:
            status, text = "lost", f"{FAILED_MARK} lost"
        elif scored or held is not None:
            status, text = "lit", "✔ lit"
        elif sim_time is not None and t_start is not None and t_start >= sim_time:
            status, text = "not_flown", "– not flown"
            reasons.append(f"the run ended at {sim_time:.1f} s")
        else:
            status, text = "unscored", "– not scored"
            if sim_time is not None and t_end is not None and sim_time < t_end:
                reasons.append(f"the run ended at {sim_time:.1f} s, before its scoring instant")
        relief = _mapping(entry.get("relief"))
        row = SegmentRow(
            index=index,
            ooi=str(entry.get("ooi") or MISSING),
            technique=str(entry.get("technique") or MISSING),
            t_start_s=t_start,
            t_end_s=t_end,
            status=status,
            status_text=text,
            reasons=reasons,
            roles=_roles(entry, held),
            held_computed=held is not None,
            scored=scored,
            times_s=[t for t in (number(v) for v in _list(entry.get("times_s"))) if t is not None],
            quality=number(entry.get("quality")),
            illuminance_mean_lux=number(entry.get("illuminance_mean_lux")),
            target_lux=number(entry.get("target_lux")),
            key_fill_ratio=number(entry.get("key_fill_ratio")),
            key_fill_ratio_requested=number(entry.get("key_fill_ratio_requested")),
            exposure_mean=number(entry.get("exposure_mean")),
            clipped_pct=number(entry.get("clipped_pct")),
            crushed_pct=number(entry.get("crushed_pct")),
            drone_in_frame_px=number(entry.get("drone_in_frame_px")),
            followers_in_frame_px=number(entry.get("followers_in_frame_px")),
            ooi_in_frame_px=number(entry.get("ooi_in_frame_px")),
            dose_lux_h=number(entry.get("dose_lux_h")),
            dose_limit_lux_h=number(entry.get("dose_limit_lux_h")),
            grazing_angle_deg=number(entry.get("grazing_angle_deg")),
            relief_recall=number(relief.get("recall")),
            relief_precision=number(relief.get("precision")),
        )
        sheet = _sheet_for(run_dir, index)
        if sheet is not None:
            row.sheet = sheet.relative_to(run_dir).as_posix()
            if crop:
                frame = crop_frame(sheet, run_dir / REPORT_FILES / f"frame_{index:02d}.png")
                if frame is not None:
                    row.frame = frame.relative_to(run_dir).as_posix()
        rows.append(row)
    return rows


def _join(items: Sequence[str]) -> str:
    return "; ".join(items)


def verdict(metrics: Mapping[str, Any], rows: Sequence[SegmentRow]) -> dict[str, Any]:
    """The one-sentence verdict: shots lit / lost, safe or not and why, how the run ended."""
    lit = [r for r in rows if r.status == "lit"]
    lost = [r for r in rows if r.status == "lost"]
    unscored = [r for r in rows if r.status == "unscored"]
    not_flown = [r for r in rows if r.status == "not_flown"]
    shots = f"{len(lit)} of {len(rows)} shots lit"
    if lost:
        shots += f", {len(lost)} lost ({_join([f'{r.ooi}: {_join(r.reasons)}' for r in lost])})"
    if unscored:
        shots += f", {len(unscored)} not scored"
    if not_flown:
        shots += f", {len(not_flown)} not flown"
    if "lighting_held" not in metrics:
        shots += " (light-hold check not computed)"

    collisions = int(number(metrics.get("collisions")) or 0)
    intrusion = number(metrics.get("fov_intrusion_s")) or 0.0
    exit_status = str(metrics.get("exit_status") or "unknown")
    problems = []
    if collisions:
        first = next(
            (e for e in _list(metrics.get("collision_events")) if isinstance(e, Mapping)), None
        )
        detail = ""
        if first is not None:
            detail = (
                f" (first: {first.get('uav')} touched {first.get('other') or first.get('geom')} "
                f"at {fmt(first.get('t_s'), '.1f', ' s')})"
            )
        problems.append(f"{collisions} collision{'s' if collisions != 1 else ''}{detail}")
    if intrusion > 0:
        problems.append(f"a follower in the camera's view for {intrusion:.1f} s")
    if exit_status in UNSAFE_EXITS and exit_status != "collision":
        problems.append(f"exit status {exit_status}")
    safe = not problems
    if safe:
        safety = (
            "safe: no collision, no follower in the camera's view (min clearance "
            f"{fmt(metrics.get('min_clearance_m'), '.2f', ' m')})"
        )
    else:
        safety = "NOT SAFE: " + ", ".join(problems)
    reason = metrics.get("exit_reason")
    if exit_status == "completed":
        ending = "run completed" + (f" ({reason})" if reason else "")
    else:
        ending = f"run ended with {exit_status}" + (f" ({reason})" if reason else "")
        if metrics.get("partial"):
            ending += ", outputs partial"
    good = safe and not lost and exit_status == "completed" and not unscored and not not_flown
    return {
        "sentence": f"{shots}; {safety}; {ending}.",
        "good": good,
        "safe": safe,
        "lit": len(lit),
        "lost": len(lost),
        "total": len(rows),
        "mark": "✔" if good else FAILED_MARK if (lost or not safe) else "!",
    }


def _events(metrics: Mapping[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    shown, routine = [], []
    for event in _list(metrics.get("events")):
        if not isinstance(event, Mapping):
            continue
        kind = str(event.get("kind") or "")
        category = event_category(kind)
        item = {
            "t": number(event.get("t")),
            "uav": event.get("uav"),
            "kind": kind,
            "detail": event.get("detail") or "",
            "category": category,
            "mark": CATEGORY_MARK[category],
            "label": CATEGORY_LABEL[category],
        }
        (routine if is_routine(event) else shown).append(item)
    for event in _list(metrics.get("collision_events")):
        if isinstance(event, Mapping):
            shown.append(
                {
                    "t": number(event.get("t_s")),
                    "uav": event.get("uav"),
                    "kind": "collision",
                    "detail": f"{event.get('geom')} touched {event.get('other')}",
                    "category": "collision",
                    "mark": CATEGORY_MARK["collision"],
                    "label": CATEGORY_LABEL["collision"],
                }
            )
    shown.sort(key=lambda e: (e["t"] is None, e["t"] or 0.0))
    return shown, routine


def timeline(
    metrics: Mapping[str, Any], rows: Sequence[SegmentRow], events: Sequence[Mapping[str, Any]]
) -> dict[str, Any] | None:
    """Coordinates of the inline SVG under the videos: segments, scoring instants, events."""
    sim_time = number(metrics.get("sim_time_s")) or 0.0
    ends = [r.t_end_s for r in rows if r.t_end_s is not None]
    t_max = max([sim_time, number(metrics.get("planned_time_s")) or 0.0, *ends])
    if t_max <= 0:
        return None
    span = TIMELINE_WIDTH - TIMELINE_LEFT - TIMELINE_RIGHT

    def x(t: float) -> float:
        return round(TIMELINE_LEFT + span * min(max(t, 0.0), t_max) / t_max, 2)

    segments = []
    for r in rows:
        if r.t_start_s is None or r.t_end_s is None:
            continue
        x0, x1 = x(r.t_start_s), x(r.t_end_s)
        label = f"{FAILED_MARK} {r.ooi}" if r.failed else r.ooi
        width = max(x1 - x0, 1.0)
        segments.append(
            {
                "row": r,
                "x": x0,
                "w": width,
                "cx": round(x0 + width / 2, 2),
                # ~7 units per character at the timeline's font size
                "label": label
                if len(label) * 7 < width - 6
                else f"{FAILED_MARK}"
                if r.failed
                else "",
                "instants": [x(t) for t in r.times_s],
            }
        )
    marks = []
    lane_ends: list[float] = []
    for event in events:
        if event["t"] is None or event["t"] > t_max:
            continue
        ex = x(event["t"])
        # Events closer than a letter's width go to the next lane (at most EVENT_LANES).
        lane = next((i for i, end in enumerate(lane_ends) if end + EVENT_GAP <= ex), None)
        if lane is None:
            if len(lane_ends) < EVENT_LANES:
                lane = len(lane_ends)
                lane_ends.append(ex)
            else:
                lane = int(np.argmin(lane_ends))
        lane_ends[lane] = ex
        marks.append({**event, "x": ex, "y": EVENT_TOP + 12 + EVENT_LANE_H * lane})
    axis_y = EVENT_TOP + 16 + EVENT_LANE_H * max(len(lane_ends), 1)
    step = next(s for s in (5, 10, 20, 30, 60, 120, 300, 600, 1e9) if t_max / s <= 12)
    ticks = [{"x": x(t), "t": t} for t in np.arange(0.0, t_max + 1e-9, step)]
    return {
        "width": TIMELINE_WIDTH,
        "t_max": t_max,
        "flown_x": x(sim_time),
        "ended_early": sim_time < t_max - 1e-6,
        "segments": segments,
        "events": marks,
        "ticks": ticks,
        "event_top": EVENT_TOP,
        "axis_y": axis_y,
        "height": axis_y + 20,
        "x0": TIMELINE_LEFT,
        "x1": TIMELINE_WIDTH - TIMELINE_RIGHT,
    }


def _existing(run_dir: Path, names: Sequence[str]) -> list[str]:
    return [n for n in names if (run_dir / n).is_file()]


def _per(values: Mapping[str, Any], spec: str, unit: str) -> str:
    """``name value, name value`` of a per-UAV or per-role mapping."""
    return ", ".join(f"{k} {fmt(v, spec, unit)}" for k, v in values.items()) or MISSING


def _flight_rows(metrics: Mapping[str, Any]) -> list[tuple[str, str]]:
    def m(key: str, spec: str, unit: str = "") -> str:
        return fmt(metrics.get(key), spec, unit)

    by_uav = _mapping(metrics.get("min_clearance_by_uav_m"))
    tracking = _mapping(metrics.get("fc_tracking_error_m"))
    mpc = _mapping(metrics.get("mpc"))
    return [
        ("exit status", f"{metrics.get('exit_status')} ({metrics.get('exit_reason') or MISSING})"),
        ("simulated time", f"{m('sim_time_s', '.1f', ' s')} of {m('planned_time_s', '.1f', ' s')}"),
        ("collisions", m("collisions", ".0f")),
        (
            "min clearance to the scene",
            f"{m('min_clearance_m', '.3f', ' m')} ({_per(by_uav, '.2f', ' m')})",
        ),
        (
            "min body-origin clearance to the map",
            f"{m('min_origin_clearance_m', '.3f', ' m')} (r_a {m('r_a_m', '.2f', ' m')})",
        ),
        ("min separation between UAVs", m("min_separation_m", ".3f", " m")),
        (
            "follower in the camera's view",
            f"{m('fov_intrusion_s', '.1f', ' s')} (frustum "
            f"{m('fov_intrusion_frustum_s', '.1f', ' s')}, video "
            f"{m('fov_intrusion_video_s', '.1f', ' s')})",
        ),
        (
            "closest follower to the view",
            _per(_mapping(metrics.get("min_frustum_distance_m")), ".2f", " m"),
        ),
        ("leader's path tracking (RMS)", m("tracking_rmse_m", ".3f", " m")),
        ("camera heading error (RMS)", m("heading_rmse_deg", ".1f", "°")),
        (
            "flight-controller tracking error",
            f"RMS {fmt(tracking.get('rmse'), '.3f', ' m')}, p95 "
            f"{fmt(tracking.get('p95'), '.3f', ' m')}, max {fmt(tracking.get('max'), '.3f', ' m')}",
        ),
        ("leader's final distance to the path's end", m("final_goal_distance_m", ".2f", " m")),
        (
            "MPC",
            f"{fmt(mpc.get('steps'), '.0f')} steps, solve median "
            f"{fmt(mpc.get('solve_ms_median'), '.2f', ' ms')}, p95 "
            f"{fmt(mpc.get('solve_ms_p95'), '.2f', ' ms')}, failures "
            f"{fmt(mpc.get('failures'), '.0f')}",
        ),
    ]


def _parameters(run_dir: Path, metrics: Mapping[str, Any]) -> dict[str, Any]:
    video = _mapping(metrics.get("video"))
    scoring = _mapping(metrics.get("lighting_scoring"))
    recorded = [
        ("mission", metrics.get("mission")),
        ("mission file", metrics.get("mission_file")),
        ("scene", metrics.get("scene")),
        ("seed", metrics.get("seed")),
        ("planned time (path end + hold)", fmt(metrics.get("planned_time_s"), ".1f", " s")),
        ("avoidance radius r_a", fmt(metrics.get("r_a_m"), ".2f", " m")),
        ("safety radius r_s", fmt(metrics.get("r_s_m"), ".2f", " m")),
        (
            "video",
            f"{video.get('width')}×{video.get('height')} px, {fmt(video.get('fps'), 'g')} fps, "
            f"{video.get('frames')} frames"
            if video
            else "none",
        ),
        ("light scoring", "on" if scoring.get("enabled") else "off" if scoring else MISSING),
        ("scoring frames", scoring.get("frame_rule") or MISSING),
    ]
    faults = [
        f for f in _list(_mapping(metrics.get("faults")).get("listed")) if isinstance(f, Mapping)
    ]
    toml_files = sorted(p for p in run_dir.glob("*.toml") if p.is_file())
    mission_texts = []
    for path in toml_files[:3]:
        try:
            mission_texts.append(
                {"name": path.name, "text": path.read_text(encoding="utf-8")[:100_000]}
            )
        except (OSError, UnicodeDecodeError):
            continue
    return {
        "recorded": recorded,
        "faults": faults,
        "injected": _mapping(metrics.get("faults")).get("injected"),
        "mission_texts": mission_texts,
    }


def _flight_machine(run_dir: Path, metrics: Mapping[str, Any]) -> list[tuple[str, Any]]:
    found: list[tuple[str, Any]] = []
    for key in ("versions", "machine", "environment", "host"):
        if key in metrics:
            found += flat_items(metrics[key], key)
    for name in FLIGHT_TIME_FILES:
        path = run_dir / name
        if path.is_file():
            try:
                found += flat_items(json.loads(path.read_text(encoding="utf-8")), name)
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                found.append((name, "unreadable"))
    return found


def dose_rows(metrics: Mapping[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for ooi, entry in _mapping(metrics.get("lighting_dose_by_ooi")).items():
        e = _mapping(entry)
        dose, limit = number(e.get("dose_lux_h")), number(e.get("dose_limit_lux_h"))
        within = e.get("within_limit")
        if within is None and dose is not None and limit is not None:
            within = dose <= limit
        rows.append({"ooi": ooi, "dose": dose, "limit": limit, "within": within is not False})
    return rows


def run_context(run_dir: Path, *, crop: bool = True) -> dict[str, Any]:
    """Everything the run template shows, from the files in ``run_dir``."""
    metrics = read_metrics(run_dir)
    rows = segment_rows(run_dir, metrics, crop=crop)
    events, routine = _events(metrics)
    videos = [
        {"file": name, "title": title}
        for name, title in (
            ("preview.mp4", "the camera UAV's view (preview.mp4)"),
            ("overview.mp4", "chase view of the formation (overview.mp4)"),
        )
        if (run_dir / name).is_file()
    ]
    plots = [
        {"file": name, "title": title}
        for name, title in (
            (
                "plots/trajectories.png",
                "Top view of every member's path and the leader's height (Fig. 2)",
            ),
            ("plots/cost.png", "Tracking cost of each UAV's position solve over time (Fig. 3)"),
            ("plots/lighting.png", "Light quality and sub-scores of every scored segment"),
        )
        if (run_dir / name).is_file()
    ]
    outputs = _existing(run_dir, ["metrics.json", "recording.rrd", "preview.mp4", "overview.mp4"])
    outputs += sorted(
        p.relative_to(run_dir).as_posix()
        for p in (run_dir / "trajectories").glob("*")
        if p.is_file()
    )
    video = _mapping(metrics.get("video"))
    return {
        "metrics": metrics,
        "title": f"{metrics.get('mission') or run_dir.name} (seed {metrics.get('seed')})",
        "verdict": verdict(metrics, rows),
        "segments": rows,
        "held_present": "lighting_held" in metrics,
        "videos": videos,
        "video_fps": number(video.get("fps")),
        "timeline": timeline(metrics, rows, events),
        "events": events,
        "routine_events": routine,
        "plots": plots,
        "flight": _flight_rows(metrics),
        "doses": dose_rows(metrics),
        "parameters": _parameters(run_dir, metrics),
        "flight_machine": _flight_machine(run_dir, metrics),
        "built_with": build_machine(),
        "outputs": outputs,
        "run_times": [
            ("started (UTC)", metrics.get("started_utc") or MISSING),
            ("wall time of the flight", fmt(metrics.get("wall_time_s"), ".1f", " s")),
            ("real-time factor", fmt(metrics.get("realtime_factor"), ".2f")),
            (
                "total with outputs",
                fmt(_mapping(metrics.get("timing")).get("total_s"), ".1f", " s"),
            ),
        ],
        "fmt_pct": fmt_pct,
    }
