"""Bursts that break their capture pattern: exit headings on rendered missions with faulty bursts.

Run by hand from the repository root (results go to the "Bursts" section of docs/benchmarks.md)::

    python -m benchmarks.bursts                       # held-out seeds (the figures reported)
    python -m benchmarks.bursts --seeds tune          # the seeds the settings were chosen on
    python -m benchmarks.bursts --ncc                 # zero-shift NCC of repeats vs normal pairs
    python -m benchmarks.bursts --static --limit 6    # the repeat check with an overlay, the body
    python -m benchmarks.bursts --good 300 --json F   # the geometry benchmark's good bursts

Missions are simulated (``pipetopo.simulate``) over random layouts of 8 junctions and 2 loops at
320 x 240 (90° field of view), every third burst with a broken pattern: one set with
``simulate.errors.drop_frame_every: 3`` (a frame dropped), one with ``repeat_frame_every: 3``
(the servo stalls for one step: one view twice, the burst one step short of 360°). Each set
mixes 6, 12 and 36 images per burst, and the two camera heads of the geometry benchmark:
optical centre 3 cm in front of the turning axis with pans logged (to 0.05°), or centred optics
with unlogged pans (the stitcher gets ``i * yaw_step`` for the i-th image written, as the
mission reader gives it). The same two sets again under the ``sim-hard`` preset (dark, noisy,
12 unlogged images, 3 cm axis offset, 1° step errors), whose normal bursts (two in three) show
whether the wide search is taken in by chance peaks. Every visit is stitched from what the
mission holds (images, pans, frames.csv times) and its exits found; exit headings are scored
against the rendered scene with the visit's true body heading (so IMU drift does not count),
matched by the optimal assignment of the geometry benchmark. Four stitchers: the default
configuration; the same without capture times (a mission without frames.csv times: repeats and
the wide search alone); the default with the wide search off; and the stitcher before the
burst work (no times, no repeat check, no wide search).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.geometry import _stats
from benchmarks.report import add_doc_option, section
from pipetopo.config import Config, StitchConfig, load_config
from pipetopo.errors import StageError
from pipetopo.evaluate.assign import assign_headings
from pipetopo.geometry import align, burst, burst_images, burst_repeats, detect_exits, stitch
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate

SEEDS = {"tune": range(100, 112), "held-out": range(500, 512)}
HEADS = ((6, True), (12, False), (36, True), (6, False), (12, True), (36, False))
# Fault sets: (name, preset or None, fault).
SETS = (
    ("drop", None, "drop"),
    ("repeat", None, "repeat"),
    ("sim-hard drop", "sim-hard", "drop"),
    ("sim-hard repeat", "sim-hard", "repeat"),
)


def mission_config(seed: int, fault: str, preset: str | None = None) -> Config:
    """The simulator settings of one mission: images and camera head from the seed (the
    preset's own under ``preset``)."""
    overrides = [f"simulate.errors.{'drop' if fault == 'drop' else 'repeat'}_frame_every=3"]
    if preset is not None:
        return load_config((preset,), overrides)
    images, logged = HEADS[seed % len(HEADS)]
    overrides += [
        f"simulate.capture.images={images}",
        f"simulate.capture.yaw_step_deg={360.0 / images}",
        f"simulate.capture.log_pan={'true' if logged else 'false'}",
        f"simulate.capture.axis_offset_m={0.03 if logged else 0.0}",
    ]
    return load_config((), overrides)


def stitchers(config: StitchConfig) -> dict[str, tuple[StitchConfig, bool]]:
    """Name -> (stitch settings, whether capture times are given)."""
    before = dataclasses.replace(config, wide_search=False, repeat_ncc=1.0, repeat_pan_fraction=0.0)
    return {
        "default": (config, True),
        "default, no capture times": (config, False),
        "default, wide search off": (dataclasses.replace(config, wide_search=False), True),
        "before (nominal pattern)": (before, False),
    }


def run_mission(job: tuple[int, str, str, str | None, tuple[str, ...]]) -> list[dict[str, Any]]:
    """Every visit of one simulated mission, stitched by the stitchers named and scored."""
    seed, label, fault, preset, names = job
    cv2.setNumThreads(1)
    config = mission_config(seed, fault, preset)
    layout = random_layout(8, 2, seed)
    sim = simulate(layout, config, seed)
    settings = config.simulate
    rows = []
    for visit in sim.visits:
        images = sim.images(visit)
        faulty = len(images) != settings.capture.images or np.any(np.abs(np.diff(visit.pans_deg)) < 1e-9)
        if visit.pans_logged_deg is not None:
            pans, logged = np.asarray(visit.pans_logged_deg), True
        else:
            pans, logged = np.arange(len(images)) * settings.capture.yaw_step_deg, False
        truth = np.mod([p.heading_deg for p in visit.scene.pipes], 360.0)
        row: dict[str, Any] = {
            "seed": seed,
            "fault": fault,
            "set": label,
            "visit": visit.name,
            "faulty": bool(faulty),
            "images": settings.capture.images,
            "logged": logged,
            "methods": {},
        }
        for name, (stitch_config, with_times) in stitchers(config.stitch).items():
            if name not in names:
                continue
            start = time.process_time()
            try:
                panorama = stitch.run(
                    images,
                    pans,
                    sim.camera,
                    visit.body_heading_deg,
                    stitch_config,
                    visit.name,
                    pan_logged=logged,
                    axis_offset_m=sim.capture.axis_offset_m,
                    times_s=visit.frame_times_s if with_times else None,
                )
            except StageError as err:
                row["methods"][name] = {"failed": str(err)}
                continue
            found = detect_exits.run(panorama, config.exits, visit.body_heading_deg + 180.0)
            seconds = time.process_time() - start
            detected, matched, errors = assign_headings(np.array(found.headings_deg), truth)
            yaw = np.abs(np.array(panorama.image_yaw_deg) - np.asarray(visit.pans_deg))
            row["methods"][name] = {
                "errors": [float(e) for e in errors],
                "missed": int(truth.size - matched.size),
                "spurious": int(len(found.headings_deg) - detected.size),
                "yaw": [float(v) for v in yaw],
                "closes": panorama.closes_circle,
                "seconds": seconds,
                "wide": sum("wide search" in w or "no overlap bridges" in w for w in panorama.warnings),
                "repeats_seen": sum(
                    "repeats image" in w or "at the pan of image" in w for w in panorama.warnings
                ),
            }
        rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown rows: per preset, stitcher and faulty/normal visits."""
    lines = [
        "| stitcher | visits | visits stitched | exit count correct "
        "| exit heading error median / p95 / max (deg) | image yaw error p95 (deg) "
        "| flagged as not closing | steps changed by the wide search | s/visit |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    names = stitchers(load_config().stitch)
    groups = [(preset, name) for preset in ("default preset", "sim-hard") for name in names]
    for preset, name in groups:
        hard = preset == "sim-hard"
        for label, keep in (
            ("dropped frame", lambda r: r["faulty"] and r["fault"] == "drop"),
            ("stalled servo", lambda r: r["faulty"] and r["fault"] == "repeat"),
            ("normal bursts of the same missions", lambda r: not r["faulty"]),
        ):
            chosen = [
                r["methods"][name]
                for r in rows
                if keep(r) and r.get("set", "").startswith("sim-hard") == hard and name in r["methods"]
            ]
            done = [m for m in chosen if "failed" not in m]
            if not chosen:
                continue
            correct = sum(1 for m in done if m["missed"] == 0 and m["spurious"] == 0)
            yaws = [v for m in done for v in m["yaw"]]
            share = 100 * correct / len(chosen)
            lines.append(
                f"| {preset}, {name}: {label} | {len(chosen)} | {len(done)} | {correct} ({share:.1f} %) "
                f"| {_stats([e for m in done for e in m['errors']])} "
                f"| {np.percentile(yaws, 95):.2f} | {sum(not m['closes'] for m in done)} "
                f"| {sum(m.get('wide', 0) > 0 for m in done)} "
                f"| {np.mean([m['seconds'] for m in done]):.3f} |"
            )
    return lines


def ncc_study(seeds: range) -> list[str]:
    """Zero-shift NCC of the band-passed images of a stall's repeat against normal neighbours."""
    repeats, normal = [], []
    for seed in seeds:
        config = mission_config(seed, "repeat")
        sim = simulate(random_layout(8, 2, seed), config, seed)
        for visit in sim.visits:
            images = [np.asarray(i, dtype=np.float32) / 255.0 for i in sim.images(visit)]
            scale = align.align_scale(sim.camera, config.stitch)
            bands = stitch.alignment_bands(images, range(len(images)), sim.camera, config.stitch, scale)
            steps = np.diff(visit.pans_deg)
            for i in range(len(images) - 1):
                value = burst_repeats.zero_shift_ncc(bands[i], bands[i + 1])
                (repeats if abs(steps[i]) < 1e-9 else normal).append(value)
    return [
        f"repeats: {len(repeats)}, zero-shift NCC min {min(repeats):.3f}, 1st percentile "
        f"{np.percentile(repeats, 1):.3f}, median {np.median(repeats):.3f}",
        f"normal consecutive pairs: {len(normal)}, max {max(normal):.3f}, 99th percentile "
        f"{np.percentile(normal, 99):.3f}, median {np.median(normal):.3f}",
    ]


def _overlaid(image: np.ndarray) -> np.ndarray:
    """HU4's burned-in text overlay (date, run, distance; white), as real sewer CCTV has one."""
    image = image.copy()
    for text, origin in (("2026-03-02 12:34  RUN3  MH12->MH13", (5, 15)), ("DIST 012.4m", (5, 60))):
        cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1)
    return image


