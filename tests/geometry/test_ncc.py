"""Shifted NCC: against a direct computation, and prepared bands give the very same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pipetopo.geometry.ncc import prepare_band, shift_ncc, shift_ncc_pairs, shift_ncc_prepared


def _direct(first: np.ndarray, second: np.ndarray, shift: int) -> float:
    """Zero-mean NCC of the overlap of ``second[:, j]`` with ``first[:, j - shift]``."""
    width = first.shape[1]
    lo, hi = max(0, shift), min(width, width + shift)
    a = first[:, lo - shift : hi - shift].astype(np.float64).ravel()
    b = second[:, lo:hi].astype(np.float64).ravel()
    a, b = a - a.mean(), b - b.mean()
    denominator = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / denominator) if denominator > 1e-12 else 0.0


@pytest.mark.parametrize("seed", range(3))
def test_shift_ncc_is_the_ncc_of_each_overlap(seed: int) -> None:
    rng = np.random.default_rng(seed)
    first = rng.random((9, 40)).astype(np.float32)
    second = np.roll(first, 7, axis=1) + 0.1 * rng.random((9, 40)).astype(np.float32)
    shifts = np.arange(-30, 31)
    scores = shift_ncc(first, second, shifts)
    assert np.allclose(scores, [_direct(first, second, int(d)) for d in shifts], atol=1e-9)
    assert shifts[int(np.argmax(scores))] == 7


@pytest.mark.parametrize(("height", "width"), [(1, 2), (5, 33), (60, 400), (120, 650)])
def test_prepared_bands_give_shift_ncc_exactly(height: int, width: int) -> None:
    # The two largest exceed numpy's 256 KiB threshold for multiplying temporaries in place.
    rng = np.random.default_rng(height * 1000 + width)
    images = [rng.random((height, width)).astype(np.float32) for _ in range(3)]
    images[2][:] = 0.5  # no variance: NCC 0
    prepared = [prepare_band(image) for image in images]
    shifts = rng.integers(-(width - 1), width, size=25)
    for i, j in ((0, 1), (1, 0), (1, 2), (2, 2)):
        expected = shift_ncc(images[i], images[j], shifts)
        assert np.array_equal(shift_ncc_prepared(prepared[i], prepared[j], shifts), expected)


def test_unequal_images_and_too_wide_shifts_are_refused() -> None:
    with pytest.raises(ValueError, match="equal"):
        shift_ncc_prepared(prepare_band(np.zeros((3, 4))), prepare_band(np.zeros((3, 5))), np.array([0]))
    with pytest.raises(ValueError, match="smaller than the width"):
        shift_ncc(np.zeros((3, 4)), np.zeros((3, 4)), np.array([4]))


@pytest.mark.parametrize(("height", "width"), [(1, 2), (7, 41), (38, 271)])
def test_pairs_at_once_give_each_pairs_numbers_exactly(height: int, width: int) -> None:
    # One inverse DFT and one NCC pass for all pairs, each at its own shifts (padded inside).
    rng = np.random.default_rng(height + width)
    images = [rng.random((height, width)).astype(np.float32) for _ in range(5)]
    images[3][:] = 0.25  # no variance: NCC 0
    prepared = [prepare_band(image) for image in images]
    pairs = [(prepared[k], prepared[(k + 1) % 5]) for k in range(5)]
    shifts = []
    for _ in pairs:
        low = int(rng.integers(-(width - 1), width))
        shifts.append(np.arange(low, min(width - 1, low + int(rng.integers(0, 30))) + 1))
    found = shift_ncc_pairs(pairs, shifts)
    assert [f.shape for f in found] == [s.shape for s in shifts]
    for scores, (first, second), window in zip(found, pairs, shifts, strict=True):
        assert np.array_equal(scores, shift_ncc_prepared(first, second, window))
    assert shift_ncc_pairs([], []) == []
