"""The closed-form arc model against numerical integration of the unicycle ODE."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from lightcrew.controllers.arc_model import (
    _rollout_scalar,
    rollout,
    rollout_gimbal,
    rollout_sx,
    sample_arc,
)


def _integrate(pose0, v, w, curvature, step_s, substeps=2000):
    """RK4 on ẋ = v cos θ, ẏ = v sin θ, ż = w, θ̇ = K v with inputs held per step."""
    state = np.array(pose0, dtype=float)
    out = []

    def f(s, vk, wk, kk):
        return np.array([vk * np.cos(s[3]), vk * np.sin(s[3]), wk, kk * vk])

    h = step_s / substeps
    for vk, wk, kk in zip(v, w, curvature, strict=True):
        for _ in range(substeps):
            k1 = f(state, vk, wk, kk)
            k2 = f(state + h / 2 * k1, vk, wk, kk)
            k3 = f(state + h / 2 * k2, vk, wk, kk)
            k4 = f(state + h * k3, vk, wk, kk)
            state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(state.copy())
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_form_matches_numerical_integration(seed):
    rng = np.random.default_rng(seed)
    n = 8
    v = rng.uniform(0.0, 1.5, n)
    w = rng.uniform(-1.0, 1.0, n)
    curvature = rng.uniform(-1.5, 1.5, n)
    curvature[2] = 0.0  # a straight arc, the sinc's removable singularity
    pose0 = np.array([1.0, -2.0, 1.5, rng.uniform(-np.pi, np.pi)])
    positions, headings = rollout(pose0, v, w, curvature, 0.5)
    reference = _integrate(pose0, v, w, curvature, 0.5)
    np.testing.assert_allclose(positions, reference[:, :3], atol=1e-9)
    np.testing.assert_allclose(headings, reference[:, 3], atol=1e-9)


def test_casadi_rollout_equals_numpy_rollout():
    rng = np.random.default_rng(3)
    n = 6
    v, w, curvature = rng.uniform(0, 1.5, n), rng.uniform(-1, 1, n), rng.uniform(-1.5, 1.5, n)
    curvature[0] = 0.0
    pose0 = np.array([0.5, 0.2, 1.0, 0.7])
    sx_v, sx_w, sx_k, sx_pose = (ca.SX.sym(name, size) for name, size in
                                 (("v", n), ("w", n), ("K", n), ("pose", 4)))  # fmt: skip
    positions, headings = rollout_sx(sx_pose, sx_v, sx_w, sx_k, 0.5)
    function = ca.Function("f", [sx_pose, sx_v, sx_w, sx_k], [ca.vertcat(*positions), *headings])
    values = function(pose0, v, w, curvature)
    expected_positions, expected_headings = rollout(pose0, v, w, curvature, 0.5)
    np.testing.assert_allclose(values[0].full().reshape(n, 3), expected_positions, atol=1e-12)
    np.testing.assert_allclose([float(h) for h in values[1:]], expected_headings, atol=1e-12)
    jacobian = ca.Function(
        "j", [sx_pose, sx_v, sx_w, sx_k], [ca.jacobian(ca.vertcat(*positions), sx_k)]
    )
    assert np.all(np.isfinite(jacobian(pose0, v, w, np.zeros(n)).full()))


def test_sample_arc_is_consistent_with_the_rollout_and_its_derivatives():
    pose0 = np.array([0.0, 0.0, 1.0, 0.3])
    v, w, curvature, step = 1.2, 0.4, 0.9, 0.5
    tau = np.linspace(0.0, step, 501)
    position, velocity, acceleration, heading = sample_arc(pose0, v, w, curvature, tau)
    end_position, end_heading = rollout(pose0, [v], [w], [curvature], step)
    np.testing.assert_allclose(position[-1], end_position[0], atol=1e-12)
    assert heading[-1] == pytest.approx(end_heading[0])
    dt = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(position, dt, axis=0)[1:-1], velocity[1:-1], atol=1e-5)
    np.testing.assert_allclose(
        np.gradient(velocity, dt, axis=0)[1:-1], acceleration[1:-1], atol=1e-5
    )
    np.testing.assert_allclose(np.linalg.norm(acceleration, axis=1), curvature * v * v)


def test_gimbal_rollout_integrates_rates():
    np.testing.assert_allclose(rollout_gimbal(0.5, [0.2, -0.4, 0.0], 0.5), [0.6, 0.4, 0.4])


@pytest.mark.parametrize("n", [8, 40])
def test_single_plan_loop_equals_the_batched_form(n):
    """Short single plans take a plain loop, batches the vectorised form: same positions."""
    rng = np.random.default_rng(11)
    v, w, curvature = rng.uniform(-0.5, 1.5, n), rng.uniform(-1, 1, n), rng.uniform(-1.5, 1.5, n)
    curvature[1] = 0.0
    pose0 = np.array([0.5, -0.2, 1.0, 2.7])
    single = rollout(pose0, v, w, curvature, 0.5)
    batched = rollout(pose0[None], v[None], w[None], curvature[None], 0.5)
    loop = _rollout_scalar(pose0, v, w, curvature, 0.5)
    for got in (single, loop):
        np.testing.assert_allclose(got[0], batched[0][0], atol=1e-12)
        np.testing.assert_allclose(got[1], batched[1][0], atol=1e-12)
