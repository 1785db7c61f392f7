"""The thesis baseline stitcher (``stitch.method: thesis``, the thesis's Algorithm 5).

The overlapping strip of each new raw image (no undistortion, no cylinder) is matched by NCC
against the leading region of the growing strip (where the nominal turn puts it, widened by
``search_deg``) and the new columns appended; the strip is cut where the first image reappears
and taken as 360° wide (no loop residual spread). Chosen by name in :func:`pipetopo.geometry.stitch.run`,
after the burst's own evidence (:mod:`pipetopo.geometry.burst`) has fixed the images and pans.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from pipetopo.config import StitchConfig
from pipetopo.geometry.cylinder import native_px_per_deg
from pipetopo.geometry.panorama import Panorama, all_yaws, nominal_steps, panorama_width
from pipetopo.mission.model import Camera


def run(
    images: list[np.ndarray],
    usable: list[int],
    pans: np.ndarray,
    direction: float,
    camera: Camera,
    heading: float,
    config: StitchConfig,
    visit: str,
    warnings: list[str],
) -> Panorama:
    """Stitch the ``usable`` images (float 0..1, camera-sized) of a burst at pans ``pans`` (deg,
    direction ``direction``) into a panorama; ``heading`` is the body's (deg, mission frame) and
    ``warnings`` the lines so far (this method's are added)."""
    rows = max(2, int(round(camera.height * (1.0 - camera.occluded_bottom))))
    native = native_px_per_deg(camera)
    # Full-height strips (occluded rows invalid) keep the horizon at the principal point row.
    height = camera.height
    # The strip grows on the side new content arrives: the left for a counter-clockwise turn.
    flip = direction < 0
    raw = {i: (images[i][:, ::-1] if flip else images[i]) for i in usable}
    steps = np.abs(nominal_steps(pans[usable], direction))
    w = camera.width
    positions = {usable[0]: 0}
    order = [*usable, usable[0]]
    loop_position = 0
    for k in range(1, len(order)):
        a, b = order[k - 1], order[k]
        overlap = int(round(w - steps[k - 1] * native))
        template_width = max(8, int(round(overlap * config.thesis_template_fraction)))
        template_width = min(template_width, w - 1)
        start = w - template_width
        template = raw[b][:rows, start:]
        # The region of the previous image where the template should lie after the nominal
        # turn (pinhole geometry), widened by the search window.
        expected = (
            camera.fx * math.tan(math.atan((start - camera.cx) / camera.fx) - math.radians(steps[k - 1]))
            + camera.cx
        )
        margin = int(math.ceil(config.search_deg * native))
        low = int(np.clip(math.floor(expected) - margin, 0, w - template_width))
        high = int(np.clip(math.ceil(expected) + margin + template_width, low + template_width, w))
        region = raw[a][:rows, low:high]
        scores = cv2.matchTemplate(region, template, cv2.TM_CCOEFF_NORMED)
        match = low + int(np.argmax(np.nan_to_num(scores[0], nan=-1.0)))
        position = positions[a] + match - start
        if k < len(order) - 1:
            positions[b] = position
        else:
            loop_position = position
    period = -loop_position
    strip_left = min(positions.values())
    closes = bool(np.max(steps) < camera.hfov_deg)
    if period <= 0 or w - period < strip_left:
        closes = False
        warnings.append("thesis stitch: the strip does not close a full turn; taken as is")
        period = max(w - strip_left, 2)
    strip = np.zeros((height, w - strip_left), dtype=np.float32)
    # Each image contributes its new columns only (appended, no blending), image 0 last-in-order.
    for i in reversed(usable):
        left = positions[i] - strip_left
        strip[:, left : left + w] = raw[i]
    window = strip[:, strip.shape[1] - period :]
    width, px_per_deg = panorama_width(config.px_per_deg if config.px_per_deg is not None else native)
    image = cv2.resize(window, (width, height), interpolation=cv2.INTER_LINEAR)
    if flip:
        image = image[:, ::-1]
    degrees_per_strip_px = 360.0 / period
    first = usable[0]
    yaw = {i: float(pans[first]) + direction * (0 - positions[i]) * degrees_per_strip_px for i in usable}
    centre = (w - 1) / 2.0
    # Window column x is strip column s(x) = w - period + (x + 0.5) * period / width - 0.5
    # (cv2.resize's pixel centres); the thesis takes period strip pixels as 360°.
    if flip:
        last = w - 0.5 - 0.5 * period / width
        left_heading = heading + yaw[first] + (last - centre) * degrees_per_strip_px
    else:
        s0 = w - period + 0.5 * period / width - 0.5
        left_heading = heading + yaw[first] - (s0 - centre) * degrees_per_strip_px
    residual = period / native - 360.0
    valid = np.zeros((height, width), dtype=bool)
    valid[:rows] = True
    return Panorama(
        visit,
        np.ascontiguousarray(np.clip(image, 0.0, 1.0)),
        valid,
        px_per_deg,
        float(np.mod(left_heading, 360.0)),
        all_yaws(yaw, pans),
        float(residual),
        "thesis",
        tuple(warnings),
        closes,
        1.0 if closes else config.open_burst_weight,
    )
