"""A run's outputs estimated before flying, bytes: what ``--out`` must have free
(lightcrew.run.out_dir, docs/outputs.md "The output folder").

An upper estimate from what decides the size: the simulated time flown, the number of UAVs (one
trajectory table each, a row every 1/``metrics_hz`` s), the videos (frames × pixels), the Rerun
recording and the light scores' contact sheets. Each rate is the one measured on the bundled
missions with a margin of 1.3 to 10 (below), so a disk the estimate finds big enough does not
fill up because of this run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lightcrew.mission.types import Mission
    from lightcrew.run.config import RunConfig

TABLE_ROW_BYTES = {"parquet": 400, "csv": 1_500}
"""Bytes per trajectory table row of one UAV (ci_short, 63 columns: 290 B parquet, 1.1 kB CSV)."""
TABLE_FILE_BYTES = 60_000
"""Bytes per trajectory table besides its rows (a parquet file's schema and pages: ~35 kB)."""
VIDEO_BYTES_PER_PIXEL = 0.05
"""H.264 bytes per pixel of one video frame (Saint Nicholas at 640×480: 0.006, ~1.7 kB/frame)."""
VIDEO_FRAME_MIN_BYTES = 2_000
"""Least bytes counted per video frame, whatever its size."""
RERUN_BYTES_PER_PIXEL = 3.0
"""Rerun recording bytes per pixel of one camera frame (logged as raw RGB images)."""
RERUN_ROW_BYTES = 1_500
"""Rerun recording bytes per UAV per metrics row (the time series)."""
SCORED_SEGMENT_BYTES = 300_000
"""Bytes per scored segment (its contact sheet: ~40 kB measured) and ``plots/lighting.png``."""
OTHER_BYTES = 1_000_000
"""metrics.json, plots/ and report.html together (~0.3 MB measured on ci_short)."""


@dataclass(frozen=True)
class OutputEstimate:
    """Estimated output sizes of one run, bytes: trajectory tables, videos (preview and
    overview), the Rerun recording, and the rest (metrics.json, plots, report, contact sheets)."""

    tables_bytes: int
    videos_bytes: int
    rerun_bytes: int
    other_bytes: int

    @property
    def total_bytes(self) -> int:
        return self.tables_bytes + self.videos_bytes + self.rerun_bytes + self.other_bytes

    def describe(self) -> str:
        """``tables 0.6 MB, videos 24 MB, other 1.6 MB`` (the parts that are not zero)."""
        parts = (
            ("tables", self.tables_bytes),
            ("videos", self.videos_bytes),
            ("Rerun recording", self.rerun_bytes),
            ("other", self.other_bytes),
        )
        return ", ".join(f"{name} {size / 1e6:.2g} MB" for name, size in parts if size)

    def __add__(self, other: OutputEstimate) -> OutputEstimate:
        return OutputEstimate(
            self.tables_bytes + other.tables_bytes,
            self.videos_bytes + other.videos_bytes,
            self.rerun_bytes + other.rerun_bytes,
            self.other_bytes + other.other_bytes,
        )


NOTHING = OutputEstimate(0, 0, 0, 0)


def flown_time_s(config: RunConfig, mission: Mission) -> float:
    """Simulated time the run will fly at most, s: the mission's end, or ``duration_s``."""
    end_s = mission.end_time_s
    return end_s if config.duration_s is None else min(config.duration_s, end_s)


def estimate_outputs(config: RunConfig, mission: Mission) -> OutputEstimate:
    """The upper estimate of the outputs of flying ``mission`` with ``config`` (module doc)."""
    time_s = flown_time_s(config, mission)
    uavs = 1 + len(mission.formation.followers)
    rows = math.ceil(time_s * config.metrics_hz) + 1
    tables = uavs * (TABLE_FILE_BYTES + rows * TABLE_ROW_BYTES[config.trajectory_format])
    videos = rerun = 0
    video = config.video
    if video is not None:
        frames = math.ceil(time_s * video.fps) + 1
        if video.max_frames is not None:
            frames = min(frames, video.max_frames)
        pixels = video.width * video.height
        per_frame = max(VIDEO_FRAME_MIN_BYTES, math.ceil(VIDEO_BYTES_PER_PIXEL * pixels))
        videos = frames * per_frame * (2 if video.overview else 1)
        if config.rerun:
            rerun = math.ceil(frames * pixels * RERUN_BYTES_PER_PIXEL)
    if config.rerun:
        rerun += uavs * rows * RERUN_ROW_BYTES
    other = OTHER_BYTES + (SCORED_SEGMENT_BYTES * len(mission.segments) if config.scoring else 0)
    return OutputEstimate(tables, videos, rerun, other)


__all__ = ["NOTHING", "OutputEstimate", "estimate_outputs", "flown_time_s"]
