"""report.html in a real browser: Debian's chromium driven by playwright (headless).

Checks that every image decodes (naturalWidth > 0), that the page logs no console error and
fetches nothing, and takes a screenshot. Skips, saying why, where chromium or playwright is
missing or chromium cannot start.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipetopo.evaluate import thumbnails
from pipetopo.evaluate.pages import render_pages
from tests.evaluate.report_fixture import make_case, write_map_folder


def _browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium)")
    manager = sync_api.sync_playwright().start()
    try:
        browser = manager.chromium.launch(executable_path=executable, args=["--no-sandbox"], headless=True)
    except Exception as err:  # any launch failure means: cannot test here
        manager.stop()
        pytest.skip(f"chromium at {executable} cannot be launched: {str(err).splitlines()[0]}")
    return manager, browser


def open_report(page_path: Path, screenshot: Path | None = None) -> dict:
    """Open report.html; return the images' natural widths, console errors and requests made."""
    manager, browser = _browser()
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        errors: list[str] = []
        requests: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto(page_path.resolve().as_uri(), wait_until="load")
        widths = page.eval_on_selector_all(
            "img", "els => els.map(e => [e.alt, e.complete ? e.naturalWidth : 0])"
        )
        if screenshot is not None:
            page.screenshot(path=str(screenshot), full_page=False)
        return {"widths": widths, "errors": errors, "requests": requests}
    finally:
        browser.close()
        manager.stop()


@pytest.mark.parametrize("n_visits", [None, 2000])
def test_report_html_renders_every_image_in_chromium(tmp_path: Path, n_visits: int | None) -> None:
    report, map_doc, layout = make_case(n_visits=n_visits)
    map_dir = write_map_folder(tmp_path / "map", map_doc)
    _, text = render_pages(report, map_doc, layout, map_dir)
    page_path = tmp_path / "report.html"
    page_path.write_text(text, encoding="utf-8")
    seen = open_report(page_path, tmp_path / "report.png")
    names = [alt for alt, _ in seen["widths"]]
    assert "the map over the layout" in names and "visit timeline" in names
    shown = min(len(map_doc["visits"]), thumbnails.MAX_THUMBNAILS)
    assert sum(alt.startswith("panorama of visit") for alt in names) == shown
    assert all(width > 0 for _, width in seen["widths"]), seen["widths"]
    assert seen["errors"] == []
    assert all(url.startswith(("file:", "data:")) for url in seen["requests"]), seen["requests"]
    assert (tmp_path / "report.png").stat().st_size > 0
