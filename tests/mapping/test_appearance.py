"""Masked circular NCC of panoramas: similarity and relative heading."""

from __future__ import annotations

import math
import tracemalloc
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.mapping.appearance import PanoramaAppearance, describe, ncc

CONFIG = default_config().identify
PX_PER_DEG = 2.0


def texture(seed: int, height: int = 60) -> np.ndarray:
    rng = np.random.default_rng(seed)
    width = round(360 * PX_PER_DEG)
    image = cv2.GaussianBlur(rng.random((height, width)).astype(np.float32), (0, 0), 2.0)
    image = (image - image.min()) / (image.max() - image.min())
    return 0.2 + 0.6 * image


@pytest.mark.parametrize("shift_deg", [0.0, 25.0, 137.5, 301.0])
def test_rotated_view_is_found_with_its_heading(shift_deg: float) -> None:
    image = texture(1)
    valid = np.ones(image.shape, bool)
    valid[-10:] = False  # the robot body hides the bottom rows
    shift_px = round(shift_deg * PX_PER_DEG)
    rolled = np.roll(image, shift_px, axis=1)
    # Same scene, second visit: both panoramas say heading 40° at column 0.
    a = describe(image, valid, PX_PER_DEG, 40.0, CONFIG)
    b = describe(rolled, np.roll(valid, shift_px, axis=1), PX_PER_DEG, 40.0, CONFIG)
    score, rotation = ncc(a, b)
    assert score > 0.9  # half-degree shifts lose a little to resampling
    # Content moved right by shift_deg: it is seen shift_deg further clockwise.
    assert ((rotation + shift_deg + 180.0) % 360.0) - 180.0 == pytest.approx(0.0, abs=0.6)


def test_heading_left_enters_the_rotation() -> None:
    image = texture(2)
    valid = np.ones(image.shape, bool)
    a = describe(image, valid, PX_PER_DEG, 10.0, CONFIG)
    b = describe(image, valid, PX_PER_DEG, 70.0, CONFIG)
    score, rotation = ncc(a, b)
    assert score > 0.99 and rotation == pytest.approx(60.0, abs=0.5)


def test_different_scenes_score_low() -> None:
    valid = np.ones((60, 720), bool)
    a = describe(texture(3), valid, PX_PER_DEG, 0.0, CONFIG)
    b = describe(texture(4), valid, PX_PER_DEG, 0.0, CONFIG)
    assert ncc(a, b)[0] < 0.3


def test_exposure_change_does_not_matter() -> None:
    image = texture(5)
    valid = np.ones(image.shape, bool)
    a = describe(image, valid, PX_PER_DEG, 0.0, CONFIG)
    b = describe(np.clip(image * 0.5, 0, 1), valid, PX_PER_DEG, 0.0, CONFIG)
    assert ncc(a, b)[0] > 0.99


def test_missing_panoramas_give_no_evidence() -> None:
    valid = np.ones((60, 720), bool)
    model = PanoramaAppearance([describe(texture(6), valid, PX_PER_DEG, 0.0, CONFIG), None])
    score, rotation = model.similarity(0, 1)
    assert np.isnan(score) and np.isnan(rotation)
    assert model.similarity(0, 0)[0] > 0.99


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="one shape"):
        describe(np.zeros((10, 20)), np.ones((10, 21), bool), 1.0, 0.0, CONFIG)
    with pytest.raises(ValueError, match="no valid pixel"):
        describe(np.zeros((10, 720)), np.zeros((10, 720), bool), 2.0, 0.0, CONFIG)


def test_similarities_are_computed_once_and_the_cache_stays_bounded(monkeypatch: pytest.MonkeyPatch) -> None:
    from pipetopo.mapping import appearance

    valid = np.ones((60, 720), bool)
    descriptors = [describe(texture(20 + k), valid, PX_PER_DEG, 10.0 * k, CONFIG) for k in range(5)]
    pairs = [(i, j) for i in range(5) for j in range(5) if i != j]
    expected = {pair: ncc(descriptors[pair[0]], descriptors[pair[1]]) for pair in pairs}
    monkeypatch.setattr(appearance, "SIMILARITY_CACHE_ENTRIES", 7)
    model = PanoramaAppearance(descriptors)
    for pair in pairs + pairs[::-1] + pairs[-5:]:
        assert model.similarity(*pair) == expected[pair]  # the same numbers, cached or not
        assert len(model._results) <= 7
    assert model.reused == 7  # the reversed list's first seven: the seven pairs kept


