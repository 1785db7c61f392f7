"""Each image's pan from the burst's own evidence, where the capture pattern broke.

A burst is meant to be ``n`` images at equal pan steps round a full turn, but real ones break
the pattern: a frame is dropped (the burst has a gap of two steps), or the servo stalls (one
view is taken twice and every later image is one step short, so the burst falls short of 360°).
Taking the pans from the nominal pattern then puts half the panorama one step off. Three kinds
of evidence give the pans back:

capture times
    A dropped frame leaves a gap of twice the usual time between two images
    (:func:`time_step_counts`); used when pans are not logged.
repeated images
    A stalled servo's two images see the same view: near-perfect NCC at zero shift, or logged
    pans that did not move. The later image is left out and, for nominal pans, every image
    after it is taken one step back (:func:`plan_burst`). What every image shows alike (a
    burned-in overlay, the robot's body) is not taken as evidence of a repeat
    (:mod:`pipetopo.geometry.burst_repeats`).
a wide alignment search
    Where the nominal steps still fail their check (a pair without a match, or a loop that does
    not add up to 360°), every pair is searched over all overlaps (:func:`wide_candidates`) and
    the candidates whose steps add up to one turn with the best total NCC are chosen
    (:func:`pipetopo.geometry.burst_closure.close_by_search`).

Pans are in degrees, signed (+ counter-clockwise), relative to the body at capture start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.geometry.burst_closure import BACKWARD_DEG, close_by_search
from pipetopo.geometry.burst_repeats import Likeness, find_repeats
from pipetopo.geometry.ncc import (
    PairAlignment,
    PreparedBand,
    parabolic_peak,
    prepare_band,
    shift_ncc_prepared,
)

# Candidate peaks kept per pair in the wide search.
CANDIDATES = 3
# A broken pattern moves a step (or the loop) by whole pan steps, to within this fraction of one.
WHOLE_STEP_FRACTION = 0.25


@dataclass(frozen=True)
class BurstPlan:
    """What the evidence says about a burst before alignment.

    Attributes
    ----------
    pans_deg
        (n,) pan of every image the evidence implies (deg, signed); a repeated image has the
        pan of the image it repeats.
    kept
        Usable images to stitch, in capture order (repeats left out).
    repeats
        ``(image, earlier image it repeats)`` pairs.
    warnings
        What was found, one line each.
    """

    pans_deg: np.ndarray
    kept: tuple[int, ...]
    repeats: tuple[tuple[int, int], ...]
    warnings: tuple[str, ...]


def nominal_step_deg(pans_deg: np.ndarray) -> float:
    """The burst's usual pan step (deg, signed): the median of its consecutive steps."""
    return float(np.median(np.diff(pans_deg)))


def time_step_counts(
    times_s: Sequence[float] | None, tolerance: float
) -> tuple[np.ndarray | None, str | None]:
    """How many nominal steps each consecutive pair of capture times spans.

    Parameters
    ----------
    times_s
        (n,) capture times (s), or None.
    tolerance
        Largest distance of a time gap (in units of the median gap) from a whole number of
        steps for the times to count as evidence.

    Returns
    -------
    (counts, problem)
        ``counts`` (n - 1,) ints >= 1, or None when the times say nothing (absent, too few,
        irregular); ``problem`` a warning when irregular times hid a possible dropped frame.
    """
    if times_s is None or len(times_s) < 3:
        return None, None
    times = np.asarray(times_s, dtype=np.float64)
    if not np.all(np.isfinite(times)):
        return None, None
    gaps = np.diff(times)
    usual = float(np.median(gaps))
    if not usual > 0:
        return None, None
    ratio = gaps / usual
    counts = np.rint(ratio)
    if np.any(counts < 1) or np.any(np.abs(ratio - counts) > tolerance):
        if np.any(ratio > 1.5):
            return None, (
                "capture times are irregular; a long gap between images is not taken as dropped frames"
            )
        return None, None
    return counts.astype(np.int64), None


