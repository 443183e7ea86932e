"""Closed-form arc model of every UAV (``../shared/method.md`` §2), NumPy and CasADi.

Between transition points a UAV flies with constant forward speed ``v`` (m/s, along its
heading θ), ascent speed ``w`` (m/s) and curvature ``K`` (1/m), so its horizontal path is a
circular arc (a straight line for K = 0) and its heading turns at ``K·v`` rad/s. The gimbal
heading φ turns at the gimbal rate ``ω`` (rad/s). The update over a duration τ is exact:

    θ⁺ = θ + K v τ
    x⁺ = x + v τ · sinc(K v τ / 2) · cos(θ + K v τ / 2)
    y⁺ = y + v τ · sinc(K v τ / 2) · sin(θ + K v τ / 2)
    z⁺ = z + w τ
    φ⁺ = φ + ω τ

with sinc(u) = sin(u)/u, sinc(0) = 1 (no branch on K = 0). World frame ENU, headings measured
from +x towards +y.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

_SMALL_U2 = 1e-8


def sinc(u: np.ndarray) -> np.ndarray:
    """sin(u)/u with sinc(0) = 1 (unnormalised), elementwise (exact for every u ≠ 0: no
    cancellation in sin(u)/u)."""
    u = np.asarray(u, dtype=float)
    return np.divide(np.sin(u), u, out=np.ones_like(u), where=u != 0.0)


def sinc_sx(u: ca.SX) -> ca.SX:
    """CasADi sin(u)/u, smooth through u = 0 (Taylor branch never divides by zero)."""
    small = u * u < _SMALL_U2
    safe_u = ca.if_else(small, 1.0, u)
    return ca.if_else(small, 1.0 - u * u / 6.0, ca.sin(safe_u) / safe_u)


SCALAR_ROLLOUT_MAX_STEPS = 32
"""Single plans up to this many arcs are rolled out in a plain loop: for the MPC's 8-arc plans
it takes 5 µs where the ~15 NumPy calls of the batched form take 21 µs (every plan a teammate
receives is rolled out, every step)."""


def _rollout_scalar(
    pose0: np.ndarray, v: np.ndarray, w: np.ndarray, curvature: np.ndarray, step_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rollout` of one plan, arc by arc (same model, same results to ~1e-15 m)."""
    x, y, z, theta = pose0.tolist()
    positions, headings = [], []
    for speed, ascent, k in zip(v.tolist(), w.tolist(), curvature.tolist(), strict=True):
        turn = k * speed * step_s
        half = 0.5 * turn
        chord = speed * step_s * (math.sin(half) / half if half != 0.0 else 1.0)
        x += chord * math.cos(theta + half)
        y += chord * math.sin(theta + half)
        z += ascent * step_s
        theta += turn
        positions.append((x, y, z))
        headings.append(theta)
    return np.array(positions).reshape(-1, 3), np.array(headings)


def rollout(
    pose0: np.ndarray, v: np.ndarray, w: np.ndarray, curvature: np.ndarray, step_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and headings after each of N constant-input arcs.

    ``pose0`` is (x, y, z, θ) in m, m, m, rad; ``v``, ``w``, ``curvature`` are (..., N) (leading
    axes broadcast for batches). Returns positions (..., N, 3) in m and headings (..., N) in rad
    at transition points 1..N (point 0, the start, is not included).
    """
    pose0 = np.asarray(pose0, dtype=float)
    v, w, curvature = (np.asarray(a, dtype=float) for a in (v, w, curvature))
    single = pose0.ndim == 1 and v.ndim == 1 and v.shape == w.shape == curvature.shape
    if single and v.size <= SCALAR_ROLLOUT_MAX_STEPS:
        return _rollout_scalar(pose0, v, w, curvature, step_s)
    turn = curvature * v * step_s
    theta_after = pose0[..., 3:4] + np.cumsum(turn, axis=-1)
    half = 0.5 * turn
    chord = v * step_s * sinc(half)
    mid_heading = theta_after - half
    shape = np.broadcast_shapes(turn.shape, w.shape, (*pose0.shape[:-1], 1))
    positions = np.empty((*shape, 3))
    positions[..., 0] = pose0[..., 0:1] + np.cumsum(chord * np.cos(mid_heading), axis=-1)
    positions[..., 1] = pose0[..., 1:2] + np.cumsum(chord * np.sin(mid_heading), axis=-1)
    positions[..., 2] = pose0[..., 2:3] + np.cumsum(w * step_s, axis=-1)
    if theta_after.shape != shape:
        theta_after = np.broadcast_to(theta_after, shape).copy()
    return positions, theta_after


def rollout_gimbal(phi0: float, rate: np.ndarray, step_s: float) -> np.ndarray:
    """Gimbal headings at transition points 1..N for rates ``rate`` (..., N) rad/s, rad."""
    return np.asarray(phi0, dtype=float)[..., None] + np.cumsum(np.asarray(rate) * step_s, axis=-1)


def rollout_sx(
    pose0: ca.SX, v: ca.SX, w: ca.SX, curvature: ca.SX, step_s: float | ca.SX
) -> tuple[list[ca.SX], list[ca.SX]]:
    """CasADi form of :func:`rollout`: lists of N positions (3×1) and N headings (scalars)."""
    x, y, z, theta = pose0[0], pose0[1], pose0[2], pose0[3]
    positions, headings = [], []
    for k in range(v.numel()):
        turn = curvature[k] * v[k] * step_s
        chord = v[k] * step_s * sinc_sx(turn / 2.0)
        x = x + chord * ca.cos(theta + turn / 2.0)
        y = y + chord * ca.sin(theta + turn / 2.0)
        z = z + w[k] * step_s
        theta = theta + turn
        positions.append(ca.vertcat(x, y, z))
        headings.append(theta)
    return positions, headings


def sample_arc(
    pose_start: np.ndarray, v: float, w: float, curvature: float, elapsed_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State along one arc at times ``elapsed_s`` (M,) after its start.

    Returns position (M, 3) m, velocity (M, 3) m/s, acceleration (M, 3) m/s² (the centripetal
    K·v² normal to the heading) and heading (M,) rad — the feed-forward for the flight controller.
    """
    tau = np.asarray(elapsed_s, dtype=float)
    theta0 = float(pose_start[3])
    turn = curvature * v * tau
    chord = v * tau * sinc(turn / 2.0)
    heading = theta0 + turn
    position = np.stack(
        [
            pose_start[0] + chord * np.cos(theta0 + turn / 2.0),
            pose_start[1] + chord * np.sin(theta0 + turn / 2.0),
            pose_start[2] + w * tau,
        ],
        axis=-1,
    )
    velocity = np.stack([v * np.cos(heading), v * np.sin(heading), np.full_like(tau, w)], axis=-1)
    centripetal = curvature * v * v
    acceleration = np.stack(
        [-centripetal * np.sin(heading), centripetal * np.cos(heading), np.zeros_like(tau)], axis=-1
    )
    return position, velocity, acceleration, heading


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Angle wrapped to [−π, π), rad."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi
