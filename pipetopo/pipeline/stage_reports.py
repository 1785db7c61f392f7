"""``reports/stitch.json`` and ``reports/exits.json``: what the geometry stage did with each visit.

One entry a visit (status, reuse, seconds and the stage's own figures), taken while the visit's
panorama is still held, and the run's counts and timings around them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pipetopo.mission.model import Mission
from pipetopo.pipeline.records import VisitGeometry, _round


def visit_entry(r: VisitGeometry, stage: str) -> dict[str, Any]:
    """One visit's entry in ``reports/<stage>.json`` (taken while its panorama is still held)."""
    entry: dict[str, Any] = {
        "visit": r.visit,
        "status": "error" if r.error else "ok",
        "reused": r.reused,
        "seconds": round(r.seconds, 4),
    }
    if r.error:
        entry["error"] = r.error
    if stage == "stitch" and r.panorama is not None:
        entry["loop_residual_deg"] = _round(r.panorama.loop_residual_deg)
        entry["warnings"] = list(r.panorama.warnings)
    if stage == "exits" and r.exits is not None:
        entry["count"] = r.exits.count
        entry["headings_deg"] = [_round(h) for h in r.exits.headings_deg]
    return entry


def stage_report(
    mission: Mission,
    stage: str,
    digest: str,
    results: Sequence[VisitGeometry],
    per_visit: list[dict[str, Any]],
    seconds_total: float,
) -> dict[str, Any]:
    """``reports/<stage>.json``: the run's counts, failures and timings around ``per_visit``
    (the :func:`visit_entry` of each result, in visit order)."""
    computed = [r for r in results if not r.reused]
    compute_seconds = sum(r.seconds for r in computed)
    return {
        "stage": stage,
        "mission": mission.name,
        "config_digest": digest,
        "visits": len(results),
        "computed": len(computed),
        "reused": len(results) - len(computed),
        "failed": sum(1 for r in results if r.error),
        "seconds_total": round(seconds_total, 4),
        "seconds_per_computed_visit": round(compute_seconds / len(computed), 4) if computed else 0.0,
        "per_visit": per_visit,
        "warnings": list(mission.warnings),
    }
