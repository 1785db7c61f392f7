"""``pipetopo batch`` throughput and overhead: ``nice -n 10 python -m benchmarks.batch``.

Renders an archive of rendered missions (tree6 and loop5 layouts, sample_missions/make.py's
recipes with other seeds; cached in --work), then measures:

1. the plain in-process work: build_map_mission + evaluate_map per mission, one after another,
   in this process with ``cv2.setNumThreads(1)`` (what a batch worker does per mission);
2. ``run_batch`` with 1 job and with 2 jobs into fresh output trees: wall time, the workers'
   start-up (the pool's first mission less its in-worker time) and the overhead per mission;
3. a rerun with nothing changed (every mission skipped), in process, scaled to 100 missions,
   and the CLI's own start-up (``pipetopo --version``), paid once per batch;
4. the workers' peak resident memory (summary column worker_peak_mb).

Prints a markdown section for docs/benchmarks.md, with the machine's load before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
from click.testing import CliRunner
from pipetopo.cli.main import cli

from benchmarks.report import add_doc_option, section
from pipetopo.batch.run import BatchOptions, run_batch
from pipetopo.batch.worker import peak_mb
from pipetopo.config import load_config
from pipetopo.evaluate.run import evaluate_map
from pipetopo.pipeline import build_map_mission

REPO = Path(__file__).resolve().parents[1]

JPEG = ["simulate.output.image_format=jpeg", "simulate.output.jpeg_quality=90"]
RECIPES = {  # sample_missions/make.py's, with the seed free
    "tree6": ("tree6.yaml", [], JPEG),
    "loop5": ("loop5.yaml", ["sim-realistic"],
              [*JPEG, "simulate.capture.images=8", "simulate.capture.yaw_step_deg=45.0"]),
}


def render(archive: Path, count: int) -> list[Path]:
    """``count`` rendered missions, alternating layouts, seeds 101, 102, ... (kept between runs)."""
    missions = []
    for index in range(count):
        name = list(RECIPES)[index % 2]
        layout, presets, overrides = RECIPES[name]
        target = archive / f"site-{name}" / f"{name}-s{101 + index}"
        if not (target / "truth.yaml").is_file():
            args = ["simulate", str(REPO / "sample_missions" / "layouts" / layout), "--out", str(target),
                    "--seed", str(101 + index), "--overwrite"]
            for preset in presets:
                args += ["--config", preset]
            for override in overrides:
                args += ["--set", override]
            result = CliRunner().invoke(cli, ["-q", *args])
            if result.exit_code != 0:
                raise SystemExit(f"simulate failed: {result.output}")
        missions.append(target)
    return missions


def in_process(missions: list[Path], out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of the plain work, one mission after another in this process."""
    cv2.setNumThreads(1)
    config = load_config()
    start, cpu = time.perf_counter(), time.process_time()
    for mission in missions:
        built = build_map_mission(mission, out / mission.name, config)
        evaluate_map(built.out.root, mission / "layout.yaml", config, mission / "truth.yaml",
                     out / mission.name / "evaluation-plain")
    return time.perf_counter() - start, time.process_time() - cpu


def batch(archive: Path, out: Path, jobs: int) -> tuple[float, float, list[dict]]:
    """Wall seconds, this (the batch) process's CPU seconds, the summary rows."""
    shutil.rmtree(out, ignore_errors=True)
    start, cpu = time.perf_counter(), time.process_time()
    result = run_batch(BatchOptions(archive, out, jobs=jobs))
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    if result.exit_code != 0:
        raise SystemExit(f"batch failed: {[r['error'] for r in result.rows if r['error']]}")
    return seconds, cpu, result.rows


def rerun_at_scale(archive: Path, out: Path, copies: int) -> tuple[int, float]:
    """A rerun with nothing changed over ``copies`` times the archive's missions.

    The copies are hard links (same names, sizes and times, so the same fingerprints); their
    manifest entries and outputs are the originals' (links), so every mission is skipped: this
    times discovery, fingerprints, the manifest and the summary, as a nightly rerun pays them.
    """
    big, big_out = archive.parent / "archive-big", archive.parent / "out-big"
    shutil.rmtree(big, ignore_errors=True)
    shutil.rmtree(big_out, ignore_errors=True)
    big_out.mkdir()
    manifest = json.loads((out / "manifest.json").read_text())
    entries = {}
    for copy in range(copies):
        for key, entry in manifest["missions"].items():
            new = f"copy{copy:03d}/{key}"
            (big / new).parent.mkdir(parents=True, exist_ok=True)
            subprocess.run(["cp", "-al", str(archive / key), str(big / new)], check=True)
            (big_out / new).parent.mkdir(parents=True, exist_ok=True)
            os.symlink((out / key).resolve(), big_out / new)
            entries[new] = entry
    (big_out / "manifest.json").write_text(json.dumps({**manifest, "missions": entries}))
    start = time.perf_counter()
    result = run_batch(BatchOptions(big, big_out))
    seconds = time.perf_counter() - start
    assert {r["status"] for r in result.rows} == {"skipped"}, {r["status"] for r in result.rows}
    return len(result.rows), seconds


