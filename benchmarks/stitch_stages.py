"""Where `stitch.run`'s CPU goes: thread CPU a visit of each stage of this tree's stitcher.

Run by hand from the repository root (results go to docs/speed.md by hand)::

    python -m benchmarks.stitch_stages MISSION [--rounds 5]

Every visit's images are decoded once, in memory (``benchmarks.stitch_speed.visits``); each round
stitches every visit with the stage functions below wrapped in thread-CPU timers (one OpenCV
thread). Reported for the round of least total CPU: ms a visit and calls a visit per stage.
Stages nest (``_warp_kept`` holds its ``warp_seen`` and band warps; the band warps and
band-passes of the radius scan are inside ``alignment_bands``), so the rows do not add up; the
top-level ones are marked ``*``.

``--tail`` times the rest of a visit's geometry the same way, on every visit's panorama
quantised to 8 bits as build-map stores it: ``detect_exits.run`` (entry pipe at 180°) with its
steps, and the appearance descriptor (``appearance.describe``)::

    python -m benchmarks.stitch_stages MISSION --tail [--rounds 5]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import functools
import time
from types import ModuleType
from typing import Any

import cv2

from benchmarks.stitch_speed import visits
from pipetopo.config import load_config
from pipetopo.geometry import align, burst, detect_exits, exits_darkness, exits_profile, stitch
from pipetopo.mapping import appearance, identify
from pipetopo.pipeline.records import quantise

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


# With --tail: the exit finder's steps and the descriptor (module, function, top level).
TAIL_STAGES: tuple[tuple[ModuleType, str, bool], ...] = (
    (exits_profile, "band_profile", False),
    (exits_profile, "log_floor", False),
    (exits_profile, "circular_smooth", False),
    (exits_profile, "RowDarkness", False),
    (exits_darkness, "upper_quartiles", False),
    (exits_profile, "_floor_centre", False),
    (exits_profile, "drop_wall_marks", False),
    (exits_darkness, "wall_contrast", False),
    (detect_exits, "run", True),
    (appearance, "describe", True),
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
    parser.add_argument("--tail", action="store_true", help="time exits and describe instead")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    jobs = visits(args.mission, [])
    stages = TAIL_STAGES if args.tail else STAGES
    work = _tail_work(jobs) if args.tail else lambda: [stitch.run(**job) for job in jobs]
    spent: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    for module, name, _ in stages:
        if hasattr(module, name):  # (a revision's tree may not have every step)
            setattr(module, name, _timed(getattr(module, name), name, spent, calls))
    best: tuple[float, dict[str, float], dict[str, int]] | None = None
    for _ in range(args.rounds + 1):  # the first round warms the caches (maps, weights)
        spent.clear()
        calls.clear()
        start = time.thread_time()
        work()
        total = time.thread_time() - start
        if best is None or total < best[0]:
            best = (total, dict(spent), dict(calls))
    assert best is not None
    total, times, counts = best
    what = "exits and describe" if args.tail else "stitch.run"
    print(f"{args.mission}: {len(jobs)} visits, {what} {1000 * total / len(jobs):.1f} ms a visit")
    print("| stage | ms a visit | calls a visit |")
    print("|---|---:|---:|")
    for _, name, top in stages:
        if name in times:
            ms, per = 1000 * times[name] / len(jobs), counts[name] / len(jobs)
            print(f"| {'*' if top else ''}{name} | {ms:.2f} | {per:.1f} |")


def _tail_work(jobs: list[dict[str, Any]]) -> Any:
    """A round of exits and descriptors over the visits' panoramas, stitched here once."""
    config = load_config(overrides=[])
    mode = identify.method_named(config.identify.method).appearance_mode
    made = [stitch.run(**job) for job in jobs]
    panoramas = [dataclasses.replace(p, image=quantise(p.image)) for p in made]

    def work() -> None:
        for panorama in panoramas:
            detect_exits.run(panorama, config.exits, 180.0)
            args = (panorama.image, panorama.valid, panorama.px_per_deg, panorama.heading_left_deg)
            appearance.describe(*args, config.identify, mode)

    return work


if __name__ == "__main__":
    main()
