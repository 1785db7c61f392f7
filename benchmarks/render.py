"""Renderer speed on one core, and the rendered-burst contact sheet of docs/images/burst.png.

Times (CPU time of this single-threaded process, so other load on the machine does not count)
``render_view`` at 320 x 240 (median over 36 headings, textures already built) for a
fitting tee and a 4-way brick manhole, a whole 12-image ``render_burst``, and building a new
junction's textures (the first image of a junction pays it once; later images reuse them).

    python -m benchmarks.render [--sheet docs/images/burst.png]
"""

from __future__ import annotations

import os

# One core: before numpy and OpenCV start their thread pools.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.report import add_doc_option, section  # noqa: E402
from pipetopo.config import load_config  # noqa: E402
from pipetopo.mission.model import Camera  # noqa: E402
from pipetopo.simulate.render import JunctionScene, PipeEnd, render_burst, render_view  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

TEE = JunctionScene(
    pipes=(PipeEnd(0.0, 0.2, 8.0), PipeEnd(90.0, 0.2, 8.0), PipeEnd(180.0, 0.2, 8.0)),
    chamber="fitting",
    chamber_radius_m=0.0,
    material="concrete",
    texture_seed=1,
    sediment=0.08,
    joint_spacing_m=1.0,
)
MANHOLE = JunctionScene(
    pipes=(
        PipeEnd(0.0, 0.225, 8.0),
        PipeEnd(80.0, 0.15, 8.0),
        PipeEnd(180.0, 0.225, 8.0),
        PipeEnd(275.0, 0.15, 8.0),
    ),
    chamber="manhole",
    chamber_radius_m=0.6,
    material="brick",
    texture_seed=2,
    sediment=0.05,
    joint_spacing_m=0.0,
)


def time_views(scene: JunctionScene, camera: Camera, settings, repeats: int = 36) -> float:
    """Median seconds per render_view, textures already built."""
    rng = np.random.default_rng(0)
    render_view(scene, camera, (0.01, -0.005, 0.0), 0.0, settings, rng)
    times = []
    for step in range(repeats):
        start = time.process_time()
        render_view(scene, camera, (0.01, -0.005, 0.0), 10.0 * step, settings, rng)
        times.append(time.process_time() - start)
    return statistics.median(times)


def time_textures(scene: JunctionScene, camera: Camera, settings, seeds: int = 4) -> float:
    """Median seconds of a junction's first image (texture building included), new seeds."""
    times = []
    for seed in range(seeds):
        fresh = replace(scene, texture_seed=1000 + seed)
        start = time.process_time()
        render_view(fresh, camera, (0.0, 0.0, 0.0), 0.0, settings, np.random.default_rng(0))
        times.append(time.process_time() - start)
    return statistics.median(times)


def burst_sheet(settings, columns: int = 4) -> np.ndarray:
    """A 12-image burst (30-degree steps, 2 cm off-centre) of the tee, labelled with pans."""
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.12)
    pans = [30.0 * i for i in range(12)]
    images = render_burst(TEE, camera, (0.015, -0.012), 12.0, pans, 0.02, settings, np.random.default_rng(5))
    tiles = []
    for pan, image in zip(pans, images, strict=True):
        tile = cv2.copyMakeBorder(image, 2, 2, 2, 2, cv2.BORDER_CONSTANT, value=255)
        cv2.putText(tile, f"pan {pan:.0f}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 255, 1, cv2.LINE_AA)
        tiles.append(tile)
    return np.vstack([np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)])


