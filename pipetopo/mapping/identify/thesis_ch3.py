"""Method ``thesis-ch3``: the thesis's chapter 3 baseline, appearance alone.

Each visit's panorama is compared (NCC) with the first visit of every known node; the best above
``identify.thesis_ch3.ncc_threshold`` is that node, otherwise the visit is a new node. One
hypothesis, decided at once, through the same map bookkeeping as ``fused``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

from pipetopo.mapping.identify.baseline import Baseline
from pipetopo.mapping.identify.committed import node_of
from pipetopo.mapping.identify.scoring import score_known, score_new
from pipetopo.mapping.identify.state import Explanations, Hypothesis, SearchView
from pipetopo.mapping.observe import VisitObservation

__all__ = ["THESIS_CH3", "ThesisCh3"]


class ThesisCh3(Baseline):
    """Appearance NCC against every known junction, a fixed threshold."""

    name = "thesis-ch3"
    appearance_mode: Literal["band-pass", "raw"] = "raw"  # the thesis compares the panoramas unfiltered

    def candidates(self, view: SearchView, h: Hypothesis, o: VisitObservation) -> Explanations:
        config = view.config
        ctx = self.likeliest_context(view, h, o)
        best: tuple[float, int] | None = None
        for node_id in range(h.next_node):
            score, _ = view.similarity(o.index, node_of(view.base, h, node_id))
            if score is not None and (best is None or score > best[0]):
                best = (score, node_id)
        if best is not None and best[0] >= config.thesis_ch3.ncc_threshold:
            known = score_known(view, h, o, ctx, node_of(view.base, h, best[1]), 0.0)
            return [(ctx, replace(known, log_likelihood=1.0))]
        new = score_new(ctx, o, config)
        return [(ctx, replace(new, log_likelihood=0.0, similarity=best[0] if best else None))]


THESIS_CH3 = ThesisCh3()
