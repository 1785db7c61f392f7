"""Reading a mission bag over 2 GB: peak memory and throughput beside the folder form.

The bag is made by repeating a simulated mission's visits (and its logs, shifted in time) until
it passes ``--target-gb``, written both as one bare ``.mcap`` (zstd, chunked, as rosbag2) and as
the folder form of the same mission. Then, each in its own process under ``/usr/bin/time -v``:

- ``pipetopo inspect`` on both forms (peak RSS, wall time);
- a read loop that loads the mission and decodes every image (``decode_grey``), both forms;
- a bare ``mcap`` read loop (mcap's own reader, every message's bytes touched, nothing decoded);
- optionally ``pipetopo build-map`` on both forms (``--build-map``; slow: every visit stitched).

    nice -n 10 python -m benchmarks.mcap --mission /tmp/sim640 --work /tmp/mcap-bench [--build-map]

``--memory 2,6`` measures instead how build-map's peak memory grows with the mission's length:
bags of the mission repeated 2 and 6 times, each mapped from scratch by ``pipetopo build-map``
under ``/usr/bin/time -v`` (section ``mcap-memory``: peak RSS per bag, MB per visit between them).

Results are printed as JSON and as the table docs/benchmarks.md holds. Delete ``--work`` after.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.report import add_doc_option, section
from pipetopo.config import default_config
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog
from pipetopo.mission.mcap_write import WriteOptions, write_mcap
from pipetopo.mission.model import Mission, Visit

READ_LOOP = """
import sys, time
from pipetopo.mission import load_mission
from pipetopo.mission.images import decode_grey
start = time.perf_counter()
mission = load_mission(sys.argv[1])
loaded = time.perf_counter()
n = 0
size = (mission.camera.width, mission.camera.height)
for visit in mission.visits:
    images = [decode_grey(f.source, "uint8", size) for f in visit.frames]  # one visit held, as stitch does
    n += len(images)
print(n, loaded - start, time.perf_counter() - loaded)
"""

MCAP_LOOP = """
import sys, time
from mcap.reader import make_reader
start = time.perf_counter()
n = total = 0
with open(sys.argv[1], "rb") as handle:
    for _, _, message in make_reader(handle).iter_messages():
        n += 1
        total += len(message.data)