def static_study(seeds: range, preset: str | None) -> list[str]:
    """The repeat check (``plan_burst`` as the stitcher calls it, and without the scale: the
    zero-shift NCC alone) on stalled-servo missions as they are, with an overlay burned in and
    with ``occluded_bottom`` dropped: stalls found, and images of normal bursts taken for repeats."""
    counts: dict[str, list[int]] = {}
    for seed in seeds:
        config = mission_config(seed, "repeat", preset)
        sim = simulate(random_layout(8, 2, seed), config, seed)
        for visit in sim.visits:
            images = [np.asarray(i) for i in sim.images(visit)]
            if images[0].dtype != np.uint8:  # the overlay is burned in as 8-bit levels
                images = [np.clip(np.rint(i * 255), 0, 255).astype(np.uint8) for i in images]
            logged = visit.pans_logged_deg is not None
            pans = (
                np.asarray(visit.pans_logged_deg)
                if logged
                else np.arange(len(images)) * config.simulate.capture.yaw_step_deg
            )
            stalls = {j + 1 for j, s in enumerate(np.diff(visit.pans_deg)) if abs(s) < 1e-9}
            for variant in ("plain", "overlay", "body"):
                camera = sim.camera
                if variant == "body":
                    camera = dataclasses.replace(camera, occluded_bottom=0.0)
                shots = [_overlaid(i) for i in images] if variant == "overlay" else images
                band_scale = align.align_scale(camera, config.stitch)
                _, usable, bands = burst_images.screen_images(shots, camera, config.stitch, band_scale, [])
                count = counts.setdefault(variant, [0, 0, 0, 0, 0])
                count[0] += len(stalls)
                for k, scale in ((1, None), (3, band_scale)):
                    plan = burst.plan_burst(pans, None, logged, bands, usable, config.stitch, scale)
                    found = {image for image, _ in plan.repeats}
                    count[k] += len(found & stalls)
                    count[k + 1] += len(found - stalls)
    return [
        f"{variant}: stalls {c[0]}, found {c[1]} -> {c[3]}; normal images taken for repeats {c[2]} -> {c[4]} "
        "(zero-shift NCC alone -> the check)"
        for variant, c in counts.items()
    ]


