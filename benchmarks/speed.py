"""Speed: `pipetopo build-map` against a decode-only pass over the same images, side by side.

Run by hand (results go to the speed section of docs/benchmarks.md)::

    python -m benchmarks.speed MISSION [MISSION ...] [--jobs 1 2 0] [--repeat 1] [--no-doc]

For each mission, in one run and alternating: a decode-only pass (a fresh interpreter doing
cv2.imread of every image, greyscale, one thread; its import time excluded and reported apart)
and `pipetopo build-map MISSION --out TMP --jobs N` from scratch (fresh interpreter, start-up
included), for each N (0: no --jobs, the command's default, which reads the load average).
Reported: wall and CPU seconds (the process and its workers; of it the kernel's, with the page
faults), the ratio to decode-only,
build-map's own per-stage timings, the peak resident memory of the largest worker, and the
load average before and after (the machine may be shared: the figures are only comparable
within one run).
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import platform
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


# Per-visit stages in one process (one OpenCV thread, as a worker runs them): each stage of
# pipeline.geometry_stage.compute_visit timed by wrapping the function it calls (CPU seconds).
STAGES = """
import functools, json, sys, time
import cv2
import scipy.signal  # find_peaks' import (a start-up cost, once per process) is not a visit's
cv2.setNumThreads(1)
from pipetopo.config import default_config
from pipetopo.geometry import detect_exits, stitch
from pipetopo.mapping import mission_map
from pipetopo.mission import load_mission
from pipetopo.pipeline import geometry_stage as stage
from pipetopo.pipeline.records import config_digests
spent = {}
def timed(name, function):
    def wrapper(*args, **kwargs):
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.process_time() - start
    return wrapper
stage.decode_grey = timed("decode", stage.decode_grey)
stitch.run = timed("stitch", stitch.run)
detect_exits.run = timed("exits", detect_exits.run)
stage.encode_png = timed("png", stage.encode_png)
stage.input_fingerprint = timed("fingerprint", stage.input_fingerprint)
config = default_config()
mission = load_mission(sys.argv[1], config.mission)
digests = config_digests(config)
describe = timed("describe", functools.partial(mission_map.describe_visit, config=config))
start = time.process_time()
for visit in mission.visits:
    heading = mission.visit_heading_deg(visit)
    stage.compute_visit(mission, config, stage.STAGES, visit, heading, digests, None, describe)
total = time.process_time() - start
spent["rest (records, reading, quantise)"] = total - sum(spent.values())
print(json.dumps({"visits": len(mission.visits), "total_s": total, **spent}))
"""


def stage_breakdown(mission: Path) -> dict[str, float]:
    """CPU seconds of each per-visit stage over every visit, in one fresh process."""
    _wall, _cpu, out = run([sys.executable, "-c", STAGES, str(mission)])
    return json.loads(out)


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


# `pipetopo ARGS` as the console script runs it, then the peak resident memory of this process
# and of its largest child (a --jobs worker), in kB, on stderr's last line.
CLI = """
import json, resource, sys
from pipetopo.cli.main import main
if __name__ == "__main__":
    sys.argv = ["pipetopo", *sys.argv[1:]]
    try:
        main()
    finally:
        peak = {w: resource.getrusage(getattr(resource, w)).ru_maxrss
                for w in ("RUSAGE_SELF", "RUSAGE_CHILDREN")}
        print(json.dumps(peak), file=sys.stderr)
