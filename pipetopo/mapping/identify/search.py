"""The search loop: hypotheses expanded visit by visit, pruned, and their oldest decisions fixed.

Hypotheses are pruned to the method's beam width and to within ``prune_log_likelihood`` of the
best; decisions older than the commit depth are fixed (N-scan pruning) into the committed map,
which every hypothesis shares, so each carries only what its pending decisions changed.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Protocol

from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import CommittedMap, links_without
from pipetopo.mapping.identify.evidence import first_context
from pipetopo.mapping.identify.method import Method, method_named
from pipetopo.mapping.identify.rerun import contradicted_calls
from pipetopo.mapping.identify.revise import Key, Reviser, decision_key
from pipetopo.mapping.identify.scoring import score_new
from pipetopo.mapping.identify.state import (
    Candidate,
    Context,
    Hypothesis,
    Identification,
    NodeState,
    VisitDecision,
    trimmed,
)
from pipetopo.mapping.identify.updates import apply
from pipetopo.mapping.observe import VisitObservation, odometry_gap
from pipetopo.text import first_few

__all__ = ["Appearance", "NoAppearance", "Search", "SimilarityCache"]

# Similarities a search keeps (entries, least recently used dropped first): the hypotheses of
# one visit ask the same few pairs, and build-map's appearance model keeps its own results for
# the later passes. ~100 B an entry; a dropped pair is asked again, the same numbers.
SIMILARITY_CACHE_ENTRIES = 4096

# (-score, hypothesis index, candidate index, candidate, context, the best alternatives)
_Expansion = tuple[float, int, int, Candidate, Context, list[dict[str, Any]]]


def _new_kept(chosen: list[_Expansion], rest: list[_Expansion]) -> list[_Expansion]:
    """``chosen`` (a full beam, best first) with the best of ``rest`` that takes the visit for a
    new junction in place of the last one whose known junction a better one already takes it
    for, when every one of ``chosen`` takes it for a known junction.

    A look-alike closure that the whole beam agrees on cannot be undone by the visits after it
    (KY4 seed 13 visit 1439: seven variants of one closure and a second closure filled the beam;
    the new junction, 10 behind, was +71 ahead over the whole pass). Rival closures keep their
    places: only a repeat of a decision already held gives way.
    """
    if any(e[3].node is None for e in chosen):
        return chosen
    held: set[int | None] = set()
    repeat = None
    for k, e in enumerate(chosen):
        if e[3].node in held:
            repeat = k
        held.add(e[3].node)
    rival = next((e for e in rest if e[3].node is None), None) if repeat is not None else None
    if rival is None:
        return chosen
    # The rival scores below every expansion chosen: the order stays best first.
    return [*chosen[:repeat], *chosen[repeat + 1 :], rival]


_NO_ODOMETRY = {  # the reasons of observe.odometry_gap, worded for identification's warning
    "drives": "the odometry log covers none of the drives between visits",
    "times": "the visits have no capture times to read the odometry at",
    "log": "no odometry log, or one that covers no capture time",
}


def _no_odometry(observations: Sequence[VisitObservation]) -> str | None:
    """Why no drive between visits has an odometry length (the warning's reason, as
    build_map's schematic-map warning words it); None when one has.

    The first visit alone may lack a reading (no capture time, or a log that starts after it)
    while the drives after it have their lengths: that is no reason to warn.
    """
    if any(o.distance_m is not None for o in observations[1:]):
        return None
    return _NO_ODOMETRY[odometry_gap(observations)]


def _no_imu(observations: Sequence[VisitObservation]) -> str | None:
    """The warning for visits without an IMU heading (every one, or which), or None."""
    lacking = [o.visit for o in observations if not o.has_imu]
    if not lacking:
        return None
    if len(lacking) == len(observations):
        return "no IMU heading: exits are aligned by appearance and exit pattern only"
    shown = first_few(lacking, 3)
    have, its = ("has", "its") if len(lacking) == 1 else ("have", "their")
    return (
        f"{len(lacking)} of {len(observations)} visits {have} no IMU heading (visit {shown}): "
        f"{its} exits are aligned by appearance and exit pattern only"
    )


class Appearance(Protocol):
    """Appearance similarity between two visits' panoramas."""

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        """Similarity of visits ``i`` and ``j`` and their relative rotation.

        Returns
        -------
        (score, rotation_deg)
            Score in [-1, 1]; the rotation (deg) to add to visit ``i``'s mission-frame headings
            so that its panorama lines up with visit ``j``'s.
        """
        ...


class NoAppearance:
    """The appearance model of a mission without panoramas: no evidence either way."""

    def similarity(self, i: int, j: int) -> tuple[float, float]:
        return float("nan"), float("nan")


class SimilarityCache:
    """The appearance model's answers by (visit, visit): at most ``entries`` kept (LRU), so the
    memory of identification does not grow with the mission (issue 16).

    ``entries`` None: :data:`SIMILARITY_CACHE_ENTRIES`. ``hits`` and ``misses`` count lookups.
    """

    def __init__(self, entries: int | None = None):
        self.entries = SIMILARITY_CACHE_ENTRIES if entries is None else entries
        if self.entries < 1:
            raise ValueError(f"a similarity cache needs room for one entry, got {self.entries}")
        # (i << 32 | j) -> complex(score, rotation): a third of a tuple-keyed entry's bytes.
        self._pairs: OrderedDict[int, complex] = OrderedDict()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self._pairs)

    def similarity(self, appearance: Appearance, i: int, j: int) -> tuple[float, float]:
        """``appearance.similarity(i, j)``, from the cache when it holds the pair."""
        key = i << 32 | j
        found = self._pairs.get(key)
        if found is not None:
            self.hits += 1
            self._pairs.move_to_end(key)
            return found.real, found.imag
        self.misses += 1
        found = self._pairs[key] = complex(*appearance.similarity(i, j))
        if len(self._pairs) > self.entries:
            self._pairs.popitem(last=False)
        return found.real, found.imag


