"""Make docs/images/panorama.png: one sample-mission panorama with its detected and true exits.

    python -m benchmarks.panorama_figure [--visit 0001]

Maps sample_missions/tree6 into a temporary folder with ``pipetopo build-map`` and draws the
chosen visit's panorama, the exits found (orange) and the simulator's true exits (cyan).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import cv2
import matplotlib
import yaml

matplotlib.use("Agg")
import matplotlib.pyplot as plt

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "sample_missions" / "tree6"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visit", default="0001")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        subprocess.run(["pipetopo", "-q", "build-map", str(MISSION), "--out", str(out)], check=True)
        pano = cv2.imread(str(out / "panoramas" / f"{args.visit}.png"), cv2.IMREAD_GRAYSCALE)
        record = json.loads((out / "visits" / f"{args.visit}.stitch.json").read_text())
        exits = json.loads((out / "visits" / f"{args.visit}.exits.json").read_text())["exits"]
    truth = yaml.safe_load((MISSION / "truth.yaml").read_text())
    true_exits = truth["visit_truth"][int(args.visit)]["exits_deg"]

    def column(heading: float) -> float:
        return ((record["heading_left_deg"] - heading) % 360.0) * record["px_per_deg"]

    fig, axes = plt.subplots(figsize=(10, 3.0), dpi=100)
    axes.imshow(pano, cmap="gray", vmin=0, vmax=255, aspect="auto")
    for found in exits:
        axes.axvline(column(found["heading_deg"]), color="tab:orange", lw=1.5)
        axes.text(
            column(found["heading_deg"]) + 4,
            18,
            f"{found['heading_deg']:.1f}°",
            color="tab:orange",
            fontsize=9,
        )
    for heading in true_exits:
        axes.axvline(column(heading), color="tab:cyan", lw=1, ls="--")
    axes.set_xlabel("panorama column (heading decreases to the right, as the camera saw it)")
    axes.set_yticks([])
    axes.set_title(
        f"sample_missions/tree6 visit {args.visit}: detected exits (orange) and true exits (cyan, dashed)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(REPO / "docs" / "images" / "panorama.png")


if __name__ == "__main__":
    main()
