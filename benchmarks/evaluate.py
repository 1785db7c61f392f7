"""Evaluation benchmark: ``pipetopo evaluate``'s core on a KY4-sized map, with and without truth.

Run by hand (results go to the evaluate section of docs/benchmarks.md)::

    python -m benchmarks.evaluate                 # KY4 (883 surveyed nodes, 1,056 pipes)
    python -m benchmarks.evaluate --quick         # Net3 only, a smoke run

No rendering: the map is drawn straight from the layout along a depth-first route
(``pipetopo.simulate.synthetic.route_explore``), in a mission frame turned by 123° and moved from
the survey's UTM-like frame (the layout is shifted to x ~ 5e5, y ~ 5e6 m), with noise on
positions (0.15 m), exit headings (1.5°) and pipe lengths (2 %). Cases: the whole route, and
its first 60 % (a mission that covered part of the network). Each case is evaluated with the
truth and from the survey alone; CPU seconds (best of ``--repeat``) and peak Python memory
(tracemalloc: numpy's arrays included) per evaluation, and whether the survey-only
correspondence equals the truth's.

Then ``--seeds`` fused maps of observation-level missions (identification and map building on
``pipetopo.simulate.synthetic`` observations, no rendering) are registered from the survey alone
and compared with the truth's correspondence, ambiguous ones counted apart.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import add_doc_option, section
from pipetopo.config import default_config
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.score import score_map
from pipetopo.layout import Layout, Node, load_layout, make_layout, wrap_deg
from pipetopo.mapping import build_map, identify
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

REPO = Path(__file__).resolve().parents[1]

LAYOUTS = REPO.parent / "shared" / "data" / "layouts"
ORIGIN = (512_000.0, 5_234_000.0)
ROTATION_DEG = 123.0


def shifted(layout: Layout) -> Layout:
    """The layout moved to UTM-like coordinates (pipes keep their lengths and headings)."""
    nodes = [Node(n.id, n.x + ORIGIN[0], n.y + ORIGIN[1], n.kind) for n in layout.nodes]
    return make_layout(layout.name, nodes, layout.pipes, folded=layout.folded)


def synthetic_map(layout: Layout, route: list[tuple[str, str | None]], seed: int) -> dict[str, Any]:
    """A map of the route, as build-map would write it, in a turned and moved mission frame."""
    rng = np.random.default_rng(seed)
    c, s = math.cos(math.radians(ROTATION_DEG)), math.sin(math.radians(ROTATION_DEG))
    start = layout.node(route[0][0])
    names = list(dict.fromkeys(n for n, _ in route))
    mid = {n: f"N{k}" for k, n in enumerate(names)}
    visits = [
        {
            "visit": f"{k:04d}",
            "node": mid[n],
            "decision": "known" if n in seen else "new",
            "similarity": None,
            "heading_deg": None,
            "exits_deg": [],
        }
        for k, (n, _) in enumerate(route)
        for seen in [set(x for x, _ in route[:k])]
    ]
    nodes = []
    for n in names:
        node = layout.node(n)
        dx, dy = node.x - start.x, node.y - start.y
        x, y = c * dx + s * dy, -s * dx + c * dy
        noise = rng.normal(0.0, 0.15, 2)
        exits = [wrap_deg(h - ROTATION_DEG + float(rng.normal(0.0, 1.5))) for h in layout.exits_deg(n)]
        nodes.append(
            {
                "id": mid[n],
                "kind": node.kind,
                "x": x + noise[0],
                "y": y + noise[1],
                "exits_deg": exits,
                "visits": [v["visit"] for v in visits if v["node"] == mid[n]],
            }
        )
    for visit, (n, _) in zip(visits, route, strict=True):
        visit["exits_deg"] = [
            wrap_deg(h - ROTATION_DEG + float(rng.normal(0.0, 1.5))) for h in layout.exits_deg(n)
        ]
    edges, seen_pipes = [], set()
    for _, pipe_id in route:
        if pipe_id is None or pipe_id in seen_pipes:
            continue
        seen_pipes.add(pipe_id)
        pipe = layout.pipe(pipe_id)
        edges.append(
            {
                "id": f"P{len(edges) + 1}",
                "source": mid[pipe.source],
                "target": mid[pipe.target],
                "label": len(edges) + 1,
                "length_m": pipe.length_m * float(1.0 + rng.normal(0.0, 0.02)),
                "heading_source_deg": wrap_deg(pipe.heading_source_deg - ROTATION_DEG),
                "heading_target_deg": wrap_deg(pipe.heading_target_deg - ROTATION_DEG),
                "traversals": 1,
            }
        )
    return {
        "format": "pipetopo.map/1",
        "mission": layout.name,
        "method": "fused",
        "metric": True,
        "nodes": nodes,
        "edges": edges,
        "visits": visits,
    }


def measure(doc: dict[str, Any], layout: Layout, truth: list[str] | None, repeat: int) -> dict[str, Any]:
    settings = default_config().evaluate
    best = math.inf
    for _ in range(repeat):  # CPU seconds of this process: the machine is shared
        start = time.process_time()
        report = evaluate(doc, layout, settings, truth=truth)
        best = min(best, time.process_time() - start)
    tracemalloc.start()
    evaluate(doc, layout, settings, truth=truth)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"seconds": best, "peak_mb": peak / 1e6, "report": report}


def survey_agreement(seeds: int) -> dict[str, Any]:
    """Fused maps of observation-level missions (random layouts of 6 to 60 junctions, a third with
    loops): does the survey-only registration find the truth's correspondence? Ambiguous apart."""
    config = default_config()
    counts = {"maps": 0, "ambiguous": 0, "clear": 0, "clear_agreeing": 0, "disagreeing": []}
    sizes = (6, 10, 15, 22, 30, 40, 50, 60)
    for seed in range(seeds):
        junctions = sizes[seed % len(sizes)]
        loops = max(1, junctions // 10) if seed % 3 == 0 else 0
        layout = random_layout(junctions, loops, 5000 + seed)
        route = route_explore(layout, seed)
        sim = simulate_observations(layout, route, SensorErrors(), seed)
        result = identify.run(sim.observations, config.identify, sim.appearance)
        topomap = build_map.run(result, sim.observations, config.map, config.identify, "bench")
        truth = score_map(topomap, layout, sim.truth).report
        alone = evaluate(map_to_dict(topomap, {}), layout, config.evaluate)
        counts["maps"] += 1
        if alone["registration"]["ambiguous"]:
            counts["ambiguous"] += 1
            continue
        counts["clear"] += 1
        if alone["correspondence"] == truth["correspondence"]:
            counts["clear_agreeing"] += 1
        else:
            counts["disagreeing"].append(f"seed {seed} ({junctions} junctions, {loops} loops)")
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="Net3 (81 nodes) instead of KY4.")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--seeds",
        type=int,
        default=48,
        help="Observation-level missions for the survey-vs-truth agreement (0: none).",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    name = "net3" if args.quick else "ky4"
    path = LAYOUTS / f"epanet-{name}.yaml"
    if not path.is_file():
        sys.exit(f"{path} not found (../shared/data/layouts)")
    layout = shifted(load_layout(path, merge_zero_length=True))
    route = route_explore(layout, 0)
    with section("evaluate", not args.no_doc):
        print(
            f"## Evaluation: `pipetopo evaluate` (`python -m benchmarks.evaluate`, "
            f"{time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(
            f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
            f"{time.strftime('%Y-%m-%d')}"
        )
        print(
            f"layout {name}: {len(layout.nodes)} nodes (folded {len(layout.folded)}), "
            f"{len(layout.pipes)} pipes"
        )
        print(
            "| case | map nodes / pipes / visits | with truth: CPU s, peak MB | survey only: CPU "
            "s, peak MB | "
            "survey = truth correspondence | confidence | ambiguous | node F1 / pipe F1 (survey) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for label, fraction in (("whole route", 1.0), ("first 60 % of the route", 0.6)):
            part = route[: max(2, int(len(route) * fraction))]
            doc = synthetic_map(layout, part, 1)
            truth = [n for n, _ in part]
            with_truth = measure(doc, layout, truth, args.repeat)
            alone = measure(doc, layout, None, args.repeat)
            t_report, s_report = with_truth["report"], alone["report"]
            reg = s_report["registration"]
            agrees = t_report["correspondence"] == s_report["correspondence"]
            m = s_report["metrics"]
            print(
                f"| {label} | {len(doc['nodes'])} / {len(doc['edges'])} / {len(doc['visits'])} | "
                f"{with_truth['seconds']:.2f} s, {with_truth['peak_mb']:.1f} MB | "
                f"{alone['seconds']:.2f} s, {alone['peak_mb']:.1f} MB | {agrees} | "
                f"{reg['confidence']:.3f} | "
                f"{reg['ambiguous']} | {m['node_f1']:.3f} / {m['edge_f1']:.3f} |"
            )

        if args.seeds:
            found = survey_agreement(args.seeds)
            print(
                f"survey-only registration of {found['maps']} observation-level fused maps: "
                f"{found['ambiguous']} ambiguous; of the {found['clear']} others, "
                f"{found['clear_agreeing']} "
                f"find the truth's correspondence; disagreeing: {found['disagreeing'] or 'none'}"
            )


if __name__ == "__main__":
    main()