class Search:
    """One identification pass over a mission's visits (implements ``SearchView``)."""

    def __init__(
        self,
        observations: Sequence[VisitObservation],
        appearance: Appearance,
        config: IdentifyConfig,
        method: Method | None = None,
        similarities: SimilarityCache | None = None,
        new_at: frozenset[int] = frozenset(),
    ):
        """``similarities`` caches the appearance model's answers; passes over one mission may
        share it (the panoramas do not change between passes). ``new_at``: the visits every
        hypothesis explains as new junctions (a rerun of :mod:`.rerun`; empty: none)."""
        self.new_at = new_at
        self.obs = list(observations)
        self.appearance = appearance
        self.config = config
        self.method = method or method_named(config.method)
        self.base = CommittedMap(cell_m=config.grid_cell_m)
        self.warnings: list[str] = []
        self.hypotheses_max = 1
        self.committed: list[VisitDecision] = []
        self._similarity_cache = SimilarityCache() if similarities is None else similarities
        self.leader: Hypothesis | None = None

    def visit_rotation(self, h: Hypothesis, j: int) -> float:
        """Rotation (deg) that brought visit ``j``'s raw headings into the map frame."""
        # The pending decisions are those of the visits after the committed ones, in order.
        k = j - len(self.committed)
        if k < 0:
            return self.committed[j].rotation_deg
        step = h.pending[k]
        assert step.decision.index == j
        return step.decision.rotation_deg

    def similarity(
        self, i: int, node: NodeState, h: Hypothesis | None = None
    ) -> tuple[float | None, float | None]:
        """Best appearance score of visit ``i`` against the node's reference visits, and its rotation.

        The rotation (deg) takes visit ``i``'s raw headings into the map frame (when ``h`` is
        given; else into the raw frame of the matching visit).
        """
        best: tuple[float | None, float | None] = (None, None)
        for j in self.method.references(node, self.config):
            score, rotation = self._similarity_cache.similarity(self.appearance, i, j)
            if math.isnan(score):
                continue
            if best[0] is None or score > best[0]:
                best = (score, rotation + (self.visit_rotation(h, j) if h is not None else 0.0))
        return best

    def commit_oldest(self, hypotheses: list[Hypothesis]) -> list[Hypothesis]:
        """Fix the oldest pending decision of the best hypothesis; drop those that disagree."""
        step = hypotheses[0].pending[0]

        chosen = decision_key(step.decision)
        kept = [h for h in hypotheses if decision_key(h.pending[0].decision) == chosen]
        for node in step.nodes:
            self.base.put_node(node)
        for edge in step.edges:
            self.base.put_edge(edge)
        self.committed.append(step.decision)
        node_ids = [node.id for node in step.nodes]
        edge_ids = [edge.id for edge in step.edges]
        # What the committed map now holds leaves the overlays.
        return [
            replace(
                h,
                pending=h.pending[1:],
                nodes=trimmed(h.nodes, node_ids, self.base.nodes),
                edges=trimmed(h.edges, edge_ids, self.base.edges),
                # The committed records may differ from this hypothesis's own (another's step).
                links=links_without(
                    h.links,
                    step.nodes,
                    [*step.edges, *(h.edges[k] for k in edge_ids if k in h.edges)],
                    self.base.version,
                ),
            )
            for h in kept
        ]

    def deferred(self, hypotheses: list[Hypothesis]) -> bool:
        """Whether the oldest pending decision stays open: a rival that decides it otherwise
        scores within ``defer_log_likelihood`` of the best, and ``defer_depth`` is not reached.

        Later visits may still overturn a close call (a look-alike taken for a known junction
        shows only when the route comes back round), so it is fixed only once they have had
        their say; a clear decision is fixed at ``commit_depth`` as before.
        """
        best = hypotheses[0]
        if len(best.pending) > self.method.defer_depth(self.config):
            return False
        first = decision_key(best.pending[0].decision)
        for h in hypotheses[1:]:
            if (
                decision_key(h.pending[0].decision) != first
                and h.score >= best.score - self.config.defer_log_likelihood
            ):
                return True
        return False

    def expand(self, hypotheses: list[Hypothesis], o: VisitObservation) -> list[_Expansion]:
        """Every candidate of every hypothesis for visit ``o``, best first (ties by position)."""
        expansions: list[_Expansion] = []
        self.leader = hypotheses[0]
        for hi, h in enumerate(hypotheses):
            pairs = self.method.candidates(self, h, o)
            pairs.sort(key=lambda p: -p[1].log_likelihood)
            summary = [
                {
                    "node": c.node,
                    "departure_exit": x.departure,
                    "log_likelihood": c.log_likelihood,
                    "terms": dict(c.terms),
                }
                for x, c in pairs[:4]
            ]
            for ci, (ctx, cand) in enumerate(pairs):
                expansions.append((-(h.score + cand.log_likelihood), hi, ci, cand, ctx, summary))
        expansions.sort(key=lambda e: (e[0], e[1], e[2]))
        return expansions

    def advance(
        self, hypotheses: list[Hypothesis], o: VisitObservation, forced: Key | None = None
    ) -> list[Hypothesis]:
        """The beam after visit ``o``: every candidate of every hypothesis, the best kept.

        ``forced``: only candidates that decide the visit so (node, kind, pipe) are kept (a
        replay of a close call with its rival, :mod:`.revise`); an empty list if none does.
        """
        config = self.config
        beam = self.method.limits(config)[0]
        expansions = self.expand(hypotheses, o)
        if forced is not None or o.index in self.new_at:
            expansions = self._deciding(hypotheses, o, expansions, forced, beam)
            if not expansions:
                return []
        best_score = -expansions[0][0]
        within = [e for e in expansions if -e[0] >= best_score - config.prune_log_likelihood]
        chosen = within[:beam]
        if config.beam_keeps_new and len(chosen) == beam > 1:
            chosen = _new_kept(chosen, within[beam:])
        # A hypothesis far behind the best keeps its loop uncorrected: it rarely recovers,
        # and corrections are most of the search's cost.
        near = best_score - config.posegraph_log_likelihood
        correct = self.method.corrects_loops and config.posegraph
        hypotheses = [
            apply(self.base, hypotheses[hi], o, ctx, cand, summary, config, correct and -negative >= near)
            for negative, hi, _, cand, ctx, summary in chosen
        ]
        self.hypotheses_max = max(self.hypotheses_max, len(hypotheses))
        return hypotheses

    def _deciding(
        self,
        hypotheses: list[Hypothesis],
        o: VisitObservation,
        expansions: list[_Expansion],
        forced: Key | None,
        beam: int,
    ) -> list[_Expansion]:
        """The first ``beam`` expansions whose decision of ``o`` has key ``forced`` (None: any)
        and is a new junction if ``o`` is one of the rerun's ``new_at`` (the map update decides
        the node and pipe ids; without the loop correction, which changes neither)."""
        found = []
        for e in expansions:
            _, hi, _, cand, ctx, summary = e
            h = apply(self.base, hypotheses[hi], o, ctx, cand, summary, self.config, False)
            d = h.pending[-1].decision
            new = o.index not in self.new_at or d.decision == "new"
            if new and (forced is None or decision_key(d) == forced):
                found.append(e)
                if len(found) == beam:
                    break
        return found

    def _start(self) -> Hypothesis:
        config = self.config
        start = Hypothesis(
            0.0, (), {}, {}, 0, 0, -1, 0.0, 0.0, 0.0, 0.0, 1.0 / config.drift_rate_deg_per_s**2, math.nan
        )
        first = score_new(first_context(self.obs[0]), self.obs[0], config)
        return apply(self.base, start, self.obs[0], None, first, [], config)

    def run(self) -> Identification:
        """Identify every visit; the best hypothesis's decisions and map."""
        result = self._pass()
        assert result is not None  # nothing forced: a new junction always explains a visit
        return result

    def rerun(self, result: Identification) -> Identification:
        """With ``revise`` and ``revise_reruns``: the best of this pass's ``result`` and the
        pass run again with each close call that a later contradiction names forced to a new
        junction (kept only by a margin: the same visits; :mod:`.rerun`). Else ``result``."""
        if not (self.config.revise and self.config.revise_reruns > 0):
            return result
        best, revised = result, []
        margin = self.config.revise_margin_log_likelihood
        for k in contradicted_calls(result.decisions, self.config):
            # The calls kept so far stay turned: each rerun builds on the best so far.
            turned = frozenset([*revised, k])
            again = Search(
                self.obs, self.appearance, self.config, self.method, self._similarity_cache, turned
            )
            rerun = again._pass()
            if rerun is not None and rerun.log_likelihood > best.log_likelihood + margin:
                best, revised = rerun, [*revised, k]
        if not revised:
            return result
        visits = ", ".join(self.obs[k].visit for k in revised)
        note = f"{len(revised)} committed decision(s) revised by a rerun of the pass: visit {visits}"
        return replace(best, notes=(*best.notes, note))

    def _pass(self) -> Identification | None:
        """One pass over the visits (None: no candidate explains the forced visit so)."""
        config = self.config
        depth = self.method.limits(config)[1]
        if not self.obs:
            raise ValueError("identification needs at least one visit")
        if (imu := _no_imu(self.obs)) is not None:
            self.warnings.append(imu)
        if len(self.obs) > 1 and (why := _no_odometry(self.obs)) is not None:
            self.warnings.append(
                f"no odometry between visits ({why}): no pipe lengths and no dead-reckoned positions"
            )
        hypotheses = [self._start()]
        reviser = None
        if config.revise:
            keep = max(config.revise_window, self.method.defer_depth(config), depth) + 1
            reviser = Reviser(config, self.obs, self.advance, self.committed, self.base, keep)
            reviser.record(0, hypotheses)
        for o in self.obs[1:]:
            hypotheses = self.advance(hypotheses, o)
            if not hypotheses:
                return None
            if reviser is not None:
                reviser.record(o.index, hypotheses)
            while len(hypotheses[0].pending) > depth and not self.deferred(hypotheses):
                if reviser is not None:
                    if reviser.holds(hypotheses, o.index):
                        break
                    hypotheses = reviser.revise(hypotheses, o.index)
                hypotheses = self.commit_oldest(hypotheses)
        while hypotheses[0].pending:
            if reviser is not None:
                # The mission's last close calls: the route has had all its say on them.
                hypotheses = reviser.revise(hypotheses, self.obs[-1].index)
            hypotheses = self.commit_oldest(hypotheses)
        best = hypotheses[0]
        nodes = tuple(self.base.nodes[k] for k in sorted(self.base.nodes))
        edges = tuple(self.base.edges[k] for k in sorted(self.base.edges))
        return Identification(
            self.method.name,
            tuple(self.committed),
            nodes,
            edges,
            best.score,
            self.hypotheses_max,
            tuple(self.warnings),
            () if reviser is None else reviser.notes(),
        )
