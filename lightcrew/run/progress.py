"""The run's progress bars: the flight (simulated seconds) and the video backlog after it.

The flight bar's ETA is tqdm's, from the average rate over the whole flight so far
(``smoothing=0``): on a shared machine a moving average swings with every neighbour's load, the
overall rate is what the rest of the flight will most likely see. With video rendered in worker
processes the bar also shows frames written of frames recorded; the frames left when the flight
ends get a bar (and an ETA) of their own (:mod:`lightcrew.evaluation.video_workers`).
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def format_rtf(rtf: float) -> str:
    """The real-time factor with three significant digits: ``0.0512``, ``1.23``, ``12.3``."""
    if not rtf > 0:
        return "0"
    return f"{rtf:.3g}" if rtf < 1000 else f"{rtf:.0f}"


def flight_bar(end_s: float, enabled: bool) -> tqdm:
    """The flight's bar over ``end_s`` simulated seconds (to stderr; nothing when disabled)."""
    return tqdm(
        total=round(end_s, 1),
        unit="sim s",
        file=sys.stderr,
        disable=not enabled,
        smoothing=0.0,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}{postfix}]",
    )


def flight_postfix(rtf: float, ooi: str, video=None) -> str:
    """``RTF 0.0512, OoI altar`` and, with video rendered in workers (``video.written``), the
    frames written of the frames recorded."""
    text = f"RTF {format_rtf(rtf)}, OoI {ooi}"
    written = getattr(video, "written", None)
    if written is not None:
        text += f", frames {written}/{video.frames}"
    return text


__all__ = ["flight_bar", "flight_postfix", "format_rtf"]
