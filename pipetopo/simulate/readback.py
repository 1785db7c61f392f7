"""A simulated mission's header as pipetopo reads it back, checked before anything is rendered.

The simulator writes ``camera`` and ``capture`` into mission.yaml (:func:`header`); the mission
reader's own code (:func:`pipetopo.mission.mission_yaml.read_header`, the pixel budget of a
burst) judges them here, so ``pipetopo simulate`` never writes a mission that ``validate`` or
``build-map`` refuses: the bounds are the reader's, not a copy. A nominal burst the stitcher
would fail in every visit is refused by the stitcher's own pattern test (one gap as wide as the
field of view only leaves an open panorama, which it maps). :func:`check_bag_times` refuses,
before any image is rendered, a timeline a bag could not hold (visits split or merged by
``mission.visit_gap_s``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipetopo.config import MissionConfig, SimulateConfig
from pipetopo.errors import ConfigError, MissionError, StageError
from pipetopo.mission.bounds import check_burst_pixels
from pipetopo.mission.mission_yaml import MISSION_FORMAT, read_header

if TYPE_CHECKING:
    from pipetopo.mission.model import Camera
    from pipetopo.simulate.run import SimVisit

__all__ = ["check_bag_times", "check_readable", "header"]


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
        over ``mission.max_visit_pixels``, or a nominal burst the stitcher fails (one image, a
        full turn, a usual step as wide as the field of view).
    """
    where = Path("mission.yaml")
    try:
        camera, _ = read_header({"format": MISSION_FORMAT, **header(settings)}, where, mission)
        check_burst_pixels(settings.capture.images, camera, mission.max_visit_pixels, where)
    except MissionError as err:
        raise ConfigError(_as_setting(err.message)) from err
    _check_nominal_burst(settings, camera)


def _check_nominal_burst(settings: SimulateConfig, camera: Camera) -> None:
    """Refuse a nominal burst (``images`` pans ``i * yaw_step_deg``, evenly timed: the burst plan
    leaves them as they are) that the stitcher's own pattern test fails."""
    import numpy as np

    from pipetopo.geometry.stitch import _check_pattern  # the stitcher's rule, not a copy

    capture = settings.capture
    burst = f"{capture.images} image(s) of {abs(capture.yaw_step_deg):g}° steps"
    if capture.images < 2:  # the stitcher's input check: no panorama from one image
        raise ConfigError(
            f"'simulate.capture.images': {burst} cannot cover 360°: the stitcher needs two "
            "images or more, every visit would fail"
        )
    pans = np.arange(capture.images, dtype=np.float64) * capture.yaw_step_deg
    try:
        _check_pattern(pans, camera, "", [])
    except StageError as err:
        reason = err.message.removeprefix("visit : ")
        raise ConfigError(
            f"'simulate.capture.images', 'yaw_step_deg' and 'simulate.camera.hfov_deg': {burst}: "
            f"{reason}; the stitcher would fail every visit"
        ) from err


def check_bag_times(visits: Sequence[SimVisit], settings: SimulateConfig, gap_s: float) -> None:
    """Refuse a timeline a bag cannot hold: a bag has no visit folders, so its reader starts a
    visit where two images lie more than ``gap_s`` (``mission.visit_gap_s``) apart. Judged on
    the frame times (s), before any image is rendered (the converter would refuse it after).

    Raises
    ------
    ConfigError
        Naming the settings: images of one burst more than ``gap_s`` apart
        (``simulate.capture.image_time_s``, a dropped frame doubles it), or consecutive visits
        not more than ``gap_s`` apart (the settle time and the drive between them).
    """
    capture = settings.capture
    for visit in visits:
        times = visit.frame_times_s
        widest = max((b - a for a, b in itertools.pairwise(times)), default=0.0)
        if widest > gap_s:
            step = f"image_time_s {capture.image_time_s:g} s"
            if widest > 1.5 * capture.image_time_s:  # a dropped frame leaves two steps
                step += ", twice it across a frame 'simulate.errors.drop_frame_every' drops"
            raise ConfigError(
                f"'simulate.capture.image_time_s': images {widest:.3g} s apart ({step}) are "
                f"more than mission.visit_gap_s ({gap_s:g} s): a bag would split the burst of "
                f"visit {visit.name}; lower it or raise mission.visit_gap_s"
            )
    for before, after in itertools.pairwise(visits):
        apart = after.frame_times_s[0] - before.frame_times_s[-1]
        if apart <= gap_s:
            raise ConfigError(
                f"visits {before.name} and {after.name} lie {apart:.3g} s apart (the turn, the "
                f"drive of pipe {before.leave_via} at 'simulate.motion.drive_speed_m_s' "
                f"{settings.motion.drive_speed_m_s:g} m/s and 'simulate.capture.settle_time_s' "
                f"{capture.settle_time_s:g} s), not more than mission.visit_gap_s ({gap_s:g} s): "
                "a bag would merge them; lower mission.visit_gap_s or raise the settle time"
            )
