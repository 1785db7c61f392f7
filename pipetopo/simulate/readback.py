"""A simulated mission's header as pipetopo reads it back, checked before anything is rendered.

The simulator writes ``camera`` and ``capture`` into mission.yaml (:func:`header`); the mission
reader's own code (:func:`pipetopo.mission.mission_yaml.read_header`, the pixel budget of a
burst) judges them here, so ``pipetopo simulate`` never writes a mission that ``validate`` or
``build-map`` refuses: the bounds are the reader's, not a copy. A burst whose nominal pattern
cannot cover 360° (every visit would fail in the stitcher) is refused too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pipetopo.config import MissionConfig, SimulateConfig
from pipetopo.errors import ConfigError, MissionError
from pipetopo.mission.bounds import check_burst_pixels, widest_pan_gap_deg
from pipetopo.mission.mission_yaml import MISSION_FORMAT, read_header

__all__ = ["check_readable", "header"]


def header(settings: SimulateConfig) -> dict[str, Any]:
    """mission.yaml's ``camera`` and ``capture`` mappings for ``settings`` (units as the file's:
    pixels, degrees, metres)."""
    camera = settings.camera
    return {
        "camera": {
            "width": camera.width,
            "height": camera.height,
            "hfov_deg": float(camera.hfov_deg),
            "distortion": [float(d) for d in camera.distortion],
            "occluded_bottom": float(camera.occluded_bottom),
        },
        "capture": {
            "yaw_step_deg": float(settings.capture.yaw_step_deg),
            "axis_offset_m": float(settings.capture.axis_offset_m),
        },
    }


def _as_setting(message: str) -> str:
    """The reader's message with mission.yaml's keys named as the simulator's settings."""
    for key in ("camera", "capture"):
        message = message.replace(f"'{key}.", f"'simulate.{key}.")
    return f"{message} (the mission reader's bound: pipetopo would refuse the simulated mission)"


def check_readable(settings: SimulateConfig, mission: MissionConfig) -> None:
    """Refuse settings whose mission pipetopo could not read back or map.

    Parameters
    ----------
    settings
        The ``simulate:`` section.
    mission
        The ``mission:`` section the mission will be read with (its pixel budgets).

    Raises
    ------
    ConfigError
        Naming the ``simulate.`` key: a camera or capture outside the reader's bounds, a burst
        over ``mission.max_visit_pixels``, or a burst whose images cannot cover 360°.
    """
    where = Path("mission.yaml")
    try:
        camera, _ = read_header({"format": MISSION_FORMAT, **header(settings)}, where, mission)
        check_burst_pixels(settings.capture.images, camera, mission.max_visit_pixels, where)
    except MissionError as err:
        raise ConfigError(_as_setting(err.message)) from err
    capture = settings.capture
    step = abs(capture.yaw_step_deg)
    if (capture.images - 1) * step >= 360.0:  # the stitcher takes less than one turn
        raise ConfigError(
            f"'simulate.capture.images': {capture.images} images of {step:g}° steps turn "
            f"{(capture.images - 1) * step:g}°, a full turn or more: a burst turns less than once"
        )
    gap = widest_pan_gap_deg([i * capture.yaw_step_deg for i in range(capture.images)])
    if gap >= camera.hfov_deg:
        raise ConfigError(
            f"'simulate.capture.images': {capture.images} image(s) of {step:g}° steps leave "
            f"a {gap:g}° gap, not under the {camera.hfov_deg:g}° field of view "
            "('simulate.camera.hfov_deg'): the burst cannot cover 360°, no visit's panorama "
            "could close"
        )
