"""Stitcher against stitcher on the same renders: a git revision's and this tree's, scored alike.

Run by hand from the repository root (results go to docs/speed.md by hand)::

    python -m benchmarks.stitch_paired --set geometry --seeds tune --visits 120
    python -m benchmarks.stitch_paired --set geometry --seeds held-out --visits 120
    python -m benchmarks.stitch_paired --set bursts --seeds tune --limit 2

For a change of the stitcher that alters pixels slightly (docs/speed.md): both stitchers get the
very same bursts, and this tree's exit finder runs on both panoramas, so any difference in the
figures is the stitcher's. ``--set geometry``: the geometry benchmark's mix
(``benchmarks.geometry.render_case``; tune = its own seeds 90000+, held-out = 590000+, a base
no threshold was chosen on). ``--set bursts``: the bursts benchmark's simulated missions with
faulty bursts (``benchmarks.bursts``; tune seeds 100+, held-out 500+; every fault set, the
default stitcher with capture times). Reported per set: visits, panoramas identical, exit count
right, heading error median / p95 / max, yaw error median / p95 / max (geometry: |estimated -
true pan|, as the geometry benchmark; bursts: the same against the visit's true pans), abs loop
residual median, bursts closing the circle, and ``stitch.run``'s CPU a visit (one process,
alternating which stitcher runs first).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from benchmarks import bursts, geometry
from benchmarks.stitch_speed import revision_stitcher
from pipetopo.config import default_config
from pipetopo.errors import StageError
from pipetopo.evaluate.assign import assign_headings
from pipetopo.geometry import detect_exits, stitch
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.scenes import heading_errors

GEOMETRY_SEEDS = {"tune": 90_000, "held-out": 590_000}


def geometry_bursts(seeds: str, visits: int) -> Any:
    """(stitch.run keyword arguments, true exit headings, true pans, exits config) per visit."""
    config = default_config()  # read once: a run outlasts edits of the working tree's files
    for index in range(visits):
        case, _, visit, pans, axis_offset = geometry.render_case(
            index, seed_base=GEOMETRY_SEEDS[seeds], config=config
        )
        job = {
            "images": visit.images,
            "pans_deg": pans,
            "camera": geometry.CAMERA,
            "heading_deg": visit.body_heading_deg,
            "config": config.stitch,
            "visit": str(index),
            "pan_logged": case["parallax"],
            "axis_offset_m": axis_offset,
        }
        yield job, np.asarray(visit.exit_headings_deg), np.asarray(visit.true_pans_deg), config.exits


def mission_bursts(seeds: str, limit: int) -> Any:
    """The same for every visit of the bursts benchmark's missions (every fault set)."""
    missions = [
        (seed, label, bursts.mission_config(seed, fault, preset))  # read once, as above
        for seed, (label, preset, fault) in itertools.product(list(bursts.SEEDS[seeds])[:limit], bursts.SETS)
    ]
    for seed, label, config in missions:
        sim = simulate(random_layout(8, 2, seed), config, seed)
        step = config.simulate.capture.yaw_step_deg
        for visit in sim.visits:
            images = sim.images(visit)
            if visit.pans_logged_deg is not None:
                pans, logged = np.asarray(visit.pans_logged_deg), True
            else:
                pans, logged = np.arange(len(images)) * step, False
            job = {
                "images": images,
                "pans_deg": pans,
                "camera": sim.camera,
                "heading_deg": visit.body_heading_deg,
                "config": config.stitch,
                "visit": f"{label}/{seed}/{visit.name}",
                "pan_logged": logged,
                "axis_offset_m": sim.capture.axis_offset_m,
                "times_s": visit.frame_times_s,
            }
            truth = np.mod([p.heading_deg for p in visit.scene.pipes], 360.0)
            yield job, truth, np.asarray(visit.pans_deg), config.exits


def _score(
    panorama: Any, job: dict[str, Any], truth: np.ndarray, pans: np.ndarray, exits: Any
) -> dict[str, Any]:
    if isinstance(panorama, StageError):
        return {"failed": str(panorama)}
    found = detect_exits.run(panorama, exits, job["heading_deg"] + 180.0)
    if "times_s" in job:  # the bursts benchmark's scoring
        detected, matched, errors = assign_headings(np.array(found.headings_deg), truth)
        count_ok = matched.size == truth.size and detected.size == len(found.headings_deg)
    else:
        errors, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
        count_ok = missed == 0 and spurious == 0
    return {
        "count_ok": bool(count_ok),
        "errors": [float(e) for e in errors],
        "yaw": [float(v) for v in np.abs(np.array(panorama.image_yaw_deg) - pans)],
        "residual": abs(float(panorama.loop_residual_deg)),
        "closes": bool(panorama.closes_circle),
    }