def plan_burst(
    pans_deg: np.ndarray,
    times_s: Sequence[float] | None,
    pan_logged: bool,
    bands: dict[int, np.ndarray] | None,
    usable: Sequence[int],
    config: StitchConfig,
    px_per_deg: float | None = None,
) -> BurstPlan:
    """The pans and the images to stitch, from capture times and repeated images.

    Parameters
    ----------
    pans_deg
        (n,) pans as given (logged, or nominal ``i * yaw_step``), deg.
    times_s
        (n,) capture times (s), or None.
    pan_logged
        Whether ``pans_deg`` were logged (then they are the evidence of the motion and the
        times are not used).
    bands
        Band-passed alignment images of the usable images by index (for repeats), or None.
    usable
        Images that are neither blank nor saturated, in capture order.
    config
        ``repeat_ncc``, ``repeat_pan_fraction``, ``time_step_tolerance``.
    px_per_deg
        Scale of ``bands``: a pair at ``repeat_ncc`` is kept where, less the burst's static
        part, it matches better a pan step on (``burst_repeats.moved_ncc``) than unshifted
        with that part, or at ``TURNED_NCC`` better than unshifted without it, or correlates
        below ``STATIC_NCC`` with ``STATIC_KEPT`` of its power left in a burst that turned
        (``TURNED_NCC``); None: the zero-shift NCC alone decides. Past a run of repeats, an
        image must repeat its neighbour as well.
    """
    pans = np.array(pans_deg, dtype=np.float64)
    warnings: list[str] = []
    step = nominal_step_deg(pans) if pans.size > 1 else 0.0
    likeness = Likeness(bands, usable, step, px_per_deg, config) if bands is not None else None
    repeats, said, alike = find_repeats(pans, step, pan_logged, usable, likeness, config)
    if likeness is not None and repeats and likeness.explained:
        # A pair let go as alike only in the static part while most of the burst was one view
        # (a long stall): judged again with the static part of the views that repeat none.
        likeness.exclude = frozenset(image for image, _ in repeats)
        repeats, said, alike = find_repeats(pans, step, pan_logged, usable, likeness, config)
    warnings.extend(said)
    if not pan_logged and pans.size > 1:
        counts, problem = time_step_counts(times_s, config.time_step_tolerance)
        if problem:
            warnings.append(problem)
        factors = np.ones(pans.size - 1) if counts is None else counts.astype(np.float64)
        for i, gap in enumerate(factors):
            if gap > 1:
                warnings.append(
                    f"images {i}->{i + 1}: capture times {int(gap)} steps apart: "
                    f"{int(gap) - 1} frame(s) dropped"
                )
        for image, original in repeats:
            # A stall: the camera did not turn between the two, so later images are a step back.
            factors[original:image] = 0.0
        if np.any(factors != 1.0):
            pans = pans[0] + np.concatenate([[0.0], np.cumsum(np.diff(pans) * factors)])
    else:
        for image, original in repeats:
            pans[image] = pans[original]
    warnings.extend(_alike_warnings(alike))
    dropped = {image for image, _ in repeats}
    kept = tuple(i for i in usable if i not in dropped)
    return BurstPlan(pans, kept, tuple(repeats), tuple(warnings))


def _alike_warnings(alike: list[tuple[float, float, bool, float | None]]) -> list[str]:
    """What says which pairs that looked alike unshifted were kept, and on which evidence
    (``alike``: their zero-shift and moved NCC, whether they were kept as turned and, for rule
    (a'), the zero-shift NCC less the static part that the moved one beat)."""
    turned = [(a, m) for a, m, moved, less in alike if moved and less is None]
    like = [(a, m, less) for a, m, moved, less in alike if moved and less is not None]
    static = [a for a, _, moved, _ in alike if not moved]
    said = []
    if turned:
        said.append(
            f"{len(turned)} image pair(s) look alike without a shift (NCC up to "
            f"{max(a for a, _ in turned):.2f}, what every image shows: an overlay, the robot's body) "
            f"but match better a pan step on (less that, NCC at least {min(m for _, m in turned):.2f}): kept"
        )
    if like:  # rule (a'): the moved NCC beat the unshifted one less the static part, not with it
        said.append(
            f"{len(like)} image pair(s) look alike without a shift (NCC up to "
            f"{max(a for a, _, _ in like):.2f}, what every image shows: an overlay, the robot's body); "
            f"less that, they match better a pan step on (NCC at least {min(m for _, m, _ in like):.2f}) "
            f"than unshifted (NCC up to {max(u for _, _, u in like):.2f}): kept"
        )
    if static:
        said.append(
            f"{len(static)} image pair(s) look alike without a shift (NCC up to {max(static):.2f}) "
            "only in what every image shows (an overlay, the robot's body), in a burst that turned: kept"
        )
    return said


