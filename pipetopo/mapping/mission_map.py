"""From a mission's per-visit geometry to its map: observations, appearance, identification, map.

:func:`run` is the mapping stage proper, pure (the mission's logs are in memory, the panoramas
and exits come from the geometry stage): it times each step so that the command line can report
where the time went.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from pipetopo.config import Config
from pipetopo.geometry.detect_exits import Exits
from pipetopo.geometry.stitch import Panorama
from pipetopo.mapping import identify
from pipetopo.mapping.appearance import Descriptor, PanoramaAppearance, describe
from pipetopo.mapping.descriptor_store import DescriptorStore, StoredDescriptor
from pipetopo.mapping.identify import Identification
from pipetopo.mapping.observe import VisitObservation, observe_mission
from pipetopo.mission.model import Mission

if TYPE_CHECKING:  # build_map (networkx, scipy.sparse) is imported when run() maps: docs/speed.md
    from pipetopo.mapping.build_map import TopoMap


@dataclass(frozen=True)
class MissionMap:
    """The mapping stage's result.

    Attributes
    ----------
    topomap
        The map.
    identification
        The decisions behind it.
    observations
        What identification saw of every visit.
    timings_s
        Seconds spent in each step (``observe``, ``appearance``, ``identify``, ``build_map``).
    warnings
        Per-visit problems (no panorama, no exits) and degradations.
    """

    topomap: TopoMap
    identification: Identification
    observations: tuple[VisitObservation, ...]
    timings_s: dict[str, float]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class VisitAppearance:
    """What mapping needs of a visit's panorama, without its pixels (a few kB, not MBs).

    Attributes
    ----------
    descriptor
        The appearance descriptor, or where it was written to a store, what reads it back
        (None for a panorama with no valid pixel).
    weight, closes_circle
        The panorama's (see :class:`pipetopo.geometry.stitch.Panorama`).
    """

    descriptor: Descriptor | StoredDescriptor | None
    weight: float
    closes_circle: bool


def describe_visit(
    panorama: Panorama, config: Config, store: DescriptorStore | None = None
) -> VisitAppearance:
    """Reduce a panorama to what :func:`run` uses of it, as soon as it exists (issue 16).

    With a ``store`` the descriptor goes to disk there (the same result, memory flat in the
    mission's length); the store must stay open until :func:`run` has returned.
    """
    # Each method says which descriptor it compares (the thesis's chapter 3 used raw panoramas).
    mode = identify.method_named(config.identify.method).appearance_mode
    descriptor = None
    if panorama.valid.any():
        descriptor = describe(
            panorama.image,
            panorama.valid,
            panorama.px_per_deg,
            panorama.heading_left_deg,
            config.identify,
            mode,
        )
        if store is not None:
            descriptor = store.add(descriptor)
    return VisitAppearance(descriptor, float(panorama.weight), bool(panorama.closes_circle))


def run(
    mission: Mission,
    panoramas: Sequence[Panorama | VisitAppearance | None],
    exits: Sequence[Exits | None],
    config: Config,
) -> MissionMap:
    """Map a mission from its visits' panoramas and exits.

    Parameters
    ----------
    mission
        The mission (logs are queried, no image is read).
    panoramas, exits
        Per visit, in visit order; None where the geometry stage failed for the visit. A
        panorama may come already reduced by :func:`describe_visit` (the same result).
    config
        The whole configuration (``identify`` and ``map`` sections are used).

    Raises
    ------
    ValueError
        If the mission has no visit, or ``panoramas`` / ``exits`` do not have one entry per visit.
    """
    n = len(mission.visits)
    if n == 0:
        raise ValueError("the mission has no visit")
    if len(panoramas) != n or len(exits) != n:
        raise ValueError(f"{len(panoramas)} panoramas and {len(exits)} exit sets for {n} visits")
    timings: dict[str, float] = {}
    warnings: list[str] = []
    start = time.perf_counter()
    headings = []
    for visit, found in zip(mission.visits, exits, strict=True):
        if found is None:
            warnings.append(f"visit {visit.name}: no exits (geometry failed); identified without them")
            headings.append(None)
        else:
            headings.append(found.exits)  # with each exit's confidence and width
    observations = observe_mission(mission, headings, config.identify)
    timings["observe"] = time.perf_counter() - start

    start = time.perf_counter()
    reduced = [
        p if p is None or isinstance(p, VisitAppearance) else describe_visit(p, config) for p in panoramas
    ]
    descriptors: list[Descriptor | StoredDescriptor | None] = []
    for visit, found in zip(mission.visits, reduced, strict=True):
        if found is not None and found.descriptor is None:
            warnings.append(f"visit {visit.name}: empty panorama; no appearance evidence")
        descriptors.append(None if found is None else found.descriptor)
    appearance = PanoramaAppearance(descriptors)
    timings["appearance"] = time.perf_counter() - start

    start = time.perf_counter()
    # An open burst's exits count for less (issue 12): identification and the map weigh them.
    observations = tuple(
        replace(o, weight=p.weight, closes_circle=p.closes_circle) if p is not None else o
        for o, p in zip(observations, reduced, strict=True)
    )
    timings["observe"] += time.perf_counter() - start

    start = time.perf_counter()
    identification = identify.run(observations, config.identify, appearance)
    timings["identify"] = time.perf_counter() - start

    start = time.perf_counter()
    # Each detection's confidence, in the observations' (sorted) exit order, for the map's judgement.
    confidences = [
        ()
        if found is None
        else tuple(
            c for _, c in sorted((float(e.heading_deg) % 360.0, float(e.confidence)) for e in found.exits)
        )
        for found in exits
    ]
    from pipetopo.mapping import build_map

    topomap = build_map.run(
        identification, observations, config.map, config.identify, mission.name, confidences
    )
    timings["build_map"] = time.perf_counter() - start
    return MissionMap(topomap, identification, observations, timings, tuple(warnings))
