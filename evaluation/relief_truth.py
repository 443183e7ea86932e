"""Ground truth of a scene's relief (``scenes/<scene>/ground_truth.json``), read only to *score*
the relief detector (:mod:`lightcrew.evaluation.relief`), never to detect.

The file has one section per OoI with ``"body"``: a tiled OoI lists ``"defects"`` (each with a
``centre_m``) and a ``tile_pitch_m``; a smooth OoI lists a ``"bulge"`` (``centre_m``,
``radius_m``). World frame ENU, metres.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

GROUND_TRUTH_FILE = "ground_truth.json"


@dataclass(frozen=True, eq=False)
class ReliefTruth:
    """True defect centres (M, 3) of one OoI, world, m; a detection within ``match_radius_m``
    of one is a hit. ``kind`` is ``"tiles"`` or ``"smooth"``."""

    body: str
    kind: str
    centres_m: np.ndarray
    match_radius_m: float


def load_relief_truth(scene_path: Path | str, ooi_body: str) -> ReliefTruth | None:
    """The relief truth of ``ooi_body`` from the ground-truth file beside the scene, or None."""
    path = Path(scene_path).parent / GROUND_TRUTH_FILE
    if not path.is_file():
        return None
    document = json.loads(path.read_text())
    for section in document.values():
        if not isinstance(section, dict) or section.get("body") != ooi_body:
            continue
        if "defects" in section:
            centres = np.array([d["centre_m"] for d in section["defects"]], dtype=float)
            return ReliefTruth(ooi_body, "tiles", centres, 0.5 * float(section["tile_pitch_m"]))
        if "bulge" in section:
            bulge = section["bulge"]
            centre = np.array([bulge["centre_m"]], dtype=float)
            return ReliefTruth(ooi_body, "smooth", centre, float(bulge["radius_m"]))
    return None