def cli_startup() -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from pipetopo.cli.main import main; main()", "--version"],
                   cwd=REPO,
                   check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=12)
    parser.add_argument("--work", type=Path, default=Path("/tmp/pipetopo-bench-batch"))
    parser.add_argument("--copies", type=int, default=10, help="archive copies for the large rerun")
    add_doc_option(parser)
    args = parser.parse_args()
    archive = args.work / "archive"
    load_before = os.getloadavg()
    missions = render(archive, args.missions)
    visits = sum(len(list((m / "junctions").iterdir())) for m in missions)

    shutil.rmtree(args.work / "plain", ignore_errors=True)
    plain, plain_cpu = in_process(missions, args.work / "plain")
    one, one_cpu, rows1 = batch(archive, args.work / "out1", 1)
    two, two_cpu, rows2 = batch(archive, args.work / "out2", 2)
    inside1 = sum(r["seconds"] for r in rows1)
    workers1 = sum(r["cpu_seconds"] for r in rows1)
    workers2 = sum(r["cpu_seconds"] for r in rows2)
    start = time.perf_counter()
    rerun = run_batch(BatchOptions(archive, args.work / "out1"))
    rerun_s = time.perf_counter() - start
    assert {r["status"] for r in rerun.rows} == {"skipped"}
    big_n, big_s = rerun_at_scale(archive, args.work / "out1", args.copies)
    startup = cli_startup()
    load_after = os.getloadavg()
    peak = max(r["worker_peak_mb"] for r in rows1 + rows2)

    with section("batch", not args.no_doc):
        n = len(missions)
        print(f"## Batch: throughput and overhead (`benchmarks/batch.py`, {time.strftime('%Y-%m-%d')}, "
              f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n")
        print(f"{n} rendered missions ({visits} visits: tree6 and loop5 layouts, seeds 101-{100 + n}), each "
              "mapped and evaluated against its layout and truth. Load average (1 min) before / after: "
              f"{load_before[0]:.1f} / {load_after[0]:.1f} on {os.cpu_count()} cores; this process in "
              "`nice -n 10`.\n")
        print("| run | wall s | missions/min | vs 1 job | CPU s: batch process + workers (in process) |")
        print("|---|---|---|---|---|")
        print(f"| in process, one after another (build_map_mission + evaluate_map) | {plain:.1f} | "
              f"{60 * n / plain:.1f} | | {plain_cpu:.1f} |")
        print(f"| batch, 1 job | {one:.1f} | {60 * n / one:.1f} | 1.00x | {one_cpu:.1f} + {workers1:.1f} |")
        print(f"| batch, 2 jobs | {two:.1f} | {60 * n / two:.1f} | {one / two:.2f}x | "
              f"{two_cpu:.1f} + {workers2:.1f} |")
        print()
        cpu_overhead = 100 * (one_cpu + workers1 - plain_cpu) / plain_cpu
        print(f"- batch overhead over the in-process work, in CPU time: {cpu_overhead:+.1f} % "
              f"(wall: {100 * (one - plain) / plain:+.1f} %); the missions' wall time inside the workers was "
              f"{inside1:.1f} s, so the pool's start, discovery, fingerprints, manifest and summary took "
              f"{one - inside1:.1f} s of wall time ({(one - inside1) / n:.2f} s per mission).")
        print(f"- rerun with nothing changed: {rerun_s:.3f} s for {n} missions; {big_s:.3f} s for {big_n} "
              f"missions ({100 * big_s / big_n:.2f} s per 100), in process; the CLI's start-up adds "
              f"{startup:.1f} s once.")
        print(f"- peak resident memory of a worker: {peak:.0f} MB (this process, after the in-process run: "
              f"{peak_mb():.0f} MB).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
