"""The avoidance function of the paper (``../shared/method.md`` §3), NumPy and CasADi.

``A(d) = (min{0, (d − r_s)/(d − r_a)})²`` with safety radius ``r_s`` > avoidance radius ``r_a``:
zero for ``d ≥ r_s``, growing to infinity as ``d ↓ r_a`` — and, read literally, **zero again**
for ``d < r_a``. The paper therefore adds hard constraints ``r_a − d ≤ 0``. An optimiser whose
iterate lands inside ``r_a`` would see no cost pushing it out, so this module uses a *guarded*
form: identical to ``A`` for ``d ≥ r_a + guard``, and below that the residual
``ρ(d) = min{0, (d − r_s)/(d − r_a)}`` continues along its tangent at ``r_a + guard`` (C¹), so
the cost keeps growing as ``d`` decreases, inside ``r_a`` too. ``A = ρ²``; the residual form is
what the Gauss-Newton solver linearises.

The same function with ``(d_s, d_a)`` instead of ``(r_s, r_a)`` is the view-pyramid term of the
follower problem.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

DEFAULT_GUARD_FRACTION = 0.05
"""Guard width as a fraction of ``r_s − r_a``: the tangent extension starts this far above r_a."""


def avoidance_residual(
    d: np.ndarray, r_s: float, r_a: float, guard_fraction: float = DEFAULT_GUARD_FRACTION
) -> np.ndarray:
    """Guarded residual ρ(d) ≤ 0 with A = ρ², unitless; exact above the guard."""
    d = np.asarray(d, dtype=float)
    d_guard = r_a + guard_fraction * (r_s - r_a)
    exact = np.minimum(0.0, (d - r_s) / np.maximum(d - r_a, d_guard - r_a))
    at_guard = (d_guard - r_s) / (d_guard - r_a)
    slope = (r_s - r_a) / (d_guard - r_a) ** 2
    return np.where(d >= d_guard, exact, at_guard + slope * (d - d_guard))


def avoidance(
    d: np.ndarray, r_s: float, r_a: float, guard_fraction: float = DEFAULT_GUARD_FRACTION
) -> np.ndarray:
    """Guarded avoidance cost A(d) = ρ(d)², unitless."""
    return avoidance_residual(d, r_s, r_a, guard_fraction) ** 2


def avoidance_paper(d: np.ndarray, r_s: float, r_a: float) -> np.ndarray:
    """The paper's literal A(d) (zero inside r_a), for reference and tests."""
    d = np.asarray(d, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.minimum(0.0, (d - r_s) / (d - r_a)) ** 2
    return np.where(d > r_a, value, 0.0)


def avoidance_residual_sx(
    d: ca.SX, r_s: ca.SX | float, r_a: ca.SX | float, guard_fraction: float = DEFAULT_GUARD_FRACTION
) -> ca.SX:
    """CasADi form of :func:`avoidance_residual` (``r_s``, ``r_a`` may be parameters)."""
    d_guard = r_a + guard_fraction * (r_s - r_a)
    exact = ca.fmin(0.0, (d - r_s) / ca.fmax(d - r_a, d_guard - r_a))
    at_guard = (d_guard - r_s) / (d_guard - r_a)
    slope = (r_s - r_a) / (d_guard - r_a) ** 2
    return ca.if_else(d >= d_guard, exact, at_guard + slope * (d - d_guard))


def avoidance_curvature_weight_sx(
    d: ca.SX, r_s: ca.SX | float, r_a: ca.SX | float, guard_fraction: float = DEFAULT_GUARD_FRACTION
) -> ca.SX:
    """Hessian weight ``1 + ρ·ρ''/ρ'²`` of a barrier residual, for the generalised Gauss-Newton.

    A(d) = ρ(d)² is convex in d, with A'' = 2ρ'² + 2ρρ''. Plain Gauss-Newton keeps only 2ρ'²
    and so underestimates the barrier's curvature (by up to 3× at r_a), which makes a
    fixed-iteration SQP overshoot near obstacles. ρρ''/ρ'² = 2(r_s − d)/(r_s − r_a) above the
    guard (0 on the linear guard extension and beyond r_s); scaling the residual's Jacobian
    row by sqrt of this weight in JᵀJ restores the exact curvature in d, still positive definite.
    """
    d_guard = r_a + guard_fraction * (r_s - r_a)
    curvature = 2.0 * (r_s - ca.fmin(d, r_s)) / (r_s - r_a)
    return ca.if_else(d >= d_guard, 1.0 + curvature, 1.0)
