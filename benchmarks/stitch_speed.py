"""Stitching speed: CPU of `stitch.run` a visit, this tree against a git revision's stitcher.

Run by hand from the repository root (results go to docs/speed.md by hand)::

    python -m benchmarks.stitch_speed MISSION [MISSION ...] [--against REV] [--rounds 5] [--search all]

Every visit's images are decoded once, in memory, as build-map decodes them; then, alternating in
one process (the machine may be shared: one process and alternation make the two comparable),
each round stitches every visit with this tree's `pipetopo.geometry.stitch` and with the stitcher
of revision REV (default HEAD: its geometry modules, copied from git into a temporary package),
the one first in even rounds the other first in odd ones. Reported per mission: min and median
over the rounds of the CPU seconds a visit, and how many visits' panoramas (every field, every
pixel, NaN equal to NaN) differ between the two. ``--search all`` sets
``stitch.parallax_search`` (a revision before it existed tried every radius).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from pipetopo.config import load_config
from pipetopo.geometry import stitch
from pipetopo.mission.folder import load_mission
from pipetopo.mission.images import decode_grey

REPO = Path(__file__).resolve().parents[1]
# The stitcher's own modules; the rest of pipetopo is shared by both sides.
MODULES = ("align", "burst", "composite", "cylinder", "ncc", "panorama", "stitch", "stitch_thesis")


def revision_stitcher(revision: str, folder: Path) -> ModuleType:
    """`stitch` of ``revision``, its geometry modules imported as package ``s1rev``."""
    package = folder / "s1rev"
    package.mkdir()
    (package / "__init__.py").write_text("")
    names = "|".join(MODULES)
    for name in MODULES:
        shown = subprocess.run(
            ["git", "show", f"{revision}:pipetopo/geometry/{name}.py"],
            cwd=REPO,
            capture_output=True,
            text=True,
        )
        if shown.returncode != 0:
            continue  # a module the revision did not have yet
        text = re.sub(rf"pipetopo\.geometry\.({names})\b", r"s1rev.\1", shown.stdout)
        text = re.sub(r"from pipetopo\.geometry import ", "from s1rev import ", text)
        (package / f"{name}.py").write_text(text)
    sys.path.insert(0, str(folder))
    return importlib.import_module("s1rev.stitch")


def visits(mission_path: str, overrides: list[str]) -> list[dict[str, Any]]:
    """Keyword arguments of `stitch.run` for every visit, images decoded."""
    config = load_config(overrides=overrides)
    mission = load_mission(mission_path, config.mission)
    size, limit = (mission.camera.width, mission.camera.height), config.mission.max_image_pixels
    return [
        {
            "images": [decode_grey(f.source, "uint8", size, limit) for f in v.frames],
            "pans_deg": v.pans_deg,
            "camera": mission.camera,
            "heading_deg": None,
            "config": config.stitch,
            "visit": v.name,
            "pan_logged": any(f.pan_logged for f in v.frames),
            "axis_offset_m": mission.capture.axis_offset_m,
            "times_s": [f.t for f in v.frames] if v.has_times else None,
        }
        for v in mission.visits
    ]


def _run(module: ModuleType, job: dict[str, Any]) -> Any:
    try:
        return module.run(**job)
    except Exception as err:  # a failed visit is compared by its message
        return f"{type(err).__name__}: {err}"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    pairs = [(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)]
    return all(
        np.array_equal(x, y, equal_nan=x.dtype.kind == "f") if isinstance(x, np.ndarray) else x == y
        for x, y in pairs
    )


def _cpu_ms(module: ModuleType, jobs: list[dict[str, Any]]) -> float:
    start = time.process_time()
    for job in jobs:
        _run(module, job)
    return (time.process_time() - start) / len(jobs) * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="+")
    parser.add_argument("--against", default="HEAD", help="git revision whose stitcher is timed too")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--search", choices=("all", "nearest-first"), help="stitch.parallax_search")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as folder:
        old = revision_stitcher(args.against, Path(folder))
        print(f"| mission | visits | differ | {args.against} min / median | this tree min / median |")
        print("|---|---:|---:|---:|---:|")
        for path in args.missions:
            jobs = visits(path, [f"stitch.parallax_search={args.search}"] if args.search else [])
            differ = sum(not _same(_run(old, job), _run(stitch, job)) for job in jobs)
            times: dict[str, list[float]] = {"old": [], "new": []}
            for round_ in range(args.rounds):
                # Alternating which goes first: a machine warming up or loaded later favours neither.
                for name in ("old", "new") if round_ % 2 == 0 else ("new", "old"):
                    times[name].append(_cpu_ms(old if name == "old" else stitch, jobs))
            cells = [f"{min(t):.1f} / {statistics.median(t):.1f} ms" for t in (times["old"], times["new"])]
            print(f"| {Path(path).name} | {len(jobs)} | {differ} | {cells[0]} | {cells[1]} |", flush=True)


if __name__ == "__main__":
    main()
