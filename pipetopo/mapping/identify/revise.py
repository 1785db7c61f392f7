"""Committed decisions revised once later visits have spoken (issue 16).

The beam keeps a close call's rival only while it survives pruning and the beam's width; a
rival behind by a few units is often pushed out by variants of the leader before the route
shows which was right (KY4, seed 1, visit 187: the right explanation 5.7 behind at the visit,
ahead by 20 to 50 from 23 visits on). :class:`Reviser`:

* records the beam after every recent visit (hypotheses are immutable: keeping the list is
  keeping the checkpoint);
* holds the commit of a close call (a hypothesis of the beam explains the visit otherwise,
  within ``revise_gap_log_likelihood`` of the best that agrees with the decisions committed
  before it) until ``revise_window`` visits have followed, so the committed map at its replay
  is the one before it;
* at its commit, if a later visit of the leader is explained worse than a new junction by
  ``revise_symptom_log_likelihood`` (the route contradicting the map), replays the search
  from the checkpoint with each rival no longer in the beam forced (``revise_rivals``), given
  up once it trails the original by ``revise_abort_log_likelihood`` at a visit;
* keeps the replay that scores more than ``revise_margin_log_likelihood`` above the original
  at the same visit (both explain the same observations, so the totals compare).

Replays are bounded by ``revise_replays_per_100_visits`` and the window, so the cost per visit
stays flat in the map's size. Frames and units as in :mod:`.state`; scores are natural
log-likelihood ratios; docs/posegraph.md (the last section) has the measurements.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import CommittedMap
from pipetopo.mapping.identify.state import Hypothesis, VisitDecision, trimmed
from pipetopo.mapping.observe import VisitObservation

__all__ = ["Reviser", "decision_key", "rebased"]

# A decision as commits compare them: (node, "new" | "known", pipe driven).
Key = tuple[int, str, int | None]


def decision_key(d: VisitDecision) -> Key:
    """The decision as :meth:`.search.Search.commit_oldest` compares them."""
    return d.node, d.decision, d.edge


def rebased(h: Hypothesis, committed: Sequence[VisitDecision], base: CommittedMap) -> Hypothesis | None:
    """Checkpoint hypothesis ``h`` on the committed map as it is now: its pending steps that
    have since been committed dropped (None when it decided one of them otherwise), and the
    records the committed map now holds left out of its overlay."""
    if not _agrees(h, committed):
        return None
    steps = h.pending
    done = sum(1 for step in steps if step.decision.index < len(committed))  # pending: in order
    if not done:
        return h
    nodes = trimmed(h.nodes, (node.id for step in steps[:done] for node in step.nodes), base.nodes)
    edges = trimmed(h.edges, (edge.id for step in steps[:done] for edge in step.edges), base.edges)
    # ``links`` is a cache read at the map's version: a new one is read from the records.
    return replace(h, pending=steps[done:], nodes=nodes, edges=edges, links={})


def _agrees(h: Hypothesis, committed: Sequence[VisitDecision]) -> bool:
    """Whether ``h``'s pending decisions agree with those committed since."""
    for step in h.pending:
        d = step.decision
        if d.index >= len(committed):
            return True
        if decision_key(d) != decision_key(committed[d.index]):
            return False
    return True