print(n, total, time.perf_counter() - start)
"""


def repeated(mission: Mission, copies: int) -> Mission:
    """``mission`` with its visits and logs repeated ``copies`` times, each copy later in time."""
    span = (
        max(mission.imu.t[-1], mission.odometry.t[-1], mission.range.t[-1], mission.visits[-1].frames[-1].t)
        + 10.0
    )
    visits, number = [], 0
    for copy in range(copies):
        for visit in mission.visits:
            frames = tuple(dataclasses.replace(f, t=f.t + copy * span) for f in visit.frames)
            visits.append(Visit(name=f"{number:05d}", index=number, frames=frames))
            number += 1

    def tile(t: np.ndarray) -> np.ndarray:
        return np.concatenate([t + copy * span for copy in range(copies)])

    imu, odo, rng = mission.imu, mission.odometry, mission.range
    total = float(odo.distance_m[-1])
    return dataclasses.replace(
        mission,
        visits=tuple(visits),
        imu=HeadingLog(t=tile(imu.t), yaw_rad=np.tile(imu.yaw_rad, copies), source=imu.source),
        # copy * total + d rounds differently from the copy before's last value: keep it monotonic
        # (the folder reader drops a decrease of even one ulp as an impossible sample).
        odometry=OdometryLog(
            t=tile(odo.t),
            distance_m=np.maximum.accumulate(
                np.concatenate([odo.distance_m + copy * total for copy in range(copies)])
            ),
        ),
        range=RangeLog(
            t=tile(rng.t),
            front_m=np.tile(rng.front_m, copies),
            left_m=np.tile(rng.left_m, copies),
            right_m=np.tile(rng.right_m, copies),
        ),
    )


def make(source: Path, work: Path, target_gb: float) -> dict:
    """Write the big bag and its folder form; returns their sizes and the repeat count."""
    mission = load_mission(source)
    per_copy = sum(len(f.source.read_bytes()) for v in mission.visits for f in v.frames)
    copies = int(np.ceil(target_gb * 1e9 / per_copy))
    big = repeated(mission, copies)
    work.mkdir(parents=True, exist_ok=True)
    config = default_config().mission
    start = time.perf_counter()
    written, _ = write_mcap(big, iter([work / "big.mcap"]), config.topics, WriteOptions())
    write_s = time.perf_counter() - start
    convert(big, work / "big-folder", "folder", config, overwrite=True)
    images = sum(len(v.frames) for v in big.visits)
    return {
        "copies": copies,
        "visits": len(big.visits),
        "images": images,
        "bag_bytes": (work / "big.mcap").stat().st_size,
        "folder_bytes": sum(p.stat().st_size for p in (work / "big-folder").rglob("*") if p.is_file()),
        "write_s": round(write_s, 1),
        "image_bytes_per_visit": per_copy / len(mission.visits),
        "messages": sum(sum(w.counts.values()) for w in written),
    }


def timed(command: list[str]) -> dict:
    """Wall time, peak RSS (MB) and stdout of a command run under /usr/bin/time -v."""
    start = time.perf_counter()
    run = subprocess.run(["/usr/bin/time", "-v", *command], capture_output=True, text=True)
    wall = time.perf_counter() - start
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr)
    return {
        "code": run.returncode,
        "wall_s": round(wall, 2),
        "peak_rss_mb": round(int(rss.group(1)) / 1024, 1) if rss else None,
        "stdout": run.stdout.strip()[-400:],
    }


def measure(work: Path, build_map: bool) -> dict:
    python, pipetopo = sys.executable, str(Path(sys.executable).with_name("pipetopo"))
    found: dict = {}
    forms = (("mcap", work / "big.mcap"), ("folder", work / "big-folder"))
    for form, path in forms:
        found[f"inspect_{form}"] = timed([pipetopo, "-q", "inspect", str(path), "--json"])
        found[f"inspect_{form}"]["stdout"] = ""
        found[f"read_{form}"] = timed([python, "-c", READ_LOOP, str(path)])
    found["mcap_loop"] = timed([python, "-c", MCAP_LOOP, str(work / "big.mcap")])
    print(json.dumps(found), flush=True)  # the quick part, in case build-map is stopped
    for form, path in forms if build_map else ():
        found[f"build_map_{form}"] = timed(
            [pipetopo, "-q", "build-map", str(path), "--out", str(work / f"map-{form}")]
        )
    if build_map:
        maps = [json.loads((work / f"map-{form}" / "map.json").read_text()) for form, _ in forms]
        found["same_map"] = maps[0] == maps[1]
    return found


def table(made: dict, found: dict) -> str:
    gb = made["bag_bytes"] / 1e9
    rows = ["| run | form | wall s | peak RSS MB | throughput |", "|---|---|---|---|---|"]
    for key, label in (
        ("inspect", "`pipetopo inspect`"),
        ("read", "load + decode every image"),
        ("build_map", "`pipetopo build-map`"),
    ):
        for form in ("mcap", "folder"):
            item = found.get(f"{key}_{form}")
            if not item:
                continue
            size = made["bag_bytes"] if form == "mcap" else made["folder_bytes"]
            rate = f"{size / 1e6 / item['wall_s']:.0f} MB/s"
            if key == "read" and item["stdout"]:
                n, load_s, _ = item["stdout"].split()
                rate += f" ({int(n) / item['wall_s']:.0f} images/s; load {float(load_s):.1f} s)"
            rows.append(f"| {label} | {form} | {item['wall_s']} | {item['peak_rss_mb']} | {rate} |")
    loop = found["mcap_loop"]
    rows.append(
        f"| bare `mcap` read loop (mcap.reader, bytes only) | mcap | {loop['wall_s']} | "
        f"{loop['peak_rss_mb']} | {made['bag_bytes'] / 1e6 / loop['wall_s']:.0f} MB/s |"
    )
    return f"{gb:.2f} GB bag\n\n" + "\n".join(rows)


def memory(source: Path, work: Path, sizes: list[int]) -> list[dict]:
    """build-map's peak RSS on bags of ``source`` repeated each of ``sizes`` times."""
    mission = load_mission(source)
    topics = default_config().mission.topics
    pipetopo = str(Path(sys.executable).with_name("pipetopo"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for copies in sizes:
        bag = work / f"memory-{copies}.mcap"
        big = repeated(mission, copies)
        write_mcap(big, iter([bag]), topics, WriteOptions())
        run = timed(
            [pipetopo, "-q", "build-map", str(bag), "--out", str(work / f"memory-{copies}-map"), "--json"]
        )
        if run["code"] != 0:
            raise SystemExit(f"build-map failed on {bag}: {run['stdout']}")
        images = sum(len(v.frames) for v in big.visits)
        rows.append(
            {
                "copies": copies,
                "visits": len(big.visits),
                "images": images,
                "bag_mb": round(bag.stat().st_size / 1e6, 1),
                **run,
            }
        )
        bag.unlink()
        print(json.dumps(rows[-1]), flush=True)
    return rows


def memory_table(rows: list[dict], source: Path) -> str:
    lines = [
        "| bag | visits | images | bag MB | build-map wall s | peak RSS MB |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {source.name} x {row['copies']} | {row['visits']} | {row['images']} | "
            f"{row['bag_mb']} | {row['wall_s']} | {row['peak_rss_mb']} |"
        )
    first, last = rows[0], rows[-1]
    slope = (last["peak_rss_mb"] - first["peak_rss_mb"]) / max(last["visits"] - first["visits"], 1)
    return (
        "\n".join(lines) + f"\n\nPeak RSS grows {1000 * slope:.0f} kB a visit between the first and "
        "the last bag."
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", type=Path, required=True, help="a simulated mission folder (640x480)")
    parser.add_argument(
        "--work", type=Path, required=True, help="scratch folder for the big bag (delete it afterwards)"
    )
    parser.add_argument("--target-gb", type=float, default=2.1)
    parser.add_argument("--build-map", action="store_true", help="also time build-map on both forms")
    parser.add_argument("--skip-make", action="store_true", help="reuse the bag already in --work")
    parser.add_argument(
        "--memory",
        metavar="N,M",
        help="build-map peak memory on bags of the mission repeated N and M times (instead of the 2 GB runs)",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    if args.memory:
        rows = memory(args.mission, args.work, [int(n) for n in args.memory.split(",")])
        with section("mcap-memory", not args.no_doc):
            print(
                f"## build-map memory on mission bags (`python -m benchmarks.mcap --memory`, "
                f"{time.strftime('%Y-%m-%d')}, {platform.machine()}, {os.cpu_count()} cores, "
                f"Python {platform.python_version()})\n"
            )
            print(memory_table(rows, args.mission))
        return
    made_file = args.work / "made.json"
    if args.skip_make:
        made = json.loads(made_file.read_text())
    else:
        made = make(args.mission, args.work, args.target_gb)
        made_file.write_text(json.dumps(made))
    found = measure(args.work, args.build_map)
    report = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
        },
        "date": time.strftime("%Y-%m-%d"),
        "made": made,
        "found": found,
    }
    print(json.dumps(report, indent=1))
    with section("mcap", not args.no_doc):
        print(
            f"## MCAP missions (`python -m benchmarks.mcap`, {time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(table(made, found))


if __name__ == "__main__":
    main()