def normalized_cross_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Zero-mean NCC of two equally shaped arrays."""
    a = a - a.mean()
    b = b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def look_alike_ncc(settings, visits: int = 4) -> dict[str, tuple[float, float]]:
    """Burst NCC (raw and high-passed) of a tee against: itself from the centre, itself from a
    stop up to 3 cm off-centre, and a look-alike (same geometry, other texture seed).

    Returns mean NCC per case, raw and high-passed (Gaussian sigma 4 px removed), 160x120 images.
    """
    camera = Camera.from_hfov(160, 120, 90.0, occluded_bottom=0.12)
    pans = [30.0 * i for i in range(12)]
    top = camera.height - round(camera.occluded_bottom * camera.height)
    rng = np.random.default_rng(0)

    def burst(scene: JunctionScene, xy: tuple[float, float], seed: int) -> np.ndarray:
        images = render_burst(scene, camera, xy, 0.0, pans, 0.0, settings, np.random.default_rng(seed))
        return np.stack([image[:top] for image in images]).astype(np.float32)

    def high_pass(stack: np.ndarray) -> np.ndarray:
        return np.stack([image - cv2.GaussianBlur(image, (0, 0), 4.0) for image in stack])

    cases = ("same, centred", "same, <=3 cm off", "look-alike")
    results: dict[str, list[tuple[float, float]]] = {name: [] for name in cases}
    for visit in range(visits):
        angle, radius = rng.uniform(0.0, 2.0 * np.pi), 0.03 * np.sqrt(rng.uniform())
        reference = burst(TEE, (0.0, 0.0), visit)
        others = {
            "same, centred": burst(TEE, (0.0, 0.0), 100 + visit),
            "same, <=3 cm off": burst(TEE, (radius * np.cos(angle), radius * np.sin(angle)), 200 + visit),
            "look-alike": burst(replace(TEE, texture_seed=50 + visit), (0.0, 0.0), 300 + visit),
        }
        for name, other in others.items():
            results[name].append(
                (
                    normalized_cross_correlation(reference, other),
                    normalized_cross_correlation(high_pass(reference), high_pass(other)),
                )
            )
    return {name: tuple(np.mean(values, axis=0)) for name, values in results.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sheet", type=Path, default=REPO / "docs" / "images" / "burst.png")
    add_doc_option(parser)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    settings = load_config().render
    camera = Camera.from_hfov(320, 240, 90.0, occluded_bottom=0.12)
    tee = time_views(TEE, camera, settings)
    manhole = time_views(MANHOLE, camera, settings)
    start = time.process_time()
    render_burst(
        TEE, camera, (0.01, 0.0), 0.0, [30.0 * i for i in range(12)], 0.02, settings, np.random.default_rng(1)
    )
    burst = time.process_time() - start
    first_tee = time_textures(TEE, camera, settings)
    first_manhole = time_textures(MANHOLE, camera, settings)
    small = time_views(TEE, Camera.from_hfov(160, 120, 90.0), settings)
    large = time_views(TEE, Camera.from_hfov(640, 480, 90.0), settings, repeats=12)
    with section("render", not args.no_doc):
        print(
            f"## Renderer (`python -m benchmarks.render`, {time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(
            f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, python "
            f"{platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}; one thread"
        )
        print("| case | time |")
        print("|---|---|")
        print(f"| render_view 320x240, fitting tee (median of 36) | {1000 * tee:.1f} ms |")
        print(f"| render_view 320x240, 4-way brick manhole (median of 36) | {1000 * manhole:.1f} ms |")
        print(f"| render_view 160x120, tee | {1000 * small:.1f} ms |")
        print(f"| render_view 640x480, tee | {1000 * large:.1f} ms |")
        print(f"| render_burst 12 x 320x240, tee | {1000 * burst:.0f} ms |")
        print(f"| first image of a new junction (textures built), tee | {1000 * first_tee:.0f} ms |")
        print(f"| first image of a new junction (textures built), manhole | {1000 * first_manhole:.0f} ms |")
        print("\n| burst NCC against a tee's burst (mean of 4 visits, 160x120) | raw | high-passed |")
        print("|---|---|---|")
        for name, (raw, high) in look_alike_ncc(settings).items():
            print(f"| {name} | {raw:.2f} | {high:.2f} |")
    sheet = burst_sheet(settings)
    args.sheet.parent.mkdir(parents=True, exist_ok=True)
    ok, encoded = cv2.imencode(".png", sheet)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    temporary = args.sheet.with_suffix(".tmp.png")
    temporary.write_bytes(encoded.tobytes())
    temporary.replace(args.sheet)
    print(f"wrote {args.sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
