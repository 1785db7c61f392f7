"""Make docs/images/report.png: report.html of a sample mission as headless chromium shows it.

    python -m benchmarks.report_figure [--out docs/images/report.png] [--keep DIR]

Maps sample_missions/tree6 with ``pipetopo build-map``, then spoils the map by hand so that the
report has something to mark (visit 0008 moved to the wrong node, pipe P5 removed, node N3's exits
turned 12°), evaluates it with ``pipetopo evaluate --truth``, opens report.html in Debian's
chromium through playwright and saves the top of the page, scaled to 800 px wide.
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

from PIL import Image
from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "sample_missions" / "tree6"


def spoil(map_json: Path) -> None:
    """The three hand-made mistakes the figure shows."""
    doc = json.loads(map_json.read_text())
    for visit in doc["visits"]:
        if visit["visit"] == "0008":
            moved_from, visit["node"] = visit["node"], "N2"
    for node in doc["nodes"]:
        if node["id"] == moved_from:
            node["visits"] = [v for v in node["visits"] if v != "0008"]
        if node["id"] == "N2":
            node["visits"].append("0008")
        if node["id"] == "N3":
            node["exits_deg"] = [(h + 12.0) % 360.0 for h in node["exits_deg"]]
    doc["edges"] = [e for e in doc["edges"] if e["id"] != "P5"]
    map_json.write_text(json.dumps(doc, indent=1))


def screenshot(page: Path, width: int, height: int) -> bytes:
    with sync_playwright() as manager:
        browser = manager.chromium.launch(
            executable_path=shutil.which("chromium"), args=["--no-sandbox"], headless=True
        )
        tab = browser.new_page(viewport={"width": width, "height": height})
        tab.goto(page.resolve().as_uri(), wait_until="load")
        data = tab.screenshot(full_page=False)
        browser.close()
    return data


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "report.png")
    parser.add_argument("--keep", type=Path, help="also copy the evaluation folder here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        # Relative paths inside the temporary folder, so the page names no machine's folders.
        work = Path(tmp)
        built, evaluation = work / "tree6-spoiled", work / "evaluation"
        subprocess.run(["pipetopo", "-q", "build-map", str(MISSION), "--out", str(built)], check=True)
        (built / "map.graphml").unlink()
        spoil(built / "map.json")
        for name in ("layout.yaml", "truth.yaml"):
            shutil.copy(MISSION / name, work / name)
        subprocess.run(
            [
                "pipetopo",
                "-q",
                "evaluate",
                built.name,
                "--layout",
                "layout.yaml",
                "--truth",
                "truth.yaml",
                "--out",
                evaluation.name,
            ],
            check=True,
            cwd=work,
        )
        shot = Image.open(io.BytesIO(screenshot(evaluation / "report.html", 1150, 1900)))
        if args.keep:
            shutil.copytree(evaluation, args.keep, dirs_exist_ok=True)
    small = shot.convert("RGB").resize((800, round(shot.height * 800 / shot.width)), Image.LANCZOS)
    small.save(args.out, optimize=True)
    print(f"{args.out}: {args.out.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
