"""Exits judged at the map (issue 16): node exit counts on rendered missions with stains and
merged pipe pairs, before and after, and the map settings chosen on tune seeds.

Run by hand (results go to the map-exits section of docs/benchmarks.md)::

    nice -n 10 python -m benchmarks.map_exits --out /tmp/map_exits.json

Missions: random layouts with ``--pairs`` merged pipe pairs added (a pipe to a new dead end
leaving a junction or bend 20-30° from one of its pipes, which the detector may read as one
dip with its neighbour), rendered with
sim-realistic, walls either at twice the texture contrast (darker stains) or textured with the
CCTV wall photos (../shared/data/sewer-cctv). Seeds 2000+ tune ``map.exit_min_confidence`` and
``map.split_min_separation_deg``; seeds 3000+ (never looked at while choosing) are reported.
"Before" is the map as build_map made it before issue 16 (identification's exits only, an
undriven exit dropped when seen at fewer than half the node's visits).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from benchmarks import mapping
from benchmarks.report import add_doc_option, section
from pipetopo.config import load_config
from pipetopo.evaluate.score import score_map
from pipetopo.layout import Layout, Node, make_layout, straight_pipe
from pipetopo.mapping import build_map, map_exits, mission_map
from pipetopo.mission import load_mission
from pipetopo.pipeline import process_visits
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission

REPO = Path(__file__).resolve().parents[1]
CCTV = REPO.parent / "shared" / "data" / "sewer-cctv"
CONFIDENCES = (0.3, 0.5, 0.7, 0.8, 0.9)
SEPARATIONS = (6.0, 10.0, 14.0)
PREFIX = 0.6  # the share of a route kept for the partial-exploration maps


def specs(tune: int, held_out: int, junctions: int, pairs: int) -> list[dict[str, Any]]:
    rows = []
    for group, base, count in (("tune", 2000, tune), ("held-out", 3000, held_out)):
        for k in range(count):
            walls = "cctv" if k % 2 and CCTV.is_dir() else "stains"
            rows.append(
                {
                    "group": group,
                    "seed": base + k,
                    "junctions": junctions,
                    "loops": 1 if k % 3 == 0 else 0,
                    "walls": walls,
                    "pairs": pairs,
                }
            )
    return rows


def _clear(layout: Layout, a: Node, b: Node, clearance_m: float) -> bool:
    """Whether a new pipe a-b (a a node of ``layout``, b new) keeps clear of everything else."""
    p, q = np.array([a.x, a.y]), np.array([b.x, b.y])
    for node in layout.nodes:
        if node.id != a.id and _distance_to_segment(np.array([node.x, node.y]), p, q) < clearance_m:
            return False
    for pipe in layout.pipes:
        s, t = layout.node(pipe.source), layout.node(pipe.target)
        if a.id in (s.id, t.id):
            continue
        u, v = np.array([s.x, s.y]), np.array([t.x, t.y])
        if min(_distance_to_segment(q, u, v), _segments_gap(p, q, u, v)) < clearance_m:
            return False
    return True


def _distance_to_segment(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(point - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(point - (a + t * ab)))


def _segments_gap(p: np.ndarray, q: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """Smallest distance between segments p-q and u-v (0 when they cross), sampled along p-q."""
    return min(_distance_to_segment(p + f * (q - p), u, v) for f in np.linspace(0.15, 1.0, 18))


def paired_layout(junctions: int, loops: int, seed: int, pairs: int) -> Layout:
    """A random layout with up to ``pairs`` merged-pipe pairs added: at a junction or bend, a new
    pipe to a new dead end leaving 20-30° from one of its pipes."""
    layout = random_layout(junctions, loops, seed)
    rng = np.random.default_rng(seed + 77)
    nodes, pipes = list(layout.nodes), list(layout.pipes)
    added = 0
    for index in rng.permutation(len(layout.nodes)):
        node = layout.nodes[int(index)]
        headings = layout.exits_deg(node.id)
        if added >= pairs or not 2 <= len(headings) <= 3:
            continue
        for _ in range(6):
            base = float(headings[int(rng.integers(len(headings)))])
            new = base + float(rng.choice([-1.0, 1.0])) * float(rng.uniform(20.0, 30.0))
            if min(abs((new - h + 180.0) % 360.0 - 180.0) for h in headings) < 19.0:
                continue
            length = float(rng.uniform(3.0, 4.5))
            end = Node(
                f"X{added}",
                node.x + length * math.cos(math.radians(new)),
                node.y + length * math.sin(math.radians(new)),
                "dead_end",
            )
            grown = make_layout(layout.name, nodes, pipes)
            if _clear(grown, node, end, 0.8):
                nodes.append(end)
                pipes.append(straight_pipe(f"PX{added}", node, end, pipes[0].diameter_m))
                added += 1
                break
        layout = make_layout(layout.name, nodes, pipes)
    return make_layout(f"{layout.name}-pairs", nodes, pipes)


def _config(spec: dict[str, Any]):
    overrides = (
        {"render": {"texture_contrast": 2.6}}
        if spec["walls"] == "stains"
        else {"render": {"wall_photos": str(CCTV)}}
    )
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as handle:
        yaml.safe_dump(overrides, handle)
    try:
        return load_config(["sim-realistic", handle.name])
    finally:
        os.unlink(handle.name)


def _score(topomap, layout, truth, before: bool = False) -> dict[str, Any]:
    score = score_map(topomap, layout, truth["visits"], truth["mission_frame"]["heading_deg"])
    nodes = {n.id: n for n in topomap.nodes}
    wrong = []
    for row in score.report["nodes"]:
        if row["exit_count"] != row["layout_exit_count"]:
            node = nodes[row["id"]]
            wrong.append(
                {
                    "node": row["id"],
                    "layout_node": row["layout_node"],
                    "visits": len(node.visits),
                    "layout_exits": row["layout_exit_count"],
                    "exits": [
                        [round(e.heading_deg, 1), e.pipe, e.seen, round(e.confidence, 3)] for e in node.exits
                    ],
                    "uncounted": [
                        [round(e.heading_deg, 1), e.seen, round(e.confidence, 3)]
                        for e in node.uncounted_exits
                    ],
                }
            )
    return {
        "nodes": score.nodes,
        "exit_count_correct": score.exit_count_correct,
        "visits_correct": score.visits_correct,
        "visits": score.visits,
        "unexplored": 0 if before else len(topomap.unexplored_exits),
        "wrong": wrong,
    }


def _old_build_map():
    """build_map as it was before issue 16 (git HEAD~ of this change is not needed: the old rule
    is identification's exits with the seen-at-half-the-visits cut)."""

    def run(identification, observations, config, identify_config, name):
        topomap = build_map.run(identification, observations, config, identify_config, name)
        state = {n.id: n for n in identification.nodes}
        nodes = []
        for node, node_id in zip(topomap.nodes, sorted(state), strict=True):
            s = state[node_id]
            kept = [
                k
                for k in range(len(s.exit_cos))
                if s.exit_pipe[k] != -1 or s.exit_seen[k] >= 0.5 * len(s.visits)
            ]
            exits = tuple(build_map.MapExit(h, None, 1) for h in (s.exits_deg[k] for k in kept))
            nodes.append(dataclasses.replace(node, exits=exits, uncounted_exits=()))
        return dataclasses.replace(topomap, nodes=tuple(nodes))

    return run


def benchmark_specs() -> list[dict[str, Any]]:
    """The mapping benchmark's 24 random missions and its EPANET layouts (benchmarks.mapping)."""
    return [
        {"group": "benchmark", **spec} for spec in mapping.mission_specs(False) + mapping.epanet_specs(False)
    ]


def _name(spec: dict[str, Any]) -> str:
    return spec.get("name") or f"{spec['group']}-{spec['seed']}-{spec['junctions']}"


def _geometry(spec: dict[str, Any], config, layout: Layout, cache: Path | None):
    """The mission (logs only), each visit's reduced panorama and exits, and the truth; cached."""
    path = None if cache is None else cache / f"{_name(spec)}.pickle"
    if path is not None and path.is_file():
        return pickle.loads(path.read_bytes())
    with tempfile.TemporaryDirectory(prefix="pipetopo-exits-") as folder:
        write_mission(simulate(layout, config, seed=spec["seed"]), Path(folder) / "mission")
        mission = load_mission(Path(folder) / "mission", config.mission)
        truth = yaml.safe_load((Path(folder) / "mission" / "truth.yaml").read_text())
        geometry = process_visits(mission, config, None)
    reduced = [
        None if g.panorama is None else mission_map.describe_visit(g.panorama, config) for g in geometry
    ]
    result = (mission, reduced, [g.exits for g in geometry], truth)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(result))
    return result


