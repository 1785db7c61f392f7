"""Robustness sweep: the whole pipeline on missions that vary one recording condition at a time.

Run by hand (results go to the robustness section of docs/benchmarks.md)::

    python -m benchmarks.robustness                 # every variant, 2 seeds each (~15 min, 2 cores)
    python -m benchmarks.robustness --only jpeg     # variants whose name contains "jpeg"

The missions we are judged on are rendered by other tools, so the pipeline must not depend on
this simulator's defaults. Each variant starts from ``sim-realistic`` and changes one thing: the
capture pattern (6 at 60°, 36 at 10°, clockwise turns, no logged pan), the optics (field of
view, image size, lens distortion, no axis offset), the stop (5 cm off-centre), lighting
(a weak lamp), the files (JPEG, colour PNG, 16-bit PNG, quaternion or gyro IMU logs, no
odometry, no IMU, no frames.csv) and the route (joystick-like instead of right-most). Every
mission is a random layout with a loop, simulated, written to the folder form, edited where the
variant says so, then read back through ``load_mission`` exactly as a user's would be, and
mapped by ``build-map``'s stages. Reported per variant: visits identified correctly, maps exactly
right, exit count correct, exit-heading error, geometry failures.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from benchmarks.report import add_doc_option, section
from pipetopo.config import load_config
from pipetopo.evaluate.score import score_map
from pipetopo.mapping import mission_map
from pipetopo.mission import load_mission
from pipetopo.pipeline import process_visits
from pipetopo.simulate.layouts import random_layout
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission

REPO = Path(__file__).resolve().parents[1]


def _images(root: Path) -> list[Path]:
    return sorted(p for p in (root / "junctions").rglob("*") if p.suffix.lower() in (".png", ".jpg"))


def _rewrite_images(convert: Callable[[np.ndarray], np.ndarray]) -> Callable[[Path], None]:
    """Re-encode every image of a mission from its greyscale pixels through ``convert``."""

    def edit(root: Path) -> None:
        for path in _images(root):
            cv2.imwrite(str(path), convert(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)))

    return edit


def _warm_colour(grey: np.ndarray) -> np.ndarray:
    # A slightly warm lamp: channels differ, so a reader must convert, not pick one.
    return np.dstack([grey * 0.85, grey * 1.0, np.minimum(grey * 1.1, 255)]).astype(np.uint8)


def _sixteen_bit(grey: np.ndarray) -> np.ndarray:
    return grey.astype(np.uint16) * 257


def _remove(name: str, log: str | None = None) -> Callable[[Path], None]:
    """Delete every file called ``name``; for a log, also its entry in mission.yaml."""

    def edit(root: Path) -> None:
        for path in root.rglob(name):
            path.unlink()
        if log is not None:
            meta = yaml.safe_load((root / "mission.yaml").read_text())
            del meta["logs"][log]
            (root / "mission.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))

    return edit


# name -> (overrides over sim-realistic, an edit of the written mission or None)
VARIANTS: dict[str, tuple[tuple[str, ...], Callable[[Path], None] | None]] = {
    "baseline (sim-realistic)": ((), None),
    "6 images at 60 deg": (("simulate.capture.images=6", "simulate.capture.yaw_step_deg=60"), None),
    "36 images at 10 deg": (("simulate.capture.images=36", "simulate.capture.yaw_step_deg=10"), None),
    "clockwise turns (-30 deg)": (("simulate.capture.yaw_step_deg=-30",), None),
    "no logged pan": (("simulate.capture.log_pan=false",), None),
    "hfov 70 deg": (("simulate.camera.hfov_deg=70",), None),
    "hfov 120 deg": (("simulate.camera.hfov_deg=120",), None),
    "640x480": (("simulate.camera.width=640", "simulate.camera.height=480"), None),
    "160x120": (("simulate.camera.width=160", "simulate.camera.height=120"), None),
    "barrel distortion": (("simulate.camera.distortion=[-0.25, 0.06, 0.0, 0.0, 0.0]",), None),
    "no axis offset": (("simulate.capture.axis_offset_m=0",), None),
    "5 cm off-centre": (("simulate.errors.off_centre_m=0.05",), None),
    "weak lamp": (("render.lamp_power=0.3",), None),
    "jpeg files q75": (("simulate.output.image_format=jpeg", "simulate.output.jpeg_quality=75"), None),
    "colour png": ((), _rewrite_images(_warm_colour)),
    "16-bit png": ((), _rewrite_images(_sixteen_bit)),
    "imu quaternion": (("simulate.logs.imu=quaternion",), None),
    "imu gyro_z": (("simulate.logs.imu=gyro_z",), None),
    "no odometry.csv": ((), _remove("odometry.csv", "odometry")),
    "no imu.csv": ((), _remove("imu.csv", "imu")),
    "no frames.csv": ((), _remove("frames.csv")),
    "joystick route": (("simulate.route.rule=random",), None),
    "drifting imu": (("simulate.errors.imu_bias_deg_s=0.02",), None),
}


def run_case(case: tuple[str, int]) -> dict[str, Any]:
    """Simulate, write, edit, load and map one mission of a variant."""
    name, seed = case
    overrides, edit = VARIANTS[name]
    config = load_config(["sim-realistic"], list(overrides))
    layout = random_layout(8, 1, seed)
    folder = Path(tempfile.mkdtemp(prefix="pipetopo-robust-"))
    try:
        root = folder / "mission"
        write_mission(simulate(layout, config, seed=seed), root)
        truth = yaml.safe_load((root / "truth.yaml").read_text())
        if edit is not None:
            edit(root)
        start = time.perf_counter()
        mission = load_mission(root, config.mission)
        geometry = process_visits(mission, config, None)
        result = mission_map.run(mission, [g.panorama for g in geometry], [g.exits for g in geometry], config)
        seconds = time.perf_counter() - start
        score = score_map(result.topomap, layout, truth["visits"], truth["mission_frame"]["heading_deg"])
        return {
            "variant": name,
            "seed": seed,
            "visits": score.visits,
            "visits_correct": score.visits_correct,
            "exact": score.exact,
            "exit_count_correct": score.exit_count_correct,
            "nodes": score.nodes,
            "nodes_true": len(set(truth["visits"])),
            "exit_errors_deg": list(score.exit_errors_deg),
            "geometry_failures": sum(1 for g in geometry if g.error),
            "seconds": seconds,
        }
    except Exception as err:  # a crash is a result here: it is what the sweep looks for
        return {"variant": name, "seed": seed, "error": f"{type(err).__name__}: {err}"}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def table(rows: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| variant | missions | visits correct | maps exact | exit count correct | "
        "exit error median / p95 / max (deg) | geometry failures | s per visit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in VARIANTS:
        group = [r for r in rows if r["variant"] == name]
        if not group:
            continue
        errors = [r for r in group if "error" in r]
        good = [r for r in group if "error" not in r]
        visits = sum(r["visits"] for r in good)
        exits = np.concatenate([r["exit_errors_deg"] for r in good]) if good else np.array([])
        exit_text = (
            f"{np.median(exits):.2f} / {np.percentile(exits, 95):.2f} / {exits.max():.2f}"
            if exits.size
            else "-"
        )
        crashed = f" ({len(errors)} crashed: {errors[0]['error'][:80]})" if errors else ""
        lines.append(
            f"| {name} | {len(group)}{crashed} | {sum(r['visits_correct'] for r in good)}/{visits} | "
            f"{sum(r['exact'] for r in good)}/{len(good)} | "
            f"{sum(r['exit_count_correct'] for r in good)}/{sum(r['nodes'] for r in good)} | {exit_text} | "
            f"{sum(r['geometry_failures'] for r in good)} | "
            f"{sum(r['seconds'] for r in good) / max(visits, 1):.2f} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="missions per variant")
    parser.add_argument("--only", default="", help="run the variants whose name contains this")
    parser.add_argument("--workers", type=int, default=2)
    add_doc_option(parser)
    args = parser.parse_args()
    cases = [(name, 300 + s) for name in VARIANTS if args.only in name for s in range(args.seeds)]
    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run_case, cases))
    for r in rows:
        if "error" in r or not r["exact"]:
            print(f"{r['variant']} seed {r['seed']}: {r.get('error') or 'map not exact'}", file=sys.stderr)
    with section("robustness", not args.no_doc):
        print(
            f"## Robustness: one condition varied at a time (`benchmarks/robustness.py`, "
            f"{datetime.date.today().isoformat()}, {platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()})\n"
        )
        print("Random 8-junction layouts with a loop, sim-realistic plus the variant, fused method.\n")
        print("\n".join(table(rows)))
        print(f"\nWall time {time.perf_counter() - started:.0f} s.")


if __name__ == "__main__":
    main()
