"""``pipetopo batch`` throughput and overhead: ``nice -n 10 python -m benchmarks.batch``.

Renders an archive of rendered missions (tree6 and loop5 layouts, sample_missions/make.py's
recipes with other seeds; cached in --work), then measures:

1. the plain in-process work: build_map_mission + evaluate_map per mission, one after another,
   in this process with ``cv2.setNumThreads(1)`` (what a batch worker does per mission);
2. ``run_batch`` with 1 job and with 2 jobs into fresh output trees: wall time, the workers'
   start-up (the pool's first mission less its in-worker time) and the overhead per mission;
3. a rerun with nothing changed (every mission skipped), in process and through the CLI,
   scaled to 100 missions, and the start-up of ``pipetopo batch --help``;
4. the workers' peak resident memory (summary column worker_peak_mb);
5. the manifest's cost per finished mission at 1,000 missions: the journal line it appends now
   against the whole-file rewrite it replaced (``--manifest-only`` runs this part alone).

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
from pipetopo.batch.manifest import JOURNAL_NAME, MANIFEST_NAME, Entry, Manifest
from pipetopo.batch.run import BatchOptions, run_batch
from pipetopo.batch.worker import peak_mb
from pipetopo.config import load_config
from pipetopo.evaluate.run import evaluate_map
from pipetopo.pipeline import build_map_mission

REPO = Path(__file__).resolve().parents[1]

JPEG = ["simulate.output.image_format=jpeg", "simulate.output.jpeg_quality=90"]
RECIPES = {  # sample_missions/make.py's, with the seed free
    "tree6": ("tree6.yaml", [], JPEG),
    "loop5": (
        "loop5.yaml",
        ["sim-realistic"],
        [*JPEG, "simulate.capture.images=8", "simulate.capture.yaw_step_deg=45.0"],
    ),
}


def render(archive: Path, count: int) -> list[Path]:
    """``count`` rendered missions, alternating layouts, seeds 101, 102, ... (kept between runs)."""
    missions = []
    for index in range(count):
        name = list(RECIPES)[index % 2]
        layout, presets, overrides = RECIPES[name]
        target = archive / f"site-{name}" / f"{name}-s{101 + index}"
        if not (target / "truth.yaml").is_file():
            args = [
                "simulate",
                str(REPO / "sample_missions" / "layouts" / layout),
                "--out",
                str(target),
                "--seed",
                str(101 + index),
                "--overwrite",
            ]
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
        evaluate_map(
            built.out.root,
            mission / "layout.yaml",
            config,
            mission / "truth.yaml",
            out / f"{mission.name}-evaluation-plain",  # beside the map: a published version is never modified
        )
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


def cli_seconds(*args: str) -> float:
    """Wall seconds of ``pipetopo ARGS`` in a fresh interpreter (its start-up included)."""
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "from pipetopo.cli.main import main; main()", *args],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - start


def _sample_entry(index: int, out: Path | None) -> Entry:
    """A realistic manifest entry: a real run's (row and metrics included) where there is one."""
    path = (out / MANIFEST_NAME) if out is not None else None
    if path is not None and path.is_file():
        value = next(iter(json.loads(path.read_text())["missions"].values()))
        return Entry(**{**value, "fingerprint": f"{index:064x}"})
    row = {"mission": f"site/run{index}", "visits": 11, "nodes": 6, "warnings": None}
    return Entry("folder", f"{index:064x}", None, "c" * 64, "0.1.0", "ok", row, {"coverage": 1.0})


def manifest_cost(work: Path, missions: int = 1000, source: Path | None = None) -> dict[str, float]:
    """Seconds and bytes the manifest costs over ``missions`` finished missions, both ways.

    ``rewrite``: the whole manifest replaced after every mission (the former behaviour);
    ``journal``: one fsync'd line per mission, then one fold into manifest.json.
    """
    entries = [_sample_entry(index, source) for index in range(missions)]
    results: dict[str, float] = {}
    for way in ("rewrite", "journal"):
        folder = work / f"manifest-{way}"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        manifest, written = Manifest(folder / MANIFEST_NAME), 0
        start = time.perf_counter()
        for index, entry in enumerate(entries):
            key = f"site/run{index:05d}"
            if way == "rewrite":
                manifest.entries[key] = entry
                manifest.save()
                written += (folder / MANIFEST_NAME).stat().st_size
            else:
                before = (folder / JOURNAL_NAME).stat().st_size if index else 0
                manifest.record(key, entry)
                written += (folder / JOURNAL_NAME).stat().st_size - before
        manifest.save()
        written += (folder / MANIFEST_NAME).stat().st_size
        results[f"{way}_s"] = time.perf_counter() - start
        results[f"{way}_mb"] = written / 2**20
    results["manifest_mb"] = (work / "manifest-journal" / MANIFEST_NAME).stat().st_size / 2**20
    return results


