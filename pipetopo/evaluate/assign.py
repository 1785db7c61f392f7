"""Optimal one-to-one matching of two sets of headings on the circle. Pure.

Used to pair a map node's exits with its layout node's (the evaluation), detected exits with
rendered ones (tests, benchmarks/geometry.py, benchmarks/exit_cues.py).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def circular_error_deg(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """|a - b| on the circle (deg, in [0, 180]), elementwise with broadcasting."""
    return np.abs(
        np.mod(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64) + 180.0, 360.0) - 180.0
    )


def assign_headings(detected: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Match detected to true headings (optimal assignment on circular distance, deg).

    Parameters
    ----------
    detected, truth
        (n,) and (m,) headings in degrees, one frame.

    Returns
    -------
    (detected_index, true_index, errors)
        Indices of the min(n, m) matched pairs into ``detected`` and ``truth`` (ascending in
        ``detected_index``), and their absolute errors (deg); empty where either is empty.
    """
    detected = np.asarray(detected, dtype=np.float64).reshape(-1)
    truth = np.asarray(truth, dtype=np.float64).reshape(-1)
    if detected.size == 0 or truth.size == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, np.zeros(0)
    cost = circular_error_deg(detected[:, None], truth[None, :])
    rows, cols = linear_sum_assignment(cost)
    return rows, cols, cost[rows, cols]
