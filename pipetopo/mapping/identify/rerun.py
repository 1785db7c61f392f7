"""Committed decisions revised long after: the pass run again with one close call turned.

A closure taken for a look-alike can be contradicted only when the route comes back, far beyond
any replay window (KY4, seed 0: visit 295, a new junction taken for a known one 0.14 m away;
the route says so 1,469 visits later, and the whole pass with the right answer scores 40.7
higher). The pass's decisions already hold what is needed to find such calls:

* a **close call**: a visit explained as a known junction by less than
  ``revise_rerun_gap_log_likelihood`` above a new one;
* a **contradiction**: a visit explained worse than a new junction by
  ``revise_symptom_log_likelihood``; its nodes are the junction decided and the one before it
  (the pipe driven between them);
* each contradiction names the close calls, at least ``revise_window`` visits before it (the
  window's replays have had the nearer ones), that closed onto one of its nodes.

For each named call (at most ``revise_reruns``, after the mission's last pass), the pass is run
again with that visit forced to a new junction; the rerun is kept if its whole score is more
than ``revise_margin_log_likelihood`` above the best so far (both explain the same visits).
Each rerun is one more pass: at most ``revise_reruns`` passes more a mission, flat in the
mission's length. Scores are natural log-likelihood ratios; docs/posegraph.md (the
last section) has the measurements.
"""

from __future__ import annotations

from collections.abc import Sequence

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.state import VisitDecision

__all__ = ["contradicted_calls"]


def contradicted_calls(decisions: Sequence[VisitDecision], config: IdentifyConfig) -> list[int]:
    """The visits of the close calls that later contradictions name, in the order the
    contradictions come, each once, at most ``revise_reruns`` of them."""
    if config.revise_reruns < 1:
        return []
    gap = config.revise_rerun_gap_log_likelihood
    symptom = -config.revise_symptom_log_likelihood
    # The close calls so far, by the known junction they closed onto (visit indices).
    calls: dict[int, list[int]] = {}
    named: list[int] = []
    for d in decisions:
        if d.index > 0 and d.log_likelihood < symptom:
            for node in sorted({d.node, decisions[d.index - 1].node}):
                for k in calls.get(node, ()):
                    if k <= d.index - config.revise_window and k not in named:
                        named.append(k)
                        if len(named) == config.revise_reruns:
                            return named
        if d.decision == "known" and d.log_likelihood < gap:
            calls.setdefault(d.node, []).append(d.index)
    return named
