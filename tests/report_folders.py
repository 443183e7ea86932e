"""Synthetic run and batch folders for the report tests: the files ``lightcrew run`` and
``lightcrew batch`` write (docs/outputs.md, docs/batch.md), with made-up numbers, built in a
second instead of flown. The metrics follow a real ci_short metrics.json field by field.
"""

from __future__ import annotations

import copy
import functools
import io
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from lightcrew.batch.results import results_frame, row, summarize, write_results, write_summary

HOSTILE = '<script>alert(\'x\')</script>" onmouseover="alert(1)" {{ 7*7 }} & <b>bold</b>'
HOSTILE_OOI = "<img src=x onerror=\"document.title='pwned'\">#?%"


def segment(
    index: int,
    ooi: str,
    t_start_s: float,
    t_end_s: float,
    *,
    scored: bool = True,
    lost: bool = False,
    reason: str | None = None,
    dose_limit_lux_h: float | None = None,
) -> dict[str, Any]:
    """One ``lighting[i]`` entry as a scored (or unscored) three-point segment writes it."""
    entry: dict[str, Any] = {
        "ooi": ooi,
        "technique": "three_point",
        "t_start_s": t_start_s,
        "t_end_s": t_end_s,
        "light_angle_error_deg": {"key": 5.033, "fill": -3.709},
        "light_distance_m": {"key": 4.206, "fill": 4.645},
        "illuminance_lux": {"key": 95.35, "fill": 34.69},
        "followers_in_frame_px": None,
        "crew_out_s": {"fill": 8.0} if lost else {},
        "shot_lost": lost,
    }
    if lost:
        entry["shot_lost_reason"] = reason or "out of formation: fill 8 s"
    if scored:
        entry.update(
            {
                "segment": index,
                "times_s": [round(t_start_s + 0.7 * (t_end_s - t_start_s), 1)],
                "exposure_mean": 0.2457,
                "clipped_pct": 0.0,
                "crushed_pct": 0.0,
                "uniformity_u0": 0.256,
                "key_fill_ratio": 1.955,
                "key_fill_ratio_requested": 2.0,
                "rim_index": None,
                "shadow_area_pct": 31.9,
                "shadow_contrast": 0.61,
                "light_angles": [
                    {
                        "role": "key",
                        "achieved_deg": -47.0,
                        "requested_deg": -45.0,
                        "error_deg": 2.03,
                    },
                    {
                        "role": "fill",
                        "achieved_deg": 44.1,
                        "requested_deg": 45.0,
                        "error_deg": 0.85,
                    },
                ],
                "ooi_in_frame_px": 4049,
                "drone_in_frame_px": 0,
                "lights_in_frame": 0,
                "drone_shadow_pct": 0.0,
                "illuminance_mean_lux": 69.67,
                "target_lux": 150.0,
                "dose_lux_h": 0.4257,
                "dose_limit_lux_h": dose_limit_lux_h,
                "quality": 0.884,
                "sub_scores": {"exposure": 0.65, "drones": 1.0, "dose": 1.0, "angle": 0.97},
            }
        )
    return entry


def held(index: int, ooi: str, *, lost: bool = False, lit: float = 0.93) -> dict[str, Any]:
    """One ``lighting_held[i]`` entry (evaluation/lighting_gate.py ``SegmentHeld.to_json``)."""
    return {
        "segment": index,
        "ooi": ooi,
        "technique": "three_point",
        "roles": {
            "key": {
                "lit_fraction": lit,
                "angle_error_median_deg": 4.1,
                "angle_error_p90_deg": 11.7,
                "distance_median_m": 4.25,
                "blocked_s": 0.0,
            },
            "fill": {
                "lit_fraction": 0.41 if lost else 0.88,
                "angle_error_median_deg": -2.5,
                "angle_error_p90_deg": 21.0 if lost else 9.0,
                "distance_median_m": 4.7,
                "blocked_s": 1.5 if lost else 0.0,
            },
        },
        "shot_lost": lost,
        "shot_lost_reason": "fill: lit 41 % < 80 %" if lost else None,
    }


