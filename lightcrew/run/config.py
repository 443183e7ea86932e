"""Settings of one closed-loop run (``lightcrew run``); invalid values raise at construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from lightcrew.evaluation.video import VideoConfig
from lightcrew.mission.types import MAX_SEED
from lightcrew.sim.abort import AbortLimits
from lightcrew.sim.render import RENDERER_KINDS


@dataclass(frozen=True)
class RunConfig:
    """One run.

    out_dir: output folder (created). seed: overrides the mission's seed (None: the mission's).
    video: None for ``--no-video``. rerun: write ``recording.rrd``. progress: show the bar.
    metrics_hz: rate of the exact distance and view tests, of the trajectory tables and of the
    Rerun time series (a divisor of the 500 Hz physics rate). duration_s: fly only this much of
    the mission (None: path end + hold). timeout_s: wall-clock budget (None: unlimited).
    trajectory_format: ``parquet`` or ``csv``. scoring: render and score the light on each
    segment's OoI (``lighting`` in metrics.json, contact sheets, ``plots/lighting.png`` when
    ``plots``); needs offscreen GL. False (``--no-scoring``): flight metrics only.
    guidance: place repair and routes above the paper's MPC (controllers/guidance.py); False
    (``--no-guidance``): the paper's references as they are. safety_filter: the 100 Hz filter
    below the MPC (controllers/safety_filter.py, docs/flight.md); False: setpoints as planned.
    renderer: ``classic`` or ``filament``, the renderer of the light scores (``--renderer``; the
    videos' is ``video.renderer``).
    """

    out_dir: Path
    seed: int | None = None
    video: VideoConfig | None = field(default_factory=VideoConfig)
    rerun: bool = False
    progress: bool = True
    plots: bool = True
    metrics_hz: float = 10.0
    duration_s: float | None = None
    timeout_s: float | None = None
    trajectory_format: str = "parquet"
    scoring: bool = True
    limits: AbortLimits = field(default_factory=AbortLimits)
    guidance: bool = True
    safety_filter: bool = True
    renderer: str = "classic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "out_dir", Path(self.out_dir))
        if self.seed is not None and not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"seed must be in [0, {MAX_SEED}], got {self.seed}")
        if not (math.isfinite(self.metrics_hz) and self.metrics_hz > 0):
            raise ValueError(f"metrics_hz must be > 0, got {self.metrics_hz}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s}")
        if self.trajectory_format not in ("parquet", "csv"):
            raise ValueError("trajectory_format must be 'parquet' or 'csv'")
        if self.renderer not in RENDERER_KINDS:
            raise ValueError(f"renderer must be one of {', '.join(RENDERER_KINDS)}")
