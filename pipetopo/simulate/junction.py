"""The simulator's junction scenes: the pipes meeting there and the chamber they meet in.

A :class:`JunctionScene` is what :mod:`pipetopo.simulate.render` draws; frames and units as
there (junction centre at the origin, z up, headings counter-clockwise, metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pipetopo.simulate import textures

CHAMBERS = ("fitting", "manhole")
# Height of a manhole chamber's open top above the pipe axes (m); above it the shaft is unlit.
CHAMBER_HEIGHT_M = 2.5
# The union of cylinders takes any number of pipes; eight bounds the per-ray work and covers
# real manholes (EPANET's Anytown has 7-way nodes).
MAX_PIPES = 8
# Depth of a manhole's floor below the widest pipe's invert (m): a small step at the pipe mouth,
# so the floor and that pipe's invert are never the same surface.
FLOOR_STEP_M = 0.01


@dataclass(frozen=True)
class PipeEnd:
    """One pipe meeting the junction.

    Attributes
    ----------
    heading_deg
        Direction the pipe leaves the junction centre (degrees, world frame, counter-clockwise).
    diameter_m
        Inner diameter (m).
    length_m
        How far the pipe runs from the junction centre (m); beyond, the ray sees an open,
        unlit far end.
    """

    heading_deg: float
    diameter_m: float
    length_m: float


@dataclass(frozen=True)
class JunctionScene:
    """Everything about a junction's look and shape.

    Attributes
    ----------
    pipes
        The pipes meeting there, 1 (a dead end) to ``MAX_PIPES`` (8).
    chamber
        ``"fitting"`` (pipes meet directly) or ``"manhole"`` (a vertical cylindrical chamber).
    chamber_radius_m
        Manhole chamber radius (m); ignored for a fitting.
    material
        Wall material: ``"concrete"``, ``"clay"`` or ``"brick"``.
    texture_seed
        Seed of every texture of the junction; look-alike junctions differ only in this.
    sediment
        Depth of deposits at the invert, as a fraction of the pipe diameter (0 = clean).
    joint_spacing_m
        Pipe joints every so many metres along each pipe (0 = none).
    """

    pipes: tuple[PipeEnd, ...]
    chamber: str
    chamber_radius_m: float
    material: str
    texture_seed: int
    sediment: float
    joint_spacing_m: float


def validate_scene(scene: JunctionScene) -> None:
    """Reject a scene that cannot be rendered, naming the offending field.

    Raises
    ------
    ValueError
        On no pipes or more than ``MAX_PIPES``, a non-positive or non-finite diameter or length, an
        unknown chamber or material, a non-positive chamber radius for a manhole, or a sediment
        depth or joint spacing out of range.
    """
    if not 1 <= len(scene.pipes) <= MAX_PIPES:
        raise ValueError(f"scene.pipes must hold 1 to {MAX_PIPES} pipes, got {len(scene.pipes)}")
    for index, pipe in enumerate(scene.pipes):
        if not math.isfinite(pipe.heading_deg):
            raise ValueError(f"scene.pipes[{index}].heading_deg must be finite, got {pipe.heading_deg}")
        if not (math.isfinite(pipe.diameter_m) and pipe.diameter_m > 0):
            raise ValueError(f"scene.pipes[{index}].diameter_m must be positive, got {pipe.diameter_m}")
        if not (math.isfinite(pipe.length_m) and pipe.length_m > 0):
            raise ValueError(f"scene.pipes[{index}].length_m must be positive, got {pipe.length_m}")
    if scene.chamber not in CHAMBERS:
        raise ValueError(f"scene.chamber must be one of {', '.join(CHAMBERS)}, got {scene.chamber!r}")
    if scene.chamber == "manhole":
        if not (math.isfinite(scene.chamber_radius_m) and scene.chamber_radius_m > 0):
            raise ValueError(f"scene.chamber_radius_m must be positive, got {scene.chamber_radius_m}")
        widest = max(p.diameter_m for p in scene.pipes)
        if scene.chamber_radius_m < 0.5 * widest:
            raise ValueError(
                f"scene.chamber_radius_m ({scene.chamber_radius_m}) must be at least the widest pipe's "
                f"radius ({0.5 * widest})"
            )
    if scene.material not in textures.MATERIALS:
        raise ValueError(
            f"scene.material must be one of {', '.join(textures.MATERIALS)}, got {scene.material!r}"
        )
    if not 0.0 <= scene.sediment < 0.5:
        raise ValueError(f"scene.sediment must be in [0, 0.5), got {scene.sediment}")
    if not (math.isfinite(scene.joint_spacing_m) and scene.joint_spacing_m >= 0):
        raise ValueError(f"scene.joint_spacing_m must be >= 0, got {scene.joint_spacing_m}")