"""


def build_map(mission: Path, jobs: int) -> dict[str, object]:
    out = Path(tempfile.mkdtemp(prefix="pipetopo-speed-"))
    script = out / "cli.py"  # a file, not -c: spawned workers re-import the main module by path
    script.write_text(CLI, encoding="utf-8")
    command = [sys.executable, str(script), "-q", "build-map", str(mission), "--out", str(out / "map")]
    try:
        before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        cpu0 = before.ru_utime + before.ru_stime
        done = subprocess.run(
            [*command, *(["--jobs", str(jobs)] if jobs else []), "--json"],
            capture_output=True,
            text=True,
            check=True,
            cwd=REPO,
        )
        wall, cpu = time.perf_counter() - start, _child_cpu() - cpu0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        report = json.loads(done.stdout)
        peak = json.loads(done.stderr.strip().splitlines()[-1])
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {
        "jobs": jobs or "default",
        "wall_s": wall,
        "cpu_s": cpu,
        # Kernel time and page faults (the process and its workers): where a cold heap shows.
        "sys_s": after.ru_stime - before.ru_stime,
        "minor_faults": after.ru_minflt - before.ru_minflt,
        "timings_s": report["timings_s"],
        "visits": report["visits"],
        "peak_parent_mb": peak["RUSAGE_SELF"] / 1024,
        "peak_worker_mb": peak["RUSAGE_CHILDREN"] / 1024,
    }


def compile_sources() -> None:
    """Byte-compile pipetopo's sources, as pip does at install and Python at a first import:
    with PYTHONDONTWRITEBYTECODE set (this team's machine sets it) an edited module would be
    compiled again in every process of every run, about 0.13 s of CPU a run that users' installs
    do not pay."""
    for folder in ("pipetopo", "cli"):
        compileall.compile_dir(REPO / folder, quiet=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="+", type=Path)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--no-stages", action="store_true", help="skip the per-visit stage breakdown")
    add_doc_option(parser)
    args = parser.parse_args()
    compile_sources()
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
                    "stages": None if args.no_stages else stage_breakdown(mission),
                }
            )
            for b in builds:
                print(
                    f"{mission.name}: {decode['images']} images, decode {decode['wall_s']:.2f} s wall "
                    f"{decode['cpu_s']:.2f} s cpu; build-map --jobs {b['jobs']} {b['wall_s']:.2f} s wall "
                    f"{b['cpu_s']:.2f} s cpu (sys {b['sys_s']:.2f}, {b['minor_faults']} faults) = "
                    f"{b['wall_s'] / decode['wall_s']:.1f}x; stages "
                    f"{b['timings_s']}; load {load0:.1f}",
                    flush=True,
                )
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({"rows": rows, "peak_child_rss_mb": round(peak, 1)}, indent=1), file=sys.stderr)
    with section("speed", not args.no_doc):
        _table(rows, peak)


def _table(rows: list[dict], peak_mb: float) -> None:
    """The speed section of docs/benchmarks.md: one row per mission, repeat and --jobs."""
    print(
        f"## Speed: build-map against decode-only ({time.strftime('%Y-%m-%d %H:%M')} UTC, "
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
    )
    print(
        "| mission | images | decode wall / CPU s | --jobs | build-map wall / CPU s | wall ratio "
        "| CPU ratio | peak MB: process / largest worker | load |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        d = row["decode"]
        for b in row["build_map"]:
            print(
                f"| {Path(row['mission']).name} | {d['images']} | {d['wall_s']:.2f} / {d['cpu_s']:.2f} "
                f"| {b['jobs']} | {b['wall_s']:.2f} / {b['cpu_s']:.2f} | {b['wall_s'] / d['wall_s']:.1f}x "
                f"| {b['cpu_s'] / d['cpu_s']:.1f}x "
                f"| {b['peak_parent_mb']:.0f} / {b['peak_worker_mb']:.0f} "
                f"| {row['load_before']:.1f} to {row['load_after']:.1f} |"
            )
    print(
        f"\nPeak resident memory of the largest process: {peak_mb:.0f} MB. The CPU ratio (build-map's "
        "process and workers, start-up included, against the decode loop's) moves less with the load."
    )
    _stage_table(rows)


def _stage_table(rows: list[dict]) -> None:
    """Where build-map's time goes: its own stage timings (wall s) and the per-visit stages (CPU)."""
    rows = [r for r in rows if r.get("stages")]
    if not rows:
        return
    print("\nbuild-map's own timings (wall s, `timings_s` of its report; start-up = the rest of the wall):\n")
    keys = [
        k
        for k in rows[0]["build_map"][0]["timings_s"]
        if any(b["timings_s"].get(k, 0) >= 0.005 for r in rows for b in r["build_map"])
    ]
    print("| mission | --jobs | " + " | ".join(keys) + " | start-up and the rest |")
    print("|---|---|" + "---:|" * (len(keys) + 1))
    for row in rows:
        for b in row["build_map"]:
            t = b["timings_s"]
            rest = b["wall_s"] - sum(t.values())
            cells = " | ".join(f"{t.get(k, 0.0):.2f}" for k in keys)
            print(f"| {Path(row['mission']).name} | {b['jobs']} | {cells} | {rest:.2f} |")
    print("\nPer-visit stages, CPU ms a visit in one process with one OpenCV thread (as a worker):\n")
    names = [k for k in rows[0]["stages"] if k not in ("visits", "total_s")]
    print("| mission | visits | " + " | ".join(names) + " | total |")
    print("|---|---:|" + "---:|" * (len(names) + 1))
    for row in rows:
        st = row["stages"]
        per = [f"{1000 * st.get(k, 0.0) / st['visits']:.1f}" for k in [*names, "total_s"]]
        print(f"| {Path(row['mission']).name} | {st['visits']} | " + " | ".join(per) + " |")


if __name__ == "__main__":
    main()
