"""End-to-end scaling: `build-map` seconds per visit on rendered missions of 10 to 2,000+ visits.

Run by hand (results go to the scaling section of docs/benchmarks.md)::

    python -m benchmarks.scaling --work /tmp/pipetopo-scaling      # ~25 min on 2 cores, ~600 MB

One mission is rendered over the EPANET KY4 layout (882 junctions, full of loops; sim-realistic,
JPEG files), about 2,100 visits. Missions of its first 10, 100, 1,000 visits and the whole are
made from it (files hard-linked, logs whole: a recorder's logs run past the last visit too),
and each is mapped from scratch by `pipetopo.pipeline.build_map_mission`, what `pipetopo
build-map` runs (decoding, stitching, exits, identification, the map, the written outputs),
single process. Reported per mission:
seconds per visit in total and per stage, and the visits identified correctly.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import yaml

from benchmarks.report import add_doc_option, section
from pipetopo.config import load_config
from pipetopo.evaluate.metrics import visit_correctness
from pipetopo.io.versions import versions_dir
from pipetopo.layout import load_layout
from pipetopo.pipeline import build_map_mission
from pipetopo.simulate.run import simulate
from pipetopo.simulate.write import write_mission

REPO = Path(__file__).resolve().parents[1]

KY4 = REPO.parent / "shared" / "data" / "layouts" / "epanet-ky4.yaml"


def prefix_mission(full: Path, visits: int, out: Path) -> list[str]:
    """A mission of the first ``visits`` visit folders of ``full`` (hard links); their truth."""
    if out.exists():
        shutil.rmtree(out)
    (out / "junctions").mkdir(parents=True)
    folders = sorted(p for p in (full / "junctions").iterdir() if p.is_dir())[:visits]
    for folder in folders:
        target = out / "junctions" / folder.name
        target.mkdir()
        for file in folder.iterdir():
            os.link(file, target / file.name)
    for name in ("mission.yaml", "imu.csv", "odometry.csv", "range.csv"):
        if (full / name).exists():
            os.link(full / name, out / name)
    truth = yaml.safe_load((full / "truth.yaml").read_text())
    return list(truth["visits"][:visits])


def render_ky4(full: Path, presets: list[str], overrides: list[str], seed: int) -> int:
    """Render the KY4 mission into ``full`` unless it is there; its number of visits."""
    if not (full / "truth.yaml").exists():
        start = time.perf_counter()
        config = load_config(presets, overrides)
        layout = load_layout(KY4, merge_zero_length=True)
        write_mission(simulate(layout, config, seed=seed), full, overwrite=True)
        print(f"rendered in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return len(yaml.safe_load((full / "truth.yaml").read_text())["visits"])


def clear_output(out: Path) -> None:
    """Remove a build-map OUT and its versions. build-map publishes OUT as a link to a version in
    a hidden sibling (with the records' cache): both go, or a second run would resume (or fail on
    the link)."""
    if out.is_symlink():
        out.unlink()
    elif out.exists():
        shutil.rmtree(out)
    shutil.rmtree(versions_dir(out), ignore_errors=True)


def build(
    mission_root: Path, out_root: Path, config_name: str, resume: bool = False
) -> tuple[dict[str, float], list[str]]:
    """`pipetopo build-map` from scratch (or resuming the geometry records of the last run in
    ``out_root`` when ``resume``): the stage timings (s) and every visit's node."""
    if not resume:
        clear_output(out_root)
    built = build_map_mission(mission_root, out_root, load_config([config_name]))
    timings = built.report["timings_s"]
    stages = {
        "load": timings["load"],
        "geometry": timings["geometry"],
        "mapping": sum(timings[k] for k in ("observe", "appearance", "identify", "build_map")),
        "write": timings["plot"] + timings["write"],
        "identify": timings["identify"],  # part of mapping
    }
    return stages, [v.node for v in built.result.topomap.visits]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/pipetopo-scaling"))
    parser.add_argument("--sizes", default="10,100,1000,0", help="visits per mission; 0 = all")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="Keep each mission's output folder and resume its per-visit geometry "
        "records (identification experiments: the geometry timings then mean nothing).",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    if not KY4.is_file():
        sys.exit(f"{KY4} is missing")
    preset = "sim-realistic"
    full = args.work / "ky4"
    total = render_ky4(full, [preset], ["simulate.output.image_format=jpeg"], seed=5)
    rows = []
    for size in (int(s) for s in args.sizes.split(",")):
        visits = size or total
        root = args.work / f"prefix-{visits}"
        if args.resume and (root / "junctions").is_dir():
            truth = yaml.safe_load((full / "truth.yaml").read_text())["visits"][:visits]
        else:
            truth = prefix_mission(full, visits, root)
        times, assignment = build(root, args.work / f"out-{visits}", preset, args.resume)
        correct = sum(visit_correctness(truth, assignment))
        rows.append((visits, times, correct))
        print(visits, times, correct, file=sys.stderr, flush=True)
    with section("scaling", not args.no_doc):
        print(
            f"## Scaling end to end (`benchmarks/scaling.py`, {datetime.date.today().isoformat()}, "
            f"{platform.machine()}, {os.cpu_count()} cores, one process, Python "
            f"{platform.python_version()})\n"
        )
        print(
            "| visits | s/visit total | load | geometry | mapping | of which identify | write "
            "| visits correct | ratio to first |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        base = None
        for visits, times, correct in rows:
            per = {k: 1000.0 * v / visits for k, v in times.items()}
            total_ms = sum(v for k, v in per.items() if k != "identify")
            base = base or total_ms
            print(
                f"| {visits} | {total_ms / 1000:.3f} | {per['load']:.1f} ms | {per['geometry']:.1f} ms | "
                f"{per['mapping']:.1f} ms | {per['identify']:.1f} ms | {per['write']:.1f} ms | "
                f"{correct}/{visits} | {total_ms / base:.2f} |"
            )


if __name__ == "__main__":
    main()
