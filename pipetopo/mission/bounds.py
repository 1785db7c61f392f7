"""Physical bounds of a pipe robot's junction camera and capture pattern, checked at load.

Values outside them load but cannot be mapped: the stitcher's tables grow without bound or its
geometry degenerates. docs/usage.md ("What is checked at load") gives each bound and its reason.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pipetopo.errors import MissionError

if TYPE_CHECKING:  # numpy too: the configuration reads this module's bounds, and stays light
    import numpy as np

    from pipetopo.mission.model import Camera

MIN_IMAGE_SIDE = 16  # px: below this no alignment window fits (the smallest test missions are 32x24)
MAX_IMAGE_SIDE = 20_000  # px: beyond any inspection camera; width x height is bounded separately
MIN_FOCAL_PX = 2.0  # px: a focal length shorter than two pixels images nothing
MAX_HALF_FOV_DEG = 85.0  # a pinhole's field of view must stay under 170° (tan 90° is infinite)
MIN_FOV_DEG = 3.0  # a narrower lens sees less than one pipe's width at a junction
MAX_ASPECT_ERROR = 0.25  # |fx - fy| / fx: real sensors have square pixels within a few per cent
MAX_OCCLUDED = 0.8  # the robot body cannot hide more than 80 % of the rows and leave the horizon
MAX_TANGENTIAL = 0.2  # |p1|, |p2|: real lenses stay below 0.01
MIN_YAW_STEP_DEG = 0.5  # a finer step takes over 720 images per burst
MAX_YAW_STEP_DEG = 180.0  # a coarser step cannot say which way the camera turned
MAX_AXIS_OFFSET_M = 1.0  # the optical centre sits within the robot, inside the pipe
PIPE_DIAMETER_M = (0.02, 10.0)  # from service pipes to the largest sewers and culverts
MAX_IMAGES_PER_VISIT = 720  # one image per half degree: every image of a burst is held at once
MAX_PAN_DEG = 3600.0  # a logged pan beyond ten turns is not a servo angle


def check_burst_pixels(
    images: int, camera: Camera, budget: int, where: Path, visit: str | None = None
) -> None:
    """Refuse a burst of ``images`` images over ``budget`` pixels (``mission.max_visit_pixels``):
    the stitcher holds a burst and its float warps at once. ``where`` is named in the message,
    and ``visit`` where ``where`` is not the visit's own (a bag)."""
    if images * camera.width * camera.height > budget:
        size = f"{images} images of {camera.width}x{camera.height}"
        held = f"visit {visit} holds {size}, above" if visit is not None else f"{size} exceed"
        raise MissionError(f"{held} mission.max_visit_pixels ({budget}) for one visit", where)


def unwrap_pans(
    pans: Sequence[float] | np.ndarray, turn: float = 360.0, direction: float | None = None
) -> np.ndarray:
    """Logged pans in capture order made continuous: a step of more than half a turn between
    consecutive values is taken as the angle wrapping (a servo or joint angle logged in [0, 360)
    or ±180°), and a whole turn is added or taken off from there on. ``turn`` is 360 for degrees,
    2 pi for radians; values already continuous come back unchanged, bit for bit. Both forms'
    readers use it (frames.csv ``pan_deg``, the bag's pan topic).

    ``direction`` (+1 counter-clockwise, -1 clockwise; :func:`burst_direction` reads it from the
    pans), when given, says which way such a step turned: one image a burst apart from the last,
    with frames dropped between (0, 30, 60, 270 turning counter-clockwise), is a 210° step that
    way, not 150° back. Without it (a bag's densely sampled pan topic, where no real step is that
    large) the shorter way is taken.
    """
    import numpy as np

    values = np.asarray(pans, dtype=np.float64)
    if not direction or values.size < 2:
        return np.unwrap(values, period=turn)
    steps = np.diff(values)
    wide = np.abs(steps) > turn / 2.0
    # A whole number of turns added at each wide step, so that the step turns ``direction``'s way.
    turned = np.where(direction >= 0, np.mod(steps, turn), -np.mod(-steps, turn))
    correction = np.where(wide, turned - steps, 0.0)
    return values + np.concatenate(([0.0], np.cumsum(correction)))


