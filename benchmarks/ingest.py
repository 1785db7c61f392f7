"""Ingest benchmark: reading a mission of 100,000 images must stay cheap and lazy.

Builds a mission of VISITS x IMAGES images in a temporary folder (hard links to one small PNG, so
it is quick to make), then measures :func:`pipetopo.mission.load_mission` (time, peak Python
memory) and ``pipetopo inspect``'s summary. Run by hand:

    python -m benchmarks.ingest [--visits 2000] [--images 50]

and copy the printed table into docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
import tracemalloc
from datetime import date
from pathlib import Path

import cv2
import numpy as np

from benchmarks.report import add_doc_option, section
from pipetopo.mission import load_mission
from pipetopo.mission.summary import summarize


def make_mission(root: Path, visits: int, images: int) -> None:
    (root / "mission.yaml").write_text(
        "format: pipetopo.mission/1\nname: ingest-benchmark\n"
        "camera: {width: 64, height: 48, hfov_deg: 90}\ncapture: {yaw_step_deg: 7.2}\n"
    )
    rng = np.random.default_rng(0)
    t = 0.0
    for v in range(visits):
        folder = root / "junctions" / f"{v:05d}"
        folder.mkdir(parents=True)
        # One file per visit, hard-linked (file systems cap the links of one file).
        template = folder / "template.bin"
        cv2.imwrite(str(template.with_suffix(".png")), rng.integers(0, 255, (48, 64), np.uint8))
        template.with_suffix(".png").rename(template)
        rows = ["file,t"]
        for i in range(images):
            os.link(template, folder / f"{i:03d}.png")
            rows.append(f"{i:03d}.png,{t:.3f}")
            t += 0.1
        (folder / "frames.csv").write_text("\n".join(rows) + "\n")
        t += 10.0
    rows = ["t,yaw_rad"] + [f"{s * 0.01:.2f},{s * 1e-5:.6f}" for s in range(int(t * 100) + 1)]
    (root / "imu.csv").write_text("\n".join(rows) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visits", type=int, default=2000)
    parser.add_argument("--images", type=int, default=50)
    add_doc_option(parser)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        make_mission(root, args.visits, args.images)
        tracemalloc.start()
        start = time.perf_counter()
        mission = load_mission(root)
        load_s = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        start = time.perf_counter()
        summarize(mission)
        inspect_s = time.perf_counter() - start
        n_images = sum(len(v.frames) for v in mission.visits)
        imu_rows = mission.imu.t.size
        # The same mission without its IMU log: what the images alone cost.
        (root / "imu.csv").unlink()
        del mission
        tracemalloc.start()
        start = time.perf_counter()
        load_mission(root)
        images_only_s = time.perf_counter() - start
        _, images_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    with section("ingest", not args.no_doc):
        print(
            f"## Ingest ({date.today().isoformat()}, {platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(
            "| images | visits | IMU rows | load_mission s | peak memory MB | without IMU: s | "
            "peak MB | bytes/image | inspect summary s |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        print(
            f"| {n_images} | {args.visits} | {imu_rows} | {load_s:.2f} | {peak / 1e6:.1f} | "
            f"{images_only_s:.2f} | {images_peak / 1e6:.1f} | {images_peak / n_images:.0f} | "
            f"{inspect_s:.2f} |"
        )


if __name__ == "__main__":
    main()
