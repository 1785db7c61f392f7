"""Darkness against the lit walls: the row quartiles, the image darkness and the box means
against the plain NumPy/OpenCV formulas they replace (bit for bit)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipetopo.geometry.exits_darkness import RowDarkness, _box_means, upper_quartiles
from pipetopo.geometry.panorama import Panorama


def _rows(seed: int, levels: bool) -> tuple[np.ndarray, np.ndarray]:
    """Random rows of every valid count modulo 4, some full, some empty, ties when ``levels``."""
    rng = np.random.default_rng(seed)
    height, width = 64, int(rng.integers(40, 140))
    values = rng.random((height, width)).astype(np.float32)
    if levels:  # 8-bit levels, as the panoramas exits are found in: many ties
        values = (np.rint(values * 255) / 255).astype(np.float32)
    valid = rng.random((height, width)) < rng.uniform(0.05, 1.0, (height, 1))
    valid[:8] = True
    valid[8:10] = False
    for row in range(10, 18):  # exactly 1..8 valid values
        valid[row] = False
        valid[row, rng.choice(width, row - 9, replace=False)] = True
    return values, valid


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("levels", [False, True])
def test_upper_quartiles_are_numpys_percentiles_bit_for_bit(seed: int, levels: bool) -> None:
    values, valid = _rows(seed, levels)
    found = upper_quartiles(values, valid)
    for row in range(values.shape[0]):
        if valid[row].any():
            expected = np.float64(np.percentile(values[row][valid[row]], 75))
            assert found[row].tobytes() == expected.tobytes(), row
        else:
            assert np.isnan(found[row])


def test_rows_with_a_non_finite_value_are_numpys_percentiles_too() -> None:
    values, valid = _rows(7, False)
    values[0, 3] = np.nan
    values[1, 5] = np.inf
    values[20, np.flatnonzero(valid[20])[0]] = -np.inf
    values[21, ~valid[21]] = np.nan  # invalid values are never read
    with np.errstate(invalid="ignore"):
        found = upper_quartiles(values, valid)
        expected = [np.percentile(values[r][valid[r]], 75) if valid[r].any() else np.nan for r in range(22)]
    np.testing.assert_array_equal(found[:22], expected)
    assert np.isnan(found[0])


def _panorama(seed: int) -> Panorama:
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.random((90, 720)).astype(np.float32), (0, 0), 3.0)
    image = np.rint(np.clip(image * 1.6 - 0.3, 0, 1) * 255).astype(np.float32) / 255
    valid = np.ones(image.shape, bool)
    valid[-12:] = False
    valid[:6, 200:340] = False  # a gap at the top: partly covered rows
    valid[40:44, 500:530] = False
    image[~valid] = 0.0
    return Panorama("v", image, valid, 2.0, 0.0, (0.0,), 0.0, "cylinder", (), True, 1.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_row_darkness_is_the_plain_formula(seed: int) -> None:
    panorama = _panorama(seed)
    floor = 1e-3
    rows = RowDarkness(panorama, floor)
    sample, sample_valid = panorama.image[:, ::4], panorama.valid[:, ::4]
    quartile = np.full(panorama.image.shape[0], np.nan)
    for row in np.flatnonzero(panorama.valid.any(axis=1)):
        if sample_valid[row].any():
            quartile[row] = np.percentile(sample[row, sample_valid[row]], 75)
        else:
            quartile[row] = np.percentile(panorama.image[row, panorama.valid[row]], 75)
    np.testing.assert_array_equal(rows.reference, np.log(quartile + floor))
    with np.errstate(divide="ignore", invalid="ignore"):
        plain = rows.reference[:, None] - np.log(panorama.image.astype(np.float64) + floor)
    known = panorama.valid & np.isfinite(plain)
    darkness, found_known = rows.image_darkness()
    np.testing.assert_array_equal(found_known, known)
    assert darkness.tobytes() == np.where(known, plain, 0.0).tobytes()


@pytest.mark.parametrize("size", [3, 8, 15])
def test_box_means_are_the_float_sums_over_the_float_counts(size: int) -> None:
    rows = RowDarkness(_panorama(2), 1e-3)
    values, known = rows.image_darkness()
    width = values.shape[1]
    padded = np.concatenate([values[:, -size:], values, values[:, :size]], axis=1)
    weight = np.concatenate([known[:, -size:], known, known[:, :size]], axis=1).astype(np.float64)
    total = cv2.boxFilter(padded, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    count = cv2.boxFilter(weight, -1, (size, size), normalize=False, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = np.where(count > 0.8 * size * size, total / count, np.nan)[:, size : size + width]
    found = _box_means(values, known, size)
    assert np.isnan(found).any() and np.isfinite(found).any()
    np.testing.assert_array_equal(found, expected)


@pytest.mark.parametrize("column", [0, 3, 300, 716, 719])
def test_core_darkness_is_the_plain_formula_wrapping_or_not(column: int) -> None:
    panorama = _panorama(3)
    rows = RowDarkness(panorama, 1e-3)
    half = 5
    columns = np.arange(column - half, column + half + 1) % panorama.width
    core_valid = panorama.valid[:, columns]
    counts = core_valid.sum(axis=1)
    log_core = np.log(panorama.image[:, columns].astype(np.float64) + 1e-3)
    with np.errstate(invalid="ignore"):
        mean = np.where(counts > 0, np.where(core_valid, log_core, 0.0).sum(axis=1) / counts, np.nan)
    found = rows.core_darkness(column, 4.0 * half)
    assert found.tobytes() == (rows.reference - mean).tobytes()