@pytest.mark.parametrize("seed", [1, 2])
def test_the_descriptor_is_the_masked_mean_of_each_cell(seed: int) -> None:
    # describe() resizes mask and masked image as two channels of one resize: each must be the
    # area mean its own resize gives, whatever the invalid pixels hold (NaN here).
    rng = np.random.default_rng(seed)
    image = texture(seed, height=97).astype(np.float32)
    valid = rng.random(image.shape) > 0.2
    valid[:, 100:180] = False
    image[~valid] = np.nan
    config = CONFIG
    found = describe(image, valid, PX_PER_DEG, 0.0, config, "raw")
    rows, width = found.shape
    weight = cv2.resize(valid.astype(np.float32), (width, rows), interpolation=cv2.INTER_AREA)
    summed = cv2.resize(
        np.where(valid, image, 0.0).astype(np.float32), (width, rows), interpolation=cv2.INTER_AREA
    )
    small = summed / np.maximum(weight, 1e-9)
    mask = weight > 0.5
    assert np.array_equal(found.mask, mask) and 0 < mask.sum() < mask.size
    assert np.array_equal(
        found.values, np.where(mask, np.log(np.maximum(small, 1e-3)).astype(np.float64), 0.0)
    )


def test_an_exact_two_by_two_reduction_is_within_an_ulp_of_the_separate_resizes() -> None:
    # 96 rows x 720 columns onto 48 x 360: OpenCV's one-channel path sums such a reduction in
    # another order than the two-channel one describe() uses (1 ulp, found in review).
    rng = np.random.default_rng(5)
    image = texture(5, height=96).astype(np.float32)
    valid = rng.random(image.shape) > 0.2
    found = describe(image, valid, PX_PER_DEG, 0.0, CONFIG, "raw")
    rows, width = found.shape
    assert (rows * 2, width * 2) == image.shape
    weight = cv2.resize(valid.astype(np.float32), (width, rows), interpolation=cv2.INTER_AREA)
    summed = cv2.resize(
        np.where(valid, image, 0).astype(np.float32), (width, rows), interpolation=cv2.INTER_AREA
    )
    mask = weight > 0.5
    assert np.array_equal(found.mask, mask)
    expected = np.where(mask, np.log(np.maximum(summed / np.maximum(weight, 1e-9), 1e-3)), 0.0)
    np.testing.assert_allclose(found.values, expected, rtol=0, atol=1e-6)


def test_a_kept_similarity_costs_under_120_bytes(monkeypatch: pytest.MonkeyPatch) -> None:
    # Issue 16: up to SIMILARITY_CACHE_ENTRIES answers are kept; as tuples keyed by tuples each
    # took 253 B (50 MB at the bound), packed (one int key, one complex value) about 95 B.
    from pipetopo.mapping import appearance

    def answer(i: int, j: int) -> tuple[float, float]:
        return math.sin(0.37 * i + j), ((37 * i + 11 * j) % 3600) / 10.0 - 180.0 + 1e-9 * i

    monkeypatch.setattr(PanoramaAppearance, "_spectrum", lambda self, i: i)
    monkeypatch.setattr(appearance, "_ncc_spectra", lambda sa, sb, a, b: answer(sa, sb))
    model = PanoramaAppearance([SimpleNamespace(shape=(48, 360))] * 1000)
    pairs = [(i, j) for i in range(300, 400) for j in range(400, 460)]
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for pair in pairs:
            model.similarity(*pair)
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert held / len(pairs) < 120
    # The same numbers, computed or from the cache.
    assert [model.similarity(*pair) for pair in pairs] == [answer(*pair) for pair in pairs]
    assert model.reused == len(pairs)
