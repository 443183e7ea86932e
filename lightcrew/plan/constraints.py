"""What a viewpoint must meet (:data:`CONSTRAINTS`, with the fix each suggests) and the errors
of an OoI the planner cannot film: one :class:`UnfilmableError` naming the OoI, the constraint
and a fix (docs/missions.md, "Planning a mission")."""

from __future__ import annotations

from lightcrew.errors import InputError
from lightcrew.sim.scene import SceneInfo

CONSTRAINTS = {
    "interior": (
        "the camera inside the interior box (within height_margin_m of its floor and vault)",
        "film it from elsewhere (a larger frame share, a wider lens) or give the scene a "
        "larger lightcrew_interior box",
    ),
    "camera_clearance": (
        "the camera at least r_a_m from every obstacle",
        "lower limits.r_a_m (--r-a-m) or clear the space in front of the object",
    ),
    "in_front": (
        "the camera in front of the OoI's surface (its target site's +z side)",
        "check the target site's zaxis (docs/scene_convention.md)",
    ),
    "light_illuminance": (
        "every light within half a stop of its role's illuminance inside the light distance range",
        "widen the light distance range, or change target_lux or the technique (--technique)",
    ),
    "light_interior": (
        "every light place inside the interior box",
        "raise target_lux (the lights come closer), narrow the light distance range, or "
        "change the technique (--technique)",
    ),
    "light_clearance": (
        "every light place at least r_s_m from obstacles and the other UAVs",
        "lower limits.r_s_m (--r-s-m), or change the technique (--technique)",
    ),
    "light_out_of_view": (
        "every light place outside the camera's view by d_a_m plus the hull reach",
        "use a narrower lens (formation.fov_horizontal_deg) or a larger light distance",
    ),
    "light_line_of_sight": (
        "every light with a clear line of sight to the target",
        "change the technique (--technique) or film the object from another side",
    ),
    "camera_reachable": (
        "the camera's viewpoint joined to the scene's free space on the route graph",
        "lower limits.r_a_m or widen the passage to the object",
    ),
    "light_reachable": (
        "every light place joined to the scene's free space on the route graph",
        "lower limits.r_a_m or change the technique (--technique)",
    ),
}
"""Constraint id -> (what it asks, the fix an error suggests), in the order they are tested."""


class UnfilmableError(InputError):
    """An OoI no viewpoint can film: names the OoI, the constraint that failed and a fix."""

    def __init__(self, scene: SceneInfo, ooi: str, constraint: str, detail: str) -> None:
        self.ooi = ooi
        self.constraint = constraint
        what, fix = CONSTRAINTS[constraint]
        super().__init__(
            scene.path,
            f"ooi {ooi}",
            f"no viewpoint films {ooi!r}: the most promising of the candidates fails "
            f"'{what}' ({detail})",
            f"{fix}; or leave it out (--oois) or plan the rest (--skip-unfilmable)",
        )


class UnfilmableDoseError(InputError):
    """The planned segment would give an OoI more light than its dose limit."""

    def __init__(self, scene: SceneInfo, ooi: str, dose: float, limit: float, lit_s: float):
        super().__init__(
            scene.path,
            f"ooi {ooi}",
            f"filming {ooi!r} for {lit_s:.0f} s gives it {dose:.3g} lux·h, above its "
            f"material's limit {limit:g} lux·h",
            "lower --dwell-s, or film it from a viewpoint nearer the one before (--order)",
        )
