"""Whether a real folder is pipetopo's own output: the rule publishing uses before it takes one over.

A folder pipetopo publishes is a link to ``.NAME.pipetopo/vNNNNNN`` (:mod:`pipetopo.io.publish`);
a real folder is only one written before publishing existed (or by another tool to the
contract). Such a folder is taken over (kept as an old version, pruned two runs later), so the
rule must never match a user's folder: a name alone (``reports/``, ``map.json``) is not enough.

A real folder is pipetopo's when

1. a file in it says so by its content: ``map.json`` with ``format: pipetopo.map/...``
   (contract section 4), ``report.json`` with ``format: pipetopo.report/...`` (section 5),
   ``run.json`` naming the pipetopo version that wrote it, or a per-visit record
   ``visits/*.stitch.json`` / ``*.exits.json`` with ``format: pipetopo.stitch/...`` /
   ``pipetopo.exits/...`` (what ``stitch`` and ``exits`` wrote); and
2. everything in it is a name pipetopo writes there (:data:`OWN_NAMES`; in ``panoramas/``,
   ``visits/`` and ``reports/`` the files pipetopo writes there), so a user's file put into an
   old output folder is never swept away with it.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

# Every name an output folder of pipetopo has held at its top (build-map, stitch, exits,
# evaluate, batch's per-mission record, evaluate's old default evaluation/ folder).
MAP_NAMES = frozenset(
    {"map.json", "map.graphml", "map.geojson", "map.png", "map.svg", "run.json", "panoramas", "visits"}
)
EVALUATION_NAMES = frozenset(
    {
        "report.json",
        "report.md",
        "report.html",
        "map.survey.geojson",
        "map.survey.wgs84.geojson",
        "map.survey.gpkg",
    }
)
OWN_NAMES = MAP_NAMES | EVALUATION_NAMES | {"reports", "evaluation", "batch.json"}
# What pipetopo writes inside its sub-folders, by suffix.
SUB_FOLDER_SUFFIXES = {"panoramas": (".png",), "visits": (".json",), "reports": (".json",)}
RECORD_FORMATS = ("pipetopo.stitch/", "pipetopo.exits/")
MAX_MARKER_BYTES = 1 << 30  # a marker file larger than this is not read (not a pipetopo output)


def _temporary(name: str) -> bool:
    """A temporary file of :mod:`pipetopo.io.atomic` left by a killed run (``.NAME.xxxx.part``),
    or the versions folder of a published sub-folder (``.evaluation.pipetopo``)."""
    if name.startswith(".") and name.endswith(".pipetopo"):
        return name[1 : -len(".pipetopo")] in OWN_NAMES
    return name.startswith(".") and (name.endswith(".part") or name.endswith(".old"))


def _json(path: Path) -> Any:
    """The JSON document at ``path``, or None where it is not a regular, readable JSON file
    (a FIFO is never opened)."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_MARKER_BYTES:
            return None
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _format(path: Path) -> str:
    data = _json(path)
    value = data.get("format") if isinstance(data, dict) else None
    return value if isinstance(value, str) else ""


def _written_by_pipetopo(run_json: Path) -> bool:
    data = _json(run_json)
    versions = data.get("versions") if isinstance(data, dict) else None
    return isinstance(versions, dict) and isinstance(versions.get("pipetopo"), str)


def folder_kind(folder: Path, published: bool = False) -> str | None:
    """What pipetopo output ``folder`` holds, by the content of its files: ``"map"`` (build-map,
    stitch, exits) or ``"evaluation"``; None when no file says pipetopo wrote it.

    ``published``: ``folder`` is a link pipetopo published, which says whose it is; its kind is
    then told by the names alone (no map.json of a large map parsed at every run)."""
    if published:
        if any((folder / name).exists() for name in ("map.json", "run.json", "visits", "panoramas")):
            return "map"
        return "evaluation" if (folder / "report.json").exists() else None
    if _format(folder / "map.json").startswith("pipetopo.map/") or _written_by_pipetopo(folder / "run.json"):
        return "map"
    if _format(folder / "report.json").startswith("pipetopo.report/"):
        return "evaluation"
    visits = folder / "visits"
    if visits.is_dir() and not visits.is_symlink():
        with os.scandir(visits) as listing:
            records = sorted(e.name for e in listing if e.name.endswith((".stitch.json", ".exits.json")))
        if records and _format(visits / records[0]).startswith(RECORD_FORMATS):
            return "map"
    return None


def foreign_entries(folder: Path, limit: int = 3) -> list[str]:
    """Up to ``limit`` entries of ``folder`` pipetopo would not have written there (relative
    names, sorted): a user's file in an old output folder."""
    found: list[str] = []
    with os.scandir(folder) as listing:
        entries = sorted(listing, key=lambda e: e.name)
    for entry in entries:
        if _temporary(entry.name):
            continue
        if entry.name not in OWN_NAMES:
            found.append(entry.name)
            continue
        suffixes = SUB_FOLDER_SUFFIXES.get(entry.name)
        if suffixes is None or entry.is_symlink() or not entry.is_dir():
            continue
        with os.scandir(entry.path) as inner:
            names = sorted(e.name for e in inner)
        found.extend(
            f"{entry.name}/{name}" for name in names if not name.endswith(suffixes) and not _temporary(name)
        )
    return found[:limit]
