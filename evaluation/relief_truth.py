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
    of one is a hit. ``kind`` is ``"tiles"`` or ``"smooth"``. ``classes`` (M,) names each
    defect's class for scores per kind and axis: ``"protrude"``, ``"tilt_x"``, ``"tilt_z"``
    (the tilt axis), ``"bulge"``."""

    body: str
    kind: str
    centres_m: np.ndarray
    match_radius_m: float
    classes: tuple[str, ...] = ()


def defect_class(defect: dict) -> str:
    """The class of one ground-truth defect entry: its kind, and for a tilt its axis."""
    kind = str(defect.get("kind", "defect"))
    return f"{kind}_{defect['tilt_axis']}" if kind == "tilt" and "tilt_axis" in defect else kind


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
            defects = section["defects"]
            centres = np.array([d["centre_m"] for d in defects], dtype=float).reshape(-1, 3)
            classes = tuple(defect_class(d) for d in defects)
            pitch = float(section["tile_pitch_m"])
            return ReliefTruth(ooi_body, "tiles", centres, 0.5 * pitch, classes)
        if "bulge" in section:
            bulge = section["bulge"]
            centre = np.array([bulge["centre_m"]], dtype=float)
            return ReliefTruth(ooi_body, "smooth", centre, float(bulge["radius_m"]), ("bulge",))
    return None
