"""Mapping benchmark: identification and map accuracy, fused against the thesis baselines, and scaling.

Run by hand (results go to the mapping section of docs/benchmarks.md)::

    python -m benchmarks.mapping --out /tmp/mapping.json            # everything (~15 min, 2 cores)
    python -m benchmarks.mapping --quick                             # a smoke run

1. Rendered missions: random layouts of 6 to 60 junctions (a third with loops) across the
   sim-easy, sim-realistic and sim-hard presets, simulated and rendered by ``pipetopo.simulate``,
   geometry by ``process_visits``, then identification by each method on the same panoramas and
   exits. Per preset and method: visits identified correctly, maps exactly right (topology and
   every visit), exit-heading error (nodes whose exit count is right), pipe-length error, node
   position RMSE (rigid fit), and the mapping stage's time per visit.
2. The EPANET layouts Net1, Anytown, Net3 (../shared/data/layouts), rendered with sim-realistic.
3. Scaling: time per visit of identification + map building against mission length, on
   observation-level data (``pipetopo.simulate.synthetic``: rendering 2,000 visits of ky4 would take
   half an hour), 10 to 2,000+ visits; accuracy there too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from benchmarks.report import add_doc_option, section
from pipetopo.config import Config, load_config
from pipetopo.evaluate.core import evaluate
from pipetopo.evaluate.score import score_map
from pipetopo.layout import Layout, load_layout
from pipetopo.mapping import build_map, identify, mission_map
from pipetopo.mapping.graph_io import map_to_dict
from pipetopo.mission import load_mission
from pipetopo.pipeline import process_visits
from pipetopo.simulate import synthetic
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission

REPO = Path(__file__).resolve().parents[1]

METHODS = ("fused", "thesis-ch3", "thesis-ch4")
PRESETS = ("sim-easy", "sim-realistic", "sim-hard")
SIZES = (6, 10, 15, 22, 30, 40, 50, 60)
LAYOUTS = REPO.parent / "shared" / "data" / "layouts"


def mission_specs(quick: bool) -> list[dict[str, Any]]:
    """24 missions: 8 sizes x 3 presets; sizes 0, 3 and 6 (a third) with loops."""
    specs = []
    sizes = SIZES[:2] if quick else SIZES
    for k, junctions in enumerate(sizes):
        loops = max(1, junctions // 10) if k % 3 == 0 else 0
        for p, preset in enumerate(PRESETS):
            seed = 1000 + 10 * k + p
            specs.append(
                {
                    "name": f"random-{junctions}-{loops}-{preset}",
                    "preset": preset,
                    "seed": seed,
                    "junctions": junctions,
                    "loops": loops,
                }
            )
    return specs


def epanet_specs(quick: bool) -> list[dict[str, Any]]:
    names = ("net1",) if quick else ("net1", "anytown", "net3")
    return [
        {
            "name": f"epanet-{n}",
            "preset": "sim-realistic",
            "seed": 7,
            "layout": str(LAYOUTS / f"epanet-{n}.yaml"),
        }
        for n in names
        if (LAYOUTS / f"epanet-{n}.yaml").is_file()
    ]


def _layout(spec: dict[str, Any]) -> Layout:
    if "layout" in spec:
        return load_layout(spec["layout"], merge_zero_length=True)
    return random_layout(spec["junctions"], spec["loops"], spec["seed"])


def _score(
    config: Config,
    mission: Any,
    panoramas: list,
    exits: list,
    layout: Layout,
    truth: dict[str, Any],
    method: str,
) -> dict[str, Any]:
    chosen = dataclasses.replace(config, identify=dataclasses.replace(config.identify, method=method))
    start = time.perf_counter()
    result = mission_map.run(mission, panoramas, exits, chosen)
    seconds = time.perf_counter() - start
    score = score_map(result.topomap, layout, truth["visits"], truth["mission_frame"]["heading_deg"])
    survey = survey_registration(result.topomap, layout, score.report, config) if method == "fused" else None
    return {
        "survey": survey,
        "map": map_to_dict(result.topomap, {}) if method == "fused" else None,
        "truth_correspondence": score.report["correspondence"],
        "method": method,
        "visits": score.visits,
        "visits_correct": score.visits_correct,
        "exact": score.exact,
        "nodes_map": len(result.topomap.nodes),
        "nodes_true": len(set(truth["visits"])),
        "exit_errors_deg": list(score.exit_errors_deg),
        "exit_count_correct": score.exit_count_correct,
        "length_errors_m": list(score.length_errors_m),
        "position_rmse_m": score.position_rmse_m,
        "mapping_s": seconds,
        "identify_s": result.timings_s["identify"],
    }


def survey_registration(
    topomap: Any, layout: Layout, with_truth: dict[str, Any], config: Config
) -> dict[str, Any]:
    """The map registered from the survey alone, against the correspondence the truth gives."""
    start = time.perf_counter()
    alone = evaluate(map_to_dict(topomap, {}), layout, config.evaluate)
    reg = alone["registration"]
    return {
        "agrees": alone["correspondence"] == with_truth["correspondence"],
        "ambiguous": reg["ambiguous"],
        "confidence": reg["confidence"],
        "seconds": time.perf_counter() - start,
        "nodes": len(topomap.nodes),
    }


def survey_summary(missions: list[dict[str, Any]]) -> dict[str, Any]:
    """Fused maps whose survey-only registration finds the truth's correspondence, ambiguous ones apart."""
    rows = [(m["spec"]["name"], r["survey"]) for m in missions for r in m["rows"] if r.get("survey")]
    clear = [(name, s) for name, s in rows if not s["ambiguous"]]
    return {
        "maps": len(rows),
        "ambiguous": sum(1 for _, s in rows if s["ambiguous"]),
        "ambiguous_but_agreeing": sum(1 for _, s in rows if s["ambiguous"] and s["agrees"]),
        "clear": len(clear),
        "clear_agreeing": sum(1 for _, s in clear if s["agrees"]),
        "clear_disagreeing": [name for name, s in clear if not s["agrees"]],
        "confidence_min_clear": min((s["confidence"] for _, s in clear), default=None),
        "seconds_max": max((s["seconds"] for _, s in rows), default=None),
    }