class Reviser:
    """Close calls recorded, their commits held, and replayed with the rival forced.

    ``advance(hypotheses, o, forced)`` is the search's step over one visit (``forced``: the
    decision key every hypothesis must take at that visit, or None); ``committed`` and
    ``base`` are the search's committed decisions and map (read, never written here).
    """

    def __init__(
        self,
        config: IdentifyConfig,
        observations: Sequence[VisitObservation],
        advance: Callable[[list[Hypothesis], VisitObservation, Key | None], list[Hypothesis]],
        committed: Sequence[VisitDecision],
        base: CommittedMap,
        keep_visits: int,
    ):
        self.config = config
        self.obs = observations
        self.advance = advance
        self.committed = committed
        self.base = base
        self.keep = keep_visits + 2
        self.beams: dict[int, list[Hypothesis]] = {}  # the beam after each recent visit
        self.rivals: dict[int, tuple[Key, ...]] = {}  # the rivals of each visit, once asked
        self.replays = 0
        self.revised: list[int] = []  # visits whose decision a replay changed

    def record(self, index: int, beam: list[Hypothesis]) -> None:
        """The beam after visit ``index`` (its checkpoint for the next visit's replay)."""
        self.beams[index] = beam
        self.beams.pop(index - self.keep, None)
        self.rivals.pop(index - self.keep, None)

    def _rival(self, hypotheses: list[Hypothesis]) -> tuple[Key, ...]:
        """The best other explanations of the oldest pending visit ``k`` (at most
        ``revise_rivals``), if it was a close call: among the beam after ``k`` that agrees with
        the decisions committed before it (node and pipe ids compare only there), within the
        gap of that beam's best."""
        k = hypotheses[0].pending[0].decision.index
        if k in self.rivals:
            return self.rivals[k]
        found: list[Key] = []
        if k in self.beams and k - 1 in self.beams:
            chosen = decision_key(hypotheses[0].pending[0].decision)
            best = None
            for h in self.beams[k]:
                if not _agrees(h, self.committed):
                    continue
                best = h.score if best is None else best
                if best - h.score > self.config.revise_gap_log_likelihood:
                    break
                key = decision_key(h.pending[-1].decision)
                if key != chosen and key not in found:
                    found.append(key)
                    if len(found) == self.config.revise_rivals:
                        break
        self.rivals[k] = tuple(found)
        return self.rivals[k]

    def _budget(self, index: int) -> bool:
        """Whether a replay is left at visit ``index``: one, plus the rate's share of the
        visits so far (a rate of 0: none)."""
        rate = self.config.revise_replays_per_100_visits
        return rate > 0.0 and self.replays < 1 + index * rate / 100.0

    def notes(self) -> tuple[str, ...]:
        """What the revision changed, for the identification's notes (none: nothing)."""
        if not self.revised:
            return ()
        visits = ", ".join(self.obs[k].visit for k in sorted(set(self.revised)))
        return (
            f"{len(self.revised)} committed decision(s) revised with the later visits "
            f"({self.replays} replays): visit {visits}",
        )

    def holds(self, hypotheses: list[Hypothesis], index: int) -> bool:
        """Whether the oldest pending decision waits: a close call, fewer than
        ``revise_window`` visits since it, and replays left in the budget."""
        pending = hypotheses[0].pending
        return (
            index - pending[0].decision.index < self.config.revise_window
            and self._budget(index)
            and bool(self._rival(hypotheses))
        )

    def _contradicted(self, hypotheses: list[Hypothesis]) -> bool:
        """Whether a visit after the oldest pending one is explained worse than a new junction
        by ``revise_symptom_log_likelihood`` (the route contradicting the map: a mapped pipe
        that is not there, a junction that does not fit)."""
        symptom = -self.config.revise_symptom_log_likelihood
        return any(s.decision.log_likelihood < symptom for s in hypotheses[0].pending[1:])

    def revise(self, hypotheses: list[Hypothesis], index: int) -> list[Hypothesis]:
        """The beam at visit ``index`` after the oldest pending close call is replayed with each
        rival forced: the best replay's when it scores higher, else ``hypotheses``."""
        k = hypotheses[0].pending[0].decision.index
        rivals = self._rival(hypotheses) if self._budget(index) else ()
        if not rivals or not self._contradicted(hypotheses):
            return hypotheses
        start = [h for h in (rebased(h, self.committed, self.base) for h in self.beams[k - 1]) if h]
        best, kept = hypotheses, None
        # A rival still in the beam has been judged by the same visits already.
        alive = {decision_key(h.pending[0].decision) for h in hypotheses}
        for rival in rivals:
            if rival in alive:
                continue
            if not start or not self._budget(index):
                break
            self.replays += 1
            beams = self._replay(start, k, index, rival)
            margin = self.config.revise_margin_log_likelihood if kept is None else 0.0
            if beams is not None and beams[index][0].score > best[0].score + margin:
                best, kept = beams[index], beams
        if kept is None:
            return hypotheses
        # The later visits' checkpoints and rivals are the replay's now.
        self.beams.update(kept)
        for j in kept:
            self.rivals.pop(j, None)
        self.revised.append(k)
        return best

    def _replay(
        self, start: list[Hypothesis], k: int, index: int, rival: Key
    ) -> dict[int, list[Hypothesis]] | None:
        """The beams after visits ``k``..``index`` from ``start`` with ``rival`` forced at ``k``
        (None if no candidate decides ``k`` so, or the beam empties)."""
        beams: dict[int, list[Hypothesis]] = {}
        replay = self.advance(start, self.obs[k], rival)
        for j in range(k, index + 1):
            if j > k:
                replay = self.advance(replay, self.obs[j], None)
            if not replay:
                return None
            # Given up this far behind the original at the same visit: the rivals the later
            # visits vindicate trail by a close call's gap or so first, not by a pipe's worth.
            if self.beams[j][0].score - replay[0].score > self.config.revise_abort_log_likelihood:
                return None
            beams[j] = replay
        return beams