def manifest_lines(cost: dict[str, float], missions: int) -> list[str]:
    return [
        f"- **Manifest at {missions} missions**: one journal line per finished mission took "
        f"{1000 * cost['journal_s'] / missions:.2f} ms ({cost['journal_s']:.2f} s in all, with the final "
        f"fold into a {cost['manifest_mb']:.1f} MB manifest.json; {cost['journal_mb']:.1f} MB written); "
        f"rewriting the whole manifest after each mission, as before, took {cost['rewrite_s']:.1f} s "
        f"and wrote {cost['rewrite_mb']:.0f} MB (it grows with the square of the missions)."
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=12)
    parser.add_argument("--work", type=Path, default=Path("/tmp/pipetopo-bench-batch"))
    parser.add_argument("--copies", type=int, default=10, help="archive copies for the large rerun")
    parser.add_argument(
        "--manifest-only",
        action="store_true",
        help="measure only the manifest's cost (item 5), print it, write nothing",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    if args.manifest_only:
        cost = manifest_cost(args.work, 1000, args.work / "out1")
        print("\n".join(manifest_lines(cost, 1000)))
        return 0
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
    big_cli_s = cli_seconds(
        "-q", "batch", str(archive.parent / "archive-big"), "--out", str(archive.parent / "out-big")
    )
    startup = cli_seconds("batch", "--help")
    cost = manifest_cost(args.work, 1000, args.work / "out1")
    load_after = os.getloadavg()
    peak = max(r["worker_peak_mb"] for r in rows1 + rows2)

    with section("batch", not args.no_doc):
        n = len(missions)
        print(
            f"## Batch: throughput and overhead (`benchmarks/batch.py`, {time.strftime('%Y-%m-%d')}, "
            f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()})\n"
        )
        print(
            f"{n} rendered missions ({visits} visits: tree6 and loop5 layouts, seeds 101-{100 + n}), each "
            "mapped and evaluated against its layout and truth. Load average (1 min) before / after: "
            f"{load_before[0]:.1f} / {load_after[0]:.1f} on {os.cpu_count()} cores; this process in "
            "`nice -n 10`.\n"
        )
        print("| run | wall s | missions/min | vs 1 job | CPU s: batch process + workers (in process) |")
        print("|---|---|---|---|---|")
        print(
            f"| in process, one after another (build_map_mission + evaluate_map) | {plain:.1f} | "
            f"{60 * n / plain:.1f} | | {plain_cpu:.1f} |"
        )
        print(f"| batch, 1 job | {one:.1f} | {60 * n / one:.1f} | 1.00x | {one_cpu:.1f} + {workers1:.1f} |")
        print(
            f"| batch, 2 jobs | {two:.1f} | {60 * n / two:.1f} | {one / two:.2f}x | "
            f"{two_cpu:.1f} + {workers2:.1f} |"
        )
        print()
        cpu_overhead = 100 * (one_cpu + workers1 - plain_cpu) / plain_cpu
        print(
            f"- batch overhead over the in-process work, in CPU time: {cpu_overhead:+.1f} % "
            f"(wall: {100 * (one - plain) / plain:+.1f} %); the missions' wall time inside the workers was "
            f"{inside1:.1f} s, so the pool's start, discovery, fingerprints, manifest and summary took "
            f"{one - inside1:.1f} s of wall time ({(one - inside1) / n:.2f} s per mission)."
        )
        print(
            f"- rerun with nothing changed: {rerun_s:.3f} s for {n} missions; {big_s:.3f} s for {big_n} "
            f"missions ({100 * big_s / big_n:.2f} s per 100), in process; through the CLI (a fresh "
            f"interpreter, imports included) {big_cli_s:.2f} s for the {big_n}; `pipetopo batch --help` "
            f"takes {startup:.2f} s."
        )
        print("\n".join(manifest_lines(cost, 1000)))
        print(
            f"- peak resident memory of a worker: {peak:.0f} MB (this process, after the in-process run: "
            f"{peak_mb():.0f} MB)."
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