def burst_direction(pans: Sequence[float], turn: float = 360.0) -> float:
    """Which way a burst's logged pans turn: the sign of the sum of its steps under half a turn
    (+1, -1, or 0 where they say nothing). Steps of half a turn or more are the ones in doubt (an
    angle wrapping, or frames dropped), so they do not vote; ``yaw_step_deg`` is not asked, as
    the contract reads it only where pans are not logged."""
    values = [float(p) for p in pans]
    total = sum(b - a for a, b in itertools.pairwise(values) if abs(b - a) <= turn / 2.0)
    return 1.0 if total > 0 else -1.0 if total < 0 else 0.0


def widest_pan_gap_deg(pans_deg: Sequence[float]) -> float:
    """The widest turn between consecutive images of a burst, the one from the last image back
    round to the first included (deg). A burst whose widest gap reaches its field of view does
    not cover 360° (the stitcher refuses it, or makes an open panorama: pipetopo/geometry/stitch.py).

    ``pans_deg`` are the images' pans in capture order (deg, logged or nominal), at least one.
    """
    pans = [float(p) for p in pans_deg]
    steps = [b - a for a, b in itertools.pairwise(pans)]
    direction = 1.0 if sum(steps) >= 0 else -1.0
    return max(abs(step) for step in [*steps, direction * 360.0 - (pans[-1] - pans[0])])


def pans_look_like_radians(pans_deg: Sequence[float], hfov_deg: float) -> bool:
    """Whether logged pans (deg, shape (n,)) that leave a gap of the field of view ``hfov_deg``
    would cover 360° read as radians: a burst logged in radians turns only about 6.3 "degrees"."""
    pans = [float(p) for p in pans_deg]
    if len(pans) < 2 or widest_pan_gap_deg(pans) < hfov_deg:
        return False
    return widest_pan_gap_deg([math.degrees(p) for p in pans]) < hfov_deg


def check_camera(camera: Camera, path: Path, focal_key: str = "fx") -> None:
    """Refuse intrinsics no real junction camera has (each bound and its reason: docs/usage.md).

    Parameters
    ----------
    camera
        The parsed camera.
    path
        mission.yaml (or the file the camera came from), for messages.
    focal_key
        The key that set the focal length (``fx`` or ``hfov_deg``), named in messages.
    """
    w, h = camera.width, camera.height
    for key, focal in (("fx", camera.fx), ("fy", camera.fy)):
        if focal < MIN_FOCAL_PX:
            raise MissionError(f"'camera.{key}' must be at least {MIN_FOCAL_PX:g} px, got {focal:g}", path)
    if abs(camera.fx - camera.fy) > MAX_ASPECT_ERROR * camera.fx:
        raise MissionError(
            f"'camera.fy' ({camera.fy:g}) differs from fx ({camera.fx:g}) by more than "
            f"{MAX_ASPECT_ERROR:.0%}: real sensors have square pixels",
            path,
        )
    for key, centre, side in (("cx", camera.cx, w), ("cy", camera.cy, h)):
        if not 0.0 <= centre <= side - 1:
            raise MissionError(
                f"'camera.{key}' ({centre:g}) puts the principal point outside the image (0 to {side - 1})",
                path,
            )
    cx, cy, fx, fy = camera.cx, camera.cy, camera.fx, camera.fy
    halves = (
        ("horizontal", math.atan((cx + 0.5) / fx), math.atan((w - 0.5 - cx) / fx)),
        ("vertical", math.atan((cy + 0.5) / fy), math.atan((h - 0.5 - cy) / fy)),
    )
    for name, first, second in halves:
        widest = math.degrees(max(first, second))
        if widest > MAX_HALF_FOV_DEG:
            raise MissionError(
                f"'camera.{focal_key}': the {name} field of view reaches {widest:.1f}° from "
                f"the axis; a pinhole model must stay within {MAX_HALF_FOV_DEG:g}°",
                path,
            )
        if math.degrees(first + second) < MIN_FOV_DEG:
            raise MissionError(
                f"'camera.{focal_key}': a {name} field of view of "
                f"{math.degrees(first + second):.2f}° is narrower than {MIN_FOV_DEG:g}°",
                path,
            )
    visible = h * (1.0 - camera.occluded_bottom)
    if visible < camera.cy + 1.0:
        raise MissionError(
            f"'camera.occluded_bottom' ({camera.occluded_bottom:g}) hides the horizon row "
            f"(cy = {camera.cy:g}): no exit could be seen",
            path,
        )
    if camera.has_distortion:
        check_distortion(camera, path)


