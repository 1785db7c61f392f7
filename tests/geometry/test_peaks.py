"""pipetopo's find_peaks gives SciPy's peaks and properties for the conditions the exit finders use."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipetopo.geometry.peaks import find_peaks


def _signal(kind: int, rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(0, 400))
    if kind == 0:  # few levels: plateaus and ties everywhere
        return rng.integers(0, 5, n).astype(float)
    if kind == 1:  # a random walk: many peaks of every prominence
        return np.cumsum(rng.normal(size=n))
    return np.round(np.sin(np.arange(n) / rng.uniform(1, 20)) * rng.uniform(1, 5), 1)  # flat tops


@pytest.mark.parametrize("seed", range(4))
def test_the_same_peaks_and_properties_as_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for trial in range(150):
        x = _signal(trial % 3, rng)
        conditions = {}
        if rng.random() < 0.5:
            conditions["height"] = float(rng.normal())
        if rng.random() < 0.6:
            conditions["distance"] = float(rng.uniform(1, 30))
        if rng.random() < 0.6:
            conditions["prominence"] = float(rng.uniform(0, 2))
        expected, expected_properties = signal.find_peaks(x, **conditions)
        peaks, properties = find_peaks(x, **conditions)
        assert np.array_equal(peaks, expected), conditions
        assert properties.keys() == expected_properties.keys()
        for key, values in expected_properties.items():
            assert np.array_equal(properties[key], values) and properties[key].dtype == values.dtype


def test_a_plateau_peak_is_its_middle_and_ends_are_not_peaks() -> None:
    peaks, _ = find_peaks(np.array([5.0, 1.0, 3.0, 3.0, 3.0, 3.0, 0.0, 2.0, 2.0]))
    assert peaks.tolist() == [3]


def test_distance_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="distance"):
        find_peaks(np.zeros(5), distance=0.5)
