"""Isomorphism and graph edit distance between a map and its covered layout."""

from __future__ import annotations

from types import SimpleNamespace

import networkx as nx
import pytest

from pipetopo.evaluate import graphs
from pipetopo.evaluate.graphs import edit_distance, isomorphic


def _multi(graph: nx.Graph, shift: int = 0) -> nx.MultiGraph:
    return nx.MultiGraph(nx.relabel_nodes(graph, lambda n: n + shift))


def test_isomorphism_sees_through_names_but_not_structure() -> None:
    six = _multi(nx.cycle_graph(6))
    assert isomorphic(six, _multi(nx.cycle_graph(6), 100), witness=False) is True
    # Same size and degrees (all 2), but two triangles: told apart without VF2.
    triangles = _multi(nx.cycle_graph(3))
    triangles.add_edges_from([(10, 11), (11, 12), (12, 10)])
    assert isomorphic(six, triangles, witness=False) is False
    # A doubled pipe is a different multigraph.
    doubled = _multi(nx.path_graph(3))
    doubled.add_edge(0, 1)
    single = _multi(nx.path_graph(3))
    single.add_edge(0, 2)
    assert isomorphic(doubled, single, witness=False) is False


def test_edit_distance_counts_edits_and_says_when_skipped() -> None:
    path = _multi(nx.path_graph(4))
    star = _multi(nx.star_graph(3))
    assert edit_distance(path, star, 12, 5.0, identical=False) == {
        "value": 2.0,
        "timed_out": False,
        "skipped": False,
    }
    big = _multi(nx.path_graph(13))
    assert edit_distance(big, big, 12, 5.0, identical=False) == {
        "value": None,
        "timed_out": False,
        "skipped": True,
    }
    assert edit_distance(big, big, 12, 5.0, identical=True)["value"] == 0.0


def test_a_search_cut_by_its_time_limit_says_so_and_a_proven_value_does_not(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Two different 14-node trees: the exact search takes far longer than 50 ms.
    a, b = (nx.MultiGraph(nx.random_labeled_tree(14, seed=seed)) for seed in (1, 2))
    cut = edit_distance(a, b, 60, 0.05, identical=False)
    assert cut["timed_out"] is True and cut["value"] is not None and cut["value"] >= 0
    # A path one node longer: 2 edits, the count lower bound, so proven even on a clock that says
    # every search used up its time (a loaded machine).
    clock = iter(range(0, 10**6, 100))
    monkeypatch.setattr(graphs, "time", SimpleNamespace(perf_counter=lambda: float(next(clock))))
    short, long = nx.MultiGraph(nx.path_graph(5)), nx.MultiGraph(nx.path_graph(6))
    assert edit_distance(short, long, 60, 5.0, identical=False) == {
        "value": 2.0,
        "timed_out": False,
        "skipped": False,
    }
