"""``plots/lighting.png``: a summary of a run's lighting scores, one group of bars per segment."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from lightcrew.evaluation.lighting_results import SegmentLighting


def _value(x: float | None) -> float:
    return float(x) if x is not None and math.isfinite(x) else 0.0


def write_lighting_plot(results: list[SegmentLighting], path: Path) -> Path:
    """Quality and sub-scores, illuminance vs target, and the technique's key figure (key/fill
    ratio vs requested; relief recall raking vs frontal) per segment, to ``path`` (PNG)."""
    if not results:
        raise ValueError("no scored segments to plot")
    path.parent.mkdir(parents=True, exist_ok=True)
    labels = [f"{r.segment_index}: {r.ooi}\n{r.technique}" for r in results]
    x = np.arange(len(results))
    fig, axes = plt.subplots(1, 3, figsize=(max(10, 3.2 * len(results)), 4))
    names = sorted({k for r in results for k in r.sub_scores})
    width = 0.8 / (len(names) + 1)
    axes[0].bar(x, [_value(r.quality) for r in results], width, label="quality", color="k")
    for j, name in enumerate(names):
        axes[0].bar(
            x + (j + 1) * width,
            [_value(r.sub_scores.get(name)) for r in results],
            width,
            label=name,
        )
    axes[0].set_ylim(0, 1.05)
    axes[0].set_title("overall quality and sub-scores")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].bar(x - 0.2, [_value(r.illuminance_mean_lux) for r in results], 0.4, label="achieved")
    axes[1].bar(x + 0.2, [_value(r.target_lux) for r in results], 0.4, label="target")
    axes[1].set_title("illuminance on the OoI (lux)")
    axes[1].legend(fontsize=7)
    first, second, tags = [], [], []
    for r in results:
        if r.technique == "three_point":
            first.append(_value(r.key_fill_ratio))
            second.append(_value(r.key_fill_ratio_requested))
            tags.append("key/fill: achieved | asked")
        else:
            first.append(_value(r.relief.recall) if r.relief else 0.0)
            second.append(_value(r.relief_frontal.recall) if r.relief_frontal else 0.0)
            tags.append("relief recall: raking | frontal")
    axes[2].bar(x - 0.2, first, 0.4, label="achieved / raking")
    axes[2].bar(x + 0.2, second, 0.4, label="asked / frontal")
    axes[2].set_title("key/fill ratio (three-point) · relief recall (side light)")
    axes[2].legend(fontsize=7)
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
