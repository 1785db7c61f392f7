"""The interface every identification method offers, and the methods by name.

A method decides which candidates explain a visit and how wide and deep the search runs; the
search loop (:mod:`.search`), the scores (:mod:`.scoring`) and the map updates (:mod:`.updates`)
are shared. ``identify.method`` picks one by name, the way hloc picks a feature extractor.
"""

from __future__ import annotations

from typing import Literal, Protocol

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.fused import FUSED
from pipetopo.mapping.identify.state import Explanations, Hypothesis, NodeState, SearchView
from pipetopo.mapping.identify.thesis_ch3 import THESIS_CH3
from pipetopo.mapping.identify.thesis_ch4 import THESIS_CH4
from pipetopo.mapping.observe import VisitObservation

__all__ = ["METHODS", "Method", "method_named"]


class Method(Protocol):
    """An identification method.

    Attributes
    ----------
    name
        The ``identify.method`` value that selects it.
    calibrates_appearance
        Whether ``identify.appearance_calibration`` applies (a second pass with the appearance
        model measured on the mission).
    appearance_mode
        The panorama descriptor it compares: ``band-pass`` or ``raw``
        (:func:`pipetopo.mapping.appearance.describe`).
    corrects_loops
        Whether ``identify.posegraph`` applies (positions re-solved at loop closures).
    revises
        Whether ``identify.revise`` and its ``revise_reruns`` apply (committed decisions
        replayed against their rivals, whole passes rerun).
    """

    name: str
    calibrates_appearance: bool
    corrects_loops: bool
    revises: bool
    appearance_mode: Literal["band-pass", "raw"]

    def limits(self, config: IdentifyConfig) -> tuple[int, int]:
        """(hypotheses kept per visit, visits before a decision is fixed)."""
        ...

    def defer_depth(self, config: IdentifyConfig) -> int:
        """Visits a close call may stay open (at most; ``limits``' depth when never deferred)."""
        ...

    def references(self, node: NodeState, config: IdentifyConfig) -> tuple[int, ...]:
        """The visits of ``node`` a new visit's appearance is compared with."""
        ...

    def candidates(self, view: SearchView, h: Hypothesis, o: VisitObservation) -> Explanations:
        """Every explanation of visit ``o`` under hypothesis ``h``, scored, with its context."""
        ...


METHODS: dict[str, Method] = {m.name: m for m in (FUSED, THESIS_CH3, THESIS_CH4)}


def method_named(name: str) -> Method:
    """The method ``identify.method`` names.

    Raises
    ------
    ValueError
        For an unknown name (the configuration's type check normally rejects it first).
    """
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown identification method '{name}'; methods: {', '.join(METHODS)}") from None
