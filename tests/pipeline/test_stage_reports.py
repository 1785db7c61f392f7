"""reports/stitch.json and reports/exits.json: per-visit entries and the run's counts."""

from types import SimpleNamespace

from pipetopo.pipeline.records import DIGITS, VisitGeometry
from pipetopo.pipeline.stage_reports import stage_report, visit_entry


def _geometry(name, *, error=None, reused=False, seconds=0.5, residual=0.123456, headings=(10.0, 190.0)):
    panorama = None if error else SimpleNamespace(loop_residual_deg=residual, warnings=("gap",))
    exits = None if error else SimpleNamespace(count=len(headings), headings_deg=headings)
    return VisitGeometry(name, panorama, exits, None, error, reused, seconds, False)


def test_visit_entry_carries_each_stage_figures_and_errors():
    ok = _geometry("0001", headings=(12.3456789, 200.0))
    assert visit_entry(ok, "stitch") == {
        "visit": "0001",
        "status": "ok",
        "reused": False,
        "seconds": 0.5,
        "loop_residual_deg": round(0.123456, DIGITS),
        "warnings": ["gap"],
    }
    exits = visit_entry(ok, "exits")
    assert exits["count"] == 2
    assert exits["headings_deg"] == [round(12.3456789, DIGITS), 200.0]
    failed = visit_entry(_geometry("0002", error="unreadable image"), "exits")
    assert failed["status"] == "error" and failed["error"] == "unreadable image"
    assert "count" not in failed


def test_stage_report_counts_computed_reused_and_failed():
    results = [
        _geometry("0001", seconds=1.0),
        _geometry("0002", reused=True, seconds=0.0),
        _geometry("0003", error="bad", seconds=3.0),
    ]
    mission = SimpleNamespace(name="m", warnings=("w",))
    entries = [visit_entry(r, "stitch") for r in results]
    report = stage_report(mission, "stitch", "abc", results, entries, 9.87654)
    assert (report["visits"], report["computed"], report["reused"], report["failed"]) == (3, 2, 1, 1)
    assert report["seconds_per_computed_visit"] == 2.0  # (1.0 + 3.0) / 2 computed visits
    assert report["seconds_total"] == 9.8765
    assert report["per_visit"] is entries and report["warnings"] == ["w"]
    assert stage_report(mission, "exits", "abc", [results[1]], [], 0.0)["seconds_per_computed_visit"] == 0.0
