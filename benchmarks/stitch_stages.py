"""Where `stitch.run`'s CPU goes: thread CPU a visit of each stage of this tree's stitcher.

Run by hand from the repository root (results go to docs/speed.md by hand)::

    python -m benchmarks.stitch_stages MISSION [--rounds 5]

Every visit's images are decoded once, in memory (``benchmarks.stitch_speed.visits``); each round
stitches every visit with the stage functions below wrapped in thread-CPU timers (one OpenCV
thread). Reported for the round of least total CPU: ms a visit and calls a visit per stage.
Stages nest (``_warp_kept`` holds its ``warp_seen`` and band warps; the band warps and
band-passes of the radius scan are inside ``alignment_bands``), so the rows do not add up; the
top-level ones are marked ``*``.
"""

from __future__ import annotations

import argparse
import collections
import functools
import time
from types import ModuleType
from typing import Any

import cv2

from benchmarks.stitch_speed import visits
from pipetopo.geometry import align, burst, stitch

# (module, function, top level): functions looked up through these modules' globals.
STAGES: tuple[tuple[ModuleType, str, bool], ...] = (
    (stitch, "_check_inputs", True),
    (stitch, "_screen_images", True),
    (burst, "plan_burst", True),
    (stitch, "_warp_kept", True),
    (stitch, "warp_seen", False),
    (stitch, "warp_band", False),
    (align, "band_pass", False),
    (align, "alignment_bands", True),
    (stitch, "prepare_band", True),
    (align, "align_loop", True),
    (burst, "wide_search", True),
    (stitch, "exposure_gains", True),
    (stitch, "composite", True),
    (stitch, "gap_warning", True),
)


def _timed(function: Any, label: str, spent: collections.Counter, calls: collections.Counter) -> Any:
    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.thread_time()
        try:
            return function(*args, **kwargs)
        finally:
            spent[label] += time.thread_time() - start
            calls[label] += 1

    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    jobs = visits(args.mission, [])
    spent: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    for module, name, _ in STAGES:
        setattr(module, name, _timed(getattr(module, name), name, spent, calls))
    best: tuple[float, dict[str, float], dict[str, int]] | None = None
    for _ in range(args.rounds + 1):  # the first round warms the caches (maps, weights)
        spent.clear()
        calls.clear()
        start = time.thread_time()
        for job in jobs:
            stitch.run(**job)
        total = time.thread_time() - start
        if best is None or total < best[0]:
            best = (total, dict(spent), dict(calls))
    assert best is not None
    total, times, counts = best
    print(f"{args.mission}: {len(jobs)} visits, stitch.run {1000 * total / len(jobs):.1f} ms a visit")
    print("| stage | ms a visit | calls a visit |")
    print("|---|---:|---:|")
    for _, name, top in STAGES:
        if name in times:
            ms, per = 1000 * times[name] / len(jobs), counts[name] / len(jobs)
            print(f"| {'*' if top else ''}{name} | {ms:.2f} | {per:.1f} |")


if __name__ == "__main__":
    main()
