"""Speed: `pipetopo build-map` against a decode-only pass over the same images, side by side.

Run by hand (results go to the speed section of docs/benchmarks.md)::

    python -m benchmarks.speed MISSION [MISSION ...] [--jobs 1 2] [--repeat 1] [--no-doc]

For each mission, in one run and alternating: a decode-only pass (a fresh interpreter doing
cv2.imread of every image, greyscale, one thread; its import time excluded and reported apart)
and `pipetopo build-map MISSION --out TMP --jobs N` from scratch (fresh interpreter, start-up
included), for each N. Reported: wall and CPU seconds (the process and its workers), the ratio
to decode-only, build-map's own per-stage timings, the peak resident memory of the largest
worker, and the load average before and after (the machine may be shared: the figures are
only comparable within one run).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.report import add_doc_option, section

REPO = Path(__file__).resolve().parents[1]

DECODE = """
import sys, time
t0 = time.perf_counter()
import cv2
from pathlib import Path
cv2.setNumThreads(1)
t1 = time.perf_counter(); c1 = time.process_time()
n = 0
for p in sorted(Path(sys.argv[1]).glob("junctions/*/*")):
    if p.suffix.lower() in (".png", ".jpg", ".jpeg"):
        assert cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) is not None
        n += 1
print(n, time.perf_counter() - t1, time.process_time() - c1, t1 - t0)
"""


def _child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(command: list[str]) -> tuple[float, float, str]:
    """Wall s, CPU s of the command and its descendants, stdout."""
    cpu0, start = _child_cpu(), time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=REPO)
    return time.perf_counter() - start, _child_cpu() - cpu0, done.stdout


def decode_only(mission: Path) -> dict[str, float]:
    wall, _cpu, out = run([sys.executable, "-c", DECODE, str(mission)])
    images, loop_wall, loop_cpu, imports = out.split()
    return {
        "images": int(images),
        "wall_s": float(loop_wall),
        "cpu_s": float(loop_cpu),
        "process_wall_s": wall,
        "imports_s": float(imports),
    }


def build_map(mission: Path, jobs: int) -> dict[str, object]:
    out = Path(tempfile.mkdtemp(prefix="pipetopo-speed-"))
    try:
        wall, cpu, stdout = run(
            [
                str(Path(sys.executable).with_name("pipetopo")),
                "-q",
                "build-map",
                str(mission),
                "--out",
                str(out / "map"),
                "--jobs",
                str(jobs),
                "--json",
            ]
        )
        report = json.loads(stdout)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {
        "jobs": jobs,
        "wall_s": wall,
        "cpu_s": cpu,
        "timings_s": report["timings_s"],
        "visits": report["visits"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="+", type=Path)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=1)
    add_doc_option(parser)
    args = parser.parse_args()
    rows = []
    for mission in args.missions:
        for _ in range(args.repeat):
            load0 = os.getloadavg()[0]
            decode = decode_only(mission)
            builds = [build_map(mission, jobs) for jobs in args.jobs]
            rows.append(
                {
                    "mission": str(mission),
                    "load_before": load0,
                    "load_after": os.getloadavg()[0],
                    "decode": decode,
                    "build_map": builds,
                }
            )
            for b in builds:
                print(
                    f"{mission.name}: {decode['images']} images, decode {decode['wall_s']:.2f} s wall "
                    f"{decode['cpu_s']:.2f} s cpu; build-map --jobs {b['jobs']} {b['wall_s']:.2f} s wall "
                    f"{b['cpu_s']:.2f} s cpu = {b['wall_s'] / decode['wall_s']:.1f}x; stages "
                    f"{b['timings_s']}; load {load0:.1f}",
                    flush=True,
                )
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({"rows": rows, "peak_child_rss_mb": round(peak, 1)}, indent=1), file=sys.stderr)
    with section("speed", not args.no_doc):
        _table(rows, peak)


def _table(rows: list[dict], peak_mb: float) -> None:
    """The speed section of docs/benchmarks.md: one row per mission, repeat and --jobs."""
    print(f"## Speed: build-map against decode-only ({time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores)\n")
    print(
        "| mission | images | decode wall / CPU s | --jobs | build-map wall / CPU s | wall ratio "
        "| CPU ratio | load |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        d = row["decode"]
        for b in row["build_map"]:
            print(
                f"| {Path(row['mission']).name} | {d['images']} | {d['wall_s']:.2f} / {d['cpu_s']:.2f} "
                f"| {b['jobs']} | {b['wall_s']:.2f} / {b['cpu_s']:.2f} | {b['wall_s'] / d['wall_s']:.1f}x "
                f"| {b['cpu_s'] / d['cpu_s']:.1f}x "
                f"| {row['load_before']:.1f} to {row['load_after']:.1f} |"
            )
    print(
        f"\nPeak resident memory of the largest process: {peak_mb:.0f} MB. The CPU ratio (build-map's "
        "process and workers, start-up included, against the decode loop's) moves less with the load."
    )


if __name__ == "__main__":
    main()
