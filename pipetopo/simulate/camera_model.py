"""The simulated camera's response: vignetting, glare, blur, auto-exposure, noise, gamma, JPEG.

What a rendered junction's radiance (:mod:`pipetopo.simulate.render`) becomes as the camera
delivers it: linear irradiance on the sensor (:func:`optics`), the visit's auto-exposure gain
(:func:`auto_gain`) and the 8-bit image (:func:`sensor_image`). The robot body hides the
bottom rows (:func:`body_top_row`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np

from pipetopo.config import RenderConfig
from pipetopo.mission.model import Camera
from pipetopo.simulate.raycast import camera_rays


def validate_settings(settings: RenderConfig) -> None:
    """Reject render settings out of range, naming the key (``render.<key>``).

    Raises
    ------
    ValueError
        On a non-positive lamp reference, gamma or texture scale, a negative power, noise,
        blur, fall-off or contrast, a vignetting strength outside [0, 1] or a JPEG quality
        outside 0..100.
    """
    positive = ("lamp_reference_m", "gamma", "texture_scale", "joint_width_m", "auto_exposure_max_gain")
    non_negative = (
        "lamp_power",
        "falloff_exponent",
        "lamp_beam_exponent",
        "ambient",
        "exposure",
        "exposure_jitter_visit",
        "exposure_jitter_image",
        "blur_sigma_px",
        "noise_read",
        "noise_shot",
        "texture_contrast",
        "sediment_albedo",
        "body_level",
        "flare",
        "flare_radius",
        "auto_exposure_level",
    )
    for key in positive:
        value = getattr(settings, key)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"render.{key} must be positive, got {value}")
    for key in non_negative:
        value = getattr(settings, key)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"render.{key} must be >= 0, got {value}")
    for key in ("vignetting", "joint_depth"):
        value = getattr(settings, key)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"render.{key} must be in [0, 1], got {value}")
    if not 0.0 <= settings.auto_exposure_percentile <= 100.0:
        value = settings.auto_exposure_percentile
        raise ValueError(f"render.auto_exposure_percentile must be in [0, 100], got {value}")
    if not 0 <= settings.jpeg_quality <= 100:
        raise ValueError(f"render.jpeg_quality must be in 0..100, got {settings.jpeg_quality}")


def body_top_row(camera: Camera) -> int:
    """First image row hidden by the robot body."""
    return camera.height - round(camera.occluded_bottom * camera.height)


def _vignette(camera: Camera, strength: float) -> np.ndarray:
    """Vignetting factor per pixel, shape (H, W): 1 - s + s cos^4(angle off axis)."""
    cos_axis = camera_rays(camera).cos_axis.reshape(camera.height, camera.width)
    return np.float32(1.0 - strength) + np.float32(strength) * cos_axis**4


def optics(radiance: np.ndarray, camera: Camera, settings: RenderConfig) -> np.ndarray:
    """What reaches the sensor: vignetting, veiling glare and optical blur.

    Parameters
    ----------
    radiance
        Linear radiance, shape (H, W), float32.

    Returns
    -------
    ndarray, shape (H, W), float32
        Linear irradiance on the sensor (same units).
    """
    signal = radiance * _vignette(camera, settings.vignetting)
    if settings.flare > 0:
        # A wide blur computed at 1/8 resolution: glare carries no detail.
        small = cv2.resize(
            signal, (max(1, camera.width // 8), max(1, camera.height // 8)), interpolation=cv2.INTER_AREA
        )
        sigma = max(settings.flare_radius * camera.width / 8.0, 0.5)
        small = cv2.GaussianBlur(small, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        glare = cv2.resize(small, (camera.width, camera.height), interpolation=cv2.INTER_LINEAR)
        signal = signal + np.float32(settings.flare) * glare
    if settings.blur_sigma_px > 0:
        signal = cv2.GaussianBlur(signal, (0, 0), settings.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    return signal


def auto_gain(signals: Sequence[np.ndarray], camera: Camera, settings: RenderConfig) -> float:
    """Auto-exposure gain of a visit: its bright percentile (body rows excluded) to the set level."""
    if settings.auto_exposure_percentile <= 0:
        return 1.0
    top = body_top_row(camera)
    seen = np.concatenate([s[:top].ravel() for s in signals])
    bright = float(np.percentile(seen, settings.auto_exposure_percentile)) if seen.size else 0.0
    return settings.auto_exposure_level / max(bright, 1e-6)


def sensor_image(
    signal: np.ndarray, settings: RenderConfig, gain: float, rng: np.random.Generator
) -> np.ndarray:
    """The sensor and encoder: exposure, shot and read noise, analog gain, gamma, 8 bits, JPEG.

    The camera first lengthens its exposure (noise-free) up to ``auto_exposure_max_gain``;
    what gain is still wanted beyond that is analog and amplifies the noise too, so a weak
    lamp or a wide, dark chamber gives noisier images.

    Parameters
    ----------
    signal
        Linear irradiance, shape (H, W), float32.
    gain
        This image's gain on top of ``settings.exposure`` (auto-exposure and its jitter).

    Returns
    -------
    ndarray, shape (H, W), uint8
    """
    exposure = min(gain, settings.auto_exposure_max_gain)
    analog = gain / exposure
    signal = signal * np.float32(settings.exposure * exposure)
    if settings.noise_read > 0 or settings.noise_shot > 0:
        shot = np.float32(settings.noise_shot) * np.maximum(signal, 0)
        sigma = np.sqrt(np.float32(settings.noise_read**2) + shot)
        signal = signal + sigma * rng.standard_normal(signal.shape, dtype=np.float32)
    if analog != 1.0:
        signal = signal * np.float32(analog)
    signal = np.clip(signal, 0.0, 1.0) ** np.float32(1.0 / settings.gamma)
    image = np.round(signal * 255.0).astype(np.uint8)
    if settings.jpeg_quality > 0:
        ok, encoded = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, settings.jpeg_quality])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        image = cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE)
    return image


def without_noise(settings: RenderConfig) -> RenderConfig:
    """The same settings with every random and lossy step off (noise, jitter, JPEG)."""
    return replace(
        settings,
        noise_read=0.0,
        noise_shot=0.0,
        exposure_jitter_visit=0.0,
        exposure_jitter_image=0.0,
        jpeg_quality=0,
    )