BASE_METRICS: dict[str, Any] = {
    "schema_version": 1,
    "mission": "Saint Nicholas CI short",
    "mission_file": "ci_short.toml",
    "scene": "saint_nicholas",
    "seed": 0,
    "exit_status": "completed",
    "exit_reason": "expert path and hold flown",
    "completed": True,
    "partial": False,
    "sim_time_s": 50.0,
    "planned_time_s": 50.0,
    "started_utc": "2026-12-18T12:35:12+00:00",
    "wall_time_s": 6.999,
    "realtime_factor": 7.144,
    "collisions": 0,
    "collision_events": [],
    "min_clearance_m": 1.212662,
    "min_clearance_by_uav_m": {"leader": 2.3, "key": 1.212662, "fill": 1.278989},
    "min_separation_m": 1.306864,
    "fov_intrusion_s": 0.0,
    "fov_intrusion_frustum_s": 0.0,
    "fov_intrusion_video_s": None,
    "min_frustum_distance_m": {"key": 1.035417, "fill": 1.222807},
    "tracking_rmse_m": 0.363944,
    "heading_rmse_deg": 14.164399,
    "fc_tracking_error_m": {"rmse": 0.036749, "p95": 0.092826, "max": 0.217892},
    "lighting": [],
    "min_origin_clearance_m": 1.526,
    "final_goal_distance_m": 0.326,
    "r_a_m": 1.0,
    "r_s_m": 2.0,
    "mpc": {
        "steps": 100,
        "solve_ms_median": 1.55,
        "solve_ms_p95": 14.3,
        "step_ms_median": 4.9,
        "step_ms_max": 415.7,
        "failures": 0,
        "by_status": {"ok": 600},
        "relaxed_solves": 5,
    },
    "faults": {"listed": [], "injected": 0},
    "events": [
        {"t": 0.0, "uav": "leader", "kind": "fc_armed", "detail": ""},
        {"t": 0.0, "uav": "leader", "kind": "fc_mode", "detail": "hold (armed)"},
        {"t": 0.0, "uav": "leader", "kind": "fc_mode", "detail": "offboard (requested)"},
        {"t": 0.0, "uav": "key", "kind": "fc_armed", "detail": ""},
        {"t": 0.0, "uav": "fill", "kind": "fc_armed", "detail": ""},
    ],
    "video": None,
    "outputs": ["metrics.json"],
    "lighting_scoring": {
        "enabled": True,
        "segments_scored": [0, 1],
        "frames": 2,
        "frame_rule": "scoring_times: ...",
    },
    "lighting_dose_by_ooi": {},
    "timing": {"total_s": 14.9, "writing_s": 7.9},
}

FAULT_EVENTS = [
    {"t": 20.0, "uav": "fill", "kind": "fault_follower_stop", "detail": "duration_s=10.0"},
    {"t": 20.0, "uav": "fill", "kind": "mpc_halted", "detail": "follower_stop"},
    {"t": 20.0, "uav": "fill", "kind": "fc_mode", "detail": "hold (requested)"},
    {"t": 21.5, "uav": "fill", "kind": "lost_plan_timeout", "detail": "latest plan 1.50 s old"},
    {"t": 30.0, "uav": "fill", "kind": "fault_follower_stop_end", "detail": ""},
    {"t": 30.0, "uav": "fill", "kind": "mpc_resumed", "detail": ""},
]


def metrics(
    *,
    mission: str = BASE_METRICS["mission"],
    oois: tuple[str, str] = ("christ_statue", "pulpit"),
    lost: tuple[bool, bool] = (False, False),
    held_lost: tuple[bool, bool] | None = None,
    fault: bool = False,
    seed: int = 0,
    **fields: Any,
) -> dict[str, Any]:
    """A ci_short-like metrics.json document: two scored segments (0-22 s, 22-45 s)."""
    document = copy.deepcopy(BASE_METRICS)
    document.update(mission=mission, seed=seed)
    document["lighting"] = [
        segment(0, oois[0], 0.0, 22.0, lost=lost[0], dose_limit_lux_h=30.0),
        segment(1, oois[1], 22.0, 45.0, lost=lost[1]),
    ]
    document["lighting_dose_by_ooi"] = {
        oois[0]: {"dose_lux_h": 0.43, "dose_limit_lux_h": 30.0, "within_limit": True},
        oois[1]: {"dose_lux_h": 0.41, "dose_limit_lux_h": None, "within_limit": True},
    }
    if held_lost is not None:
        document["lighting_held"] = [
            held(0, oois[0], lost=held_lost[0]),
            held(1, oois[1], lost=held_lost[1]),
        ]
    if fault:
        document["faults"] = {
            "listed": [
                {
                    "kind": "follower_stop",
                    "uav": "fill",
                    "t_s": 20.0,
                    "params": {"duration_s": 10.0},
                }
            ],
            "injected": 1,
        }
        document["events"] = document["events"] + FAULT_EVENTS
    document.update(fields)
    return document