def _variants(mission, reduced, exits, config, layout, truth, explored: str) -> dict[str, Any]:
    """Before, and every setting of the grid, on one mission (or mission prefix)."""
    config = dataclasses.replace(config, map=dataclasses.replace(config.map, explored=explored))
    result = mission_map.run(mission, reduced, exits, config)
    confidences = [
        ()
        if found is None
        else tuple(
            c for _, c in sorted((float(e.heading_deg) % 360.0, float(e.confidence)) for e in found.exits)
        )
        for found in exits
    ]
    rows = {
        "before": _score(
            _old_build_map()(result.identification, result.observations, config.map, config.identify, "m"),
            layout,
            truth,
            True,
        )
    }
    for confidence in CONFIDENCES:
        for separation in SEPARATIONS:
            chosen = dataclasses.replace(
                config.map, exit_min_confidence=confidence, split_min_separation_deg=separation
            )
            topomap = build_map.run(
                result.identification, result.observations, chosen, config.identify, "m", confidences
            )
            rows[f"{confidence}|{separation}"] = _score(topomap, layout, truth)
    return {"rows": rows, "detections": _detection_confidences(result, confidences)}


def run_mission(spec: dict[str, Any], cache: Path | None = None) -> dict[str, Any]:
    if spec["group"] == "benchmark":
        config, layout = load_config([spec["preset"]]), mapping._layout(spec)
    else:
        config = _config(spec)
        layout = paired_layout(spec["junctions"], spec["loops"], spec["seed"], spec["pairs"])
    close = sum(
        1
        for n in layout.nodes
        for a in layout.exits_deg(n.id)
        for b in layout.exits_deg(n.id)
        if a < b and min(b - a, 360 - (b - a)) < 32.0
    )
    start = time.perf_counter()
    mission, reduced, exits, truth = _geometry(spec, config, layout, cache)
    seconds = time.perf_counter() - start
    whole = _variants(mission, reduced, exits, config, layout, truth, "auto")
    # The first PREFIX of the route: pipes left unexplored, whose exits the map must still count.
    n = max(2, int(PREFIX * len(mission.visits)))
    part = dataclasses.replace(mission, visits=mission.visits[:n])
    prefix = _variants(
        part, reduced[:n], exits[:n], config, layout, truth | {"visits": truth["visits"][:n]}, "partial"
    )
    return {
        "spec": spec,
        "close_pairs": close,
        "seconds": seconds,
        "rows": whole["rows"],
        "detections": whole["detections"],
        "prefix_rows": prefix["rows"],
    }


