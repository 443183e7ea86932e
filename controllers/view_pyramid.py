"""Signed distance to the camera's view pyramid (``../shared/method.md`` §4.3), NumPy and CasADi.

The pyramid has its apex at the camera, its axis along the camera's optical axis (gimbal yaw φ,
pitch ϑ positive up) and four side planes from the real field of view: horizontal half-angle
``h`` (45° for the default 90° lens) and vertical half-angle ``v = atan(tan h · 3/4)`` for a 4:3
sensor (36.87°). With outward unit normals ``n_i`` of the four planes,

    s(p) = max_i n_i · (p − apex)

is **negative inside** the pyramid and exactly minus the distance to its border there (the
nearest border point of a convex cone from inside lies on a side plane). Outside it is a lower
bound of the true distance (exact where the nearest point is on a face, smaller near edges and
behind the camera), i.e. conservative for keeping lights out of the shot.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

DEFAULT_FOV_HORIZONTAL_DEG = 90.0
DEFAULT_ASPECT = 4.0 / 3.0


def half_angles_rad(
    fov_horizontal_deg: float = DEFAULT_FOV_HORIZONTAL_DEG, aspect: float = DEFAULT_ASPECT
) -> tuple[float, float]:
    """(horizontal, vertical) half-angles of a pinhole camera, rad (4:3 and 90° -> 45°, 36.87°)."""
    half_h = math.radians(fov_horizontal_deg) / 2.0
    return half_h, math.atan(math.tan(half_h) / aspect)


def _frame(yaw, pitch, cos, sin, stack):
    forward = stack([cos(pitch) * cos(yaw), cos(pitch) * sin(yaw), sin(pitch)])
    left = stack([-sin(yaw), cos(yaw), 0.0 * yaw])
    up = stack([-sin(pitch) * cos(yaw), -sin(pitch) * sin(yaw), cos(pitch)])
    return forward, left, up


def side_normals(
    yaw_rad: np.ndarray, pitch_rad: np.ndarray, half_h_rad: float, half_v_rad: float
) -> np.ndarray:
    """Outward unit normals of the pyramid's four side planes, (..., 4, 3), world."""
    yaw = np.asarray(yaw_rad, dtype=float)
    pitch = np.asarray(pitch_rad, dtype=float)
    forward, left, up = _frame(
        yaw, pitch, np.cos, np.sin, lambda c: np.stack(np.broadcast_arrays(*c), -1)
    )
    sh, ch = math.sin(half_h_rad), math.cos(half_h_rad)
    sv, cv = math.sin(half_v_rad), math.cos(half_v_rad)
    return np.stack(
        [-sh * forward + ch * left, -sh * forward - ch * left,
         -sv * forward + cv * up, -sv * forward - cv * up],
        axis=-2,
    )  # fmt: skip


def signed_distance(
    points_m: np.ndarray,
    apex_m: np.ndarray,
    yaw_rad: np.ndarray,
    pitch_rad: np.ndarray,
    half_h_rad: float,
    half_v_rad: float,
) -> np.ndarray:
    """Signed distance of points (..., 3) to pyramids with apex (..., 3), m (negative inside)."""
    yaw = np.asarray(yaw_rad, dtype=float)
    pitch = np.asarray(pitch_rad, dtype=float)
    forward, left, up = _frame(
        yaw, pitch, np.cos, np.sin, lambda c: np.stack(np.broadcast_arrays(*c), -1)
    )
    rel = np.asarray(points_m, dtype=float) - np.asarray(apex_m, dtype=float)
    f = np.sum(rel * forward, -1)
    lat = np.sum(rel * left, -1)
    vert = np.sum(rel * up, -1)
    sh, ch, sv, cv = (
        math.sin(half_h_rad),
        math.cos(half_h_rad),
        math.sin(half_v_rad),
        math.cos(half_v_rad),
    )
    return np.max(
        np.stack(
            [-sh * f + ch * lat, -sh * f - ch * lat, -sv * f + cv * vert, -sv * f - cv * vert]
        ),
        axis=0,
    )


def signed_distance_sx(
    point: ca.SX, apex: ca.SX, yaw: ca.SX, pitch: ca.SX, half_h: ca.SX, half_v: ca.SX
) -> ca.SX:
    """CasADi form of :func:`signed_distance` for one point (3×1); angles may be parameters."""
    forward, left, up = _frame(yaw, pitch, ca.cos, ca.sin, lambda c: ca.vertcat(*c))
    rel = point - apex
    f, lat, vert = ca.dot(rel, forward), ca.dot(rel, left), ca.dot(rel, up)
    sh, ch, sv, cv = ca.sin(half_h), ca.cos(half_h), ca.sin(half_v), ca.cos(half_v)
    return ca.fmax(
        ca.fmax(-sh * f + ch * lat, -sh * f - ch * lat),
        ca.fmax(-sv * f + cv * vert, -sv * f - cv * vert),
    )
