"""Descriptors on disk and the bounded spectra cache: the same similarities, flat memory."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.mapping.appearance import PanoramaAppearance, _spectra, describe
from pipetopo.mapping.descriptor_store import DescriptorStore

CONFIG = default_config().identify


def descriptors(count: int, seed: int = 0) -> list:
    """Band-pass descriptors of random panoramas, with uncovered rows and dark openings."""
    rng = np.random.default_rng(seed)
    found = []
    for k in range(count):
        image = cv2.GaussianBlur(rng.random((60, 720)).astype(np.float32), (0, 0), 2.0)
        image = 0.2 + 0.6 * (image - image.min()) / (image.max() - image.min())
        image[:, 100 + 7 * k : 160 + 7 * k] = 0.01  # an exit opening: masked out
        valid = np.ones(image.shape, bool)
        valid[-8 - k % 5 :] = False  # the robot body
        found.append(describe(image, valid, 2.0, float(rng.uniform(-180, 180)), CONFIG))
    return found


def test_a_stored_descriptor_reads_back_exactly(tmp_path: Path) -> None:
    originals = descriptors(4)
    with DescriptorStore(tmp_path) as store:
        stored = [store.add(d) for d in originals]
        for d, s in zip(reversed(originals), reversed(stored), strict=True):
            back = s.load()
            assert back.values.tobytes() == d.values.tobytes()
            assert np.array_equal(back.mask, d.mask) and back.mask.dtype == bool
            assert (back.heading_left_deg, back.px_per_deg, s.shape) == (
                d.heading_left_deg,
                d.px_per_deg,
                d.values.shape,
            )
        # Valid values as float64 and the mask as bits: smaller than the arrays in memory.
        assert store.bytes_written < sum(d.values.nbytes for d in originals)


def test_the_store_leaves_no_file(tmp_path: Path) -> None:
    store = DescriptorStore(tmp_path)
    store.add(descriptors(1)[0])
    assert os.listdir(tmp_path) == []  # unlinked from the start: nothing to publish
    store.close()
    with pytest.raises(ValueError):
        store.add(descriptors(1)[0])


def test_stored_and_bounded_give_the_same_similarities(tmp_path: Path) -> None:
    originals = descriptors(8, seed=3)
    pairs = [(i, j) for i in range(8) for j in range(8)]
    reference = PanoramaAppearance(originals, cache_bytes=2**40)
    expected = [reference.similarity(i, j) for i, j in pairs]
    one = sum(s.nbytes for s in _spectra(originals[0]))
    with DescriptorStore(tmp_path) as store:
        # Room for three visits' spectra: most look-ups miss and recompute from disk.
        bounded = PanoramaAppearance([store.add(d) for d in originals], cache_bytes=3 * one)
        assert [bounded.similarity(i, j) for i, j in pairs] == expected
        assert len(bounded._spectra) <= 3 and bounded.misses > 8
        assert bounded.hits + bounded.misses == 2 * len(pairs)


def test_the_cache_keeps_the_recent_visits() -> None:
    originals = descriptors(5, seed=4)
    one = sum(s.nbytes for s in _spectra(originals[0]))
    model = PanoramaAppearance(originals, cache_bytes=3 * one)
    for j in (1, 2, 3, 4):
        model.similarity(0, j)  # visit 0 stays recent throughout
    assert list(model._spectra) == [3, 0, 4]
    misses = model.misses
    model.similarity(4, 0)
    assert model.misses == misses  # both still held
