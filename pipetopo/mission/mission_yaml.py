"""mission.yaml's mapping checked (contract section 1a): its keys and format, the camera and the
capture pattern within physical bounds (:mod:`pipetopo.mission.bounds`), and the log file names.

Pure: the parsed mapping in, model records out; ``path`` only names the file in errors. The file
itself is read by :mod:`pipetopo.mission.folder` (and, beside a bag, :mod:`pipetopo.mission.forms`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pipetopo.config import MissionConfig, check_keys
from pipetopo.config.strict_yaml import shown
from pipetopo.errors import MissionError
from pipetopo.mission.bounds import (
    MAX_AXIS_OFFSET_M,
    MAX_HALF_FOV_DEG,
    MAX_IMAGE_SIDE,
    MAX_IMAGES_PER_VISIT,
    MAX_OCCLUDED,
    MAX_YAW_STEP_DEG,
    MIN_FOV_DEG,
    MIN_IMAGE_SIDE,
    MIN_YAW_STEP_DEG,
    check_camera,
)
from pipetopo.mission.model import Camera, CaptureSettings

MISSION_FORMAT = "pipetopo.mission/1"
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)
MISSION_KEYS = ("format", "name", "robot", "pipe_diameter_m", "camera", "capture", "logs")
CAMERA_KEYS = ("width", "height", "hfov_deg", "fx", "fy", "cx", "cy", "distortion", "occluded_bottom")
CAPTURE_KEYS = ("yaw_step_deg", "axis_offset_m")
LOG_KEYS = ("imu", "odometry", "range")
DEFAULT_LOGS = {"imu": "imu.csv", "odometry": "odometry.csv", "range": "range.csv"}
# Free text (contract 1a): read as written, so ``name: 2024-03-02`` is that text, not a date.
TEXT_KEYS = ("name", "robot")


def _finite(value: float) -> bool:
    """Whether a YAML number is finite and fits a float (a 300-digit integer does not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def read_number(
    data: dict[str, Any],
    key: str,
    where: str,
    path: Path,
    *,
    positive: bool = False,
    integer: bool = False,
    default: Any = ...,
) -> Any:
    if key not in data:
        if default is ...:
            raise MissionError(f"missing key '{key}' in {where}", path)
        return default
    value = data[key]
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind) or not _finite(value):
        wanted = "an integer" if integer else "a number"
        raise MissionError(f"'{where}.{key}' must be {wanted}, got {shown(value)}", path)
    if positive and value <= 0:
        raise MissionError(f"'{where}.{key}' must be positive, got {value!r}", path)
    return value if integer else float(value)


def parse_camera(data: Any, path: Path) -> Camera:
    """Build the :class:`Camera` of mission.yaml's ``camera`` mapping, within physical bounds."""
    if not isinstance(data, dict):
        raise MissionError("'camera' must be a mapping", path)
    check_keys(data, CAMERA_KEYS, "camera", MissionError, path)
    width = read_number(data, "width", "camera", path, positive=True, integer=True)
    height = read_number(data, "height", "camera", path, positive=True, integer=True)
    for key, side in (("width", width), ("height", height)):
        if not MIN_IMAGE_SIDE <= side <= MAX_IMAGE_SIDE:
            raise MissionError(
                f"'camera.{key}' must be {MIN_IMAGE_SIDE} to {MAX_IMAGE_SIDE} pixels, got {side}", path
            )
    distortion = data.get("distortion", [0.0] * 5)
    if (
        not isinstance(distortion, list)
        or len(distortion) not in DISTORTION_LENGTHS
        or not all(isinstance(d, (int, float)) and not isinstance(d, bool) and _finite(d) for d in distortion)
    ):
        raise MissionError(
            f"'camera.distortion' must be a list of {', '.join(map(str, DISTORTION_LENGTHS))} "
            f"numbers (OpenCV order k1 k2 p1 p2 k3 ...), got {distortion!r}",
            path,
        )
    occluded = read_number(data, "occluded_bottom", "camera", path, default=0.0)
    if not 0.0 <= occluded <= MAX_OCCLUDED:
        raise MissionError(
            f"'camera.occluded_bottom' must be in [0, {MAX_OCCLUDED}] (the robot body "
            f"cannot hide more of the image), got {occluded}",
            path,
        )
    distortion_t = tuple(float(d) for d in distortion)
    if "hfov_deg" in data:
        if any(k in data for k in ("fx", "fy", "cx", "cy")):
            raise MissionError("give either 'camera.hfov_deg' or 'fx, fy, cx, cy', not both", path)
        hfov = read_number(data, "hfov_deg", "camera", path, positive=True)
        if not MIN_FOV_DEG <= hfov <= 2 * MAX_HALF_FOV_DEG:
            raise MissionError(
                f"'camera.hfov_deg' must be {MIN_FOV_DEG:g} to {2 * MAX_HALF_FOV_DEG:g}° for "
                f"a pinhole camera, got {hfov}",
                path,
            )
        camera = Camera.from_hfov(width, height, hfov, distortion_t, occluded)
        check_camera(camera, path, focal_key="hfov_deg")
        return camera
    if not all(k in data for k in ("fx", "cx", "cy")):
        raise MissionError("the camera needs 'hfov_deg' or 'fx, fy, cx, cy'", path)
    fx = read_number(data, "fx", "camera", path, positive=True)
    fy = read_number(data, "fy", "camera", path, positive=True, default=fx)
    cx = read_number(data, "cx", "camera", path)
    cy = read_number(data, "cy", "camera", path)
    camera = Camera(width, height, fx, fy, cx, cy, distortion_t, occluded)
    check_camera(camera, path)
    return camera