def wide_candidates(
    first: np.ndarray | PreparedBand,
    second: np.ndarray | PreparedBand,
    direction: float,
    px_per_deg: float,
    config: StitchConfig,
) -> list[PairAlignment]:
    """The best few turns between two band-passed images over every overlap.

    Parameters
    ----------
    first, second
        (h, w) outputs of :func:`pipetopo.geometry.align.prepare_for_alignment`, or their
        :func:`pipetopo.geometry.ncc.prepare_band` (the same result, each transformed once).
    direction
        +1 for a counter-clockwise burst, -1 for clockwise: steps run that way (up to
        ``BACKWARD_DEG`` against it, where a stall's repeat lies).
    px_per_deg
        Scale of the bands.
    config
        ``wide_min_overlap_deg`` (smaller overlaps give chance peaks) and ``min_ncc``.

    Returns
    -------
    list of PairAlignment
        Up to ``CANDIDATES`` local NCC maxima of at least ``min_ncc``, strongest first.
    """
    width = first.shape[1]
    limit = width - max(int(math.ceil(config.wide_min_overlap_deg * px_per_deg)), 8)
    back = int(math.ceil(BACKWARD_DEG * px_per_deg))
    if limit <= back + 2:
        return []
    shifts = np.arange(-back, limit + 1) if direction > 0 else np.arange(-limit, back + 1)
    if not isinstance(first, PreparedBand):
        first = prepare_band(first)
    if not isinstance(second, PreparedBand):
        second = prepare_band(second)
    scores = shift_ncc_prepared(first, second, shifts)
    inner = np.arange(1, scores.size - 1)
    peaks = inner[
        (scores[inner] > scores[inner - 1])
        & (scores[inner] >= scores[inner + 1])
        & (scores[inner] >= config.min_ncc)
    ]
    best = peaks[np.argsort(-scores[peaks], kind="stable")][:CANDIDATES]
    return [
        PairAlignment(
            float((shifts[i] + parabolic_peak(scores, int(i))) / px_per_deg), float(scores[i]), True
        )
        for i in best
    ]


def pattern_fails(pairs: list[PairAlignment], direction: float, config: StitchConfig) -> bool:
    """Whether the nominal steps fail their check: a pair without a match, or no closed loop.

    Dark, noisy bursts fail it often without any fault (weak matches); it only says the
    evidence is worth a closer look (:func:`wide_search`), not that the pattern broke.
    """
    miss = abs(sum(p.step_deg for p in pairs) - direction * 360.0)
    return any(not p.measured for p in pairs) or miss > config.max_loop_residual_deg


@dataclass(frozen=True)
class PatternCheck:
    """What the wide search made of a burst whose nominal steps failed their check.

    Attributes
    ----------
    steps
        The steps that replace the nominal ones (one per cyclically consecutive pair, closing
        the loop), or None: the nominal steps stand.
    broken
        Whether the evidence says the pattern broke: a pair has a strong match (at least
        ``wide_min_ncc``, ``wide_margin`` above its windowed peak) a whole number of steps
        from its nominal step (:func:`whole_steps`). A broken pattern without ``steps`` is a
        burst that does not close the circle.
    """

    steps: list[PairAlignment] | None
    broken: bool


def whole_steps(offset_deg: float, step_deg: float, slack_deg: float = 0.0) -> bool:
    """Whether ``offset_deg`` is a whole number (not 0) of pan steps ``step_deg``, within
    ``WHOLE_STEP_FRACTION`` of a step plus ``slack_deg``: what a dropped frame (+1) or a stall
    (-1) does to a step. Parallax (the optical centre off the turning axis) shifts near walls
    by other amounts, which are no evidence of a broken pattern."""
    step = max(abs(step_deg), 1e-9)
    whole = round(abs(offset_deg) / step)
    return whole >= 1 and abs(abs(offset_deg) - whole * step) <= WHOLE_STEP_FRACTION * step + slack_deg


def _strong(
    pair: PairAlignment,
    nominal_deg: float,
    usual_deg: float,
    slack_deg: float,
    found: Sequence[PairAlignment],
    config: StitchConfig,
) -> list[PairAlignment]:
    """The wide candidates that clearly beat a pair's windowed peak, a whole number of usual
    steps ``usual_deg`` (give or take ``slack_deg`` more) from its nominal step ``nominal_deg``."""
    # An unmeasured pair's best NCC in its window is no peak (too weak, or on the window's
    # edge, on the slope of the true peak outside it): only the floor applies.
    floor = max(config.wide_min_ncc, pair.ncc + config.wide_margin) if pair.measured else config.wide_min_ncc
    return [
        c for c in found if c.ncc >= floor and whole_steps(c.step_deg - nominal_deg, usual_deg, slack_deg)
    ]


