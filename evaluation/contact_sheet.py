"""Contact sheet of one scored segment: the frame, the OoI mask, the first two lights alone (key
and fill, or the side light) and a false-colour illuminance map (lux) of the OoI."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from lightcrew.evaluation.lighting_results import SegmentLighting


def write_contact_sheet(result: SegmentLighting, path: Path) -> Path:
    """Write the contact sheet PNG of ``result`` (which must carry its images) to ``path``."""
    images = result.images
    if images is None:
        raise ValueError("this SegmentLighting carries no images (scored without keep_images)")
    path.parent.mkdir(parents=True, exist_ok=True)
    blank = np.zeros_like(images.full)
    alone = list(zip(images.roles, images.light_alone, strict=True))[:2]
    while len(alone) < 2:
        alone.append(("", blank))
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.4))
    panels = [
        ("frame", images.full),
        (f"OoI mask ({int(images.mask.sum())} px)", images.mask),
        *((f"{role} only" if role else "(no second light)", image) for role, image in alone),
    ]
    for ax, (title, image) in zip(axes[:4], panels, strict=True):
        ax.imshow(image, cmap="gray" if image.ndim == 2 else None)
        ax.set_title(title, fontsize=9)
    lux = images.lux
    finite = lux[np.isfinite(lux)]
    top = float(np.percentile(finite, 99)) if finite.size else 1.0
    shown = axes[4].imshow(np.ma.masked_invalid(lux), cmap="inferno", vmin=0, vmax=max(top, 1e-6))
    axes[4].set_title("illuminance on the OoI (lux)", fontsize=9)
    fig.colorbar(shown, ax=axes[4], fraction=0.046, pad=0.04)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    summary = (
        f"segment {result.segment_index}: {result.ooi} ({result.technique}), t = "
        f"{', '.join(f'{t:.1f}' for t in result.times_s)} s | quality {result.quality:.2f} | "
        f"exposure {result.exposure_mean:.2f} | U0 {result.uniformity_u0:.2f} | "
        f"E {result.illuminance_mean_lux:.0f} lx (target {result.target_lux:.0f})"
    )
    if result.technique == "three_point":
        summary += (
            f" | key/fill {result.key_fill_ratio:.2f} (asked {result.key_fill_ratio_requested:g})"
        )
    else:
        summary += f" | grazing {result.grazing_angle_deg:.1f}°"
        if result.relief is not None:
            summary += f" | relief recall {result.relief.recall:.2f}"
    fig.suptitle(summary, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
