"""The state estimate: truth by default; seeded noise, bias, drift and latency on demand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lightcrew.sim.estimator import EstimatorNoise, StateEstimator
from lightcrew.sim.fleet import Fleet, UavSpec


@pytest.fixture(scope="module")
def fleet() -> Fleet:
    return Fleet.build(
        [UavSpec("a", "camera", (1.0, 2.0, 3.0)), UavSpec("b", "light", (4.0, 0.0, 2.0))]
    )


def moving_data(fleet: Fleet) -> mujoco.MjData:
    data = mujoco.MjData(fleet.model)
    fleet.reset(data)
    for u in fleet.uavs:
        data.qvel[u.qvel_adr : u.qvel_adr + 6] = (0.5, -0.2, 0.1, 0.3, -0.1, 0.2)
    mujoco.mj_forward(fleet.model, data)
    return data


def test_default_estimate_is_the_truth(fleet: Fleet) -> None:
    data = moving_data(fleet)
    est = StateEstimator(fleet.uavs, fleet.model.opt.timestep)
    est.reset(data)
    for _ in range(20):
        mujoco.mj_step(fleet.model, data)
        states = est.update(data)
        for u, s in zip(fleet.uavs, states, strict=True):
            a, v = u.qpos_adr, u.qvel_adr
            assert s.position_m == tuple(data.qpos[a : a + 3])
            assert s.quaternion == tuple(data.qpos[a + 3 : a + 7])
            assert s.velocity_m_s == tuple(data.qvel[v : v + 3])
            assert s.body_rates_rad_s == tuple(data.qvel[v + 3 : v + 6])
            assert s.gimbal_yaw_rad == data.qpos[u.gimbal_yaw_qpos_adr]
            assert s.time_s == data.time


def test_noise_statistics_and_per_uav_models(fleet: Fleet) -> None:
    data = moving_data(fleet)
    noise = EstimatorNoise(
        position_std_m=0.01, velocity_std_m_s=0.05, gyro_std_rad_s=0.02, attitude_std_rad=0.01
    )
    est = StateEstimator(fleet.uavs, 0.002, {"a": noise}, seed=3)
    est.reset(data)
    pos, vel, rates, quat_err = [], [], [], []
    for _ in range(4000):
        a, b = est.update(data)
        pos.append(np.subtract(a.position_m, data.qpos[0:3]))
        vel.append(np.subtract(a.velocity_m_s, data.qvel[0:3]))
        rates.append(np.subtract(a.body_rates_rad_s, data.qvel[3:6]))
        quat_err.append(2 * np.arccos(min(1.0, abs(np.dot(a.quaternion, data.qpos[3:7])))))
        assert b.position_m == tuple(data.qpos[9:12])  # "b" has no noise model: truth
    assert np.std(pos, axis=0) == pytest.approx([0.01] * 3, rel=0.1)
    assert np.abs(np.mean(pos, axis=0)).max() < 0.001
    assert np.std(vel, axis=0) == pytest.approx([0.05] * 3, rel=0.1)
    assert np.std(rates, axis=0) == pytest.approx([0.02] * 3, rel=0.1)
    # Rotation angle of a 3-axis 0.01 rad error: a Maxwell distribution, mean 0.01·√(8/π).
    assert np.mean(quat_err) == pytest.approx(0.01 * np.sqrt(8 / np.pi), rel=0.1)


def test_bias_drift_and_latency(fleet: Fleet) -> None:
    model = fleet.model
    data = moving_data(fleet)
    est = StateEstimator(
        fleet.uavs,
        0.002,
        EstimatorNoise(position_bias_std_m=0.1, gyro_bias_std_rad_s=0.05, latency_s=0.02),
        seed=1,
    )
    est.reset(data)
    truth, estimates = [], []
    for _ in range(100):
        mujoco.mj_step(model, data)
        truth.append(data.qpos[0:3].copy())
        estimates.append(np.array(est.update(data)[0].position_m))
    bias = estimates[50] - truth[40]
    assert np.linalg.norm(bias) > 0.01
    # 0.02 s = 10 steps late, offset by a constant bias.
    for k in range(10, 100):
        assert estimates[k] - truth[k - 10] == pytest.approx(bias, abs=1e-12)
    drift = StateEstimator(fleet.uavs, 0.002, EstimatorNoise(position_drift_m_sqrt_s=0.1), seed=1)
    drift.reset(data)
    offsets = [np.subtract(drift.update(data)[0].position_m, data.qpos[0:3]) for _ in range(2500)]
    # A random walk: after 5 s the offset spreads like 0.1·√5 per axis; it is far from white.
    assert 0.02 < np.abs(offsets[-1]).max() < 1.5
    assert np.abs(np.diff(offsets, axis=0)).max() < 0.02


def test_same_seed_same_estimates_and_reset_replays(fleet: Fleet) -> None:
    data = moving_data(fleet)
    noise = EstimatorNoise(position_std_m=0.01, gyro_bias_std_rad_s=0.01)

    def run(seed: int) -> list:
        est = StateEstimator(fleet.uavs, 0.002, noise, seed=seed)
        est.reset(data)
        return [est.update(data) for _ in range(50)]

    assert run(7) == run(7)
    assert run(7) != run(8)
    est = StateEstimator(fleet.uavs, 0.002, noise, seed=7)
    est.reset(data)
    first = [est.update(data) for _ in range(10)]
    est.reset(data)
    assert [est.update(data) for _ in range(10)] == first


def test_invalid_noise_models(fleet: Fleet) -> None:
    with pytest.raises(ValueError, match=">= 0"):
        EstimatorNoise(position_std_m=-1.0)
    with pytest.raises(ValueError, match="multiple of the physics"):
        StateEstimator(fleet.uavs, 0.002, EstimatorNoise(latency_s=0.003))
    with pytest.raises(ValueError, match="unknown UAVs"):
        StateEstimator(fleet.uavs, 0.002, {"ghost": EstimatorNoise()})
    assert EstimatorNoise().noiseless and not EstimatorNoise(latency_s=0.01).noiseless
