"""The planner's default numbers, each with where it came from (written into planned missions).

Lighting asks by material class (what a restorer would ask; the OoI's material is read from the
names of its visual geoms' MuJoCo materials, e.g. ``canvas``, ``marble``, ``gilt``) and by
technique; framing, timing and clearance margins of the viewpoint search. Units in the names.
"""

from __future__ import annotations

from dataclasses import dataclass

from lightcrew.mission.types import DEFAULT_KEY_FILL_RATIO, DEFAULT_LIGHT_DISTANCE_MIN_M


@dataclass(frozen=True)
class MaterialLighting:
    """What a material class asks: key (or side) illuminance, lux, and a dose limit, lux·h
    (None: no conservation limit), each with the source written next to it in the mission."""

    name: str
    keywords: tuple[str, ...]
    target_lux: float
    dose_limit_lux_h: float | None
    source: str


MATERIALS = (
    MaterialLighting(
        "light-sensitive (paint, canvas, textile, paper)",
        ("canvas", "paint", "fresco", "textile", "silk", "paper", "parchment", "polychrome"),
        50.0,
        20.0,
        "50 lux: conservation practice for highly light-sensitive objects (docs/missions.md, "
        "~50 lux); dose limit 20 lux·h per mission: the experts' altar paintings (tour.toml, "
        "nave.toml)",
    ),
    MaterialLighting(
        "moderately sensitive (wood, gilding, stucco, plaster)",
        ("wood", "gilt", "gold", "stucco", "plaster"),
        150.0,
        None,
        "150 lux: the experts' pulpit and side altars (tour.toml, nave.toml); ~200 lux is the "
        "ceiling for moderately sensitive objects (docs/missions.md)",
    ),
    MaterialLighting(
        "insensitive (stone, metal, glass, mosaic)",
        ("marble", "stone", "tin", "brass", "bronze", "steel", "iron", "glass", "grout", "mosaic"),
        150.0,
        None,
        "150 lux: the experts' statues and altars (tour.toml); stone, metal and mosaic carry no "
        "dose limit (docs/missions.md)",
    ),
)
"""Material classes, most sensitive first: an OoI takes the first class one of its materials
matches (a painting in a gilt frame is a painting)."""

UNKNOWN_MATERIAL = MaterialLighting(
    "unknown (no material name matched)",
    (),
    100.0,
    None,
    "100 lux: the experts' organ loft (tour.toml), between the sensitive and the robust asks",
)

KEY_FILL_RATIO = dict(DEFAULT_KEY_FILL_RATIO)
"""key:fill by technique: 2 for three-point (2:1, the format's default and the experts' most
common), 1 for raking light (both grazing lights alike); lightcrew.mission.types."""

LIGHT_DISTANCE_MIN_M = DEFAULT_LIGHT_DISTANCE_MIN_M
"""Nearest a light may come to the target, m: the format's default (1.5 m)."""
LIGHT_DISTANCE_MAX_M = 9.0
"""Farthest a light may be, m: the experts' 9 m (tour.toml; the format's default is 8 m,
DEFAULT_LIGHT_DISTANCE_MAX_M)."""

INTENSITIES_CD = (2500.0, 1600.0, 1000.0, 600.0, 4000.0, 8000.0, 16000.0)
"""Each light's maximum intensity (formation.intensity_cd), cd, tried in this order; the plan
takes the first that films every OoI, else the one that films the most. 2500 cd is what the
experts' missions give (tour.toml; photometry.DEFAULT_INTENSITY_CD was 2500 cd); the
formation places a light at d = sqrt(I cos(incidence) / E), so a lower maximum brings the
lights in (a side chapel), a higher one takes them out of a large object's view; the
in-flight dimmer gives the asked lux either way (docs/missions.md, dimming)."""

SIDE_ANGLE_DEG = 80.0
"""Raking light's bearing from the camera axis, deg: 10° off the surface, as conservators set
it (tools/scenegen/random_church.py, the bundled raking missions)."""

FRAME_SHARE = 0.7
"""Share of the frame's width (or height, whichever binds) the OoI fills at the preferred
camera distance: a documentation framing with a margin round the object."""
MIN_CAMERA_DISTANCE_M = 1.2
"""Nearest the camera stands to a target, m (closer, a 90° lens distorts the object)."""

VIEW_CLEARANCE_M = 0.3
"""A planned light place keeps d_a + the hull reach + this outside the camera's view pyramid
(widened by view_margin_deg), m: the MPC's hard bound plus room for tracking errors."""

CRUISE_SHARE = 0.6
"""Share of v_max_m_s (and w_max_m_s) the transits are timed at: the experts' tour averages
~0.9 m/s under v_max 1.5 m/s (tour.toml), leaving the followers' MPC room to catch up."""
SETTLE_MARGIN_S = 6.0
"""Time after the slowest UAV's planned arrival before the filming window opens, s (each
segment's settle_s = its transit time + this): the lights settle into their places."""
DWELL_S = 20.0
"""Default time the camera holds each viewpoint, s (at least the transit time + twice the
settle margin, so that the filming window is at least half of the segment)."""
FIRST_SETTLE_S = 12.0
"""Least settle time of the first segment, s: the followers take off from their planned starts
(controllers/start_poses.py) and fly to their first places."""
HOLD_S = 5.0
"""Hover at the last viewpoint after the path, s (the last OoI stays lit and filmed)."""
MIN_LEG_S = 1.0
"""Shortest time between two waypoints, s."""
