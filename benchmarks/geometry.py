"""Geometry benchmark: stitching and exit detection on rendered junctions with known exits.

Run by hand from the repository root (results go to the geometry section of docs/benchmarks.md)::

    python -m benchmarks.geometry                 # 300 visits, 2 worker processes
    python -m benchmarks.geometry --visits 60 --workers 1

Every visit is a random junction (1 to 5 pipes, a quarter with a 45° branch, 40 % manholes,
three materials, sediment, joints), rendered at 320 x 240 (90° field of view, bottom 15 % hidden
by the robot body) from a stop up to 3 cm off-centre, with 6, 12 or 36 images per burst; a
third with a weak lamp and three times the sensor noise (dark and noisy). Half the visits have
the simulator's default camera head (optical centre 3 cm in front of the turning axis, pans
logged to 0.05°), half a centred optical centre with unlogged pans (true steps off nominal by
0.3° each). On the same bursts: the defaults (stitch cylinder + exits profile), the thesis
baselines (stitch thesis + exits template), the two crossed combinations, and OpenCV's
cv2.Stitcher in PANORAMA mode (success = a panorama using every image; its yaw error from its
estimated camera rotations). Times are per visit on one core (cv2.setNumThreads(1)), images in
memory (decoding is not included); a separate run times the default at 640 x 480, 12 images.
Where ../shared/data/sewer-cctv is present (or ``--photos DIR``), 100 more visits of the same
mix, other seeds, have walls textured by those real CCTV frames (``render.wall_photos``), for the
default method alone: the detector must not depend on this simulator's procedural textures.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import math
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.report import add_doc_option, section
from pipetopo.config import Config, default_config
from pipetopo.errors import StageError
from pipetopo.geometry import detect_exits, stitch
from pipetopo.mission.model import Camera
from pipetopo.simulate.scenes import darker, heading_errors, random_scene, render_visit

CAMERA = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.15)
SHARED_PHOTOS = Path(__file__).resolve().parents[2] / "shared" / "data" / "sewer-cctv"
METHODS = {
    "default (cylinder + profile)": ("cylinder", "profile"),
    "thesis (Alg. 5 + Alg. 7)": ("thesis", "template"),
    "cylinder + template": ("cylinder", "template"),
    "thesis stitch + profile": ("thesis", "profile"),
}


def _visit_case(index: int) -> dict[str, Any]:
    return {
        "images": (6, 12, 36)[index % 3],
        "dark": index % 3 == (index // 3) % 3,
        "parallax": (index // 2) % 2 == 0,
        "branch_45": index % 4 == 1,
    }


def _relative_yaw_error(estimated: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """|error| of yaws relative to the first image, after the best constant offset (deg)."""
    difference = np.mod(estimated - truth + 180.0, 360.0) - 180.0
    return np.abs(difference - np.median(difference))


def _opencv_stitcher(images: list[np.ndarray], true_pans: np.ndarray) -> dict[str, Any]:
    """cv2.Stitcher (PANORAMA): success, yaw error of its camera rotations, time."""
    stitcher = cv2.Stitcher.create(cv2.Stitcher_PANORAMA)
    colour = [cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) for image in images]
    start = time.process_time()
    try:
        status, _ = stitcher.stitch(colour)
    except cv2.error:
        status = -1
    seconds = time.process_time() - start
    result: dict[str, Any] = {
        "ok": False,
        "status_ok": status == cv2.Stitcher_OK,
        "used": 0,
        "seconds": seconds,
        "yaw_errors": [],
    }
    if status != cv2.Stitcher_OK:
        return result
    used = list(np.asarray(stitcher.component()).ravel())
    result["used"] = len(used) / len(images)
    if len(used) != len(images):
        return result
    yaws = []
    for camera in stitcher.cameras():
        rotation = np.asarray(camera.R, dtype=np.float64)
        # The camera's optical axis (z) in the stitcher's frame, its heading about the y axis.
        axis = rotation @ np.array([0.0, 0.0, 1.0])
        yaws.append(math.degrees(math.atan2(axis[0], axis[2])))
    yaws_arr = np.array(yaws)
    truth = true_pans[np.array(used)]
    errors = min(
        (_relative_yaw_error(sign * yaws_arr, truth) for sign in (1.0, -1.0)),
        key=lambda e: float(np.median(e)),
    )
    result.update(ok=True, yaw_errors=[float(e) for e in errors])
    return result


def render_case(
    index: int, photos: str | None = None, seed_base: int | None = None, config: Config | None = None
) -> tuple[dict[str, Any], Any, Any, np.ndarray, float]:
    """Visit ``index`` of the benchmark's mix (``photos``: the CCTV-walled set, other seeds;
    ``seed_base``: yet other seeds, for sets to check a change on that it was not made on;
    ``config``: the configuration whose render settings are used, default_config() if None).

    Returns (case, scene, rendered visit, the pans the stitcher is given (deg), axis offset (m)).
    """
    case = _visit_case(index)
    config = default_config() if config is None else config
    if seed_base is None:
        seed_base = 290_000 if photos else 90_000
    rng = np.random.default_rng(seed_base + index)
    scene = random_scene(rng, branch_45=case["branch_45"])
    settings = darker(config.render, 0.1, 3.0) if case["dark"] else config.render
    settings = dataclasses.replace(settings, wall_photos=photos)
    axis_offset = 0.03 if case["parallax"] else 0.0
    visit = render_visit(
        rng,
        scene,
        CAMERA,
        settings,
        images=case["images"],
        off_centre_m=0.03,
        axis_offset_m=axis_offset,
        pan_sigma_deg=0.3,
    )
    if case["parallax"]:
        pans = visit.true_pans_deg + rng.normal(0.0, 0.05, visit.true_pans_deg.size)
    else:
        pans = visit.nominal_pans_deg
    return case, scene, visit, pans, axis_offset


def run_visit(index: int, photos: str | None = None) -> dict[str, Any]:
    """Render visit ``index`` and run every method on it; with ``photos`` (a folder of CCTV
    frames for the walls' texture), other seeds and the default method only."""
    cv2.setNumThreads(1)
    config = default_config()
    case, scene, visit, pans, axis_offset = render_case(index, photos)
    truth = visit.exit_headings_deg
    out: dict[str, Any] = {
        "index": index,
        **case,
        "chamber": scene.chamber,
        "exits": int(truth.size),
        "methods": {},
        "photos": bool(photos),
    }
    panoramas: dict[str, Any] = {}
    for stitch_method in ("cylinder",) if photos else ("cylinder", "thesis"):
        stitch_config = dataclasses.replace(config.stitch, method=stitch_method)
        start = time.process_time()
        try:
            panorama = stitch.run(
                visit.images,
                pans,
                CAMERA,
                visit.body_heading_deg,
                stitch_config,
                str(index),
                pan_logged=case["parallax"],
                axis_offset_m=axis_offset,
            )
        except StageError as err:
            panorama = err
        panoramas[stitch_method] = (panorama, time.process_time() - start)
    default = next(iter(METHODS))
    methods = {default: METHODS[default]} if photos else METHODS
    for name, (stitch_method, exits_method) in methods.items():
        panorama, stitch_seconds = panoramas[stitch_method]
        if isinstance(panorama, StageError):
            out["methods"][name] = {"failed": str(panorama), "seconds": stitch_seconds}
            continue
        exits_config = dataclasses.replace(config.exits, method=exits_method)
        start = time.process_time()
        found = detect_exits.run(panorama, exits_config, visit.body_heading_deg + 180.0)
        exits_seconds = time.process_time() - start
        errors, missed, spurious = heading_errors(np.array(found.headings_deg), truth)
        yaw = np.abs(np.array(panorama.image_yaw_deg) - visit.true_pans_deg)
        out["methods"][name] = {
            "count_ok": missed == 0 and spurious == 0,
            "missed": missed,
            "spurious": spurious,
            "errors": [float(e) for e in errors],
            "yaw_errors": [float(e) for e in yaw],
            "residual": float(panorama.loop_residual_deg),
            "seconds": stitch_seconds + exits_seconds,
        }
    if not photos:
        out["opencv"] = _opencv_stitcher(visit.images, visit.true_pans_deg)
    return out


def time_large(visits: int) -> dict[str, float]:
    """Default stitch + exits per 12-image 640 x 480 visit, one core, best and median of visits."""
    cv2.setNumThreads(1)
    config = default_config()
    camera = Camera.from_hfov(640, 480, 90.0, occluded_bottom=0.15)
    times = []
    for index in range(visits):
        rng = np.random.default_rng(7_000 + index)
        visit = render_visit(
            rng,
            random_scene(rng),
            camera,
            config.render,
            images=12,
            off_centre_m=0.03,
            axis_offset_m=0.03 if index % 2 else 0.0,
        )
        for _ in range(2):
            start = time.process_time()
            panorama = stitch.run(
                visit.images,
                visit.true_pans_deg,
                camera,
                0.0,
                config.stitch,
                pan_logged=bool(index % 2),
                axis_offset_m=0.03 if index % 2 else 0.0,
            )
            detect_exits.run(panorama, config.exits, 180.0)
            times.append((index % 2, time.process_time() - start))
    centred = [t for p, t in times if not p] or [math.nan]
    offset = [t for p, t in times if p] or [math.nan]
    return {
        "centred_median": float(np.median(centred)),
        "offset_median": float(np.median(offset)),
        "all_median": float(np.median([t for _, t in times])),
    }


def _stats(values: list[float]) -> str:
    if not values:
        return "- / - / -"
    array = np.asarray(values)
    return f"{np.median(array):.2f} / {np.percentile(array, 95):.2f} / {np.max(array):.2f}"


def table(results: list[dict[str, Any]]) -> list[str]:
    """The markdown rows of the comparison."""
    lines = [
        "| method | visits stitched | exit count correct | heading error median / p95 / max (deg) "
        "| missed / spurious exits | yaw error median / p95 / max (deg) | abs loop residual median (deg) "
        "| s/visit (1 core) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in METHODS:
        rows = [r["methods"][name] for r in results]
        done = [r for r in rows if "failed" not in r]
        errors = [e for r in done for e in r["errors"]]
        yaws = [e for r in done for e in r["yaw_errors"]]
        count = sum(r["count_ok"] for r in done)
        lines.append(
            f"| {name} | {len(done)}/{len(rows)} | {count}/{len(rows)} ({100 * count / len(rows):.1f} %) "
            f"| {_stats(errors)} | {sum(r['missed'] for r in done)} / {sum(r['spurious'] for r in done)} "
            f"| {_stats(yaws)} | {np.median([abs(r['residual']) for r in done]):.2f} "
            f"| {np.mean([r['seconds'] for r in rows]):.3f} |"
        )
    opencv = [r["opencv"] for r in results]
    good = [r for r in opencv if r["ok"]]
    partial = [r for r in opencv if r["status_ok"]]
    used = np.mean([r["used"] for r in partial]) if partial else 0.0
    lines.append(
        f"| cv2.Stitcher (PANORAMA) | {len(good)}/{len(opencv)} with every image ({len(partial)} returned "
        f"a panorama, of {100 * used:.0f} % of the images on average) | - | - | - "
        f"| {_stats([e for r in good for e in r['yaw_errors']])} (relative) | - "
        f"| {np.mean([r['seconds'] for r in opencv]):.3f} |"
    )
    return lines


def breakdown(results: list[dict[str, Any]], stitcher: bool = True) -> list[str]:
    """Default method by condition (and how often cv2.Stitcher used every image)."""
    name = next(iter(METHODS))
    groups = {
        "all visits": lambda r: True,
        "6 images": lambda r: r["images"] == 6,
        "12 images": lambda r: r["images"] == 12,
        "36 images": lambda r: r["images"] == 36,
        "dark and noisy": lambda r: r["dark"],
        "normal light": lambda r: not r["dark"],
        "fitting": lambda r: r["chamber"] == "fitting",
        "manhole": lambda r: r["chamber"] == "manhole",
        "45° branch": lambda r: r["branch_45"],
        "axis offset 3 cm, logged pans": lambda r: r["parallax"],
        "centred optics, nominal pans": lambda r: not r["parallax"],
        "1 exit (dead end)": lambda r: r["exits"] == 1,
        "5 exits": lambda r: r["exits"] == 5,
    }
    lines = [
        "| default, by condition | visits | exit count correct | heading error median / p95 / max (deg) "
        "| yaw error median / p95 (deg) |" + (" cv2.Stitcher success |" if stitcher else ""),
        "|---|---|---|---|---|" + ("---|" if stitcher else ""),
    ]
    for label, keep in groups.items():
        chosen = [r for r in results if keep(r)]
        rows = [r["methods"][name] for r in chosen if "failed" not in r["methods"][name]]
        errors = [e for r in rows for e in r["errors"]]
        yaws = np.array([e for r in rows for e in r["yaw_errors"]])
        count = sum(r["count_ok"] for r in rows)
        if not chosen:
            continue
        yaw_text = f"{np.median(yaws):.2f} / {np.percentile(yaws, 95):.2f}" if yaws.size else "-"
        line = (
            f"| {label} | {len(chosen)} | {count} ({100 * count / len(chosen):.1f} %) "
            f"| {_stats(errors)} | {yaw_text} |"
        )
        if stitcher:
            line += f" {sum(r['opencv']['ok'] for r in chosen)}/{len(chosen)} |"
        lines.append(line)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visits", type=int, default=300)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--large", type=int, default=6, help="640x480 visits to time")
    parser.add_argument(
        "--photos",
        type=Path,
        default=SHARED_PHOTOS if SHARED_PHOTOS.is_dir() else None,
        help="folder of real CCTV frames for a run on walls with their texture "
        "(default: ../shared/data/sewer-cctv where present)",
    )
    parser.add_argument("--photo-visits", type=int, default=100)
    add_doc_option(parser)
    args = parser.parse_args()
    started = time.perf_counter()
    # Fresh worker processes: forking after OpenCV has started its threads can deadlock.
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(run_visit, range(args.visits), chunksize=4)
        photo_results = (
            pool.starmap(run_visit, [(i, str(args.photos)) for i in range(args.photo_visits)], chunksize=4)
            if args.photos
            else []
        )
    name = next(iter(METHODS))
    for r in results + photo_results:
        row = r["methods"][name]
        if "failed" in row or not row["count_ok"]:
            kind = "photo-textured visit" if r["photos"] else "visit"
            print(
                f"default wrong: {kind} {r['index']} {r['chamber']} {r['exits']} exits, {r['images']} "
                f"images, dark {r['dark']}: missed {row.get('missed')}, spurious {row.get('spurious')}",
                file=sys.stderr,
            )
    large = time_large(args.large)
    elapsed = time.perf_counter() - started
    with section("geometry", not args.no_doc):
        date = datetime.date.today().isoformat()
        print(
            f"## Geometry: stitching and exits (`benchmarks/geometry.py`, {date}, {platform.machine()}, "
            f"{os.cpu_count()} cores, 1 core per visit, Python {platform.python_version()}, "
            f"OpenCV {cv2.__version__})\n"
        )
        print("\n".join(table(results)))
        print()
        print("\n".join(breakdown(results)))
        print()
        if photo_results:
            print(
                f"The default on {len(photo_results)} more visits (other seeds, the same mix) whose walls "
                f"carry the texture of real CCTV frames ({args.photos.name}, `render.wall_photos`):\n"
            )
            print("\n".join(breakdown(photo_results, stitcher=False)))
            print()
        print(
            f"Default stitch + exits per 12-image 640x480 visit, one core: median "
            f"{large['all_median']:.3f} s "
            f"(centred optics {large['centred_median']:.3f} s; 3 cm axis offset, with the parallax radius "
            f"search, {large['offset_median']:.3f} s). Benchmark wall time {elapsed:.0f} s."
        )


if __name__ == "__main__":
    main()
