"""The steps round a burst that close one turn with the best total NCC (the wide search's last step).

Every cyclically consecutive pair of a burst's images has a few possible steps (its windowed
match, the wide search's candidates, :mod:`pipetopo.geometry.burst`); one is chosen per pair so
that the steps add up to 360° (within a tolerance) with the largest total NCC, by dynamic
programming over the sums at ``SUM_RESOLUTION_DEG`` (:func:`close_by_search`).

Steps are in degrees, signed (+ counter-clockwise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pipetopo.geometry.ncc import PairAlignment

# A wide-search step may run this far against the turn (deg): a stall's repeat is at zero.
BACKWARD_DEG = 2.0
# Resolution of the sums searched for a closed loop (deg); the chosen sum is re-checked exactly.
SUM_RESOLUTION_DEG = 0.05


def _forward(
    options: Sequence[Sequence[PairAlignment]], direction: float, low: float, bins: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Best total score for every reachable sum of one option per pair, and the choices made."""
    score = np.full(bins, -np.inf)
    score[int(round(-low / SUM_RESOLUTION_DEG))] = 0.0
    choices = []
    for pair in options:
        best = np.full(bins, -np.inf)
        choice = np.full(bins, -1, dtype=np.int16)
        for c, option in enumerate(pair):
            move = int(round(option.step_deg * direction / SUM_RESOLUTION_DEG))
            value = option.ncc if option.measured else 0.0
            moved = np.full(bins, -np.inf)
            if move >= 0:
                moved[move:] = score[: bins - move] + value
            else:
                moved[:move] = score[-move:] + value
            better = moved > best
            best[better] = moved[better]
            choice[better] = c
        score = best
        choices.append(choice)
    return score, choices


def _backtrack(
    options: Sequence[Sequence[PairAlignment]], choices: list[np.ndarray], end: int, direction: float
) -> list[PairAlignment]:
    chosen: list[PairAlignment] = []
    for pair, choice in zip(reversed(options), reversed(choices), strict=True):
        option = pair[int(choice[end])]
        chosen.append(option)
        end -= int(round(option.step_deg * direction / SUM_RESOLUTION_DEG))
    chosen.reverse()
    return chosen


def close_by_search(
    options: Sequence[Sequence[PairAlignment]],
    direction: float,
    tolerance_deg: float,
    min_gap_deg: float | None = None,
    gap_allowed: Sequence[bool] | None = None,
) -> list[PairAlignment] | None:
    """One option per pair whose steps add up to one turn, with the largest total NCC.

    Parameters
    ----------
    options
        Per cyclically consecutive pair, its possible steps: measured candidates (their NCC
        is their score) and unmeasured ones (scored 0, so any match is preferred).
    direction
        +1 counter-clockwise, -1 clockwise.
    tolerance_deg
        Largest |sum - 360°| accepted.
    min_gap_deg
        One pair may instead be a gap no overlap can match, at least this wide, taking what
        the others leave of the turn (unmeasured): chosen when that lets more steps be
        matched than any closure by the options alone (the best total NCC decides which pair
        and whether). None: no gap.
    gap_allowed
        Per pair, whether it may be the gap (None: every pair).

    Returns
    -------
    list of PairAlignment, or None when no choice closes the loop.
    """
    count = len(options)
    low = -count * BACKWARD_DEG - 1.0
    high = 360.0 + tolerance_deg + count * BACKWARD_DEG + 1.0
    bins = int(math.ceil((high - low) / SUM_RESOLUTION_DEG)) + 1
    target = np.arange(bins) * SUM_RESOLUTION_DEG + low
    score, choices = _forward(options, direction, low, bins)
    window = np.flatnonzero((np.abs(target - 360.0) <= tolerance_deg) & np.isfinite(score))
    best: tuple[float, list[PairAlignment]] | None = None
    if window.size:
        end = int(window[np.argmax(score[window])])
        best = (float(score[end]), _backtrack(options, choices, end, direction))
    if min_gap_deg is not None:
        # A gap wins only with more matched steps than any closure by nominal steps.
        for gap in range(count):
            if gap_allowed is not None and not gap_allowed[gap]:
                continue
            others = [pair for k, pair in enumerate(options) if k != gap]
            score, choices = _forward(others, direction, low, bins)
            room = np.flatnonzero((360.0 - target >= min_gap_deg) & (target > 0) & np.isfinite(score))
            if room.size == 0:
                continue
            end = int(room[np.argmax(score[room])])
            if best is None or score[end] > best[0]:
                rest = _backtrack(others, choices, end, direction)
                step = direction * (360.0 - sum(p.step_deg * direction for p in rest))
                best = (float(score[end]), [*rest[:gap], PairAlignment(step, 0.0, False), *rest[gap:]])
    if best is None:
        return None
    chosen = best[1]
    if abs(sum(p.step_deg for p in chosen) * direction - 360.0) > tolerance_deg:
        return None
    return chosen