def parse_capture(data: Any, path: Path) -> CaptureSettings:
    """Build the :class:`CaptureSettings` of mission.yaml's ``capture`` mapping."""
    if not isinstance(data, dict):
        raise MissionError("'capture' must be a mapping", path)
    check_keys(data, CAPTURE_KEYS, "capture", MissionError, path)
    step = read_number(data, "yaw_step_deg", "capture", path)
    if step == 0.0:
        raise MissionError("'capture.yaw_step_deg' must be non-zero", path)
    if not MIN_YAW_STEP_DEG <= abs(step) <= MAX_YAW_STEP_DEG:
        raise MissionError(
            f"'capture.yaw_step_deg' must be {MIN_YAW_STEP_DEG:g} to {MAX_YAW_STEP_DEG:g}° "
            f"either way (non-zero, a burst of at most {MAX_IMAGES_PER_VISIT} images), "
            f"got {step}",
            path,
        )
    offset = read_number(data, "axis_offset_m", "capture", path, default=0.0)
    if abs(offset) > MAX_AXIS_OFFSET_M:
        raise MissionError(
            f"'capture.axis_offset_m' must be within ±{MAX_AXIS_OFFSET_M:g} m (the camera "
            f"sits inside the pipe), got {offset}",
            path,
        )
    return CaptureSettings(yaw_step_deg=step, axis_offset_m=offset)


def read_header(
    data: dict[str, Any], yaml_path: Path, config: MissionConfig
) -> tuple[Camera, CaptureSettings]:
    """Check mission.yaml's keys and format; its camera (within the pixel limit) and capture."""
    check_keys(data, MISSION_KEYS, "mission.yaml", MissionError, yaml_path)
    fmt = data.get("format", MISSION_FORMAT)
    if fmt != MISSION_FORMAT:
        raise MissionError(f"unsupported format {fmt!r}; this reader knows {MISSION_FORMAT!r}", yaml_path)
    if "camera" not in data:
        raise MissionError("missing key 'camera'", yaml_path)
    if "capture" not in data:
        raise MissionError("missing key 'capture'", yaml_path)
    camera = parse_camera(data["camera"], yaml_path)
    limit = config.max_image_pixels
    if camera.width * camera.height > limit:
        # Every image is checked against the camera's size before decoding, so this bounds
        # what is ever decoded.
        raise MissionError(
            f"camera of {camera.width}x{camera.height} pixels exceeds mission.max_image_pixels ({limit})",
            yaml_path,
        )
    return camera, parse_capture(data["capture"], yaml_path)


def read_log_names(data: dict[str, Any], yaml_path: Path) -> dict[str, str]:
    """The file name of each log: mission.yaml's ``logs`` over the contract's defaults."""
    log_names = dict(DEFAULT_LOGS)
    if "logs" in data:
        if not isinstance(data["logs"], dict):
            raise MissionError("'logs' must be a mapping", yaml_path)
        check_keys(data["logs"], LOG_KEYS, "logs", MissionError, yaml_path)
        for key, value in data["logs"].items():
            if not isinstance(value, str):
                raise MissionError(f"'logs.{key}' must be a file name", yaml_path)
            log_names[key] = value
    return log_names


def read_text(data: dict[str, Any], key: str, default: str, yaml_path: str | Path) -> str:
    """A free-text key (``name``, ``robot``): text as written (see :data:`TEXT_KEYS`), ``default``
    when absent; anything else (null, a list, a quoted-and-tagged number) is refused."""
    value = data.get(key, default)
    if not isinstance(value, str):
        raise MissionError(f"'{key}' must be text, got {shown(value)}; write it in quotes", yaml_path)
    return value
