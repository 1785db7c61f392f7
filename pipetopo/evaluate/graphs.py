"""Whole-graph comparisons of a map with the covered part of its layout: isomorphism and graph
edit distance (networkx). Pure, but the edit distance stops at a time limit."""

from __future__ import annotations

import time
from typing import Any

import networkx as nx

from pipetopo.layout import Layout


def map_graph(doc: dict[str, Any]) -> nx.MultiGraph:
    """The map's nodes and pipes as a MultiGraph."""
    graph = nx.MultiGraph()
    graph.add_nodes_from(n["id"] for n in doc["nodes"])
    for edge in doc["edges"]:
        graph.add_edge(edge["source"], edge["target"], key=edge["id"])
    return graph


def covered_graph(layout: Layout, reached: set[str], expected: set[str]) -> nx.MultiGraph:
    """The reached layout nodes and the expected layout pipes as a MultiGraph."""
    graph = nx.MultiGraph()
    graph.add_nodes_from(sorted(reached))
    for pipe in layout.pipes:
        if pipe.id in expected:
            graph.add_edge(pipe.source, pipe.target, key=pipe.id)
    return graph


def isomorphic(a: nx.MultiGraph, b: nx.MultiGraph, witness: bool, max_nodes: int = 60) -> bool | None:
    """Whether two multigraphs are isomorphic.

    ``witness``: the correspondence already maps one onto the other (then True without a
    search). Different sizes, degree sequences or Weisfeiler-Lehman hashes are False; otherwise
    VF2 up to ``max_nodes`` nodes, None (not decided) above.
    """
    if witness:
        return True
    if a.number_of_nodes() != b.number_of_nodes() or a.number_of_edges() != b.number_of_edges():
        return False
    if sorted(d for _, d in a.degree()) != sorted(d for _, d in b.degree()):
        return False
    if _wl_hash(a) != _wl_hash(b):  # different hashes: not isomorphic (equal ones prove nothing)
        return False
    if a.number_of_nodes() > max_nodes:
        return None
    return bool(nx.is_isomorphic(a, b))


def _wl_hash(graph: nx.MultiGraph) -> str:
    """Weisfeiler-Lehman hash of the graph with each pipe's multiplicity as its label."""
    simple = nx.Graph()
    simple.add_nodes_from(graph.nodes)
    for u, v in graph.edges():
        count = simple.edges[u, v]["count"] + 1 if simple.has_edge(u, v) else 1
        simple.add_edge(u, v, count=str(count))
    return nx.weisfeiler_lehman_graph_hash(simple, edge_attr="count")


def edit_distance(
    a: nx.MultiGraph, b: nx.MultiGraph, max_nodes: int, timeout_s: float, identical: bool
) -> dict[str, Any]:
    """Graph edit distance (unit costs, on the simple graphs) within a time limit.

    Returns ``{value, timed_out, skipped}``: skipped when either graph has more than
    ``max_nodes`` nodes; ``timed_out`` when the search hit ``timeout_s`` (value then the best
    found, an upper bound). ``identical``: the graphs are known isomorphic (value 0, no search).
    """
    if identical:
        return {"value": 0.0, "timed_out": False, "skipped": False}
    if max_nodes <= 0 or max(a.number_of_nodes(), b.number_of_nodes()) > max_nodes:
        return {"value": None, "timed_out": False, "skipped": True}
    simple_a, simple_b = nx.Graph(a), nx.Graph(b)
    start = time.perf_counter()
    value = nx.graph_edit_distance(simple_a, simple_b, timeout=timeout_s)
    # networkx does not say whether it stopped early. A value at the count lower bound is proven
    # optimal whatever the clock says; otherwise a search that used up the time is taken as cut.
    lower = abs(simple_a.number_of_nodes() - simple_b.number_of_nodes()) + abs(
        simple_a.number_of_edges() - simple_b.number_of_edges()
    )
    timed_out = value != lower and (value is None or time.perf_counter() - start >= timeout_s)
    return {"value": None if value is None else float(value), "timed_out": bool(timed_out), "skipped": False}