@functools.cache
def _contact_sheet_png(seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.4))
    for ax, title in zip(axes, ("frame", "OoI mask", "key only", "fill only", "lux"), strict=True):
        ax.imshow(rng.uniform(0.0, 0.6, size=(48, 64, 3)))
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("segment: synthetic", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90)
    plt.close(fig)
    return buffer.getvalue()


def contact_sheet(path: Path, seed: int = 0) -> Path:
    """A PNG laid out like evaluation/contact_sheet.py's (five panels in a row, 1530x306)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_contact_sheet_png(seed % 2))
    return path


@functools.cache
def _plot_png() -> bytes:
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot([0, 1, 2], [0, 1, 0])
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=60)
    plt.close(fig)
    return buffer.getvalue()


def plot_png(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_plot_png())
    return path


def video(path: Path, frames: int = 8, fps: float = 2.0) -> Path:
    """A tiny H.264 MP4, encoded as evaluation/video.py does (libx264, yuv420p)."""
    import imageio.v2 as imageio

    writer = imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        pixelformat="yuv420p",
        ffmpeg_log_level="error",
    )
    for k in range(frames):
        frame = np.zeros((96, 128, 3), dtype=np.uint8)
        frame[:, : 16 * (k + 1)] = (40, 80, 160)
        writer.append_data(frame)
    writer.close()
    return path


def run_folder(
    folder: Path,
    document: dict[str, Any],
    *,
    sheets: bool = True,
    plots: bool = True,
    videos: bool = False,
) -> Path:
    """A run folder: metrics.json, trajectories/, plots/*.png, contact sheets, videos."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "metrics.json").write_text(json.dumps(document, indent=2), encoding="utf-8")
    (folder / "trajectories").mkdir(exist_ok=True)
    for uav in ("leader", "key", "fill"):
        (folder / "trajectories" / f"{uav}.csv").write_text("t_s,x_m\n0.0,0.0\n")
    if plots:
        for name in ("trajectories", "cost", "lighting"):
            plot_png(folder / "plots" / f"{name}.png")
    if sheets:
        for entry in document["lighting"]:
            if entry.get("quality") is not None:
                index = entry["segment"]
                name = f"segment_{index:02d}_{entry['ooi']}.png"
                contact_sheet(folder / "lighting" / name, seed=index)
    if videos:
        video(folder / "preview.mp4")
        video(folder / "overview.mp4")
        document = dict(document, video={"frames": 8, "fps": 2.0, "width": 128, "height": 96})
        (folder / "metrics.json").write_text(json.dumps(document, indent=2), encoding="utf-8")
    return folder


BATCH_RUNS = (
    # run id, mission file, seed, fault set, parameter set, lost shots, status
    ("ci_short-s0-fnone-pdefault", "ci_short.toml", 0, "none", "default", (False, False), "ok"),
    (
        "ci_short-s0-ffill_stop-pdefault",
        "ci_short.toml",
        0,
        "fill_stop",
        "default",
        (False, True),
        "ok",
    ),
    ("ci_short-s1-fnone-pfast", "ci_short.toml", 1, "none", "fast", (False, False), "ok"),
    ("tour-s0-fnone-pdefault", "tour.toml", 0, "none", "default", (False, False), "failed"),
)


def batch_folder(folder: Path, *, mission_name: str = BASE_METRICS["mission"]) -> Path:
    """A batch folder as lightcrew batch leaves it: runs/<id>/, results table, summary."""
    rows = []
    for run_id, mission_file, seed, faults, parameters, lost, status in BATCH_RUNS:
        spec = {
            "run_id": run_id,
            "spec.mission": f"/missions/{mission_file}",
            "spec.seed": seed,
            "spec.faults": faults,
            "spec.parameters": parameters,
            "spec.overrides": json.dumps({"mpc.alpha": 2.0} if parameters == "fast" else {}),
        }
        run_dir = folder / "runs" / run_id
        if status == "failed":
            run_dir.mkdir(parents=True)
            (run_dir / "failure.json").write_text(
                json.dumps({"error": "MissionError: bad override", "traceback": "..."})
            )
            rows.append(row(spec, "failed", "MissionError: bad override", None))
            continue
        document = metrics(
            mission=mission_name,
            lost=lost,
            fault=faults != "none",
            seed=seed,
            min_clearance_m=1.2 - 0.1 * seed,
        )
        run_folder(run_dir, document, plots=False)
        rows.append(row(spec, "finished", None, document))
    frame = results_frame(rows)
    write_results(frame, folder)
    write_summary(summarize(frame, "synthetic"), folder)
    return folder
