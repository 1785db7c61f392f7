"""report.md and report.html from hand-made reports."""

from __future__ import annotations

from pipetopo.evaluate.pages import render_pages
from tests.evaluate.report_fixture import empty_case, make_case


def test_pages_show_the_metrics_and_flag_the_wrong_parts() -> None:
    report, map_doc, layout = make_case()
    md, page = render_pages(report, map_doc, layout, None)
    assert "visits correct" in md and f"{report['metrics']['visits_correct']:.3f}" in md
    assert "| m3 | D |" in md  # the wrong node, listed
    assert "Wrong map pipes (1)" in md
    assert page.startswith("<!DOCTYPE html>") and "</html>" in page
    assert "http://" not in page and "https://" not in page


def test_pages_cope_with_nulls_and_empty_lists() -> None:
    report, map_doc, layout = empty_case()
    md, page = render_pages(report, map_doc, layout, None)
    assert "n/a" in md and "ambiguous" in md
    assert "<table>" in page
