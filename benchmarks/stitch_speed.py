"""Stitching speed: CPU of `stitch.run` a visit, this tree against a git revision's stitcher.

Run by hand from the repository root (results go to docs/speed.md by hand)::

    python -m benchmarks.stitch_speed MISSION [MISSION ...] [--against REV] [--rounds 5] [--search all]
    python -m benchmarks.stitch_speed MISSION [MISSION ...] --tail   # exits and describe too

Every visit's images are decoded once, in memory, as build-map decodes them; then, alternating in
one process (the machine may be shared: one process and alternation make the two comparable),
each round stitches every visit with this tree's `pipetopo.geometry.stitch` and with the stitcher
of revision REV (default HEAD: its geometry modules, copied from git into a temporary package),
the one first in even rounds the other first in odd ones. Reported per mission: min and median
over the rounds of the CPU seconds a visit, and how many visits' panoramas (every field, every
pixel, NaN equal to NaN) differ between the two. ``--search all`` sets
``stitch.parallax_search`` (a revision before it existed tried every radius).

``--tail`` times the rest of a visit's geometry as a worker runs it, each side on its own
panoramas (quantised to 8 bits as build-map stores them): ``detect_exits.run`` and the
appearance descriptor (``appearance.describe`` with identification's mode), and counts the
visits whose exits (every field, the profile) or descriptor (values, mask) differ.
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
from pipetopo.geometry import detect_exits, stitch
from pipetopo.mapping import appearance, identify
from pipetopo.mission.folder import load_mission
from pipetopo.mission.images import decode_grey
from pipetopo.pipeline.records import quantise

REPO = Path(__file__).resolve().parents[1]
# The stitcher's own modules; the rest of pipetopo is shared by both sides.
MODULES = ("align", "burst", "composite", "cylinder", "ncc", "panorama", "stitch", "stitch_thesis")
# With --tail: the exit finders and the appearance descriptor as well.
TAIL_MODULES = ("detect_exits", "exits_darkness", "exits_profile", "exits_template")


def revision_stitcher(revision: str, folder: Path, tail: bool = False) -> ModuleType:
    """`stitch` of ``revision``, its geometry modules imported as package ``s1rev`` (with
    ``tail`` also its exit finders and ``s1rev.appearance``, the revision's mapping/appearance.py)."""
    package = folder / "s1rev"
    package.mkdir()
    (package / "__init__.py").write_text("")
    modules = MODULES + TAIL_MODULES if tail else MODULES
    names = "|".join(modules)
    sources = [(name, f"pipetopo/geometry/{name}.py") for name in modules]
    if tail:
        sources.append(("appearance", "pipetopo/mapping/appearance.py"))
    for name, source in sources:
        shown = subprocess.run(
            ["git", "show", f"{revision}:{source}"],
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


def _tail_ms(modules: tuple[ModuleType, ModuleType], panoramas: list[Any], config: Any) -> list[float]:
    """CPU ms a visit of (exits, describe) with ``modules`` (detect_exits, appearance)."""
    spent = [0.0, 0.0]
    for panorama, entry in panoramas:
        _tail_outputs(modules, panorama, entry, config, spent)
    return [t / max(len(panoramas), 1) * 1000.0 for t in spent]


def _tail_outputs(
    modules: tuple[ModuleType, ModuleType], panorama: Any, entry: float, config: Any, spent: list[float]
) -> Any:
    """(exits, descriptor) of one panorama, CPU seconds of each added to ``spent``."""
    exits, appearance = modules
    mode = identify.method_named(config.identify.method).appearance_mode
    start = time.process_time()
    found = exits.run(panorama, config.exits, entry)
    middle = time.process_time()
    args = (panorama.image, panorama.valid, panorama.px_per_deg, panorama.heading_left_deg)
    descriptor = appearance.describe(*args, config.identify, mode)
    spent[0] += middle - start
    spent[1] += time.process_time() - middle
    return found, descriptor


def tail(old_stitch: ModuleType, jobs: list[dict[str, Any]], rounds: int) -> list[str]:
    """Table cells for exits and describe: old and new min / median, and visits differing."""
    config = load_config(overrides=[])
    sides = {
        "old": (importlib.import_module("s1rev.detect_exits"), importlib.import_module("s1rev.appearance")),
        "new": (detect_exits, appearance),
    }
    panoramas: dict[str, list[Any]] = {}
    for name, module in (("old", old_stitch), ("new", stitch)):
        made = [_run(module, job) for job in jobs]  # heading None: the entry pipe at 180°
        panoramas[name] = [
            (dataclasses.replace(p, image=quantise(p.image)), 180.0) for p in made if not isinstance(p, str)
        ]
    differ = [0, 0]
    for (a, entry), (b, _) in zip(panoramas["old"], panoramas["new"], strict=True):
        (found_a, desc_a), (found_b, desc_b) = (
            _tail_outputs(sides["old"], a, entry, config, [0.0, 0.0]),
            _tail_outputs(sides["new"], b, entry, config, [0.0, 0.0]),
        )
        same = [dataclasses.astuple(e) for e in found_a.exits] == [
            dataclasses.astuple(e) for e in found_b.exits
        ]
        differ[0] += not (same and np.array_equal(found_a.profile, found_b.profile))
        differ[1] += not (
            np.array_equal(desc_a.values, desc_b.values) and np.array_equal(desc_a.mask, desc_b.mask)
        )
    times: dict[str, list[list[float]]] = {"old": [], "new": []}
    for round_ in range(rounds):
        for name in ("old", "new") if round_ % 2 == 0 else ("new", "old"):
            times[name].append(_tail_ms(sides[name], panoramas[name], config))
    cells = []
    for stage in range(2):
        old_t, new_t = ([r[stage] for r in times[n]] for n in ("old", "new"))
        cells.append(
            f"{differ[stage]} | {min(old_t):.1f} / {statistics.median(old_t):.1f} ms | "
            f"{min(new_t):.1f} / {statistics.median(new_t):.1f} ms"
        )
    return cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="+")
    parser.add_argument("--against", default="HEAD", help="git revision whose stitcher is timed too")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--search", choices=("all", "nearest-first"), help="stitch.parallax_search")
    parser.add_argument("--tail", action="store_true", help="time exits and describe too")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as folder:
        old = revision_stitcher(args.against, Path(folder), args.tail)
        header = f"| mission | visits | differ | {args.against} min / median | this tree min / median |"
        if args.tail:
            header += " exits differ | old | new | describe differ | old | new |"
        print(header)
        print("|---|---:|---:|---:|---:|" + ("---:|" * 6 if args.tail else ""))
        for path in args.missions:
            jobs = visits(path, [f"stitch.parallax_search={args.search}"] if args.search else [])
            differ = sum(not _same(_run(old, job), _run(stitch, job)) for job in jobs)
            times: dict[str, list[float]] = {"old": [], "new": []}
            for round_ in range(args.rounds):
                # Alternating which goes first: a machine warming up or loaded later favours neither.
                for name in ("old", "new") if round_ % 2 == 0 else ("new", "old"):
                    times[name].append(_cpu_ms(old if name == "old" else stitch, jobs))
            cells = [f"{min(t):.1f} / {statistics.median(t):.1f} ms" for t in (times["old"], times["new"])]
            if args.tail:
                cells += tail(old, jobs, args.rounds)
            print(f"| {Path(path).name} | {len(jobs)} | {differ} | {' | '.join(cells)} |", flush=True)


if __name__ == "__main__":
    main()
