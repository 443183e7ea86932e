"""Lighting scores on synthetic images with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from lightcrew.evaluation import light_metrics as lm


def test_luma_of_uint8_and_float_agree() -> None:
    grey = np.full((4, 5, 3), 128, dtype=np.uint8)
    assert lm.luma(grey) == pytest.approx(np.full((4, 5), 128 / 255))
    assert lm.luma(grey.astype(float) / 255) == pytest.approx(lm.luma(grey))
    with pytest.raises(ValueError, match="image"):
        lm.luma(np.zeros(3))


def test_exposure_counts_clipped_and_crushed() -> None:
    image = np.full((10, 10), 0.5)
    image[0, :] = 1.0  # 10 clipped
    image[1, :5] = 0.0  # 5 crushed
    result = lm.exposure(image, np.ones((10, 10), bool))
    assert result.clipped_pct == pytest.approx(10.0)
    assert result.crushed_pct == pytest.approx(5.0)
    assert result.mean == pytest.approx((10 * 1.0 + 80 * 0.5 + 5 * 0.5) / 100)
    assert np.isnan(lm.exposure(image, np.zeros((10, 10), bool)).mean)


def test_uniformity_is_min_over_mean() -> None:
    lux = np.array([[100.0, 200.0], [300.0, 400.0]])
    mask = np.array([[True, True], [True, False]])
    assert lm.uniformity_u0(lux, mask) == pytest.approx(100.0 / 200.0)


def test_key_fill_ratio_recovers_a_known_ratio() -> None:
    rng = np.random.default_rng(3)
    fill = rng.uniform(0.05, 0.2, size=(20, 20))
    key = 3.0 * fill
    key[0, 0] = 0.0  # unlit by the key: ignored
    mask = np.ones((20, 20), bool)
    assert lm.key_fill_ratio(key, fill, mask) == pytest.approx(3.0)
    assert np.isnan(lm.key_fill_ratio(np.zeros((4, 4)), np.zeros((4, 4)), np.ones((4, 4), bool)))


def test_rim_index_sees_an_outline() -> None:
    mask = np.zeros((30, 30), bool)
    mask[5:25, 5:25] = True
    rim = np.zeros((30, 30))
    rim[mask] = 0.05
    edge = mask & ~np.pad(mask[1:-1, 1:-1] & mask[2:, 1:-1] & mask[:-2, 1:-1], 1)
    rim[edge] = 0.5
    assert lm.rim_index(rim, mask, band_px=1) > 5.0
    flat = np.where(mask, 0.2, 0.0)
    assert lm.rim_index(flat, mask) == pytest.approx(1.0)


def test_shadows_area_and_contrast() -> None:
    shading_map = np.ones((10, 10))
    shading_map[:, :3] = 0.2  # 30 % of the region in a shadow at 20 % of the lit level
    result = lm.shadows(shading_map, np.ones((10, 10), bool))
    assert result.area_pct == pytest.approx(30.0)
    assert result.contrast == pytest.approx(0.8)
    none = lm.shadows(np.ones((5, 5)), np.ones((5, 5), bool))
    assert none.area_pct == 0.0 and none.contrast == 0.0


def test_shading_divides_out_albedo() -> None:
    albedo = np.array([[0.2, 0.8]])
    light = np.array([[0.5, 0.5]])
    assert lm.shading(albedo * light, albedo) == pytest.approx(light)


def test_pixels_of_counts_ids_and_dose_integrates() -> None:
    seg = np.array([[1, 2, 3], [3, 3, -1]])
    assert lm.pixels_of(seg, np.array([3, 7])) == 3
    assert lm.light_dose_lux_h(np.full(3600, 100.0), dt_s=1.0) == pytest.approx(100.0)
    with pytest.raises(ValueError):
        lm.light_dose_lux_h(np.ones(3), dt_s=0.0)


def test_grid_means_keep_only_whole_cells() -> None:
    values = np.arange(36, dtype=float).reshape(6, 6)
    mask = np.ones((6, 6), bool)
    mask[0, 0] = False  # spoils the top-left 3x3 cell
    means = lm.grid_means(values, mask, 3)
    assert means == pytest.approx(
        [values[:3, 3:].mean(), values[3:, :3].mean(), values[3:, 3:].mean()]
    )
    assert lm.grid_means(values, np.zeros((6, 6), bool), 2).size == 0
    with pytest.raises(ValueError):
        lm.grid_means(values, mask[:5], 3)


def test_u0_on_a_grid_ignores_a_single_dark_pixel() -> None:
    lux = np.full((16, 16), 100.0)
    lux[5, 5] = 0.0
    mask = np.ones((16, 16), bool)
    assert lm.uniformity_u0(lux, mask) == 0.0
    cells = lm.grid_means(lux, mask, 8)
    assert lm.uniformity_u0(cells, np.ones(cells.shape, bool)) == pytest.approx(
        (100.0 * 63 / 64) / np.mean([100.0 * 63 / 64, 100.0, 100.0, 100.0])
    )
