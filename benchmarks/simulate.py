"""Simulator speed: seconds per visit, split into planning/logs, rendering and writing.

    python -m benchmarks.simulate [--junctions 10] [--loops 2]

Times, on one core: ``simulate`` (route, errors, logs; no images) and ``write_mission`` (which
renders each visit's burst and encodes it) for a random layout at the default configuration
(320 x 240, 12 images per visit), the same for JPEG storage, and ``simulate`` alone over the
EPANET ky4 layout (about 2,100 visits) when ../shared/data is present. Prints a Markdown
section for docs/benchmarks.md.
"""

from __future__ import annotations

import os

# One core: before numpy and OpenCV start their thread pools.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402

from benchmarks.report import add_doc_option, section  # noqa: E402
from pipetopo.config import load_config  # noqa: E402
from pipetopo.layout import load_layout  # noqa: E402
from pipetopo.simulate.layouts import random_layout  # noqa: E402
from pipetopo.simulate.run import simulate  # noqa: E402
from pipetopo.simulate.write import csv_text, log_columns, write_mission  # noqa: E402

KY4 = Path(__file__).resolve().parents[2] / "shared" / "data" / "layouts" / "epanet-ky4.yaml"


def folder_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--junctions", type=int, default=10)
    parser.add_argument("--loops", type=int, default=2)
    add_doc_option(parser)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rows = []
    layout_start = time.perf_counter()
    layout = random_layout(args.junctions, args.loops, 1)
    layout_s = time.perf_counter() - layout_start
    for label, overrides in (("png", []), ("jpeg 90", ["simulate.output.image_format=jpeg"])):
        config = load_config([], overrides)
        start = time.perf_counter()
        sim = simulate(layout, config, 1)
        plan_s = time.perf_counter() - start
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            write_mission(sim, Path(folder) / "mission")
            write_s = time.perf_counter() - start
            size = folder_bytes(Path(folder) / "mission")
        visits = len(sim.visits)
        per_visit = (plan_s + write_s) / visits
        rows.append(
            f"| random {args.junctions} nodes, {args.loops} loops, {label} | {visits} | "
            f"{plan_s:.2f} | {write_s:.1f} | {per_visit:.2f} | {size / visits / 1e3:.0f} |"
        )
    large = ""
    if KY4.is_file():
        ky4 = load_layout(KY4, merge_zero_length=True)
        start = time.perf_counter()
        sim = simulate(ky4, load_config(), 1)
        plan_s = time.perf_counter() - start
        start = time.perf_counter()
        logs = sum(len(csv_text(columns)) for columns in log_columns(sim).values())
        csv_s = time.perf_counter() - start
        large = (
            f"\nOver EPANET ky4 ({len(ky4.nodes)} nodes, {len(ky4.pipes)} pipes): "
            f"{len(sim.visits)} visits planned with their logs in {plan_s:.1f} s, "
            f"logs formatted in {csv_s:.1f} s "
            f"({logs / 1e6:.0f} MB of CSV); rendering them is the cost per visit above."
        )
    with section("simulate", not args.no_doc):
        today = datetime.date.today().isoformat()
        print(
            f"## Simulate: seconds per visit (`benchmarks/simulate.py`, {today}, {platform.machine()}, "
            f"1 core, Python {platform.python_version()})\n"
        )
        print(
            "| mission | visits | simulate s (route, errors, logs) | write s (render + encode) | s/visit "
            "| kB/visit |"
        )
        print("|---|---|---|---|---|---|")
        print("\n".join(rows))
        print(
            f"\n320 x 240, 12 images per visit, default configuration; random_layout took "
            f"{layout_s:.3f} s. "
            "Rendering is nearly all of the time; a junction's first visit also builds its textures "
            "(the jpeg row reuses those the png row built in the same process)." + large
        )


if __name__ == "__main__":
    main()