def _stitch(module: ModuleType, job: dict[str, Any]) -> tuple[Any, float]:
    start = time.process_time()
    try:
        result = module.run(**job)
    except StageError as err:
        result = err
    return result, time.process_time() - start


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, StageError) or isinstance(b, StageError):
        return str(a) == str(b)
    return bool(np.array_equal(a.image, b.image) and np.array_equal(a.valid, b.valid)) and (
        a.image_yaw_deg == b.image_yaw_deg and a.warnings == b.warnings
    )


def _stats(values: list[float]) -> str:
    if not values:
        return "-"
    return " / ".join(f"{v:.2f}" for v in (np.median(values), np.percentile(values, 95), max(values)))


def row(name: str, scores: list[dict[str, Any]], seconds: list[float]) -> str:
    done = [s for s in scores if "failed" not in s]
    errors = [e for s in done for e in s["errors"]]
    yaws = [y for s in done for y in s["yaw"]]
    residual = statistics.median([s["residual"] for s in done]) if done else float("nan")
    return (
        f"{name} | {sum(s['count_ok'] for s in done)} | {_stats(errors)} | {_stats(yaws)} | "
        f"{residual:.2f} | {sum(s['closes'] for s in done)} | {1000 * statistics.mean(seconds):.1f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=("geometry", "bursts"), default="geometry")
    parser.add_argument("--seeds", choices=("tune", "held-out"), default="tune")
    parser.add_argument("--visits", type=int, default=120, help="geometry: visits of the mix")
    parser.add_argument("--limit", type=int, default=2, help="bursts: seeds of the set")
    parser.add_argument("--against", default="HEAD", help="git revision whose stitcher is compared")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    source = (
        geometry_bursts(args.seeds, args.visits)
        if args.set == "geometry"
        else mission_bursts(args.seeds, args.limit)
    )
    scores: dict[str, list[dict[str, Any]]] = {"old": [], "new": []}
    seconds: dict[str, list[float]] = {"old": [], "new": []}
    same = 0
    with tempfile.TemporaryDirectory() as folder:
        old = revision_stitcher(args.against, Path(folder))
        for number, (job, truth, pans, exits) in enumerate(source):
            made = {}
            for name in ("old", "new") if number % 2 == 0 else ("new", "old"):
                made[name], spent = _stitch(old if name == "old" else stitch, job)
                seconds[name].append(spent)
                scores[name].append(_score(made[name], job, truth, pans, exits))
            same += _same(made["old"], made["new"])
    visits = len(scores["old"])
    print(f"{args.set}, {args.seeds} seeds: {visits} visits, {same} panoramas identical")
    print(
        "| stitcher | exit count right | heading error median / p95 / max (deg) | "
        "yaw error median / p95 / max (deg) | abs loop residual median (deg) | closes | stitch CPU a visit |"
    )
    print("|---|---:|---|---|---:|---:|---:|")
    for name, label in (("old", args.against), ("new", "this tree")):
        print(f"| {row(label, scores[name], seconds[name])} |")
    print(paired(scores["old"], scores["new"]))


def paired(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> str:
    """Exit by exit, on visits both count right: how this tree's heading errors differ."""
    changes = [
        b - a
        for x, y in zip(old, new, strict=True)
        if x.get("count_ok") and y.get("count_ok") and len(x["errors"]) == len(y["errors"])
        for a, b in zip(x["errors"], y["errors"], strict=True)
    ]
    if not changes:
        return "no exits both count right"
    change = np.array(changes)
    return (
        f"paired, {change.size} exits: heading error change mean {change.mean():+.4f}°, "
        f"|change| median {np.median(np.abs(change)):.4f}° / max {np.abs(change).max():.3f}°; "
        f"better {int(np.sum(change < -1e-9))}, worse {int(np.sum(change > 1e-9))}, "
        f"same {int(np.sum(np.abs(change) <= 1e-9))}"
    )


if __name__ == "__main__":
    main()
