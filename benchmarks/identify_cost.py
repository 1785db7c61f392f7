"""Identification cost per visit against the map's size: observation-level KY4, route prefixes.

Run by hand (results go to the identify-cost section of docs/benchmarks.md)::

    python -m benchmarks.identify_cost            # ~2 min on one core

The KY4 layout (882 junctions, 1,055 pipes, full of loops) is driven along the benchmark's
exploring route (`pipetopo.simulate.synthetic`, realistic sensor errors, one seed); the
identification (`pipetopo.mapping.identify.run`, both passes, default configuration) runs on
the route's first 100, 1,000 visits and the whole (2,111). Reported per prefix: CPU ms a visit
(lowest of repeats timing at least 2,000 visits, after one warm-up run: the first run of a
process pays scipy's import), the ratio to the first prefix, and what drives the cost, counted
in a separate untimed run: the known-node candidates scored a visit (the search's work,
which grows with how many mapped junctions lie near the robot, not with the map's size) and
the CPU time per candidate, the nodes the map-path searches settle a visit, and the peak of
the memory identification allocates (tracemalloc, in that untimed run).
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

from benchmarks.report import add_doc_option, section
from pipetopo.config import IdentifyConfig, load_config
from pipetopo.layout import load_layout
from pipetopo.mapping import identify
from pipetopo.mapping.identify import fused, paths
from pipetopo.simulate import synthetic

REPO = Path(__file__).resolve().parents[1]
KY4 = REPO.parent / "shared" / "data" / "layouts" / "epanet-ky4.yaml"


def _candidates_scored(sim: synthetic.SyntheticMission, config: IdentifyConfig) -> tuple[int, int, int]:
    """Known-node candidates scored over one identification (both passes), the nodes its
    map-path searches settled, and the peak of the memory it allocated (bytes, tracemalloc:
    Python's allocations, numpy's included)."""
    calls = settled = 0
    original, run = fused.score_known, paths._Dijkstra.run

    def counting(*args: object) -> object:
        nonlocal calls
        calls += 1
        return original(*args)  # type: ignore[arg-type]

    def settling(search: paths._Dijkstra, *args: object) -> None:
        nonlocal settled
        before = len(search.settled)
        run(search, *args)  # type: ignore[arg-type]
        settled += len(search.settled) - before

    fused.score_known = counting  # type: ignore[assignment]
    paths._Dijkstra.run = settling  # type: ignore[method-assign]
    tracemalloc.start()
    try:
        identify.run(sim.observations, config, sim.appearance)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        fused.score_known = original
        paths._Dijkstra.run = run  # type: ignore[method-assign]
    return calls, settled, peak


def _side_by_side(
    sims: list[synthetic.SyntheticMission], ours: IdentifyConfig, other: IdentifyConfig
) -> None:
    """CPU ms a visit of two settings on each prefix, timed alternately, the lowest of three."""
    print("| visits | ms a visit, --set | ms a visit, --against |")
    print("|---|---|---|")
    for sim in sims:
        visits = len(sim.observations)
        best = [math.inf, math.inf]
        for _ in range(3):
            for k, config in enumerate((ours, other)):
                repeats = max(1, 2000 // visits)
                start = time.process_time()
                for _ in range(repeats):
                    identify.run(sim.observations, config, sim.appearance)
                best[k] = min(best[k], (time.process_time() - start) / repeats)
        print(f"| {visits} | {1e3 * best[0] / visits:.2f} | {1e3 * best[1] / visits:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="route and sensor seed")
    parser.add_argument("--sizes", default="100,1000,0", help="visits per prefix; 0 = the whole route")
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], help="identify.KEY=VALUE, as pipetopo's --set"
    )
    parser.add_argument(
        "--against",
        action="append",
        default=[],
        help="identify.KEY=VALUE: also time these settings, alternately with --set's on each prefix "
        "(the lowest of three each), and print both; for a loaded machine. Writes no doc.",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    if not KY4.is_file():
        sys.exit(f"{KY4} is missing")
    layout = load_layout(KY4, merge_zero_length=True)
    config = load_config(["sim-realistic"], args.overrides).identify
    route = synthetic.route_explore(layout, args.seed)
    sims = []
    for size in (int(s) for s in args.sizes.split(",")):
        prefix = route[:size] if size else route
        sims.append(synthetic.simulate_observations(layout, prefix, synthetic.SensorErrors(), args.seed))
    identify.run(sims[0].observations, config, sims[0].appearance)  # warm-up (imports)
    if args.against:
        _side_by_side(sims, config, load_config(["sim-realistic"], args.against).identify)
        return
    rows = []
    for sim in sims:
        visits = len(sim.observations)
        times = []
        for _ in range(max(1, 2000 // visits)):
            start = time.process_time()
            result = identify.run(sim.observations, config, sim.appearance)
            times.append(time.process_time() - start)
        cpu = min(times)  # a shared machine's load only ever adds: the lowest is the run's own cost
        correct, _ = synthetic.score_assignment(sim.truth, result.assignment)
        rows.append((visits, cpu, *_candidates_scored(sim, config), correct))
        print(visits, f"{1e3 * cpu / visits:.2f} ms a visit", file=sys.stderr, flush=True)
    with section("identify-cost", not args.no_doc):
        print(
            f"## Identification cost per visit (`benchmarks/identify_cost.py`, "
            f"{datetime.date.today().isoformat()}, {platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()})\n"
        )
        print(
            f"Observation-level KY4, seed {args.seed}, route prefixes, both passes, CPU time. "
            "See docs/posegraph.md, section Cost per visit, for where the time goes."
            + (f" Settings: {', '.join(args.overrides)}." if args.overrides else "")
            + "\n"
        )
        print(
            "| visits | ms a visit | ratio to first | candidates scored a visit | µs a candidate "
            "| map-path nodes settled a visit | peak MiB allocated | visits right |"
        )
        print("|---|---|---|---|---|---|---|---|")
        first = None
        for visits, cpu, scored, settled, peak, correct in rows:
            per_visit = 1e3 * cpu / visits
            first = first or per_visit
            print(
                f"| {visits} | {per_visit:.2f} | {per_visit / first:.2f} | {scored / visits:.1f} | "
                f"{1e6 * cpu / scored:.0f} | {settled / visits:.0f} | {peak / 2**20:.1f} | "
                f"{correct}/{visits} |"
            )


if __name__ == "__main__":
    main()
