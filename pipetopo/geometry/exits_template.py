"""The ``template`` exit method: the thesis's baseline (Algorithm 7).

Gaussian blur, zero-mean NCC against a dark elliptical exit template, local maxima above a
threshold; heading = x_centre / width x 360° from the left edge (turned to this
non-mirrored panorama's convention: ``heading_left - x / px_per_deg``).

The score (the NCC, clipped to 0..1) is the exit's confidence; every exit is given the
template's width.
"""

from __future__ import annotations

import cv2
import numpy as np

from pipetopo.config import ExitsConfig
from pipetopo.geometry.stitch import Panorama

# (x_centre, score, width_px) per exit: panorama columns (fractional), NCC, pixels.
Found = list[tuple[float, float, float]]


def _exit_template(config: ExitsConfig, px_per_deg: float) -> np.ndarray:
    """A dark ellipse (exit) on a bright surround, float32, twice the exit's size."""
    width = max(3, int(round(config.template_width_deg * px_per_deg)))
    height = max(3, int(round(config.template_height_deg * px_per_deg)))
    template = np.ones((2 * height + 1, 2 * width + 1), dtype=np.float32)
    cv2.ellipse(template, (width, height), (width // 2, height // 2), 0, 0, 360, 0.0, -1)
    return template


def template_exits(panorama: Panorama, config: ExitsConfig) -> tuple[Found, np.ndarray]:
    """Thesis Algorithm 7: (x_centre, score, width_px) of each exit and the best NCC per column."""
    image = panorama.image.astype(np.float32)
    if config.template_blur_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), config.template_blur_px)
    template = _exit_template(config, panorama.px_per_deg)
    t_height, t_width = template.shape
    height, width = image.shape
    if t_height > height:
        template = cv2.resize(template, (t_width, height))
        t_height = height
    half = t_width // 2
    # Wrap the panorama so a template may straddle its 0/360° seam.
    wrapped = np.concatenate([image[:, width - half :], image, image[:, : t_width - half - 1]], axis=1)
    scores = cv2.matchTemplate(wrapped, template, cv2.TM_CCOEFF_NORMED)
    scores = np.nan_to_num(scores, nan=-1.0)
    profile = scores.max(axis=0)[:width].astype(np.float64)
    min_distance = max(1, int(round(config.min_separation_deg * panorama.px_per_deg)))
    shift = int(np.argmin(profile))
    rolled = np.append(np.roll(profile, -shift), profile[shift])
    # Imported here: scipy.signal costs about a second of every start-up that never finds exits.
    from scipy.signal import find_peaks

    peaks, properties = find_peaks(rolled, height=config.template_threshold, distance=min_distance)
    found = [
        (float(np.mod(p + shift, width)), float(h), float(config.template_width_deg * panorama.px_per_deg))
        for p, h in zip(peaks, properties["peak_heights"], strict=True)
    ]
    return found, profile


class TemplateMethod:
    """``exits.method: template``: :func:`template_exits`, the NCC as confidence."""

    name = "template"

    def find(
        self, panorama: Panorama, config: ExitsConfig, entry_heading_deg: float | None
    ) -> tuple[Found, np.ndarray]:
        """(x_centre, confidence, width_px) of each exit and the (W,) best NCC per column.

        ``entry_heading_deg`` is not used (the thesis's method has no entry cue).
        """
        found, profile = template_exits(panorama, config)
        return [(x, float(np.clip(score, 0.0, 1.0)), width_px) for x, score, width_px in found], profile


TEMPLATE = TemplateMethod()