def wide_search(
    pairs: list[PairAlignment],
    nominal: np.ndarray,
    bands: dict[int, np.ndarray] | dict[int, PreparedBand],
    usable: list[int],
    direction: float,
    px_per_deg: float,
    config: StitchConfig,
    warnings: list[str],
) -> PatternCheck:
    """Whether the pattern broke, and steps that close the loop from a search of every pair
    over all overlaps where it did.

    Only strong evidence overrules the pattern: a pair's step may change only to a candidate
    of at least ``wide_min_ncc`` that beats its windowed peak by ``wide_margin`` and lies a
    whole number of steps from its nominal step (a drop or a stall; not parallax), a gap may
    only take a pair without a confident match, and the steps chosen must beat the nominal
    ones' total NCC by ``wide_margin``; otherwise the nominal steps stand (a dark, noisy
    burst's chance peaks and near walls' parallax do not move them).

    Parameters
    ----------
    pairs
        The windowed alignment of every cyclically consecutive pair of ``usable`` images.
    nominal
        (n,) their nominal steps (deg, signed).
    bands
        Their band-passed alignment images by index, at ``px_per_deg``, or those images'
        :func:`pipetopo.geometry.ncc.prepare_band`.
    usable
        The images stitched, in capture order.
    direction, config
        As for :func:`wide_candidates`; ``max_loop_residual_deg`` bounds the closure,
        ``wide_search`` whether steps may be replaced at all.
    warnings
        Gets one line per step the search changed.
    """
    count = len(usable)
    found = [
        wide_candidates(bands[usable[k]], bands[usable[(k + 1) % count]], direction, px_per_deg, config)
        for k in range(count)
    ]
    # A step wider than this has no overlap the search could match: a gap (a stall, a drop).
    unmatchable = next(iter(bands.values())).shape[1] / px_per_deg - config.wide_min_overlap_deg
    check = judge_pattern(pairs, nominal, found, direction, unmatchable, config)
    if check.steps is not None:
        for k, (old, new) in enumerate(zip(pairs, check.steps, strict=True)):
            pair = f"images {usable[k]}->{usable[(k + 1) % count]}"
            if new is not old and new.measured:
                warnings.append(
                    f"{pair}: a {new.step_deg:.1f}° step found by a wide search "
                    f"(NCC {new.ncc:.2f}) instead of the {old.step_deg:.1f}° expected"
                )
            elif new is not old:
                warnings.append(
                    f"{pair}: a gap of {new.step_deg:.1f}° no overlap bridges (what the matched "
                    f"steps leave of the turn) instead of the {old.step_deg:.1f}° expected"
                )
    return check


def judge_pattern(
    pairs: list[PairAlignment],
    nominal: np.ndarray,
    found: Sequence[Sequence[PairAlignment]],
    direction: float,
    unmatchable_deg: float,
    config: StitchConfig,
) -> PatternCheck:
    """:func:`wide_search` once the candidates are found: ``found`` holds each pair's
    (:func:`wide_candidates`), ``unmatchable_deg`` the narrowest step no overlap can match."""
    usual = float(np.median(np.abs(nominal)))
    # The closing pair's nominal step carries the errors of all the others (pan_sigma_deg each).
    slack = [0.0] * (len(pairs) - 1) + [config.pan_sigma_deg * math.sqrt(len(pairs) - 1)]
    strong = [
        _strong(pair, float(step), usual, more, cands, config)
        for pair, step, more, cands in zip(pairs, nominal, slack, found, strict=True)
    ]
    # Only a strong match says the pattern broke: a loop residual does not (with the optical
    # centre off the axis, near walls make confident matches miss a turn by 15-30° unbroken).
    broken = any(strong)
    if not (broken and config.wide_search):
        return PatternCheck(None, broken)
    options = [
        [pair, *more] if pair.measured else [*more, pair] for pair, more in zip(pairs, strong, strict=True)
    ]
    confident = [p.measured and p.ncc >= config.wide_min_ncc for p in pairs]
    chosen = close_by_search(
        options, direction, config.max_loop_residual_deg, unmatchable_deg, [not c for c in confident]
    )
    if chosen is None:
        return PatternCheck(None, broken)
    gain = sum(p.ncc for p in chosen if p.measured) - sum(p.ncc for p in pairs if p.measured)
    if all(new is old for new, old in zip(chosen, pairs, strict=True)) or gain < config.wide_margin:
        return PatternCheck(None, broken)
    return PatternCheck(chosen, broken)
