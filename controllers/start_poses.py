"""Planned start positions of the followers: never a silent fall-back.

Each follower starts where the crew can take off from: inside the scene's interior box, at least
``clearance_m`` (r_s) from every obstacle and from every UAV placed before it, outside the
camera's view pyramid, and on its role's side of the camera where the room allows (a positive
role angle is the camera's right). Candidates are tried in a fixed order — behind the camera and
to the role's side first (the offsets the runner always used), then the mirrored side, then
wider rings at other heights — so the result is deterministic and, where the first ring has a
free place, identical to what the runner chose before this module.

Where no candidate satisfies every rule, :func:`plan_start_positions` raises
:class:`NoStartPositionError` naming the follower and the rule that failed most narrowly, so the
mission layer can refuse the mission with one clear error (``validate`` and ``run`` alike).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lightcrew.controllers.view_pyramid import signed_distance as view_signed_distance

START_BEHIND_M = (1.5, 2.5, 0.5, 3.5)
START_SIDE_M = (2.5, 3.0, 2.0, 3.5)
"""The first ring: offsets behind the camera and to the role's side, m (the runner's own)."""
WIDER_BEHIND_M = (0.0, 1.0, 2.0, 3.0, 4.5, -1.0, -2.0)
WIDER_SIDE_M = (1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
WIDER_HEIGHT_M = (0.0, 0.8, -0.8, 1.6, -1.6, 2.5)
"""Wider rings tried after the first, m (behind, lateral, height offsets from the camera)."""
VIEW_MARGIN_M = 0.3
"""A start must lie at least this far outside the view pyramid, m."""


class NoStartPositionError(ValueError):
    """No start for ``follower`` satisfies the rules; ``reason`` says which failed closest."""

    def __init__(self, follower: str, reason: str) -> None:
        self.follower = follower
        self.reason = reason
        super().__init__(f"no start position for {follower!r}: {reason}")


@dataclass(frozen=True)
class StartCamera:
    """The camera's start: position (m, ENU), gimbal yaw and pitch (rad), view half-angles."""

    position_m: np.ndarray
    yaw_rad: float
    pitch_rad: float
    half_h_rad: float
    half_v_rad: float


def _candidates(camera: StartCamera, side: float) -> np.ndarray:
    forward = np.array([np.cos(camera.yaw_rad), np.sin(camera.yaw_rad), 0.0])
    left = np.array([-np.sin(camera.yaw_rad), np.cos(camera.yaw_rad), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    origin = np.asarray(camera.position_m, dtype=float)
    first = [
        origin - behind * forward + side * lateral * left
        for lateral in START_SIDE_M
        for behind in START_BEHIND_M
    ]
    mirrored = [
        origin - behind * forward - side * lateral * left
        for lateral in START_SIDE_M
        for behind in START_BEHIND_M
    ]
    wider = [
        origin - behind * forward + s * lateral * left + height * up
        for height in WIDER_HEIGHT_M
        for s in (side, -side)
        for lateral in WIDER_SIDE_M
        for behind in WIDER_BEHIND_M
    ]
    return np.array(first + mirrored + wider)


def plan_start_positions(
    camera: StartCamera,
    follower_names: Sequence[str],
    role_sides: Sequence[float],
    clearance_m: float,
    signed_distance: Callable[[np.ndarray], np.ndarray],
    interior_min_m: np.ndarray,
    interior_max_m: np.ndarray,
) -> np.ndarray:
    """Start positions (F, 3), m, one per follower in order (module doc).

    role_sides: +1 for a role on the camera's left, −1 on its right, 0 for either.
    signed_distance: (N, 3) points -> (N,) signed distance to the nearest obstacle, m.
    Raises :class:`NoStartPositionError` when a follower has no start satisfying every rule.
    """
    placed = [np.asarray(camera.position_m, dtype=float)]
    lo = np.asarray(interior_min_m, dtype=float)
    hi = np.asarray(interior_max_m, dtype=float)
    starts = []
    for name, side in zip(follower_names, role_sides, strict=True):
        candidates = _candidates(camera, side if side else 1.0)
        inside = np.all((candidates >= lo) & (candidates <= hi), axis=1)
        clear = signed_distance(candidates) >= clearance_m
        apart = (
            np.min(np.linalg.norm(candidates[:, None, :] - np.array(placed)[None], axis=2), axis=1)
            >= clearance_m
        )
        out_of_view = (
            view_signed_distance(
                candidates,
                camera.position_m,
                camera.yaw_rad,
                camera.pitch_rad,
                camera.half_h_rad,
                camera.half_v_rad,
            )
            >= VIEW_MARGIN_M
        )
        ok = inside & clear & apart & out_of_view
        if not ok.any():
            rules = {
                "inside the interior box": inside,
                f"at least r_s = {clearance_m:g} m from obstacles": clear,
                f"at least r_s = {clearance_m:g} m from the UAVs placed before it": apart,
                "outside the camera's view": out_of_view,
            }
            passing = {rule: int(mask.sum()) for rule, mask in rules.items()}
            failing = min(passing, key=passing.get)
            raise NoStartPositionError(
                name,
                f"none of {len(candidates)} places around the camera's start is {failing} "
                "together with the other rules",
            )
        chosen = candidates[int(np.argmax(ok))]
        placed.append(chosen)
        starts.append(chosen)
    return np.array(starts).reshape(len(follower_names), 3)


__all__ = ["NoStartPositionError", "StartCamera", "plan_start_positions"]
