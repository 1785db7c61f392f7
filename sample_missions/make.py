"""Regenerate the committed sample missions exactly: ``python sample_missions/make.py``.

Each recipe is one ``pipetopo simulate`` run (layout, seed, configuration); the simulator is
deterministic, so the same code and libraries give the same bytes. Images are JPEG (quality
90) at 320 x 240 to keep the missions small (together under 5 MB).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
JPEG = ["simulate.output.image_format=jpeg", "simulate.output.jpeg_quality=90"]

# name: (layout file, seed, presets, overrides)
RECIPES: dict[str, tuple[str, int, list[str], list[str]]] = {
    # The thesis's kind of network: a tree of six junctions, 12 images at 30° per visit.
    "tree6": ("layouts/tree6.yaml", 1, [], JPEG),
    # One loop of look-alike bends, realistic errors, 8 images at 45° per visit.
    "loop5": (
        "layouts/loop5.yaml",
        2,
        ["sim-realistic"],
        [*JPEG, "simulate.capture.images=8", "simulate.capture.yaw_step_deg=45.0"],
    ),
}


def command(name: str) -> list[str]:
    """The ``pipetopo`` arguments that make sample mission ``name``."""
    layout, seed, presets, overrides = RECIPES[name]
    args = ["simulate", str(HERE / layout), "--out", str(HERE / name), "--seed", str(seed), "--overwrite"]
    for preset in presets:
        args += ["--config", preset]
    for override in overrides:
        args += ["--set", override]
    return args


def main() -> int:
    from pipetopo.cli.main import cli

    for name in RECIPES:
        try:
            cli.main(args=["-q", *command(name)], prog_name="pipetopo", standalone_mode=False)
        except SystemExit as stop:
            if stop.code:
                return int(stop.code)
        print(f"made {HERE / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
