"""Method ``thesis-ch4``: the thesis's chapter 4 baseline, exit pattern and IMU reversal check.

Among the neighbours of the previous node (along its mapped pipes), the first whose exit
headings all match the visit's within ``identify.thesis_ch4.exit_tolerance_deg`` and whose exit
towards the previous node, reversed, agrees with the IMU heading on arrival within
``identify.thesis_ch4.imu_tolerance_deg`` is that node; otherwise the visit is a new node. One
hypothesis, decided at once, through the same map bookkeeping as ``fused``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

from pipetopo.angles import wrap180
from pipetopo.mapping.identify.baseline import Baseline
from pipetopo.mapping.identify.committed import edge_of, node_of
from pipetopo.mapping.identify.evidence import match
from pipetopo.mapping.identify.scoring import score_known, score_new
from pipetopo.mapping.identify.state import NO_PIPE, Explanations, Hypothesis, SearchView
from pipetopo.mapping.observe import VisitObservation

__all__ = ["THESIS_CH4", "ThesisCh4"]


class ThesisCh4(Baseline):
    """Exit pattern and the IMU reversal check among the previous node's neighbours."""

    name = "thesis-ch4"
    appearance_mode: Literal["band-pass", "raw"] = "band-pass"

    def candidates(self, view: SearchView, h: Hypothesis, o: VisitObservation) -> Explanations:
        config = view.config
        own = config.thesis_ch4
        ctx = self.likeliest_context(view, h, o)
        a = ctx.a
        assert a is not None
        arriving = o.arrive_heading_deg if o.arrive_heading_deg is not None else o.heading_deg
        exits = ctx.exits
        for k, pipe in enumerate(a.exit_pipe):
            if pipe == NO_PIPE:
                continue
            neighbour_id, neighbour_exit = edge_of(view.base, h, pipe).other_end(a.id, k)
            neighbour = node_of(view.base, h, neighbour_id)
            stored = neighbour.exits_deg
            if len(stored) != len(exits):
                continue
            pairs = match(exits, stored, 0.0, own.exit_tolerance_deg)
            if len(pairs) != len(stored):
                continue
            if arriving is not None and neighbour_exit != NO_PIPE:
                # |IMU_now - (IMU_neighbour->prev + 180)|: the neighbour's exit towards the
                # previous node is the reverse of how we drive into the neighbour now.
                expected = stored[neighbour_exit] + 180.0
                if abs(wrap180(arriving - expected)) > own.imu_tolerance_deg:
                    continue
            known = score_known(view, h, o, ctx, neighbour, 0.0)
            return [(ctx, replace(known, log_likelihood=1.0))]
        new = score_new(ctx, o, config)
        return [(ctx, replace(new, log_likelihood=0.0))]


THESIS_CH4 = ThesisCh4()
