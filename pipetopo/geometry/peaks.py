"""Peaks of a 1-D signal: the part of ``scipy.signal.find_peaks`` the exit finders use.

``import scipy.signal`` costs 0.9 to 2.5 s (it loads most of SciPy), paid by every process
that finds exits, each ``--jobs`` worker included, for one function (docs/speed.md). This is the
same algorithm as SciPy's (``_local_maxima_1d``, ``_select_by_peak_distance``,
``_peak_prominences``, conditions applied in SciPy's order), so it gives the same peaks and
properties; tests/geometry/test_peaks.py checks it against SciPy.
"""

from __future__ import annotations

import math

import numpy as np


def find_peaks(x: np.ndarray, *, height: float | None = None, distance: float | None = None,
               prominence: float | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Indices of the local maxima of ``x`` that meet the conditions, and their properties.

    Parameters
    ----------
    x
        (n,) signal (taken as float64).
    height
        Minimum peak height (``properties["peak_heights"]``).
    distance
        Minimum distance between kept peaks in samples (>= 1); the higher peak wins.
    prominence
        Minimum prominence (``properties["prominences"]``, ``"left_bases"``, ``"right_bases"``).

    Returns
    -------
    peaks : ndarray of intp, shape (k,)
        A plateau's peak is its middle sample (the left one of two).
    properties : dict of (k,) arrays
    """
    x = np.asarray(x, order="C", dtype=np.float64)
    if x.ndim != 1:
        raise ValueError("`x` must be a 1-D array")
    if distance is not None and distance < 1:
        raise ValueError("`distance` must be greater or equal to 1")
    values = x.tolist()
    peaks = _local_maxima(values)
    properties: dict[str, np.ndarray] = {}
    if height is not None:
        heights = x[peaks]
        keep = height <= heights
        peaks, properties = peaks[keep], {"peak_heights": heights[keep]}
    if distance is not None:
        keep = _select_by_distance(peaks, x[peaks], distance)
        peaks = peaks[keep]
        properties = {key: array[keep] for key, array in properties.items()}
    if prominence is not None:
        properties.update(zip(("prominences", "left_bases", "right_bases"),
                              _prominences(values, peaks), strict=True))
        keep = prominence <= properties["prominences"]
        peaks = peaks[keep]
        properties = {key: array[keep] for key, array in properties.items()}
    return peaks, properties


def _local_maxima(x: list[float]) -> np.ndarray:
    """Middles of the samples or flat runs higher than both neighbours (not at either end)."""
    midpoints = []
    i, i_max = 1, len(x) - 1
    while i < i_max:
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < i_max and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                midpoints.append((i + ahead - 1) // 2)
                i = ahead
        i += 1
    return np.asarray(midpoints, dtype=np.intp)


def _select_by_distance(peaks: np.ndarray, priority: np.ndarray, distance: float) -> np.ndarray:
    """Which peaks to keep so that none is nearer than ``distance`` to a higher kept one."""
    size = peaks.shape[0]
    reach = math.ceil(distance)
    keep = np.ones(size, dtype=bool)
    order = np.argsort(priority)  # SciPy's call: its tie order is part of the result
    positions = peaks.tolist()
    for i in range(size - 1, -1, -1):
        j = int(order[i])
        if not keep[j]:
            continue
        k = j - 1
        while k >= 0 and positions[j] - positions[k] < reach:
            keep[k] = False
            k -= 1
        k = j + 1
        while k < size and positions[k] - positions[j] < reach:
            keep[k] = False
            k += 1
    return keep


def _prominences(x: list[float], peaks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each peak's prominence and the bases it is measured from (no window: SciPy's wlen=None)."""
    prominences = np.empty(peaks.shape[0], dtype=np.float64)
    left_bases = np.empty(peaks.shape[0], dtype=np.intp)
    right_bases = np.empty(peaks.shape[0], dtype=np.intp)
    last = len(x) - 1
    for number, peak in enumerate(peaks.tolist()):
        top = x[peak]
        i = left = peak
        left_min = top
        while i >= 0 and x[i] <= top:
            if x[i] < left_min:
                left_min, left = x[i], i
            i -= 1
        i = right = peak
        right_min = top
        while i <= last and x[i] <= top:
            if x[i] < right_min:
                right_min, right = x[i], i
            i += 1
        prominences[number] = top - max(left_min, right_min)
        left_bases[number], right_bases[number] = left, right
    return prominences, left_bases, right_bases