def run_mission(spec: dict[str, Any]) -> dict[str, Any]:
    """Simulate, render, run geometry once and every method; the rows of one mission."""
    config = load_config([spec["preset"]])
    layout = _layout(spec)
    with tempfile.TemporaryDirectory(prefix="pipetopo-bench-") as folder:
        start = time.perf_counter()
        write_mission(simulate(layout, config, seed=spec["seed"]), Path(folder) / "mission")
        render_s = time.perf_counter() - start
        mission = load_mission(Path(folder) / "mission", config.mission)
        truth = yaml.safe_load((Path(folder) / "mission" / "truth.yaml").read_text())
        start = time.perf_counter()
        geometry = process_visits(mission, config, None)
        geometry_s = time.perf_counter() - start
        panoramas = [g.panorama for g in geometry]
        exits = [g.exits for g in geometry]
        rows = [_score(config, mission, panoramas, exits, layout, truth, m) for m in METHODS]
    return {
        "spec": spec,
        "visits": len(truth["visits"]),
        "render_s": render_s,
        "geometry_s": geometry_s,
        "geometry_failures": sum(1 for g in geometry if g.error),
        "rows": rows,
    }


def run_mission_safely(spec: dict[str, Any]) -> dict[str, Any]:
    """:func:`run_mission`, a failure recorded instead of raised (e.g. a node the renderer cannot draw)."""
    try:
        return run_mission(spec)
    except Exception as err:
        return {"spec": spec, "error": f"{type(err).__name__}: {err}", "rows": []}


def epanet_observation_level(quick: bool) -> list[dict[str, Any]]:
    """Every EPANET layout at the observation level, each method (Anytown has 7-pipe nodes the
    renderer cannot draw)."""
    config = load_config(["sim-realistic"])
    names = ("net1",) if quick else ("net1", "anytown", "net3", "ky4")
    rows = []
    for name in names:
        path = LAYOUTS / f"epanet-{name}.yaml"
        if not path.is_file():
            continue
        layout = load_layout(path, merge_zero_length=True)
        route = synthetic.route_explore(layout, 3)
        sim = synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), 3)
        for method in METHODS:
            chosen = dataclasses.replace(config.identify, method=method)
            result = identify.run(sim.observations, chosen, sim.appearance)
            correct, exact = synthetic.score_assignment(sim.truth, result.assignment)
            rows.append(
                {
                    "layout": name,
                    "method": method,
                    "visits": len(route),
                    "visits_correct": correct,
                    "exact": exact,
                    "nodes_map": len(result.nodes),
                    "nodes_true": len(set(sim.truth)),
                }
            )
    return rows


