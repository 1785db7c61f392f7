"""Peak memory of `pipetopo build-map` against mission length (issue 16: flat in length).

Run by hand (results go to the memory section of docs/benchmarks.md)::

    python -m benchmarks.memory --work /tmp/pipetopo-memory     # renders once, ~15 min on 2 cores

One mission is rendered over the EPANET KY4 layout (882 junctions, full of loops; sim-realistic)
with the issue's camera: 160x120 images, 6 a visit (60 deg steps), about 2,100 visits. Missions of
its first 100, 1,000 visits and the whole are made from it (benchmarks/scaling.py's prefixes: files
hard-linked, logs whole), and each is mapped from scratch by `pipetopo build-map` in a child
process, with `--jobs 1` and `--jobs 2`. Reported per run: wall seconds and the peak resident set
(``VmHWM``) of the build-map process and of its largest worker, read from /proc every 0.1 s while
it runs (``ru_maxrss`` of a child would start at this process's size: exec keeps the high-water
mark of the process it replaced, and this one holds the rendered mission).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.report import add_doc_option, section
from benchmarks.scaling import KY4, clear_output, prefix_mission, render_ky4

PRESET = "sim-realistic"
CAMERA = [
    "simulate.camera.width=160",
    "simulate.camera.height=120",
    "simulate.capture.images=6",
    "simulate.capture.yaw_step_deg=60",
]


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants now alive (Linux /proc)."""
    found, todo = [], [pid]
    while todo:
        current = todo.pop()
        found.append(current)
        for task in Path(f"/proc/{current}/task").glob("*/children"):
            try:
                todo += [int(child) for child in task.read_text().split()]
            except OSError:
                continue
    return found


def _high_water_mb(pid: int) -> float:
    """The process's peak resident set so far (MB), 0 once it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0.0
    line = next((x for x in status.splitlines() if x.startswith("VmHWM:")), "VmHWM: 0 kB")
    return int(line.split()[1]) / 1024.0


def build_map(mission: Path, out: Path, jobs: int) -> tuple[float, float, float]:
    """`pipetopo build-map MISSION --out OUT --jobs N` from scratch: (wall s, peak MB of the
    build-map process, peak MB of its largest worker)."""
    clear_output(out)
    entry = "from pipetopo.cli.main import main; main()"
    command = [sys.executable, "-c", entry, "-q", "build-map", str(mission), "--out", str(out)]
    command += ["--jobs", str(jobs), "--config", PRESET]
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    peaks: dict[int, float] = {}
    while child.poll() is None:
        for pid in _tree(child.pid):
            peaks[pid] = max(peaks.get(pid, 0.0), _high_water_mb(pid))
        time.sleep(0.1)
    wall = time.perf_counter() - start
    if child.returncode != 0:
        sys.exit(f"build-map failed on {mission} (exit {child.returncode})")
    workers = [mb for pid, mb in peaks.items() if pid != child.pid]
    return wall, peaks.get(child.pid, 0.0), max(workers, default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/pipetopo-memory"))
    parser.add_argument("--sizes", default="100,1000,0", help="visits per mission; 0 = all")
    parser.add_argument("--jobs", default="1,2", help="build-map --jobs values to run")
    add_doc_option(parser)
    args = parser.parse_args()
    if not KY4.is_file():
        sys.exit(f"{KY4} is missing")
    full = args.work / "ky4"
    total = render_ky4(full, [PRESET], CAMERA, seed=11)
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        visits = size or total
        root = args.work / f"prefix-{visits}"
        prefix_mission(full, visits, root)
        for jobs in (int(j) for j in args.jobs.split(",")):
            wall, parent, worker = build_map(root, args.work / f"out-{visits}-j{jobs}", jobs)
            rows.append((visits, jobs, wall, parent, worker))
            print(visits, jobs, f"{wall:.1f} s", f"{parent:.0f}/{worker:.0f} MB", file=sys.stderr, flush=True)
    with section("memory", not args.no_doc):
        print(
            f"## Peak memory against mission length (`benchmarks/memory.py`, "
            f"{datetime.date.today().isoformat()}, {platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()})\n"
        )
        print(
            "Rendered KY4 (seed 11), sim-realistic, 160x120 images, 6 a visit. The logs are whole in\n"
            "every prefix (as a recorder's are), so what grows with length is what build-map keeps\n"
            "per visit. Wall times from a shared machine are not speed figures (benchmarks/speed.py\n"
            "and benchmarks/scaling.py are).\n"
        )
        print("| visits | --jobs | wall s | s/visit | peak RSS MB: build-map | largest worker |")
        print("|---:|---:|---:|---:|---:|---:|")
        for visits, jobs, wall, parent, worker in rows:
            worker_mb = f"{worker:.0f}" if worker else "-"
            print(f"| {visits} | {jobs} | {wall:.1f} | {wall / visits:.3f} | {parent:.0f} | {worker_mb} |")


if __name__ == "__main__":
    main()
