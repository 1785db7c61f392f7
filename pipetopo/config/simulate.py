"""Sections of the simulator: ``render`` (junction images) and ``simulate`` (robot, route, scenes).

Field docs live in ``configs/default.yaml``, next to the values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipetopo.config.bounds import at_least, between, positive
from pipetopo.mission import bounds as mission_bounds


@dataclass(frozen=True)
class RenderConfig:
    """How the simulator renders junction images (lamp, camera response, textures)."""

    lamp_power: float
    lamp_reference_m: float
    falloff_exponent: float
    lamp_beam_exponent: float
    ambient: float
    exposure: float
    auto_exposure_percentile: float
    auto_exposure_level: float
    auto_exposure_max_gain: float
    flare: float
    flare_radius: float
    exposure_jitter_visit: float
    exposure_jitter_image: float
    gamma: float
    vignetting: float
    blur_sigma_px: float
    noise_read: float
    noise_shot: float
    jpeg_quality: int
    camera_height_m: float
    texture_scale: float
    texture_contrast: float
    joint_depth: float
    joint_width_m: float
    sediment_albedo: float
    body_level: float
    wall_photos: str | None


# The mission reader's own bounds (docs/usage.md "What is checked at load"): a simulated mission
# is one pipetopo reads back. What no field bound can say (the yaw step either way, the focal
# length, the horizon row, a burst the stitcher takes) pipetopo.simulate.readback checks.


@dataclass(frozen=True)
class SimCameraConfig:
    """The simulated junction camera (written to mission.yaml)."""

    width: int = between(mission_bounds.MIN_IMAGE_SIDE, mission_bounds.MAX_IMAGE_SIDE)
    height: int = between(mission_bounds.MIN_IMAGE_SIDE, mission_bounds.MAX_IMAGE_SIDE)
    hfov_deg: float = between(mission_bounds.MIN_FOV_DEG, 2 * mission_bounds.MAX_HALF_FOV_DEG)
    occluded_bottom: float = between(0.0, mission_bounds.MAX_OCCLUDED)
    distortion: tuple[float, ...]


@dataclass(frozen=True)
class SimCaptureConfig:
    """How the simulated robot takes a visit's burst."""

    yaw_step_deg: float
    images: int = between(1, mission_bounds.MAX_IMAGES_PER_VISIT)
    axis_offset_m: float = between(0.0, mission_bounds.MAX_AXIS_OFFSET_M)
    image_time_s: float = positive()  # a burst's frames at one instant are no burst
    settle_time_s: float = positive()
    log_pan: bool


@dataclass(frozen=True)
class SimMotionConfig:
    """How fast the simulated robot drives and turns."""

    drive_speed_m_s: float = positive()
    turn_rate_deg_s: float = positive()


@dataclass(frozen=True)
class SimErrorsConfig:
    """The simulated robot's errors (all standard deviations unless named a maximum)."""

    off_centre_m: float
    arrival_heading_deg: float
    pan_step_deg: float
    pan_log_deg: float
    imu_bias_deg_s: float
    imu_random_walk_deg_sqrt_s: float
    imu_noise_deg: float
    odometry_scale: float
    odometry_noise_m_sqrt_m: float
    range_noise_m: float
    drop_frame_every: int = at_least(0)
    repeat_frame_every: int = at_least(0)


@dataclass(frozen=True)
class SimLogsConfig:
    """Which logs the simulated robot writes, and how often it samples them."""

    imu: Literal["yaw_rad", "quaternion", "gyro_z"]
    imu_rate_hz: float = positive()
    odometry_rate_hz: float = positive()
    range_rate_hz: float = positive()
    range_max_m: float = positive()


@dataclass(frozen=True)
class SimRouteConfig:
    """Which way the simulated robot explores."""

    rule: Literal["right-most", "random"]
    unexplored_bias: float


@dataclass(frozen=True)
class SimSceneConfig:
    """How each junction of a layout looks."""

    materials: tuple[str, ...]
    manhole_min_exits: int
    chamber_radius_m: float = positive()
    sediment_max: float
    joint_spacing_m: tuple[float, ...]
    lookalike_fraction: float


@dataclass(frozen=True)
class SimRandomLayoutConfig:
    """The shape of ``simulate --random-layout`` networks."""

    pipe_length_m: tuple[float, ...]
    diameter_m: float = positive()
    min_angle_deg: float = at_least(0.0)
    clearance_m: float = at_least(0.0)


@dataclass(frozen=True)
class SimOutputConfig:
    """How a simulated mission's images are stored."""

    image_format: Literal["png", "jpeg"]
    jpeg_quality: int = between(1, 100)


@dataclass(frozen=True)
class SimulateConfig:
    """The simulator (``pipetopo simulate``): robot, camera, errors, route, scenes, output."""

    robot: str
    camera: SimCameraConfig
    capture: SimCaptureConfig
    motion: SimMotionConfig
    errors: SimErrorsConfig
    logs: SimLogsConfig
    route: SimRouteConfig
    scene: SimSceneConfig
    random_layout: SimRandomLayoutConfig
    output: SimOutputConfig
