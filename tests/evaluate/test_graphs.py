"""Isomorphism and graph edit distance between a map and its covered layout."""

from __future__ import annotations

import networkx as nx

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
    assert edit_distance(path, star, 12, 5.0, identical=False) == {"value": 2.0, "timed_out": False,
                                                                     "skipped": False}
    big = _multi(nx.path_graph(13))
    assert edit_distance(big, big, 12, 5.0, identical=False) == {"value": None, "timed_out": False,
                                                                   "skipped": True}
    assert edit_distance(big, big, 12, 5.0, identical=True)["value"] == 0.0