def _detection_confidences(result, confidences) -> dict[str, list[float]]:
    """Detection confidence over the node's visits (map_exits' rule) of every detected exit,
    split by whether identification tied a pipe to it (a pipe mouth) or not (a wall mark, in
    these missions that drive every pipe)."""
    split: dict[str, list[float]] = {"driven": [], "undriven": []}
    for state in result.identification.nodes:
        values = map_exits._confidences(
            state, result.observations, result.identification.decisions, confidences
        )
        for k, value in enumerate(values):
            if state.exit_seen[k] > 0:
                split["driven" if state.exit_pipe[k] != -1 else "undriven"].append(round(value, 3))
    return split


def _safe(job: tuple[dict[str, Any], Path | None]) -> dict[str, Any]:
    spec, cache = job
    try:
        return run_mission(spec, cache)
    except Exception as err:  # a layout the renderer cannot draw: recorded, not fatal
        return {"spec": spec, "error": f"{type(err).__name__}: {err}"}


def totals(missions: list[dict[str, Any]], group: str, which: str = "rows") -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for m in missions:
        if m["spec"]["group"] != group or "error" in m:
            continue
        for key, row in m[which].items():
            t = out.setdefault(
                key,
                {
                    "missions": 0,
                    "nodes": 0,
                    "exit_count_correct": 0,
                    "visits": 0,
                    "visits_correct": 0,
                    "unexplored": 0,
                },
            )
            t["missions"] += 1
            for k in ("nodes", "exit_count_correct", "visits", "visits_correct", "unexplored"):
                t[k] += row[k]
    return out