def good_visit(index: int) -> dict[str, Any]:
    """Visit ``index`` of the geometry benchmark's mix (good bursts), default stitch + exits."""
    from benchmarks.geometry import CAMERA, render_case

    cv2.setNumThreads(1)
    config = load_config()
    case, _, visit, pans, axis_offset = render_case(index)
    start = time.process_time()
    panorama = stitch.run(
        visit.images,
        pans,
        CAMERA,
        visit.body_heading_deg,
        config.stitch,
        str(index),
        pan_logged=case["parallax"],
        axis_offset_m=axis_offset,
    )
    found = detect_exits.run(panorama, config.exits, visit.body_heading_deg + 180.0)
    seconds = time.process_time() - start
    detected, matched, errors = assign_headings(np.array(found.headings_deg), visit.exit_headings_deg)
    return {
        "index": index,
        "errors": [float(e) for e in errors],
        "missed": int(visit.exit_headings_deg.size - matched.size),
        "spurious": int(len(found.headings_deg) - detected.size),
        "yaw": [float(v) for v in panorama.image_yaw_deg],
        "seconds": seconds,
        "warnings": list(panorama.warnings),
        "closes": panorama.closes_circle,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", choices=sorted(SEEDS), default="held-out")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--limit", type=int, help="only the first N seeds of the set")
    parser.add_argument("--offset", type=int, default=0, help="skip the first N seeds of the set")
    parser.add_argument(
        "--sets",
        default=",".join(name for name, _, _ in SETS),
        help="fault sets, comma-separated (default: all)",
    )
    parser.add_argument("--stitchers", help="stitchers per set, 'SET=NAME;NAME/SET=...' (default: every one)")
    parser.add_argument("--ncc", action="store_true", help="only the repeat NCC study")
    parser.add_argument(
        "--static", action="store_true", help="only the repeat check with an overlay and the body in view"
    )
    parser.add_argument("--preset", help="--static: the missions' preset (default: the default mix)")
    parser.add_argument(
        "--good", type=int, default=0, help="only the first N visits of the geometry benchmark (good bursts)"
    )
    parser.add_argument("--json", type=Path, help="write the per-visit results here")
    parser.add_argument("--from-json", type=Path, help="report the results of an earlier --json run")
    add_doc_option(parser)
    args = parser.parse_args()
    seeds = SEEDS[args.seeds]
    seeds = seeds[args.offset : args.offset + args.limit if args.limit else None]
    if args.good:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            good = pool.map(good_visit, range(args.good), chunksize=4)
        errors = [e for r in good for e in r["errors"]]
        correct = sum(1 for r in good if r["missed"] == 0 and r["spurious"] == 0)
        print(
            f"{len(good)} good bursts: exit count correct {correct}, heading error {_stats(errors)}, "
            f"not closing {sum(not r['closes'] for r in good)}, "
            f"s/visit {np.mean([r['seconds'] for r in good]):.3f}"
        )
        if args.json:
            args.json.write_text(json.dumps(good))
        return
    if args.ncc:
        print("\n".join(ncc_study(seeds)))
        return
    if args.static:
        print("\n".join(static_study(seeds, args.preset)))
        return
    started = time.perf_counter()
    every = tuple(stitchers(load_config().stitch))
    chosen = dict(item.split("=", 1) for item in args.stitchers.split("/")) if args.stitchers else {}
    wanted = args.sets.split(",")
    jobs = [
        (seed, label, fault, preset, tuple(chosen[label].split(";")) if label in chosen else every)
        for seed in seeds
        for label, preset, fault in SETS
        if label in wanted
    ]
    rows: list[dict[str, Any]] = []
    if args.from_json:
        rows = json.loads(args.from_json.read_text())
        jobs = sorted({(r["seed"], r["set"]) for r in rows})
    else:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            # Written as each mission ends: a long run cut short keeps what it measured.
            for mission in pool.imap(run_mission, jobs, chunksize=1):
                rows.extend(mission)
                if args.json:
                    args.json.write_text(json.dumps(rows))
    for row in rows:
        method = row["methods"]["default"]
        if "failed" in method or method["missed"] or method["spurious"]:
            print(
                f"default wrong: {row['set']} seed {row['seed']} visit {row['visit']} "
                f"faulty {row['faulty']} {row['images']} images logged {row['logged']}: {method}",
                file=sys.stderr,
            )
    with section("bursts", not args.no_doc):
        date = datetime.date.today().isoformat()
        print(
            f"## Bursts that break their pattern (`benchmarks/bursts.py --seeds {args.seeds}`, {date}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print("\n".join(table(rows)))
        stalls = [r for r in rows if r["faulty"] and r["fault"] == "repeat" and r["set"] == "repeat"]
        seen = sum(r["methods"]["default"].get("repeats_seen", 0) > 0 for r in stalls)
        false = sum(r["methods"]["default"].get("repeats_seen", 0) for r in rows if not r["faulty"])
        print(
            f"\nRepeats seen (by NCC or logged pan) in {seen} of {len(stalls)} stalled bursts; "
            f"{false} images of normal bursts taken for repeats."
        )
        done = sorted({r["seed"] for r in rows})
        missions = len({(r["seed"], r["set"]) for r in rows})
        print(
            f"\n{missions} missions, seeds {done[0]}-{done[-1]}; wall time "
            f"{time.perf_counter() - started:.0f} s."
        )


if __name__ == "__main__":
    main()
