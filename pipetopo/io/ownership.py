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
2. everything in it is a name pipetopo writes there (:data:`OWN_NAMES`), and so is everything
   in its sub-folders: in ``reports/`` the stage reports (:data:`REPORT_NAMES`), in ``visits/``
   the per-visit records, in ``panoramas/`` ``<visit>.png`` of a visit the folder's records or
   map.json name, in ``evaluation/`` (evaluate's old default) what an evaluation folder holds.
   So a user's file put into an old output folder is never swept away with it.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from pipetopo.errors import PipetopoError
from pipetopo.io.json_read import loads_json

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
# The stage reports pipetopo has written in reports/ (OutputFolder.stage_report, evaluate's).
REPORT_NAMES = frozenset({"stitch.json", "exits.json", "build_map.json", "evaluate.json"})
RECORD_SUFFIXES = (".stitch.json", ".exits.json")  # visits/<visit>.<stage>.json
# What an evaluation folder holds (evaluate's old default evaluation/ inside a map folder too).
EVALUATION_FOLDER = EVALUATION_NAMES | {"reports"}
RECORD_FORMATS = ("pipetopo.stitch/", "pipetopo.exits/")
MAX_MARKER_BYTES = 1 << 30  # a marker file larger than this is not read (not a pipetopo output)


def _temporary(name: str) -> bool:
    """A temporary file of :mod:`pipetopo.io.atomic` left by a killed run (``.NAME.xxxx.part``),
    or the versions folder of a published sub-folder (``.evaluation.pipetopo``)."""
    if name.startswith(".") and name.endswith(".pipetopo"):
        return name[1 : -len(".pipetopo")] in OWN_NAMES
    return name.startswith(".") and (name.endswith(".part") or name.endswith(".old"))


def json_document(path: Path) -> Any:
    """The JSON document at ``path``, or None where it is not a regular, readable JSON file
    (a FIFO is never opened; nested too deep, too large or damaged alike)."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_MARKER_BYTES:
            return None
        return loads_json(path.read_text(encoding="utf-8"), path, PipetopoError)
    except (OSError, ValueError, PipetopoError):  # nested too deep too: not pipetopo's
        return None


def json_format(path: Path) -> str:
    """The ``format`` string of the JSON document at ``path``; "" where it has none or is not a
    regular, readable JSON file (never opened when it is a FIFO)."""
    data = json_document(path)
    value = data.get("format") if isinstance(data, dict) else None
    return value if isinstance(value, str) else ""


def _written_by_pipetopo(run_json: Path) -> bool:
    data = json_document(run_json)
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
    mapped = json_format(folder / "map.json").startswith("pipetopo.map/")
    if mapped or _written_by_pipetopo(folder / "run.json"):
        return "map"
    if json_format(folder / "report.json").startswith("pipetopo.report/"):
        return "evaluation"
    visits = folder / "visits"
    if visits.is_dir() and not visits.is_symlink():
        with os.scandir(visits) as listing:
            records = sorted(e.name for e in listing if e.name.endswith((".stitch.json", ".exits.json")))
        if records and json_format(visits / records[0]).startswith(RECORD_FORMATS):
            return "map"
    return None


def _visit_names(folder: Path) -> set[str]:
    """The visits an old output folder names: its ``visits/`` records and map.json's visits."""
    names: set[str] = set()
    visits = folder / "visits"
    if visits.is_dir() and not visits.is_symlink():
        with os.scandir(visits) as listing:
            for entry in listing:
                stage = next((s for s in RECORD_SUFFIXES if entry.name.endswith(s)), None)
                if stage is not None:
                    names.add(entry.name[: -len(stage)])
    data = json_document(folder / "map.json")
    rows = data.get("visits") if isinstance(data, dict) else None
    for row in rows if isinstance(rows, list) else ():
        if isinstance(row, dict) and isinstance(row.get("visit"), str):
            names.add(row["visit"])
    return names


def _inner_foreign(path: str, name: str, visits: set[str], evaluation: bool) -> list[str]:
    """Entries of the sub-folder ``name`` (at ``path``) pipetopo would not have written there."""
    found: list[str] = []
    with os.scandir(path) as inner:
        entries = sorted(inner, key=lambda e: e.name)
    for entry in entries:
        if _temporary(entry.name):
            continue
        if name == "evaluation":  # evaluate's old default folder, inside a map folder
            found.extend(f"{name}/{n}" for n in _foreign_in(entry, EVALUATION_FOLDER, visits, True))
            continue
        if name == "reports":
            own = entry.name in ({"evaluate.json"} if evaluation else REPORT_NAMES)
        elif name == "visits":
            own = entry.name.endswith(RECORD_SUFFIXES)
        else:  # panoramas: one per visit the folder names
            own = entry.name.endswith(".png") and entry.name[: -len(".png")] in visits
        if not own or entry.is_dir(follow_symlinks=False):
            found.append(f"{name}/{entry.name}")
    return found


def _foreign_in(
    entry: os.DirEntry[str], allowed: frozenset[str], visits: set[str], evaluation: bool
) -> list[str]:
    """``entry`` (a name at the top of an output folder, or of its ``evaluation/``) and whatever
    inside it pipetopo would not have written there."""
    if entry.name not in allowed:
        return [entry.name]
    folder = entry.name in {"reports", "visits", "panoramas", "evaluation"}
    if entry.is_symlink():  # a link is moved and pruned as a link: its target is never touched
        return []
    if folder != entry.is_dir():
        return [entry.name]  # a file where pipetopo writes a folder, or the other way round
    return _inner_foreign(entry.path, entry.name, visits, evaluation) if folder else []


def foreign_entries(folder: Path, limit: int = 3, kind: str | None = None) -> list[str]:
    """Up to ``limit`` entries of ``folder`` pipetopo would not have written there (relative
    names, sorted): a user's file in an old output folder. ``kind``: ``"evaluation"`` where
    the folder is an evaluation (its ``reports/`` holds evaluate.json alone)."""
    found: list[str] = []
    visits = _visit_names(folder)
    with os.scandir(folder) as listing:
        entries = sorted(listing, key=lambda e: e.name)
    for entry in entries:
        if not _temporary(entry.name):
            found.extend(_foreign_in(entry, OWN_NAMES, visits, kind == "evaluation"))
    return found[:limit]
