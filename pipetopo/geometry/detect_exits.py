"""Finding the pipe exits of a junction in its 360° panorama: the stage and its methods.

Pipe openings read dark: the robot's lamp lights the near walls, and its light falls off down a
pipe. ``exits.method`` picks the method by name, each in its own module behind
:class:`ExitMethod`:

``profile`` (default, :mod:`pipetopo.geometry.exits_profile`)
    Dark dips of a circular brightness profile of the horizon band, told from wall marks and
    full-height stripes.
``template`` (:mod:`pipetopo.geometry.exits_template`)
    The thesis's Algorithm 7: NCC against a dark elliptical exit template.

Headings are degrees in the mission frame, counter-clockwise, in [0, 360). Clock positions put
the entry pipe at 12 and increase clockwise seen from above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipetopo.angles import wrap360 as wrap_deg
from pipetopo.config import ExitsConfig
from pipetopo.geometry.exits_profile import PROFILE
from pipetopo.geometry.exits_template import TEMPLATE
from pipetopo.geometry.stitch import Panorama

__all__ = ["METHODS", "Exit", "ExitMethod", "Exits", "clock_position", "method_named", "run"]


@dataclass(frozen=True)
class Exit:
    """One pipe leaving the junction.

    Attributes
    ----------
    heading_deg
        Direction from the junction centre (deg, mission frame, [0, 360)).
    confidence
        0..1: how clearly it stands out (``profile``: 0.5 at ``min_depth``; a shallower dip
        split from an abutting pipe's end scores less; ``template``: the NCC).
    width_deg
        Angular width of the opening at half depth (deg).
    clock
        Clock position relative to the entry pipe (12 = entry, clockwise; in [0.5, 12.5)), or None.
    """

    heading_deg: float
    confidence: float
    width_deg: float
    clock: float | None


@dataclass(frozen=True)
class Exits:
    """The exits found in one visit's panorama.

    Attributes
    ----------
    visit
        The visit's name.
    exits
        Sorted by heading.
    entry_heading_deg
        Heading of the pipe the robot came in by (deg, mission frame), or None.
    profile
        (W,) the circular profile the exits were found in, one value per panorama column
        (``profile``: log brightness; ``template``: best NCC per column).
    method
        ``exits.method`` that found them.
    """

    visit: str
    exits: tuple[Exit, ...]
    entry_heading_deg: float | None
    profile: np.ndarray
    method: str

    @property
    def count(self) -> int:
        """Number of exits."""
        return len(self.exits)

    @property
    def dead_end(self) -> bool:
        """A junction with one exit (the way in) is a dead end."""
        return len(self.exits) == 1

    @property
    def headings_deg(self) -> tuple[float, ...]:
        """Exit headings (deg, mission frame), sorted."""
        return tuple(e.heading_deg for e in self.exits)


def clock_position(heading_deg: float, entry_heading_deg: float | None) -> float | None:
    """Clock position of a heading relative to the entry pipe (12 o'clock), clockwise.

    Returns
    -------
    float or None
        Hours in [0.5, 12.5): 3 is a quarter turn clockwise of the entry; None without an entry.
    """
    if entry_heading_deg is None:
        return None
    hours = float(np.mod(entry_heading_deg - heading_deg, 360.0)) / 30.0
    return hours + 12.0 if hours < 0.5 else hours


class ExitMethod(Protocol):
    """An exit detection method.

    Attributes
    ----------
    name
        The ``exits.method`` value that selects it.
    """

    name: str

    def find(
        self, panorama: Panorama, config: ExitsConfig, entry_heading_deg: float | None
    ) -> tuple[list[tuple[float, float, float]], np.ndarray]:
        """The exits of ``panorama`` and the profile they were found in.

        Returns
        -------
        (found, profile)
            ``(x_centre, confidence, width_px)`` per exit (panorama columns, fractional; 0..1;
            pixels), and the (W,) circular profile, one value per column.
        """
        ...


METHODS: dict[str, ExitMethod] = {m.name: m for m in (PROFILE, TEMPLATE)}


def method_named(name: str) -> ExitMethod:
    """The method ``exits.method`` names.

    Raises
    ------
    ValueError
        For an unknown name (the configuration's type check normally rejects it first).
    """
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown exit method '{name}'; methods: {', '.join(METHODS)}") from None


def run(panorama: Panorama, config: ExitsConfig, entry_heading_deg: float | None = None) -> Exits:
    """Find the exits of one visit's panorama.

    Parameters
    ----------
    panorama
        From :func:`pipetopo.geometry.stitch.run`.
    config
        The ``exits:`` section.
    entry_heading_deg
        Heading of the pipe the robot came in by (deg, mission frame: body heading at capture
        start + 180°), for clock positions and as the reference open end against which wall
        marks are told from exits; None leaves both out.

    Returns
    -------
    Exits
        Sorted by heading; one exit makes a dead end.
    """
    if panorama.image.ndim != 2 or panorama.image.shape != panorama.valid.shape:
        raise ValueError(
            f"panorama image and valid mask must be equal 2-D arrays, got "
            f"{panorama.image.shape} and {panorama.valid.shape}"
        )
    found, profile = method_named(config.method).find(panorama, config, entry_heading_deg)
    exits = []
    for x, confidence, width_px in found:
        heading = wrap_deg(panorama.heading_left_deg - x / panorama.px_per_deg)
        exits.append(
            Exit(
                heading,
                float(confidence),
                width_px / panorama.px_per_deg,
                clock_position(heading, entry_heading_deg),
            )
        )
    exits.sort(key=lambda e: e.heading_deg)
    entry = None if entry_heading_deg is None else wrap_deg(entry_heading_deg)
    return Exits(panorama.visit, tuple(exits), entry, profile.astype(np.float32), config.method)