def scaling(quick: bool) -> list[dict[str, Any]]:
    """Identification + map building per visit against mission length (observation level).

    The growing cases are prefixes of one route over one network (ky4: 882 junctions, full of
    loops), so only the length of the mission and the size of the map change between them.
    """
    config = load_config(["sim-realistic"])
    cases: list[tuple[str, Layout, int | None]] = [
        ("random 6 nodes, 1 loop, whole route", random_layout(6, 1, 1), None),
        ("random 50 nodes, 5 loops, whole route", random_layout(50, 5, 1), None),
    ]
    ky4 = LAYOUTS / "epanet-ky4.yaml"
    if ky4.is_file() and not quick:
        layout = load_layout(ky4, merge_zero_length=True)
        cases += [(f"ky4, first {n} visits", layout, n) for n in (10, 30, 100, 300, 1000)]
        cases += [("ky4, whole route", layout, None)]
    rows = []
    for name, layout, limit in cases:
        route = synthetic.route_explore(layout, 0)
        if limit is not None:
            route = route[:limit]
        sim = synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), 0)
        best = float("inf")
        # Short missions take milliseconds: repeat them more, so the best time is not noise.
        for _ in range(max(3, 2000 // len(route))):
            start = time.perf_counter()
            result = identify.run(sim.observations, config.identify, sim.appearance)
            build_map.run(result, sim.observations, config.map, config.identify)
            best = min(best, time.perf_counter() - start)
        correct, exact = synthetic.score_assignment(sim.truth, result.assignment)
        rows.append(
            {
                "case": name,
                "visits": len(route),
                "ms_per_visit": 1000 * best / len(route),
                "visits_correct": correct,
                "exact": exact,
                "hypotheses_max": result.hypotheses_max,
            }
        )
    return rows


def _summarise(missions: list[dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    table: dict[str, dict[str, Any]] = {}
    for method in METHODS:
        for group in sorted({m["spec"][key] for m in missions}):
            rows = [
                r for m in missions if m["spec"][key] == group for r in m["rows"] if r["method"] == method
            ]
            exits = np.concatenate([r["exit_errors_deg"] for r in rows]) if rows else np.array([])
            lengths = np.concatenate([r["length_errors_m"] for r in rows]) if rows else np.array([])
            visits = sum(r["visits"] for r in rows)
            table[f"{group}|{method}"] = {
                "missions": len(rows),
                "visits": visits,
                "visits_correct_pct": 100.0 * sum(r["visits_correct"] for r in rows) / max(visits, 1),
                "exact_pct": 100.0 * sum(r["exact"] for r in rows) / max(len(rows), 1),
                "nodes_map": sum(r["nodes_map"] for r in rows),
                "nodes_true": sum(r["nodes_true"] for r in rows),
                # Map nodes whose exit count is their layout node's (issue 16: exits judged at the map).
                "exit_counts_right": sum(r["exit_count_correct"] for r in rows),
                "exit_median_deg": float(np.median(exits)) if exits.size else float("nan"),
                "exit_p95_deg": float(np.percentile(exits, 95)) if exits.size else float("nan"),
                "length_median_m": float(np.median(lengths)) if lengths.size else float("nan"),
                "position_rmse_median_m": float(np.nanmedian([r["position_rmse_m"] for r in rows])),
                "ms_per_visit": 1000.0 * sum(r["mapping_s"] for r in rows) / max(visits, 1),
            }
    return table


def markdown(summary: dict[str, dict[str, Any]], title: str) -> str:
    lines = [
        f"| {title} | method | missions | visits | visits correct | maps exact | nodes (map/true) | "
        "exit counts right | exit err median / p95 | pipe length err median | position RMSE median | "
        "mapping ms/visit |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, s in summary.items():
        group, method = key.split("|")
        lines.append(
            f"| {group} | {method} | {s['missions']} | {s['visits']} | "
            f"{s['visits_correct_pct']:.1f} % | {s['exact_pct']:.0f} % | "
            f"{s['nodes_map']}/{s['nodes_true']} | "
            f"{s['exit_counts_right']}/{s['nodes_map']} | "
            f"{s['exit_median_deg']:.2f}° / {s['exit_p95_deg']:.2f}° | "
            f"{100 * s['length_median_m']:.1f} cm | "
            f"{100 * s['position_rmse_median_m']:.1f} cm | {s['ms_per_visit']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="A few small missions only.")
    parser.add_argument("--out", type=Path, help="Write every result as JSON here.")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--observation-only",
        action="store_true",
        help="Only the observation-level parts (EPANET identification and scaling).",
    )
    parser.add_argument(
        "--only",
        metavar="SUBSTRING",
        help="Only the rendered missions whose name holds SUBSTRING (e.g. sim-hard); "
        "skips the observation-level parts.",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    started = time.perf_counter()
    specs = [] if args.observation_only else mission_specs(args.quick) + epanet_specs(args.quick)
    if args.only:
        specs = [s for s in specs if args.only in s["name"]]
    # Largest first, so that the workers finish together.
    order = sorted(range(len(specs)), key=lambda k: -specs[k].get("junctions", 100))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        done = dict(zip(order, pool.map(run_mission_safely, [specs[k] for k in order]), strict=True))
    missions = [done[k] for k in range(len(specs))]
    failed = [m for m in missions if "error" in m]
    missions = [m for m in missions if "error" not in m]
    random_missions = [m for m in missions if "layout" not in m["spec"]]
    epanet = [m for m in missions if "layout" in m["spec"]]
    scale = [] if args.only else scaling(args.quick)
    observation_epanet = [] if args.only else epanet_observation_level(args.quick)
    result = {
        "machine": {
            "platform": platform.platform(),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "date": time.strftime("%Y-%m-%d"),
        "by_preset": _summarise(random_missions, "preset"),
        "epanet": _summarise(epanet, "name") if epanet else {},
        "scaling": scale,
        "survey_registration": survey_summary(missions),
        "epanet_observation_level": observation_epanet,
        "failed": [{"spec": m["spec"], "error": m["error"]} for m in failed],
        "missions": [
            {k: v for k, v in m.items() if k != "rows"}
            | {
                "rows": [
                    {k: v for k, v in r.items() if k not in ("exit_errors_deg", "length_errors_m")}
                    for r in m["rows"]
                ]
            }
            for m in missions
        ],
        "seconds": time.perf_counter() - started,
    }
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))
    with section("mapping", not args.no_doc):
        print(
            f"## Mapping: identification and the map (`python -m benchmarks.mapping`, "
            f"{time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(markdown(result["by_preset"], "preset"))
        print()
        if epanet:
            print(markdown(result["epanet"], "layout"))
            print()
        print("| layout | method | visits | visits correct | exact | nodes (map/true) |")
        print("|---|---|---|---|---|---|")
        for row in observation_epanet:
            print(
                f"| {row['layout']} | {row['method']} | {row['visits']} | "
                f"{100 * row['visits_correct'] / row['visits']:.1f} % | {row['exact']} | "
                f"{row['nodes_map']}/{row['nodes_true']} |"
            )
        print()
        for m in failed:
            print(f"FAILED {m['spec']['name']}: {m['error']}")
        print("| case | visits | ms/visit (identify + build_map) | visits correct | exact | hypotheses max |")
        print("|---|---|---|---|---|---|")
        for row in scale:
            print(
                f"| {row['case']} | {row['visits']} | {row['ms_per_visit']:.2f} | "
                f"{100 * row['visits_correct'] / row['visits']:.1f} % | {row['exact']} | "
                f"{row['hypotheses_max']} |"
            )
        print()
        for m in missions:
            fused = next(r for r in m["rows"] if r["method"] == "fused")
            print(
                f"{m['spec']['name']}: {m['visits']} visits, render {m['render_s']:.0f} s, geometry "
                f"{m['geometry_s']:.1f} s ({m['geometry_failures']} failed), fused "
                f"{fused['visits_correct']}/"
                f"{fused['visits']} exact={fused['exact']}"
            )
        print("survey-only registration of the fused maps:", json.dumps(result["survey_registration"]))
        print(f"total {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
