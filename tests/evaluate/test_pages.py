"""report.md and report.html from hand-made reports (tests/evaluate/report_fixture.py)."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np

from pipetopo.evaluate import thumbnails
from pipetopo.evaluate.pages import png_size, render_html, render_markdown, render_pages
from tests.evaluate.report_fixture import drift_deg, empty_case, make_case, write_map_folder

IMG = re.compile(r'<img src="data:image/(png|jpeg);base64,([A-Za-z0-9+/=]+)" alt="([^"]*)"')


def _images(page: str) -> list[tuple[str, str, bytes]]:
    return [(kind, alt, base64.b64decode(data)) for kind, data, alt in IMG.findall(page)]


def test_pages_show_the_metrics_and_flag_the_wrong_parts() -> None:
    report, map_doc, layout = make_case()
    md, page = render_pages(report, map_doc, layout, None)
    assert f"{report['metrics']['visits_correct']:.3f}" in md
    assert "| m3 | D | 0.000 | 2 / 3 |" in md  # the wrong node, with its exit counts
    assert "Wrong map pipes (1)" in md and "| e3 | m3 - m4 | P4 | 10.0 |" in md
    assert "Visits decided wrongly (2)" in md
    assert "The mission covered 5 of 6 layout nodes and 4 of 5 pipes." in md
    assert "| exit angle error | ±5° | ±10.0° (max) |" in md
    assert "## Layout nodes the mission did not reach (1)" in md and "| F |" in md
    assert "| m3 | D | WRONG | 0.000 | 2 / 3 | 0.0 0.0 |" in md
    assert "| 0004 | new | m3 | D | WRONG | n/a | 0.0 0.0 0.0 |  |" in md
    assert "<tr><td>m3</td><td>D</td><td>WRONG</td><td>0.000</td><td>2 / 3</td><td>0.0 0.0</td></tr>" in page
    assert (
        "<tr><td>m1</td><td>B</td><td>right</td><td>0.000</td><td>3 / 3</td><td>0.0 10.0 0.0</td></tr>"
        in page
    )
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "http://" not in page and "https://" not in page and "<script" not in page


def test_html_plots_are_decodable_inline_images() -> None:
    report, map_doc, layout = make_case()
    _, page = render_pages(report, map_doc, layout, None)
    images = _images(page)
    assert [alt for _, alt, _ in images] == [
        "the map over the layout",
        "heading error histogram",
        "visit timeline",
    ]
    for _, _, data in images:
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert decoded is not None and decoded.shape[1] == png_size(data)[0]


def test_overlay_marks_the_wrong_node_red_at_its_layout_position() -> None:
    from pipetopo.evaluate import plots

    report, map_doc, layout = make_case(wrong_node=True)
    positions = plots.map_positions(report, map_doc)
    for node_id, (x, y) in positions.items():
        true = layout.node(report["correspondence"][node_id])
        assert abs(x - true.x) < 1e-6 and abs(y - true.y) < 1e-6
    red = np.array([0xD6, 0x28, 0x28])
    with_wrong = cv2.imdecode(np.frombuffer(plots.overlay_png(report, map_doc, layout), np.uint8), 1)
    right_report, right_map, _ = make_case(wrong_node=False)
    without = cv2.imdecode(np.frombuffer(plots.overlay_png(right_report, right_map, layout), np.uint8), 1)

    def reds(image: np.ndarray) -> int:
        return int(np.sum(np.all(np.abs(image[:, :, ::-1].astype(int) - red) < 20, axis=2)))

    assert reds(with_wrong) > reds(without) + 50


def test_pages_are_byte_identical_run_to_run(tmp_path: Path) -> None:
    report, map_doc, layout = make_case()
    folder = write_map_folder(tmp_path / "map", map_doc)
    first = render_pages(report, map_doc, layout, folder)
    report["timings_s"] = {"registration": 12.5, "metrics": 0.75}  # timings differ run to run
    assert render_pages(report, map_doc, layout, folder) == first


def test_pages_cope_with_nulls_and_empty_lists() -> None:
    report, map_doc, layout = empty_case()
    md, page = render_pages(report, map_doc, layout, Path("/nonexistent"))
    assert "| visits correct | n/a | visits_correct |" in md and "The registration is ambiguous" in md
    assert "time limit reached" in md and "Coverage: not known." in md
    assert len(_images(page)) == 3


def test_survey_only_report_says_there_is_no_truth() -> None:
    report, map_doc, _ = make_case(truth=False, wrong_node=False, ambiguous=True)
    md, page = render_markdown(report, map_doc), render_html(report, map_doc)
    assert "| visits correct | n/a | visits_correct |" in md and "| truth | none |" in md
    assert "from the survey alone" in md and "Visit decisions" not in md
    assert "The registration is ambiguous" in page


def test_strip_shows_wrong_visits_first_with_exits_drawn(tmp_path: Path) -> None:
    report, map_doc, layout = make_case()
    folder = write_map_folder(tmp_path / "map", map_doc)
    _, page = render_pages(report, map_doc, layout, folder)
    strip = [alt for kind, alt, _ in _images(page) if kind == "jpeg"]
    wrong = [v["visit"] for v in report["visits"] if v["correct"] is False]
    assert strip[: len(wrong)] == [f"panorama of visit {v}" for v in wrong]
    assert len(strip) == len(map_doc["visits"])
    # The detected exit of visit 0000 (no drift) is drawn red at its column, the layout's in teal.
    visit = map_doc["visits"][0]
    jpeg, width, _ = thumbnails.thumbnail(folder, visit["visit"], [visit["exits_deg"][0]])
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR).astype(int)
    column = int(round(((0.0 - visit["exits_deg"][0]) % 360.0) * width / 360.0)) % width
    band = image[:, max(column - 2, 0) : column + 3]
    assert np.any((band[:, :, 2] > 150) & (band[:, :, 1] < 90))  # red (BGR)
    assert np.any((band[:, :, 0] > 120) & (band[:, :, 2] < 90))  # teal
    # Rows no camera image covered (alpha 0) are light grey, not black.
    assert np.all(image[-3:, : column - 4] > 180)


def test_warnings_are_shown() -> None:
    report, map_doc, _ = make_case()
    report["warnings"] = ["the layout has 2 coincident nodes folded", "a <b> tag"]
    md, page = render_markdown(report, map_doc), render_html(report, map_doc)
    assert "## Warnings" in md and "- the layout has 2 coincident nodes folded" in md
    assert "<li>a &lt;b&gt; tag</li>" in page


def test_a_2000_visit_mission_stays_a_small_page(tmp_path: Path) -> None:
    report, map_doc, layout = make_case(n_visits=2000)
    folder = write_map_folder(tmp_path / "map", map_doc, width=1000, height=240)
    _, page = render_pages(report, map_doc, layout, folder)
    size = len(page.encode("utf-8"))
    assert size < 5_000_000, size
    jpegs = [alt for kind, alt, _ in _images(page) if kind == "jpeg"]
    assert len(jpegs) == thumbnails.MAX_THUMBNAILS
    wrong = sum(1 for v in report["visits"] if v["correct"] is False)
    assert wrong > thumbnails.MAX_THUMBNAILS  # the cap, not the wrong count, bounds the strip


def test_pick_visits_takes_wrong_first_then_an_even_sample() -> None:
    rows = [{"visit": f"{k:04d}", "correct": k % 10 != 3} for k in range(100)]
    picked = thumbnails.pick_visits(rows, limit=20)
    assert [r["visit"] for r in picked[:10]] == [f"{k:04d}" for k in range(3, 100, 10)]
    rest = [int(r["visit"]) for r in picked[10:]]
    assert len(rest) == 10 and rest == sorted(rest) and rest[-1] - rest[0] > 70


def test_a_visit_name_cannot_reach_outside_the_map_folder(tmp_path: Path) -> None:
    _, map_doc, _ = make_case()
    folder = write_map_folder(tmp_path / "map", map_doc)
    # What map/panoramas/../../outside.png and map/visits/../../outside.stitch.json would read.
    (tmp_path / "outside.png").write_bytes((folder / "panoramas" / "0000.png").read_bytes())
    (tmp_path / "outside.stitch.json").write_bytes((folder / "visits" / "0000.stitch.json").read_bytes())
    assert thumbnails.thumbnail(folder, "0000", []) is not None
    assert thumbnails.thumbnail(folder, "../../outside", []) is None


def test_names_are_text_not_markup() -> None:
    report, map_doc, layout = make_case()
    report["mission"] = map_doc["mission"] = "run $3 <b>&"
    for row in report["nodes"]:
        row["id"] = row["id"] + r"_$\q$"  # as maths, matplotlib fails on the unknown \q
    for node in map_doc["nodes"]:
        node["id"] = node["id"] + r"_$\q$"
    md, page = render_pages(report, map_doc, layout, None)
    assert "<title>Evaluation of run $3 &lt;b&gt;&amp;</title>" in page
    assert r"m3_$\q$" in md and len(_images(page)) == 3


def test_expected_exits_are_turned_by_the_drift_the_map_removed(tmp_path: Path) -> None:
    report, map_doc, layout = make_case()
    folder = write_map_folder(tmp_path / "map", map_doc)
    for k in (3, 4):  # 9 and 12 degrees of drift
        assert drift_deg(k) > 5.0
        visit = map_doc["visits"][k]
        stitch = json.loads((folder / "visits" / f"{visit['visit']}.stitch.json").read_text())
        record = json.loads((folder / "visits" / f"{visit['visit']}.exits.json").read_text())
        expected = thumbnails.expected_exits(report["visits"][k], report, layout)
        detected, placed = thumbnails.marks(stitch, record, expected, visit)
        width = stitch["width"]

        def gap(a: float, b: float, width: int = width) -> float:
            return abs((a - b + width / 2) % width - width / 2)

        assert len(placed) == len(detected) > 0
        assert all(min(gap(p, d) for d in detected) < 0.1 for p in placed)
        # Without the map's row the drift is not known and the marks are off by it.
        _, unturned = thumbnails.marks(stitch, record, expected, None)
        assert all(abs(min(gap(p, d) for d in detected) - drift_deg(k) * width / 360) < 0.1 for p in unturned)
        # From the exits alone (no headings) the same turn is found.
        no_heading = {**visit, "heading_deg": None}
        _, from_exits = thumbnails.marks(stitch, record, expected, no_heading)
        assert all(min(gap(p, d) for d in detected) < 0.1 for p in from_exits)


def test_what_the_map_lacks_is_listed_and_a_pipe_through_several_names_its_path() -> None:
    report, map_doc, _ = make_case()
    report["coverage"]["missing_nodes"] = ["F"]
    report["missing_edges"] = ["P5"]
    report["edges"][3].update({"layout_pipe": None, "correct": False, "layout_path": ["P3", "P4"]})
    md = render_markdown(report, map_doc)
    assert "## Layout nodes the mission reached that the map lacks (1)\n\n| layout node |\n|---|\n| F |" in md
    assert "## Layout pipes between reached nodes that the map lacks (1)" in md and "| P5 |" in md
    assert "| e3 | m3 - m4 | passes P3 - P4 | 10.0 |" in md


def test_listings_are_capped_and_say_how_many_there_are() -> None:
    report, map_doc, _ = make_case()
    report["coverage"]["uncovered_nodes"] = [f"U{k}" for k in range(120)]
    md = render_markdown(report, map_doc)
    assert "## Layout nodes the mission did not reach (first 50 of 120)" in md
    assert "| U49 |" in md and "| U50 |" not in md


def test_metrics_name_their_keys_and_unknown_plain_metrics_are_shown() -> None:
    report, map_doc, _ = make_case()
    report["metrics"]["loops_closed"] = 3
    report["metrics"]["nested_new"] = {"a": 1}
    md = render_markdown(report, map_doc)
    assert "| exit heading error (deg) | median 0.00, p95 10.00, max 10.00 | exit_heading_error_deg |" in md
    assert "| loops closed | 3.000 | loops_closed |" in md and "nested_new" not in md


def test_an_ambiguous_registration_says_whether_the_fit_is_poor_or_symmetric() -> None:
    report, map_doc, layout = make_case()
    report["registration"]["ambiguous"] = True
    md = render_markdown(report, map_doc)
    assert "fits about as well" in md and "fits the map poorly" not in md
    for node in report["nodes"][1:]:
        node["correct"] = False
    md, page = render_pages(report, map_doc, layout, None)
    for text in (md, page):
        assert f"only 1 of {len(report['nodes'])} map nodes right" in text and "symmetric" not in text


def test_wrong_nodes_say_why_lengths_show_millimetres_and_evidence_names_map_nodes() -> None:
    from pipetopo.evaluate.page_rows import evidence_text

    report, map_doc, _ = make_case()
    report["metrics"]["length_error_m"] = {"median": 0.013825, "p95": 0.0204}
    md = render_markdown(report, map_doc)
    assert "median 0.014, p95 0.020" in md
    assert "| m3 | D | 0.000 | 2 / 3 | exit count differs from its layout node's |" in md
    visit = {
        "evidence": {
            "alternatives": [{"node": None, "log_likelihood": -3.0}, {"node": 1, "log_likelihood": -1.0}]
        }
    }
    ids = [str(n["id"]) for n in map_doc["nodes"]]
    assert evidence_text(visit, ids) == f"log-likelihood: {ids[1]} -1.0, new -3.0"
