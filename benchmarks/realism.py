"""Compare the renderer's straight-pipe view with real sewer CCTV frames.

Reads the frames from ``../shared/data/sewer-cctv`` relative to the repository (skips cleanly
when absent; the frames are never copied into the repository), renders the same kind of view
(looking down a straight pipe from near its axis) with the default ``render`` configuration,
and measures both the same way:

- brightness fall-off: mean grey level against radius from the vanishing point (the darkest
  point of the heavily blurred image), radius in units of the image height;
- wall contrast: local standard deviation (7 x 7 window) over the wall annulus, absolute and
  relative to the local mean;
- gradient magnitudes (Sobel) over the wall annulus: median and 90th percentile;
- power spectrum slope: the log-log slope of the radially averaged power spectrum of the whole
  (Hann-windowed) image between 0.02 and 0.25 cycles per pixel.

Writes ``docs/images/realism.png`` (real frames beside renders, and the fall-off profiles) and
prints a Markdown table for docs/realism.md.

    python -m benchmarks.realism [--renders 8] [--out docs/images/realism.png]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
FRAMES = REPO.parent / "shared" / "data" / "sewer-cctv"

# Radius bins (fraction of image height) of the fall-off profile.
PROFILE_EDGES = np.linspace(0.0, 0.7, 15)
# The wall annulus (fraction of image height) where texture statistics are taken.
WALL_RADII = (0.3, 0.6)
# Rows at the top hidden from the statistics: the frames' (blurred) on-screen text.
TEXT_ROWS = 0.15


@dataclass(frozen=True)
class Stats:
    profile: np.ndarray  # (len(PROFILE_EDGES) - 1,) mean grey level 0..255 per radius bin
    far_to_wall: float  # mean at r < 0.1 h over mean in the wall annulus
    local_std: float  # median local std in the wall annulus (grey levels)
    local_cv: float  # median local std / local mean in the wall annulus
    gradient_median: float  # Sobel magnitude (grey levels per pixel), wall annulus
    gradient_p90: float
    spectrum_slope: float  # log-log slope of the radially averaged power spectrum


def vanishing_point(grey: np.ndarray) -> tuple[float, float]:
    """Darkest point of the heavily blurred image, searched in its central part (x, y pixels)."""
    h, w = grey.shape
    blurred = cv2.GaussianBlur(grey.astype(np.float32), (0, 0), 0.06 * h)
    y0, y1, x0, x1 = int(0.2 * h), int(0.8 * h), int(0.2 * w), int(0.8 * w)
    _, _, location, _ = cv2.minMaxLoc(blurred[y0:y1, x0:x1])
    return float(location[0] + x0), float(location[1] + y0)


def spectrum_slope(grey: np.ndarray, low: float = 0.02, high: float = 0.25) -> float:
    """Log-log slope of the radially averaged power spectrum (Hann window, mean removed)."""
    h, w = grey.shape
    window = np.outer(np.hanning(h), np.hanning(w))
    image = (grey - grey.mean()) * window
    power = np.abs(np.fft.fft2(image)) ** 2
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    bins = np.geomspace(low, high, 16)
    centres, means = [], []
    for a, b in itertools.pairwise(bins):
        ring = (f >= a) & (f < b)
        if ring.any():
            centres.append(math.sqrt(a * b))
            means.append(power[ring].mean())
    slope, _ = np.polyfit(np.log(centres), np.log(means), 1)
    return float(slope)


def measure(grey: np.ndarray) -> Stats:
    """All statistics of one greyscale image (float, 0..255)."""
    grey = grey.astype(np.float32)
    h, w = grey.shape
    cx, cy = vanishing_point(grey)
    yy, xx = np.mgrid[0:h, 0:w]
    radius = np.hypot(xx - cx, yy - cy) / h
    usable = yy >= TEXT_ROWS * h
    profile = np.array(
        [
            grey[usable & (radius >= a) & (radius < b)].mean()
            if np.any(usable & (radius >= a) & (radius < b))
            else np.nan
            for a, b in itertools.pairwise(PROFILE_EDGES)
        ]
    )
    wall = usable & (radius >= WALL_RADII[0]) & (radius < WALL_RADII[1])
    far = radius < 0.1
    mean = cv2.blur(grey, (7, 7))
    square = cv2.blur(grey * grey, (7, 7))
    local_std = np.sqrt(np.maximum(square - mean * mean, 0.0))
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    gradient = np.hypot(gx, gy)
    return Stats(
        profile=profile,
        far_to_wall=float(grey[far].mean() / max(grey[wall].mean(), 1e-6)),
        local_std=float(np.median(local_std[wall])),
        local_cv=float(np.median(local_std[wall] / np.maximum(mean[wall], 1.0))),
        gradient_median=float(np.median(gradient[wall])),
        gradient_p90=float(np.percentile(gradient[wall], 90)),
        spectrum_slope=spectrum_slope(grey),
    )


def default_render_settings():  # imports stay lazy, so a skip needs no package
    """The ``render`` section of the default configuration."""
    from pipetopo.config import load_config

    return load_config().render


def render_views(count: int, width: int, height: int) -> list[np.ndarray]:
    """Straight-pipe renders with the default configuration, varied as real surveys are."""
    from pipetopo.mission.model import Camera
    from pipetopo.simulate.render import straight_pipe_view

    settings = default_render_settings()
    camera = Camera.from_hfov(width, height, 80.0)
    materials = ("concrete", "clay", "brick")
    diameters = (0.225, 0.3, 0.375)
    rng = np.random.default_rng(2024)
    views = []
    for index in range(count):
        views.append(
            straight_pipe_view(
                camera,
                settings,
                rng,
                diameter_m=diameters[index % 3],
                material=materials[(index // 3 + index) % 3],
                texture_seed=index,
                sediment=float(rng.uniform(0.0, 0.12)),
                joint_spacing_m=(1.0, 2.0, 0.6)[index % 3],
                offset_m=(float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.04, 0.0))),
            )
        )
    return views


def summarise(stats: list[Stats]) -> dict[str, tuple[float, float]]:
    """Median and interquartile half-range of each scalar statistic."""
    out = {}
    for name in ("far_to_wall", "local_std", "local_cv", "gradient_median", "gradient_p90", "spectrum_slope"):
        values = np.array([getattr(s, name) for s in stats])
        q1, q2, q3 = np.percentile(values, [25, 50, 75])
        out[name] = (float(q2), float(q1), float(q3))
    return out


def contact_sheet(real: list[np.ndarray], rendered: list[np.ndarray], columns: int) -> np.ndarray:
    """Real frames in the top rows, renders below, same size, labelled."""
    h, w = rendered[0].shape
    tiles = [cv2.resize(r.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA) for r in real[:columns]]
    top = np.hstack(tiles)
    bottom = np.hstack([r.astype(np.uint8) for r in rendered[:columns]])
    for row, label in ((top, "real CCTV"), (bottom, "rendered")):
        cv2.putText(row, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, 255, 2, cv2.LINE_AA)
    return np.vstack([top, np.full((6, top.shape[1]), 255, np.uint8), bottom])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--renders", type=int, default=12)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "realism.png")
    args = parser.parse_args(argv)
    paths = sorted(FRAMES.glob("*.png"))
    if not paths:
        print(f"skipped: no CCTV frames at {FRAMES}")
        return 0
    real = [cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2GRAY) for p in paths]
    height, width = real[0].shape
    rendered = render_views(args.renders, width, height)
    real_stats = [measure(r) for r in real]
    render_stats = [measure(r) for r in rendered]

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sheet = contact_sheet(real, rendered, 4)
    centres = 0.5 * (PROFILE_EDGES[:-1] + PROFILE_EDGES[1:])
    figure = plt.figure(figsize=(12, 7.6), dpi=100)
    grid = figure.add_gridspec(2, 1, height_ratios=[2.2, 1])
    axes = figure.add_subplot(grid[0])
    axes.imshow(sheet, cmap="gray", vmin=0, vmax=255)
    axes.set_axis_off()
    plot = figure.add_subplot(grid[1])
    for stats, colour, label in ((real_stats, "tab:orange", "real"), (render_stats, "tab:blue", "rendered")):
        profiles = np.array([s.profile for s in stats])
        plot.fill_between(centres, *np.nanpercentile(profiles, [25, 75], axis=0), color=colour, alpha=0.25)
        plot.plot(centres, np.nanmedian(profiles, axis=0), color=colour, label=f"{label} (median, IQR)")
    plot.set_xlabel("radius from the vanishing point / image height")
    plot.set_ylabel("mean grey level")
    plot.set_ylim(0, 255)
    plot.legend(loc="upper left")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    temporary = args.out.with_suffix(".tmp.png")
    figure.savefig(temporary)
    temporary.replace(args.out)

    real_summary, render_summary = summarise(real_stats), summarise(render_stats)
    print(f"{len(real)} real frames, {len(rendered)} renders, {width}x{height}\n")
    print("| statistic | real: median (IQR) | rendered: median (IQR) |")
    print("|---|---|---|")
    for name, (median, q1, q3) in real_summary.items():
        r_median, r_q1, r_q3 = render_summary[name]
        print(f"| {name} | {median:.3g} ({q1:.3g}–{q3:.3g}) | {r_median:.3g} ({r_q1:.3g}–{r_q3:.3g}) |")
    real_profile = np.nanmedian(np.array([s.profile for s in real_stats]), axis=0)
    render_profile = np.nanmedian(np.array([s.profile for s in render_stats]), axis=0)
    print("\n| radius / h | " + " | ".join(f"{c:.2f}" for c in centres) + " |")
    print("|---|" + "---|" * len(centres))
    print("| real | " + " | ".join(f"{v:.0f}" for v in real_profile) + " |")
    print("| rendered | " + " | ".join(f"{v:.0f}" for v in render_profile) + " |")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
