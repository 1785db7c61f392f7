"""Repeated images in a burst: one view taken twice (a servo stall, a frame sent twice).

A repeat shows near-perfect NCC at zero shift (:func:`zero_shift_ncc`). What every image shows
alike (a burned-in text overlay, the robot's body) raises the zero-shift NCC of real neighbours
too; such a pair is kept where, less that static part (:func:`static_part`, of the images not
yet found to repeat another), it matches better a pan step on (:func:`moved_ncc`) than it
matches unshifted with the static part (a) or, at ``TURNED_NCC`` or more, without it (a'), or
(b) no longer looks alike while the static part leaves enough of each view and some
neighbours of the burst show that it turned.
A stall or a frozen feed shows neither: its view is what the burst's mean holds.
:func:`pipetopo.geometry.burst.plan_burst` turns the repeats into pans. Where the static part
is a large fraction of the views (:func:`static_fraction`), the stitcher aligns the views less
it too (:func:`views_less_static`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.geometry.ncc import shift_ncc

# A pair that looks alike only in what every image shows: its views less that static part
# correlate below STATIC_NCC, and that part leaves at least STATIC_KEPT of each view's power.
STATIC_NCC = 0.2
STATIC_KEPT = 0.1
# ... and only in a burst where some neighbours, less the static part, match a pan step on at
# TURNED_NCC or more: a dead servo or a frozen feed with fresh sensor noise leaves only noise,
# which correlates with nothing and would pass the rule above (REV2 H1).
TURNED_NCC = 0.4
# The alignment works on the views less the static part where that part is at least this
# fraction of their power (static_fraction): big overlays (a banner, label boxes, a page of
# text) lock the alignment onto themselves (docs/benchmarks.md, "Overlays in the alignment").
STATIC_ALIGN_FRACTION = 0.35


def zero_shift_ncc(first: np.ndarray, second: np.ndarray) -> float:
    """Zero-mean NCC of two equally sized band-passed images without any shift (-1..1)."""
    a = first.astype(np.float64).ravel()
    b = second.astype(np.float64).ravel()
    a = a - a.mean()
    b = b - b.mean()
    # Element-wise sums, not BLAS dot products: a threaded BLAS costs more than the sum here.
    denominator = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b)) / denominator if denominator > 1e-12 else 0.0


@dataclass(frozen=True)
class StaticPart:
    """What a burst's images show alike, by pixel of their band-passed views.

    Attributes
    ----------
    mean
        (h, w) float64 per-pixel mean of the views: a burned-in overlay, the robot's body and
        the lamp's pattern are all in it; a turning view averages out.
    weight
        (h, w) float64 in 0..1, ``v / (v + mean**2)`` with ``v`` the median over pixels of
        their variance across the views: near 0 where a pixel holds more of the static pattern
        than a turning view changes a pixel, near 1 where the view turns.
    """

    mean: np.ndarray
    weight: np.ndarray


def static_part(bands: dict[int, np.ndarray], usable: Sequence[int]) -> StaticPart | None:
    """The :class:`StaticPart` of the usable images' band-passed views (``bands``, each (h, w)),
    or None for fewer than three (two images' residuals are each other's negatives)."""
    if len(usable) < 3:
        return None
    total = np.zeros(bands[usable[0]].shape, dtype=np.float64)
    squares = np.zeros_like(total)
    for index in usable:
        view = bands[index].astype(np.float64)
        total += view
        squares += view * view
    mean = total / len(usable)
    variance = np.maximum(squares / len(usable) - mean * mean, 0.0)
    # The scale is the burst's typical change, not the pixel's own: where the overlay hides the
    # scene, what the band-pass leaks of the scene's brightness into it changes too.
    typical = float(np.median(variance))
    power = typical + mean * mean
    weight = np.divide(typical, power, out=np.zeros_like(power), where=power > 1e-12)
    return StaticPart(mean, weight)


def less_static(view: np.ndarray, static: StaticPart | None) -> np.ndarray:
    """``view`` (h, w) less its least-squares multiple of the static mean, weighted by how much
    each pixel changes across the burst, (h, w) float64; as it is for ``static`` None."""
    a = view.astype(np.float64)
    if static is None:
        return a
    # A multiple, not the mean itself: exposure scales the static pattern with each image.
    mean = static.mean
    power = float(np.sum(mean * mean))
    if power > 1e-12:
        a = a - (float(np.sum(a * mean)) / power) * mean
    return a * np.sqrt(static.weight)


def moved_ncc(
    first: np.ndarray, second: np.ndarray, step_deg: float, px_per_deg: float, min_overlap_deg: float
) -> float:
    """The best NCC of two views (h, w, at ``px_per_deg``) over turns from half of ``step_deg``
    (deg, signed) their way to an overlap of ``min_overlap_deg``: how well the second matches
    the first a pan step or more on (-1..1; 0 where no such turn overlaps)."""
    if step_deg == 0.0:  # pans that never turn: no step to match
        return 0.0
    width = first.shape[1]
    low = int(math.ceil(0.5 * abs(step_deg) * px_per_deg))
    # The wide search's smallest overlap: smaller ones give chance peaks.
    high = width - max(int(math.ceil(min_overlap_deg * px_per_deg)), 8)
    if high < max(low, 1):
        return 0.0
    shifts = np.arange(max(low, 1), high + 1) * (1 if step_deg > 0 else -1)
    return float(np.max(shift_ncc(first, second, shifts)))


def find_repeats(
    pans: np.ndarray,
    step: float,
    pan_logged: bool,
    usable: Sequence[int],
    likeness: Likeness | None,
    config: StitchConfig,
) -> tuple[list[tuple[int, int]], list[str], list[tuple[float, float, bool, float | None]]]:
    """``plan_burst``'s pass over the burst: the ``(image, earlier image)`` repeats, their
    warnings, and the (zero-shift NCC, moved NCC, whether kept as turned, the zero-shift NCC
    less the static part where that decided: rule (a'), else None) of the pairs that looked
    alike but were kept (not turned: alike only in the static part)."""
    repeats: list[tuple[int, int]] = []
    warnings: list[str] = []
    alike: list[tuple[float, float, bool, float | None]] = []
    last = previous = None
    for index in usable:
        if last is not None:
            if pan_logged and abs(pans[index] - pans[last]) < config.repeat_pan_fraction * abs(step):
                repeats.append((index, last))
                warnings.append(
                    f"image {index} was logged at the pan of image {last} "
                    f"({pans[index] - pans[last]:+.2f}°): the servo stalled; left out"
                )
                previous = index
                continue
            if likeness is not None:
                repeated = {image for image, _ in repeats}
                verdict = likeness.judge(last, index, repeated)
                if verdict[0] and previous != last:
                    # Past a run of repeats a real view follows its neighbour, not the run's first.
                    verdict = likeness.judge(previous, index, repeated)
                is_repeat, score, moved, turned, unshifted = verdict
                if is_repeat:
                    repeats.append((index, last))
                    warnings.append(_repeat_warning(index, last, score, moved))
                    previous = index
                    continue
                if moved is not None:
                    alike.append((score, moved, bool(turned), unshifted))
        last = previous = index
    return repeats, warnings, alike


class Likeness:
    """Whether two usable images of a burst are one view taken twice (for ``plan_burst``)."""

    def __init__(
        self,
        bands: dict[int, np.ndarray],
        usable: Sequence[int],
        step_deg: float,
        px_per_deg: float | None,
        config: StitchConfig,
    ) -> None:
        self.bands, self.usable, self.step_deg = bands, list(usable), step_deg
        self.px_per_deg, self.config = px_per_deg, config
        self._static: tuple[frozenset[int], StaticPart | None] | None = None
        self.exclude: frozenset[int] = frozenset()  # left out of the static part from the start
        # Whether a pair was let go on its likeness less the static part ((a') or (b)).
        self.explained = False
        self._turned_at_all: bool | None = None

    def judge(
        self, first: int, second: int, repeated: set[int]
    ) -> tuple[bool, float, float | None, bool | None, float | None]:
        """(repeat, zero-shift NCC, moved NCC or None where not needed or no scale, whether the
        pair was kept as turned: (a) or (a') of the module's rules, not (b), and for (a') the
        zero-shift NCC less the static part the moved one beat, else None) of a pair;
        ``repeated``: the images found to repeat another so far."""
        score = zero_shift_ncc(self.bands[first], self.bands[second])
        if score < self.config.repeat_ncc or self.px_per_deg is None:
            return score >= self.config.repeat_ncc, score, None, None, None
        static = self._static_without(frozenset(repeated) | self.exclude)
        a, b = (less_static(self.bands[i], static) for i in (first, second))
        # The usual step, not this pair's: past a stall the pair is one step apart.
        moved = moved_ncc(a, b, self.step_deg, self.px_per_deg, self.config.wide_min_overlap_deg)
        # The zero-shift NCC holds the static part, the moved one not: an overlay or the body
        # raises only the first; a stall or a frozen feed has no turn to match.
        if moved > score:
            return False, score, moved, True, None
        # Like against like: less the static part a big overlay leaves a turning pair unlike
        # unshifted; a stall stays alike, and what noise alone matches stays below TURNED_NCC.
        # Where a long stall is most of the burst, its view is the static part: judged again.
        unshifted = zero_shift_ncc(a, b)
        if moved >= TURNED_NCC and moved > unshifted:
            self.explained = True
            return False, score, moved, True, unshifted
        # Dark views turn with too little texture to match: alike only in the static part,
        # unless that part is nearly all of them (a long stall or a frozen feed is its own mean).
        kept = min(_power_kept(self.bands[i], v) for i, v in ((first, a), (second, b)))
        explained = unshifted < STATIC_NCC and kept >= STATIC_KEPT and self._turned()
        self.explained |= explained
        return not explained, score, moved, False, None

    def _turned(self) -> bool:
        """Whether some neighbours of the burst, less its static part, match a pan step on at
        TURNED_NCC: evidence that the camera turned at all (worked out once, where needed)."""
        if self._turned_at_all is None:
            static = static_part(self.bands, self.usable)
            views = {i: less_static(self.bands[i], static) for i in self.usable}
            min_overlap = self.config.wide_min_overlap_deg
            self._turned_at_all = any(
                moved_ncc(views[a], views[b], self.step_deg, self.px_per_deg, min_overlap) >= TURNED_NCC
                for a, b in itertools.pairwise(self.usable)
            )
        return self._turned_at_all

    def _static_without(self, repeated: frozenset[int]) -> StaticPart | None:
        """The static part of the images that repeat none (each view once: a stall's repeats
        would make its view static), made again only when ``repeated`` changed."""
        if self._static is None or self._static[0] != repeated:
            left = [i for i in self.usable if i not in repeated]
            self._static = (repeated, static_part(self.bands, left))
        return self._static[1]


def static_fraction(
    bands: dict[int, np.ndarray], usable: Sequence[int], static: StaticPart | None = None
) -> float:
    """How much of the usable views' power (band-passed, (h, w) each) is static: the share
    ``s`` their per-pixel mean holds, less what a mean of ``n`` unlike views holds by chance,
    ``(n * s - 1) / (n - 1)``: about 0 for views that turned, 1 for views all alike (may be a
    little below 0); 0 for fewer than three views. Views ``v_i = p + r_i`` with a static
    pattern ``p`` and unlike rests ``r_i`` give ``|p|**2 / (|p|**2 + |r|**2)``. ``static``:
    their :func:`static_part` if already made (else made here)."""
    if static is None:
        static = static_part(bands, usable)
    if static is None:
        return 0.0
    count = len(usable)
    power = sum(float(np.sum(np.square(bands[i], dtype=np.float64))) for i in usable) / count
    share = float(np.sum(static.mean * static.mean)) / power if power > 1e-12 else 0.0
    return (count * share - 1.0) / (count - 1.0)


def views_less_static(
    bands: dict[int, np.ndarray], usable: Sequence[int], static: StaticPart | None = None
) -> dict[int, np.ndarray]:
    """The usable views (h, w) less the static part of them all (:func:`less_static`), float64;
    ``static``: that part if already made (else made here)."""
    if static is None:
        static = static_part(bands, usable)
    return {i: less_static(bands[i], static) for i in usable}


def _power_kept(view: np.ndarray, less: np.ndarray) -> float:
    """The share of ``view``'s power (about its mean) that :func:`less_static` left, 0..1."""
    raw = view.astype(np.float64)
    power = float(np.sum((raw - raw.mean()) ** 2))
    return float(np.sum((less - less.mean()) ** 2)) / power if power > 1e-12 else 0.0


def _repeat_warning(index: int, last: int, score: float, moved: float | None) -> str:
    """The line that says an image was left out as a repeat, with the evidence."""
    motion = "" if moved is None else f", {moved:.2f} a pan step or more on"
    return (
        f"image {index} repeats image {last} (NCC {score:.2f} without a shift{motion}): the servo "
        "stalled or the frame was sent twice; left out (an overlay or the robot's body in every "
        "image can look so too: stitch.repeat_ncc sets the bound)"
    )
