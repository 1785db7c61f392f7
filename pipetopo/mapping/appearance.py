"""Appearance similarity of two visits: masked circular NCC of their panoramas over all headings.

Each panorama becomes a small descriptor: resampled to ``appearance_px_per_deg`` columns per
degree and ``appearance_rows`` rows, log intensity (so exposure changes are an offset), and, for
the default ``band-pass`` mode, the large-scale shading removed (a normalised Gaussian high-pass
at ``appearance_highpass_deg``) so that the dark exit openings, which every junction of one shape
shares, do not dominate; pixels the burst never covered and the exit openings themselves are
masked out. The similarity of two visits is the best zero-mean NCC over every cyclic column
shift, computed with FFTs along the columns (six correlations give the masked statistics of all
shifts at once, Padfield's masked NCC), refined to a sub-pixel shift. The shift gives the relative
heading. Mode ``raw`` (the thesis-ch3 baseline) keeps raw intensity and masks only uncovered
pixels.

Pure apart from caching the per-visit FFTs (a bounded LRU, so memory does not grow with the
mission; build-map keeps the descriptors themselves on disk, :mod:`.descriptor_store`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import cv2
import numpy as np

from pipetopo.angles import wrap180
from pipetopo.config import IdentifyConfig

MIN_OVERLAP = 0.3  # a shift must overlap this fraction of the best overlap to count
DARK_FRACTION = 0.35  # pixels darker than this fraction of the median are exit openings
EPS = 1e-9
# Spectra kept for reuse (bytes): 80 visits at the default 48 x 360 descriptor (417 kB each);
# a miss costs three row FFTs (~0.3 ms). Does not change any result.
SPECTRA_CACHE_BYTES = 32 * 2**20
# Similarities kept for reuse: identification's second pass (the calibrated one) and the
# calibration compare mostly the pairs the first pass compared; about 0.1 kB an entry (26k
# entries at 2,111 visits), a pair costs ~0.3 ms to compute. Does not change any result.
SIMILARITY_CACHE_ENTRIES = 200_000


@dataclass(frozen=True)
class Descriptor:
    """A panorama reduced for matching.

    Attributes
    ----------
    values, mask
        (rows, columns) float64 descriptor and its bool validity (bool: one byte a cell, kept
        per visit for the whole mission).
    heading_left_deg
        Heading (deg, the panorama's frame) of column 0; column x looks at
        ``heading_left_deg - x / px_per_deg``.
    px_per_deg
        Columns per degree.
    """

    values: np.ndarray
    mask: np.ndarray
    heading_left_deg: float
    px_per_deg: float

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return tuple(self.values.shape)  # type: ignore[return-value]

    def load(self) -> Descriptor:
        """Itself (a :class:`~pipetopo.mapping.descriptor_store.StoredDescriptor` reads its arrays)."""
        return self


class DescriptorRef(Protocol):
    """A descriptor or a stand-in for one: what the NCC needs besides its arrays, and the arrays."""

    @property
    def shape(self) -> tuple[int, int]: ...
    @property
    def heading_left_deg(self) -> float: ...
    @property
    def px_per_deg(self) -> float: ...
    def load(self) -> Descriptor: ...


def describe(
    image: np.ndarray,
    valid: np.ndarray,
    px_per_deg: float,
    heading_left_deg: float,
    config: IdentifyConfig,
    mode: Literal["band-pass", "raw"] = "band-pass",
) -> Descriptor:
    """The descriptor of one panorama.

    Parameters
    ----------
    image
        (H, W) panorama, values 0..1, W = round(360 * px_per_deg), wrapping cyclically.
    valid
        (H, W) bool, pixels some image covered.
    px_per_deg
        The panorama's columns per degree.
    heading_left_deg
        Heading of column 0 (deg).
    config
        ``appearance_px_per_deg``, ``appearance_rows``, ``appearance_highpass_deg``.
    mode
        ``band-pass`` (default) or ``raw`` (thesis baseline).

    Raises
    ------
    ValueError
        If the arrays are not 2-D of one shape or the panorama has no valid pixel.
    """
    image = np.asarray(image, dtype=np.float32)
    valid = np.asarray(valid, dtype=bool)
    if image.ndim != 2 or image.shape != valid.shape:
        raise ValueError(f"panorama and mask must be 2-D of one shape, got {image.shape} and {valid.shape}")
    if not valid.any():
        raise ValueError("the panorama has no valid pixel")
    width = max(8, round(360.0 * config.appearance_px_per_deg))
    rows = max(2, min(config.appearance_rows, image.shape[0]))
    # The mask and the masked image as the two channels of one resize, in half the time: each is
    # what its own resize gives, but for an exact 2x2 reduction (summed in another order: 1 ulp).
    pair = np.empty((*image.shape, 2), dtype=np.float32)
    pair[..., 0] = valid
    np.copyto(pair[..., 1], image)
    np.copyto(pair[..., 1], 0.0, where=~valid)
    resized = cv2.resize(pair, (width, rows), interpolation=cv2.INTER_AREA)
    weight, summed = resized[..., 0], resized[..., 1]
    small = summed / np.maximum(weight, EPS)
    mask = weight > 0.5
    values = np.log(np.maximum(small, 1e-3)).astype(np.float64)
    if mode == "band-pass":
        median = float(np.median(small[mask])) if mask.any() else 0.0
        mask &= small > DARK_FRACTION * median
        sigma = config.appearance_highpass_deg * config.appearance_px_per_deg
        m = mask.astype(np.float64)
        # Wrap horizontally (the panorama is a full circle), not vertically.
        pad = int(math.ceil(3 * sigma))
        padded_v = np.pad(values * m, ((0, 0), (pad, pad)), mode="wrap")
        padded_m = np.pad(m, ((0, 0), (pad, pad)), mode="wrap")
        blur_v = cv2.GaussianBlur(padded_v, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)[:, pad:-pad]
        blur_m = cv2.GaussianBlur(padded_m, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)[:, pad:-pad]
        values = values - blur_v / np.maximum(blur_m, EPS)
    values = np.where(mask, values, 0.0)
    return Descriptor(values, mask, float(heading_left_deg), width / 360.0)


def ncc(a: Descriptor, b: Descriptor) -> tuple[float, float]:
    """Best masked zero-mean NCC of two descriptors over all cyclic shifts, and its rotation.

    Returns
    -------
    (score, rotation_deg)
        Score in [-1, 1] (-1 when they never overlap enough); the rotation (deg) to add to
        ``a``'s headings to line it up with ``b``.
    """
    return _ncc_spectra(_spectra(a), _spectra(b), a, b)


def _spectra(d: Descriptor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mask = d.mask.astype(np.float64)
    return (
        np.fft.rfft(mask, axis=1),
        np.fft.rfft(d.values * mask, axis=1),
        np.fft.rfft(d.values**2 * mask, axis=1),
    )


def _ncc_spectra(
    sa: tuple[np.ndarray, np.ndarray, np.ndarray],
    sb: tuple[np.ndarray, np.ndarray, np.ndarray],
    a: DescriptorRef,
    b: DescriptorRef,
) -> tuple[float, float]:
    if a.shape != b.shape:
        raise ValueError(f"descriptors differ in shape: {a.shape} and {b.shape}")
    width = a.shape[1]
    m_a, v_a, q_a = sa
    m_b, v_b, q_b = sb

    def corr(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        # sum over rows and columns of x[r, c] * y[r, c + s], for every shift s
        return np.fft.irfft(np.sum(np.conj(x) * y, axis=0), n=width)

    count = corr(m_a, m_b)
    sum_a = corr(v_a, m_b)
    sum_b = corr(m_a, v_b)
    sum_ab = corr(v_a, v_b)
    sum_aa = corr(q_a, m_b)
    sum_bb = corr(m_a, q_b)
    safe = np.maximum(count, 1.0)
    covariance = sum_ab - sum_a * sum_b / safe
    var_a = np.maximum(sum_aa - sum_a**2 / safe, 0.0)
    var_b = np.maximum(sum_bb - sum_b**2 / safe, 0.0)
    score = covariance / np.sqrt(np.maximum(var_a * var_b, EPS))
    enough = count >= MIN_OVERLAP * max(float(count.max()), 1.0)
    score = np.where(enough & (var_a > EPS) & (var_b > EPS), score, -1.0)
    best = int(np.argmax(score))
    peak = float(score[best])
    shift = float(best)
    left, right = score[(best - 1) % width], score[(best + 1) % width]
    curvature = left - 2.0 * peak + right
    if curvature < 0.0 and left > -1.0 and right > -1.0:
        shift += 0.5 * (left - right) / curvature
    # a[x] ~ b[x + s]: heading of a's column x is L_a - x/p, of b's column x + s is L_b - (x + s)/p.
    rotation = wrap180(b.heading_left_deg - a.heading_left_deg - shift / a.px_per_deg)
    return float(np.clip(peak, -1.0, 1.0)), rotation


class PanoramaAppearance:
    """Similarity between the visits of a mission, from their panoramas (None where missing).

    Parameters
    ----------
    descriptors
        One per visit, None for a visit without a panorama: descriptors, or stand-ins whose
        ``load()`` reads them (build-map's are on disk, :mod:`.descriptor_store`).
    cache_bytes
        Bound of the spectra kept for reuse (least recently used dropped first).

    Attributes
    ----------
    hits, misses
        Spectra found in the cache / computed, so far.
    reused
        Similarities answered from the cache of results (:data:`SIMILARITY_CACHE_ENTRIES`).
    """

    def __init__(self, descriptors: Sequence[DescriptorRef | None], cache_bytes: int = SPECTRA_CACHE_BYTES):
        self.descriptors = list(descriptors)
        self.cache_bytes = cache_bytes
        self.hits = self.misses = self.reused = 0
        self._spectra: OrderedDict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
        self._held = 0
        # (i << 32 | j) -> complex(score, rotation): 94 B an entry where tuples took 253.
        self._results: dict[int, complex] = {}

    def _spectrum(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        found = self._spectra.get(i)
        if found is not None:
            self.hits += 1
            self._spectra.move_to_end(i)
            return found
        self.misses += 1
        descriptor = self.descriptors[i]
        assert descriptor is not None
        found = self._spectra[i] = _spectra(descriptor.load())
        self._held += sum(s.nbytes for s in found)
        # The two visits being compared stay (each call holds at most two).
        while self._held > self.cache_bytes and len(self._spectra) > 2:
            _, dropped = self._spectra.popitem(last=False)
            self._held -= sum(s.nbytes for s in dropped)
        return found

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        key = i << 32 | j
        found = self._results.get(key)
        if found is not None:
            self.reused += 1
            return found.real, found.imag
        a, b = self.descriptors[i], self.descriptors[j]
        if a is None or b is None or a.shape != b.shape:
            return math.nan, math.nan
        found = complex(*_ncc_spectra(self._spectrum(i), self._spectrum(j), a, b))
        if len(self._results) >= SIMILARITY_CACHE_ENTRIES:
            del self._results[next(iter(self._results))]  # the oldest: memory stays bounded
        self._results[key] = found
        return found.real, found.imag