def _share(t: dict[str, int]) -> str:
    return f"{t['exit_count_correct']} ({100 * t['exit_count_correct'] / max(t['nodes'], 1):.1f} %)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tune", type=int, default=4)
    parser.add_argument("--held-out", type=int, default=6)
    parser.add_argument("--junctions", type=int, default=12)
    parser.add_argument("--pairs", type=int, default=3, help="merged pipe pairs added per layout")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--benchmark-missions",
        action="store_true",
        help="also the mapping benchmark's missions (its 24 random ones and EPANET layouts)",
    )
    parser.add_argument("--out", type=Path)
    parser.add_argument(
        "--cached-only", action="store_true", help="only the missions whose geometry --cache already holds"
    )
    parser.add_argument(
        "--cache", type=Path, help="keep each mission's geometry here (reruns skip rendering)"
    )
    add_doc_option(parser)
    args = parser.parse_args()
    started = time.perf_counter()
    todo = specs(args.tune, args.held_out, args.junctions, args.pairs)
    if args.benchmark_missions:
        todo += benchmark_specs()
    if args.cached_only and args.cache is not None:
        todo = [spec for spec in todo if (args.cache / f"{_name(spec)}.pickle").is_file()]
    # Largest first, so that the workers finish together.
    todo.sort(key=lambda spec: -spec.get("junctions", 100))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        missions = list(pool.map(_safe, [(spec, args.cache) for spec in todo]))
    groups = ("tune", "held-out", "benchmark")
    whole = {g: totals(missions, g) for g in groups}
    prefix = {g: totals(missions, g, "prefix_rows") for g in groups}
    settings = [k for k in whole["tune"] if k != "before"]
    default = "0.5|10.0"
    # Chosen on the tune seeds: most right exit counts over whole routes and prefixes, then the
    # setting nearest the default (ties broken towards it).
    best = (
        max(
            settings,
            key=lambda k: (
                whole["tune"][k]["exit_count_correct"] + prefix["tune"][k]["exit_count_correct"],
                -abs(float(k.split("|")[0]) - 0.5),
                -abs(float(k.split("|")[1]) - 10.0),
            ),
        )
        if settings
        else default
    )
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "date": time.strftime("%Y-%m-%d"),
        "whole": whole,
        "prefix": prefix,
        "chosen": best,
        "missions": missions,
        "seconds": time.perf_counter() - started,
    }
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))
    with section("map-exits", not args.no_doc):
        print(
            f"## Exits judged at the map (`python -m benchmarks.map_exits`, {time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores shared with other work)\n"
        )
        print(
            "Node exit counts at the map against the layout; whole routes (every pipe driven, "
            f"`map.explored: auto`) and their first {PREFIX:.0%} (`partial`: undriven pipes must be "
            "counted from the detections). Settings: `map.exit_min_confidence`, "
            "`map.split_min_separation_deg`; before: the map of before issue 16.\n"
        )
        print(
            "| missions | setting | missions | whole: map nodes | whole: exit count right | "
            "whole: unexplored exits | prefix: map nodes | prefix: exit count right |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for group in groups:
            keys = ["before", *settings] if group == "tune" else ["before", default, best]
            for key in dict.fromkeys(keys):
                t, q = whole[group].get(key), prefix[group].get(key)
                if not t:
                    continue
                print(
                    f"| {group} | {key.replace('|', ', ')} | {t['missions']} | {t['nodes']} | "
                    f"{_share(t)} | {t['unexplored']} | {q['nodes']} | {_share(q)} |"
                )
        print()
        for m in missions:
            if "error" in m:
                print(f"FAILED {m['spec'].get('name', m['spec'])}: {m['error']}")
        print(f"\nchosen on tune seeds: {best}; total {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
