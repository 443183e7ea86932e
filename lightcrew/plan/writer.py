"""A :class:`~.planner.Plan` as mission TOML (docs/missions.md), commented: where each number
came from (the defaults' sources, the viewpoint's framing, the slowest UAV of each transit);
:func:`write_plan` writes it and loads it back with the validator."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from lightcrew.mission.loader import load_mission
from lightcrew.mission.types import Mission
from lightcrew.paths import scenes_dir
from lightcrew.plan import defaults
from lightcrew.plan.planner import Plan
from lightcrew.sim.scene import SceneInfo


def _vector(p: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.3f}" for v in p) + "]"


def comment_lines(text: str, width: int = 96, first: str = "#", rest: str = "#") -> list[str]:
    """``text`` as TOML comment lines of at most ``width`` characters (a longer word stands
    alone), the first starting ``first``, the others ``rest``."""
    words, lines, line = text.split(), [], first
    for word in words:
        if len(line) + 1 + len(word) > width:
            lines.append(line)
            line = rest
        line += " " + word
    return [*lines, line]


def mission_toml(plan: Plan, scene_ref: str) -> str:
    """The plan's mission file text; ``scene_ref``: its ``scene`` field."""
    req, mpc, scene = plan.request, plan.mpc, plan.scene
    filmed = ", ".join(shot.segment.ooi for shot in plan.shots)
    lines = comment_lines(
        f"Planned by `lightcrew plan` (lightcrew/plan/) for scene {scene.name!r}: {filmed}, "
        f"order {req.order}. Each segment is the transit to its OoI's viewpoint and the dwell "
        "there; settle_s covers the transit of the slowest UAV plus "
        f"{defaults.SETTLE_MARGIN_S:g} s (lightcrew/plan/defaults.py), so the lighting gate "
        "judges the settled dwell. Field reference: docs/missions.md."
    )
    for _ooi, why in plan.skipped:
        lines += comment_lines(f"Left out (--skip-unfilmable): {why}")
    lines += [
        "",
        "[mission]",
        f'name = "{scene.name} planned tour"',
        f'scene = "{scene_ref}"',
        "seed = 0",
        f"hold_s = {plan.hold_s:g}   # hover at the last viewpoint (lightcrew/plan/defaults.py)",
        "",
        "[formation]",
        "followers = ["
        + ", ".join(f'"{role}"' for role in plan.formation.followers)
        + "]   # key and fill: the roles both techniques use",
        f"intensity_cd = {plan.formation.intensity_cd:g}"
        "   # each light's maximum: the first of lightcrew/plan/defaults.py INTENSITIES_CD "
        "that films the most OoIs",
        f"side_angle_deg = {plan.formation.geometry.side_angle_deg:g}"
        "   # raking light 10 deg off the surface, as conservators set it",
        "",
        "[limits]",
        f"r_a_m = {mpc.r_a_m:g}   # {'asked' if req.r_a_m is not None else 'MPCParams default'}",
        f"r_s_m = {mpc.r_s_m:g}   # {'asked' if req.r_s_m is not None else 'MPCParams default'}",
        f"v_max_m_s = {mpc.v_max_m_s:g}   # "
        f"{'asked' if req.v_max_m_s is not None else 'MPCParams default'}; transits are timed "
        f"at {defaults.CRUISE_SHARE:g} of it",
        "",
    ]
    for t_s, p, note in plan.waypoints:
        lines += ["[[path]]", f"t_s = {t_s:.1f}", f"position_m = {_vector(p)}   # {note}", ""]
    for shot in plan.shots:
        s, view, material = shot.segment, shot.viewpoint, shot.material
        framing = (
            f"{view.ooi}: {view.size_m[0]:.1f} x {view.size_m[1]:.1f} m, camera "
            f"{view.distance_m:.1f} m off (size-based {view.preferred_distance_m:.1f} m"
            f"{'; ' + view.note if view.note else ''}), fills {100 * view.frame_share:.0f} % "
            "of the frame; light places "
            + ", ".join(
                f"{role} {_vector(place)} ({lux:.0f} lux)"
                for role, place, lux in zip(
                    plan.formation.followers, view.lights_m, view.lux, strict=True
                )
            )
        )
        if shot.transit is not None:
            framing += (
                f"; transit {shot.arrive_s - s.t_start_s:.1f} s, set by the "
                f"{shot.transit.slowest} (leader {shot.transit.leader_s:.1f} s, followers "
                + ", ".join(f"{t:.1f}" for t in shot.transit.follower_s)
                + " s)"
            )
        lines += comment_lines(framing)
        lines += [
            "[[segment]]",
            f"t_start_s = {s.t_start_s:.1f}",
            f"t_end_s = {s.t_end_s:.1f}",
            f'ooi = "{s.ooi}"',
            f'technique = "{s.technique}"',
            f"settle_s = {s.settle_s:.1f}   # transit + {defaults.SETTLE_MARGIN_S:g} s"
            + (" (the followers fly from their starts)" if shot.transit is None else ""),
        ]
        lines += [
            f"target_lux = {s.target_lux:g}   # {material.name}",
            *comment_lines(material.source),
            f"key_fill_ratio = {s.key_fill_ratio:g}   # the default for {s.technique}",
            f"light_distance_min_m = {s.light_distance_min_m:g}   # the format's default",
            f"light_distance_max_m = {s.light_distance_max_m:g}   # the experts' (tour.toml)",
        ]
        if s.dose_limit_lux_h is not None:
            lines.append(f"dose_limit_lux_h = {s.dose_limit_lux_h:g}   # {material.name}")
        lines.append("")
    return "\n".join(lines)


def scene_reference(scene: SceneInfo, out_file: Path) -> str:
    """The mission's ``scene`` field: the bundled scene's name, else the path of its scene.xml
    relative to the mission's folder."""
    path = Path(scene.path).resolve()
    bundled = Path(scenes_dir()).resolve()
    if path.parent.parent == bundled and path.name == "scene.xml":
        return path.parent.name
    return Path(os.path.relpath(path, Path(out_file).resolve().parent)).as_posix()


def write_plan(plan: Plan, out_file: str | Path) -> Mission:
    """Write the plan as a mission file and load it back (the validator's checks): the
    loaded mission, whose ``warnings`` a planned mission should not have. The file appears only
    once the validator has accepted it (MissionError otherwise, nothing written)."""
    out = Path(out_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = mission_toml(plan, scene_reference(plan.scene, out))
    temporary = out.with_name(out.name + ".part.toml")
    temporary.write_text(text)
    try:
        mission = load_mission(temporary)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    os.replace(temporary, out)
    return dataclasses.replace(mission, file=out)
