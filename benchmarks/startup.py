"""Start-up of the command line: ``pipetopo --help``, ``config show``, and ``inspect`` up to its work.

Run by hand: ``python -m benchmarks.startup [MISSION]`` (MISSION: a mission of about 100
visits; without it one is simulated into a temporary folder). Each figure is the median of
10 fresh interpreters (``time.perf_counter`` around ``subprocess.run``); ``inspect`` is timed
until the mission loader is entered (the start-up a user waits before any visit is read) and
in full, ``build-map --jobs 1`` until its first visit's work begins (imports, configuration,
the mission loaded, the output folder checked and locked: issue 15's 0.5 s). The imports of
``--help`` come from ``python -X importtime``. Writes its section of docs/benchmarks.md between
the ``startup`` markers.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from benchmarks.report import add_doc_option, write_section

REPO = Path(__file__).resolve().parents[1]
RUNS = 10
# Runs `pipetopo ARGS` in-process but stops when the mission loader is entered.
UNTIL_LOAD = """
import sys
import pipetopo.mission as mission
def stop(*args, **kwargs):
    raise SystemExit(0)
mission.load_mission = stop
from pipetopo.cli.main import main
sys.argv = ["pipetopo", *sys.argv[1:]]
main()
"""
# Runs `pipetopo build-map ARGS` in-process but stops when the first visit's work begins.
UNTIL_VISIT = """
import sys
import pipetopo.pipeline.geometry_stage as stage
def stop(*args, **kwargs):
    raise SystemExit(0)
stage.compute_visit = stop
from pipetopo.cli.main import main
sys.argv = ["pipetopo", *sys.argv[1:]]
main()
"""


def timed(args: list[str], runs: int = RUNS) -> list[float]:
    """Wall seconds of ``runs`` fresh interpreters running ``args``."""
    seconds = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        seconds.append(time.perf_counter() - start)
    return seconds


def heavy_imports(args: list[str]) -> list[str]:
    """Top-level modules over 20 ms cumulative in ``python -X importtime`` of ``args``."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", *args], cwd=REPO, capture_output=True, text=True, check=False
    )
    found = []
    for line in done.stderr.splitlines():
        parts = line.split("|")
        top = len(parts) == 3 and parts[1].strip().isdigit() and not parts[2].startswith("  ")
        if top and int(parts[1]) > 20_000:
            found.append(f"{parts[2].strip()} {int(parts[1]) / 1000:.0f} ms")
    return found


def mission_of_100(folder: Path) -> Path:
    out = folder / "m100"
    subprocess.run(
        [
            sys.executable,
            "-c",
            "from pipetopo.cli.main import main; main()",
            "-q",
            "simulate",
            "--random-layout",
            "--junctions",
            "50",
            "--loops",
            "2",
            "--seed",
            "5",
            "--out",
            str(out),
            "--set",
            "simulate.capture.images=5",  # 72° steps overlap the 90° field of view (4 x 90° only abut)
            "--set",
            "simulate.capture.yaw_step_deg=72",
            "--set",
            "simulate.camera.width=64",
            "--set",
            "simulate.camera.height=48",
        ],
        cwd=REPO,
        check=True,
    )
    return out


def measure(mission: Path, scratch: Path) -> dict[str, list[float]]:
    cli = [sys.executable, "-c", "from pipetopo.cli.main import main; main()"]
    return {
        "python -c pass (the interpreter alone)": timed([sys.executable, "-c", "pass"]),
        "pipetopo --help": timed([*cli, "--help"]),
        "pipetopo config show": timed([*cli, "config", "show"]),
        "pipetopo build-map --help": timed([*cli, "build-map", "--help"]),
        "pipetopo inspect MISSION, until the loader starts": timed(
            [sys.executable, "-c", UNTIL_LOAD, "inspect", str(mission)]
        ),
        "pipetopo inspect MISSION, in full": timed([*cli, "inspect", str(mission)], runs=3),
        "pipetopo build-map MISSION --jobs 1, until the first visit's work": timed(
            [
                sys.executable,
                "-c",
                UNTIL_VISIT,
                "-q",
                "build-map",
                str(mission),
                "--out",
                str(scratch / "map"),
                "--jobs",
                "1",
            ]
        ),
    }


def markdown(figures: dict[str, list[float]], visits: int, imports: list[str]) -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = [
        "## Start-up",
        "",
        f"`python -m benchmarks.startup`, {date.today().isoformat()}, {platform.machine()} "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, load average {load:.1f} "
        "(the machine was shared). Median and max of 10 fresh interpreters (3 for the full inspect); "
        f"the mission has {visits} visits.",
        "",
        "| command | median s | max s |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {statistics.median(v):.3f} | {max(v):.3f} |" for name, v in figures.items()]
    lines += [
        "",
        "Commands are imported on first use (cli/main.py's table of names), and no command "
        "module imports numpy, OpenCV, SciPy, pandas, networkx or matplotlib at module level. "
        "Imports over 20 ms in `--help`: " + (", ".join(imports) or "none") + ".",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "mission",
        nargs="?",
        type=Path,
        help="a mission of about 100 visits (default: one simulated into a temporary folder)",
    )
    add_doc_option(parser)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        mission = args.mission or mission_of_100(Path(folder))
        visits = len([p for p in (mission / "junctions").iterdir() if p.is_dir()])
        figures = measure(mission, Path(folder))
        imports = heavy_imports(
            [
                "-c",
                "import sys; from pipetopo.cli.main import main; sys.argv = ['pipetopo', '--help']; main()",
            ]
        )
    text = markdown(figures, visits, imports)
    print(text)
    if not args.no_doc:
        write_section("startup", text)


if __name__ == "__main__":
    main()