def check_distortion(camera: Camera, path: Path) -> None:
    """Refuse a distortion whose undistortion is not unique over the image, or reaches 85°.

    The radial factor r (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶) must rise
    monotonically from the axis until it reaches the image corners within 85° of the axis; the
    iterative undistortion the stitcher uses must then stay within reach.
    """
    import cv2
    import numpy as np

    d = list(camera.distortion) + [0.0] * (14 - len(camera.distortion))
    k1, k2, p1, p2, k3, k4, k5, k6 = d[:8]
    if max(abs(p1), abs(p2)) > MAX_TANGENTIAL or max(abs(v) for v in d[8:]) > MAX_TANGENTIAL:
        raise MissionError(
            f"'camera.distortion': tangential, prism and tilt terms must stay within "
            f"±{MAX_TANGENTIAL:g} (real lenses: under 0.01)",
            path,
        )
    xs = np.array([-0.5 - camera.cx, camera.width - 0.5 - camera.cx]) / camera.fx
    ys = np.array([-0.5 - camera.cy, camera.height - 0.5 - camera.cy]) / camera.fy
    corner = float(np.max(np.hypot(xs[:, None], ys[None, :])))
    r = np.linspace(0.0, math.tan(math.radians(MAX_HALF_FOV_DEG)) * math.sqrt(2.0), 8193)
    r2 = r * r
    with np.errstate(all="ignore"):
        denominator = 1.0 + k4 * r2 + k5 * r2**2 + k6 * r2**3
        radial = r * (1.0 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / denominator
    reached = np.flatnonzero(radial >= corner)
    if reached.size == 0:
        raise MissionError(
            "'camera.distortion' maps nothing within 85° of the axis onto the image "
            "corners: the lens would see more than a pinhole can",
            path,
        )
    upto = int(reached[0]) + 1
    if np.any(denominator[:upto] <= 0) or np.any(np.diff(radial[:upto]) <= 0):
        raise MissionError(
            "'camera.distortion' folds back inside the image (not monotonic in the radius): "
            "its undistortion is not unique",
            path,
        )
    # The stitcher sizes its tables from OpenCV's iterative undistortion of the edges (five
    # iterations: not exact for strong barrels, but it must stay finite and within reach).
    edges = np.array(
        [[u, v] for u in (-0.5, camera.width - 0.5) for v in (-0.5, camera.height - 0.5)]
        + [[camera.cx, -0.5], [camera.cx, camera.height - 0.5]],
        dtype=np.float64,
    )
    undistorted = cv2.undistortPoints(edges.reshape(-1, 1, 2), camera.matrix, np.asarray(camera.distortion))
    reach = 2.0 * math.tan(math.radians(MAX_HALF_FOV_DEG))
    if not (np.all(np.isfinite(undistorted)) and np.all(np.abs(undistorted) <= reach)):
        raise MissionError(
            "'camera.distortion' is too strong: OpenCV's undistortion of the image edges "
            f"leaves ±{reach:.0f} (normalised), the stitcher could not size its tables",
            path,
        )
