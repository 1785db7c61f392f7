"""Which single-panorama cues tell a spurious exit (a wall mark) from a true one?

Run by hand from the repository root (results go to the geometry section of docs/benchmarks.md)::

    python -m benchmarks.exit_cues                  # 3 sets of 300 visits, 2 worker processes
    python -m benchmarks.exit_cues --visits 60

The visits are the geometry benchmark's mix (``benchmarks/geometry.py``) on three sets of seeds:
the benchmark's own, another set, and a set whose walls carry real CCTV frames (where
../shared/data/sewer-cctv is present). The default detector runs on each; its exits are matched
to the true ones (optimal assignment on circular distance), and every exit left unmatched is
spurious. For each exit it measures:

darkness
    How far below the lit walls the exit's core lies at the horizon (natural log): the row's
    upper quartile less the core's mean log brightness, rows within 2 of the horizon.
aspect
    ``exits.max_aspect``'s ratio: the core's vertical extent at half that darkness over its width.
wall contrast
    The core's mean darkness (a square of half the exit's width, on the horizon) over the
    darkest square of that size on the wall away from the horizon and from every exit's
    columns: a constant-false-alarm-rate test against the visit's own wall marks.
size vs entry
    tan(width / 2) of the exit over that of the entry pipe's exit (the one nearest the entry
    heading): every opening of a junction lies at about the same distance from the camera, so
    the ratio follows the pipes' diameters. The entry pipe's exit is the one the detector's
    wall-mark test takes (``exits_darkness.entry_exit_index``: within 30° of the entry heading);
    where there is none, both ratios are left out.
darkness vs entry
    The exit's darkness over that of the entry pipe's exit: the robot came in by that pipe, so
    it is an open pipe end on this very panorama, and its far field is as dark as this visit's
    camera, lamp and noise let an open end be; a mark on the wall is darker than the wall only
    by its albedo.
rim sectors
    Of 8 sectors of the ring 1.3-1.8 radii out from the exit's centre (on the horizon), the
    fraction whose mean darkness is under half the core's (r < 0.5 radii; the radius is half
    the exit's width; darkness smoothed at radius / 8): a hole in a lit wall is ringed by wall.
sharpness
    Darkness at 0.6-0.8 radii less that at 1.2-1.4 radii, over the core's: a mouth has a rim, a
    stain may fade out.
uniformity
    The standard deviation of the smoothed darkness within 0.7 radii over its mean: a far field
    is even, a cluster of spots is not.
confidence
    The detector's own.

For each cue: its range over the true exits, its value at every spurious exit, and how many
true exits the best single threshold that rejects every spurious exit would lose.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import multiprocessing
import os
import platform
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.geometry import CAMERA, SHARED_PHOTOS, render_case
from benchmarks.report import add_doc_option, section
from pipetopo.config import default_config
from pipetopo.evaluate.assign import assign_headings
from pipetopo.geometry import detect_exits, exits_darkness, exits_profile, stitch
from pipetopo.geometry.exits_profile import band_profile

CUES = (
    "darkness",
    "darkness vs entry",
    "aspect",
    "wall contrast",
    "size vs entry",
    "rim sectors",
    "sharpness",
    "uniformity",
    "confidence",
)


def _shape_cues(
    darkness: np.ndarray, valid: np.ndarray, column: int, horizon: int, width_px: float
) -> tuple[float, float, float]:
    """(rim sectors, sharpness, uniformity) of the dark disc centred on (horizon, column).

    rim sectors: the fraction of 8 sectors of the ring 1.3-1.8 radii out whose mean darkness is
    under half the core's (r < 0.5 radii); sharpness: (darkness at 0.6-0.8 radii - at 1.2-1.4
    radii) over the core's; uniformity: the core's (r < 0.7 radii) standard deviation over its mean.
    """
    radius = max(width_px / 2.0, 2.0)
    half = int(math.ceil(2.0 * radius)) + 2
    columns = np.arange(column - half, column + half + 1) % darkness.shape[1]
    row0, row1 = max(0, horizon - half), min(darkness.shape[0], horizon + half + 1)
    patch = darkness[row0:row1][:, columns]
    known = valid[row0:row1][:, columns].astype(np.float64)
    sigma = max(1.0, radius / 8.0)
    smooth = cv2.GaussianBlur(patch * known, (0, 0), sigma)
    weight = cv2.GaussianBlur(known, (0, 0), sigma)
    with np.errstate(invalid="ignore", divide="ignore"):
        smooth = np.where(weight > 0.5, smooth / weight, np.nan)
    dy, dx = np.mgrid[row0 - horizon : row1 - horizon, -half : half + 1]
    r = np.hypot(dy, dx) / radius
    angle = np.arctan2(dy, dx)

    def mean(mask: np.ndarray) -> float:
        values = smooth[mask & np.isfinite(smooth)]
        return float(values.mean()) if values.size else math.nan

    core = mean(r < 0.5)
    if not core > 0:
        return math.nan, math.nan, math.nan
    sectors = []
    for k in range(8):
        lo = -math.pi + k * math.pi / 4.0
        value = mean((r > 1.3) & (r < 1.8) & (angle >= lo) & (angle < lo + math.pi / 4.0))
        if math.isfinite(value):
            sectors.append(value < 0.5 * core)
    rim = float(np.mean(sectors)) if sectors else math.nan
    sharp = (mean((r > 0.6) & (r < 0.8)) - mean((r > 1.2) & (r < 1.4))) / core
    inner = smooth[(r < 0.7) & np.isfinite(smooth)]
    uniform = float(inner.std() / inner.mean()) if inner.size and inner.mean() > 0 else math.nan
    return rim, sharp, uniform


def measure_visit(job: tuple[int, str | None, int]) -> dict[str, Any]:
    """Render one visit, detect its exits with and without the wall-mark test, and measure every
    cue of each exit found without it."""
    index, photos, seed_base = job
    cv2.setNumThreads(1)
    config = default_config()
    case, scene, visit, pans, axis_offset = render_case(index, photos, seed_base)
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
    entry = float(np.mod(visit.body_heading_deg + 180.0, 360.0))
    without = dataclasses.replace(config.exits, wall_mark_entry_ratio=0.0)
    found = detect_exits.run(panorama, without, entry)
    with_test = detect_exits.run(panorama, config.exits, entry)
    truth = visit.exit_headings_deg
    result: dict[str, Any] = {
        "set": seed_base,
        "index": index,
        "ok_without": found.count == truth.size,
        "ok_with": with_test.count == truth.size,
        "exits": [],
    }
    if not found.exits:
        return result
    matched = np.zeros(found.count, dtype=bool)
    matched[assign_headings(np.array(found.headings_deg), truth)[0]] = True

    brightness, _ = band_profile(panorama, config.exits.band_deg, config.exits.min_valid_fraction)
    rows = exits_darkness.RowDarkness(panorama, exits_profile.log_floor(brightness))
    darkness, valid = rows.image_darkness()
    centres = [
        int(round(float(panorama.heading_column(e.heading_deg)))) % panorama.width for e in found.exits
    ]
    widths = [e.width_deg * panorama.px_per_deg for e in found.exits]
    # As the detector's test takes it: None where no exit lies within reach of the entry heading.
    entry_index = exits_darkness.entry_exit_index(found.headings_deg, entry)
    exit_darkness = [rows.horizon_darkness(c, w) for c, w in zip(centres, widths, strict=True)]
    reference = math.nan if entry_index is None else exit_darkness[entry_index]

    for k, exit_ in enumerate(found.exits):
        column, width_px = centres[k], widths[k]
        rim, sharp, uniform = _shape_cues(darkness, valid, column, rows.horizon, width_px)
        if entry_index is None or k == entry_index:
            size_ratio = against_entry = math.nan
        else:
            entry_width = found.exits[entry_index].width_deg
            size_ratio = math.tan(math.radians(exit_.width_deg / 2.0)) / math.tan(
                math.radians(entry_width / 2.0)
            )
            against_entry = exit_darkness[k] / reference if reference > 0 else math.nan
        result["exits"].append(
            {
                "set": seed_base,
                "index": index,
                "chamber": scene.chamber,
                "dark": case["dark"],
                "true": bool(matched[k]),
                "heading": exit_.heading_deg,
                "width_deg": exit_.width_deg,
                "darkness": exit_darkness[k],
                "darkness vs entry": against_entry,
                "aspect": rows.extent_px(column, width_px) / width_px,
                "wall contrast": exits_darkness.wall_contrast(
                    darkness, valid, rows.horizon, column, width_px, centres, widths
                ),
                "size vs entry": size_ratio,
                "confidence": exit_.confidence,
                "rim sectors": rim,
                "sharpness": sharp,
                "uniformity": uniform,
            }
        )
    return result


def threshold_cost(true_values: np.ndarray, spurious_values: np.ndarray) -> tuple[int, str]:
    """True exits lost by the best one-sided threshold that rejects every spurious exit."""
    true_values = true_values[np.isfinite(true_values)]
    spurious_values = spurious_values[np.isfinite(spurious_values)]
    if spurious_values.size == 0:
        return 0, "-"
    keep_above = int(np.sum(true_values <= spurious_values.max()))  # exits need a value above t
    keep_below = int(np.sum(true_values >= spurious_values.min()))  # exits need a value below t
    return (keep_above, "above") if keep_above <= keep_below else (keep_below, "below")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visits", type=int, default=300, help="visits per set")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--photos",
        type=Path,
        default=SHARED_PHOTOS if SHARED_PHOTOS.is_dir() else None,
        help="folder of CCTV frames for the photo-walled sets",
    )
    parser.add_argument(
        "--sets",
        nargs="+",
        default=["90000", "190000", "photos:290000"],
        help="seed bases of the sets; 'photos:' before one textures its walls with --photos "
        "(default: the benchmark's own, another set, and a CCTV-walled set)",
    )
    parser.add_argument("--dump", type=Path, help="also write every exit's cues to this JSON file")
    add_doc_option(parser)
    args = parser.parse_args()
    sets: list[tuple[str | None, int]] = []
    for name in args.sets:
        photos, _, seed = name.rpartition(":")
        if photos and not args.photos:
            print(f"skipping set {name}: no --photos folder (../shared/data/sewer-cctv is absent)")
            continue
        sets.append((str(args.photos) if photos else None, int(seed)))
    jobs = [(i, photos, seed_base) for photos, seed_base in sets for i in range(args.visits)]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        visits = pool.map(measure_visit, jobs, chunksize=4)
    exits = [e for visit in visits for e in visit["exits"]]
    if args.dump:
        args.dump.write_text(json.dumps(visits, indent=1))
    true = [e for e in exits if e["true"]]
    spurious = [e for e in exits if not e["true"]]
    with section("exit_cues", not args.no_doc):
        date = datetime.date.today().isoformat()
        print(
            f"## Exit cues (`benchmarks/exit_cues.py`, {date}, {platform.machine()}, "
            f"{os.cpu_count()} cores, "
            f"Python {platform.python_version()})\n"
        )
        print(
            f"{len(jobs)} visits in {len(sets)} sets of {args.visits}; without the wall-mark test, "
            f"{len(true)} true exits detected and {len(spurious)} spurious:\n"
        )
        for e in spurious:
            print(
                f"- set {e['set']} visit {e['index']} ({e['chamber']}, {'dark' if e['dark'] else 'lit'}): "
                f"{e['heading']:.1f} deg, {e['width_deg']:.1f} deg wide"
            )
        print("\nExit count right per set, without / with the wall-mark test (`exits.wall_mark_*`):\n")
        print("| set | visits | without | with |")
        print("|---|---|---|---|")
        for photos, seed_base in sets:
            mine = [v for v in visits if v["set"] == seed_base]
            print(
                f"| {seed_base}{' (CCTV walls)' if photos else ''} | {len(mine)} | "
                f"{sum(v['ok_without'] for v in mine)} | {sum(v['ok_with'] for v in mine)} |"
            )
        print(
            "\n| cue | true exits: min / 1st pct / median / max | spurious exits | true exits lost "
            "by a threshold rejecting every spurious one |"
        )
        print("|---|---|---|---|")
        for cue in CUES:
            values = np.array([e[cue] for e in true], dtype=np.float64)
            finite = values[np.isfinite(values)]
            bad = np.array([e[cue] for e in spurious], dtype=np.float64)
            lost, side = threshold_cost(values, bad)
            stats = " / ".join(
                f"{v:.2f}" if v < 1000 else "> 1000"  # a wall with no dark patch
                for v in (finite.min(), np.percentile(finite, 1), np.median(finite), finite.max())
            )
            print(
                f"| {cue} | {stats} | {', '.join(f'{v:.2f}' for v in bad)} | {lost} of {finite.size} "
                f"(keeping exits {side}) |"
            )
        exits_config = default_config().exits
        ratio, contrast = exits_config.wall_mark_entry_ratio, exits_config.wall_mark_contrast
        under = [e for e in exits if e["darkness vs entry"] < ratio and e["wall contrast"] < contrast]
        print(
            f"\nUnder both `wall_mark_entry_ratio` ({ratio}) and `wall_mark_contrast` ({contrast}): "
            f"{sum(e['true'] for e in under)} of {len(true)} true exits, "
            f"{sum(not e['true'] for e in under)} of {len(spurious)} spurious."
        )


if __name__ == "__main__":
    main()
