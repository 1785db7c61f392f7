"""Checking a file against the contract (docs/mission-format.md): map, report, layout, truth, mission.

A map (map.json, map.graphml, or the map's GeoJSON) is checked against its JSON Schema (draft
2020-12, in this package and in docs/schemas/: the keys contract section 4 requires, typed as it
says, the rest free), then for what a schema cannot say (:mod:`pipetopo.schemas.references`),
then by the checks ``evaluate`` makes when it reads a map, so a valid map is one ``evaluate``
reads. A report is checked by its schema and its correspondence against the map's nodes. NaN
and Infinity are rejected in every JSON file. Layouts and truth files are read by ``evaluate``'s
loader (zero-length pipes between coincident nodes folded; ``simulate`` folds them only with
``--merge-zero-length``), missions by ``build-map``'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipetopo.errors import MapError, PipetopoError
from pipetopo.io.json_read import loads_json
from pipetopo.schemas.files import (
    MAX_JSON_BYTES,
    check_regular,
    non_finite,
    read_regular_text,
)
from pipetopo.schemas.references import (
    Problem,
    geojson_records,
    looks_like_map_geojson,
    map_references,
    report_map_ids,
    report_references,
)

if TYPE_CHECKING:
    from pipetopo.config import Config

KINDS = ("map", "report", "layout", "truth", "mission")
SCHEMA_FILES = {"map": "map.schema.json", "report": "report.schema.json"}


@dataclass(frozen=True)
class Validation:
    """The outcome of checking one file: its kind, the problems (none when valid), a summary."""

    path: Path
    kind: str
    problems: tuple[Problem, ...]
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def valid(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "file": str(self.path),
            "kind": self.kind,
            "valid": self.valid,
            "problems": [{"where": p.where, "message": p.message} for p in self.problems],
            "summary": self.summary,
        }


@cache
def schema(kind: str) -> dict[str, Any]:
    """The JSON Schema of ``map`` or ``report`` (a dict)."""
    text = resources.files("pipetopo.schemas").joinpath(SCHEMA_FILES[kind]).read_text(encoding="utf-8")
    return json.loads(text)


def _peek_json(path: Path) -> Any:
    """``path`` parsed as JSON, or None where it is not a readable regular JSON file."""
    return _read_json(path)[0]


def detect_kind(path: Path) -> str:
    """The kind of ``path`` from its name and content (a folder: a mission, or a build-map OUT)."""
    if path.is_dir():
        if (path / "map.json").is_file() and not (path / "mission.yaml").is_file():
            return "map"
        return "mission"
    name = path.name.lower()
    if name.endswith(".mcap"):
        return "mission"
    if name.endswith(".graphml"):
        return "map"
    if name.endswith((".json", ".geojson")):
        data = _peek_json(path)
        if isinstance(data, dict) and data.get("type") == "FeatureCollection":
            return "map" if looks_like_map_geojson(data) else "layout"
        form = str(data.get("format", "")) if isinstance(data, dict) else ""
        for kind in ("report", "map", "layout", "truth"):
            if form.startswith(f"pipetopo.{kind}/"):
                return kind
        if name.endswith(".geojson"):
            return "map" if name.startswith("map.") else "layout"
        return "report" if "report" in name else "map"
    if name.endswith(".gpkg") or "layout" in name:
        return "layout"
    if "truth" in name:
        return "truth"
    if name == "mission.yaml":
        return "mission"
    return "layout"


def _json_path(parts: Any) -> str:
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _schema_errors(data: Any, kind: str, definition: str | None = None, prefix: str = "") -> list[Problem]:
    """Schema errors of ``data`` against ``kind``'s schema (or one of its ``$defs``), sorted by path."""
    from jsonschema import Draft202012Validator

    full = schema(kind)
    target = full if definition is None else {"$ref": f"#/$defs/{definition}", "$defs": full["$defs"]}
    validator = Draft202012Validator(target)
    found = sorted(validator.iter_errors(data), key=lambda e: (list(map(str, e.absolute_path)), e.message))
    return [
        Problem(prefix + _json_path(e.absolute_path) if e.absolute_path else prefix.rstrip("."), e.message)
        for e in found
    ]


def _structure(data: Any, kind: str) -> list[Problem]:
    """NaN, Infinity or an integer beyond a double anywhere (the first), else the schema errors."""
    found = non_finite(data)
    if found is not None:
        return [Problem(*found)]
    return _schema_errors(data, kind)


def check_json(data: Any, kind: str) -> list[Problem]:
    """Problems of a parsed map.json or report.json: NaN/Infinity, schema errors, then references.

    A map with neither also gets the checks ``evaluate`` makes on reading it
    (:func:`pipetopo.evaluate.inputs.check_map_doc`); a report its correspondence against its
    own per-node rows (see :func:`validate_file` for the map and layout files).
    """
    if kind == "map":
        return _structure(data, "map") or map_references(data) or _evaluate_rule(data)
    return _structure(data, kind) or report_references(data, report_map_ids(data), None)


def _evaluate_rule(doc: dict[str, Any]) -> list[Problem]:
    """The map checks ``evaluate`` makes, as problems: validate rejects whatever evaluate rejects."""
    from pipetopo.evaluate.inputs import check_map_doc

    try:
        check_map_doc(doc, Path("map"))
    except MapError as err:
        return [Problem("", err.message)]
    return []


def _summary(data: dict[str, Any], kind: str) -> dict[str, Any]:
    if kind == "map":
        return {
            "format": data.get("format"),
            "nodes": len(data.get("nodes", [])),
            "edges": len(data.get("edges", [])),
            "visits": len(data.get("visits", [])),
        }
    return {"format": data.get("format"), "metrics": len(data.get("metrics", {}))}


def _read_json(path: Path) -> tuple[Any, list[Problem]]:
    try:
        text = read_regular_text(path, "file", PipetopoError, MAX_JSON_BYTES)
        return loads_json(text, path, PipetopoError), []
    except PipetopoError as err:
        return None, [Problem(str(path) + (f":{err.line}" if err.line else ""), err.message)]


def _check_graphml(path: Path) -> Validation:
    """A map.graphml: read as ``evaluate`` reads it, then the map's schema and references."""
    from pipetopo.mapping.graph_io import map_doc_from_graphml

    try:
        check_regular(path, "map", MapError, MAX_JSON_BYTES)
        doc = map_doc_from_graphml(path)
    except MapError as err:
        return Validation(path, "map", (Problem(str(err.path or path), err.message),))
    doc.setdefault("config", {})  # GraphML holds the graph (contract section 4), not the configuration
    summary = _summary(doc, "map") | {"form": "graphml"}
    return Validation(path, "map", tuple(check_json(doc, "map")), summary)


def _check_map_geojson(path: Path, data: Any) -> Validation:
    """A map's GeoJSON (contract section 4): Point nodes and LineString pipes with map.json's properties."""
    found = non_finite(data)  # as in every JSON file: the schema's "number" takes NaN and 10**400
    if found is not None:
        return Validation(path, "map", (Problem(*found),), {"form": "geojson"})
    nodes, edges, problems, wheres = geojson_records(data)
    kinds = ["node"] * len(nodes) + ["edge"] * len(edges)
    for record, definition, where in zip([*nodes, *edges], kinds, wheres, strict=True):
        problems += _schema_errors(record, "map", definition, f"{where}.properties.")
    if not problems:
        problems = map_references({"nodes": nodes, "edges": edges})
    if not problems and not nodes:  # as map.json and map.graphml (evaluate's rule)
        problems = [Problem("", "the map has no nodes")]
    summary = {"form": "geojson", "nodes": len(nodes), "edges": len(edges)}
    return Validation(path, "map", tuple(problems), summary)


def _check_map(path: Path) -> Validation:
    target = path / "map.json" if path.is_dir() else path
    if target.suffix.lower() == ".graphml":
        return _check_graphml(target)
    data, problems = _read_json(target)
    if problems:
        return Validation(target, "map", tuple(problems))
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        return _check_map_geojson(target, data)
    summary = _summary(data, "map") if isinstance(data, dict) else {}
    return Validation(target, "map", tuple(check_json(data, "map")), summary)


def _check_report(path: Path) -> Validation:
    target = path / "report.json" if path.is_dir() else path
    data, problems = _read_json(target)
    if problems:
        return Validation(target, "report", tuple(problems))
    notes: list[str] = []
    problems = _structure(data, "report")
    if not problems:
        problems = report_references(data, *_report_files(target, data, notes))
    summary = _summary(data, "report") if isinstance(data, dict) else {}
    return Validation(target, "report", tuple(problems), summary | ({"notes": notes} if notes else {}))


def _named_file(report: Path, name: Any, what: str, notes: list[str]) -> Path | None:
    """The file a report names, if it is there: an absolute path, or a relative one beside the
    report. Never the working directory: evaluate records paths as it was given them (relative
    to where it ran), so a relative path elsewhere may be another mission's file."""
    if not isinstance(name, str) or not name:
        return None
    given = Path(name)
    candidate = given if given.is_absolute() else report.parent / given
    if candidate.exists():
        return candidate
    where = "not there" if given.is_absolute() else "a relative path, not beside the report"
    notes.append(f"correspondence not checked against the {what} it names ({name}: {where})")
    return None


def _report_files(
    path: Path, data: dict[str, Any], notes: list[str]
) -> tuple[list[str] | None, set[str] | None]:
    """The map's node ids (the report's own per-node rows, else the map file it names) and the
    layout's (the layout file it names), each None where not to be had (said in ``notes``)."""
    from pipetopo.evaluate.inputs import load_map
    from pipetopo.layout import load_layout

    map_ids, layout_ids = report_map_ids(data), None
    map_file = None if map_ids is not None else _named_file(path, data.get("map"), "map", notes)
    layout_file = _named_file(path, data.get("layout"), "layout", notes)
    try:
        if map_file is not None:  # the report's own rows first: the map may be newer
            map_ids = [n["id"] for n in load_map(map_file).doc["nodes"]]
    except PipetopoError as err:
        notes.append(f"correspondence not checked against the map it names ({err})")
    try:
        if layout_file is not None:
            layout = load_layout(layout_file, merge_zero_length=True)
            layout_ids = {n.id for n in layout.nodes} | set(layout.folded)
    except PipetopoError as err:
        notes.append(f"correspondence not checked against the layout it names ({err})")
    return map_ids, layout_ids


def _check_loader(
    path: Path, kind: str, crs: str | None, config: Config | None
) -> tuple[list[Problem], dict[str, Any]]:
    """Layouts, truth and missions: the commands' own loaders, their first error as the problem
    (a mission read with ``config``'s ``mission`` settings, the defaults when None)."""
    try:
        if kind == "layout":
            from pipetopo.layout import load_layout

            layout = load_layout(path, merge_zero_length=True, crs=crs)  # as evaluate reads it
            summary = {"name": layout.name, "nodes": len(layout.nodes), "pipes": len(layout.pipes)}
            return [], summary | ({"folded": len(layout.folded)} if layout.folded else {})
        if kind == "truth":
            return _check_truth(path, crs)
        from pipetopo.mission import load_mission

        mission = load_mission(path, None if config is None else config.mission)
        return [], {"name": mission.name, "visits": len(mission.visits), "warnings": list(mission.warnings)}
    except PipetopoError as err:
        where = str(err.path or path) + (f":{err.line}" if err.line else "")
        return [Problem(where, err.message)], {}


def _check_truth(path: Path, crs: str | None) -> tuple[list[Problem], dict[str, Any]]:
    from pipetopo.errors import TruthError
    from pipetopo.evaluate.inputs import load_truth, read_truth_yaml
    from pipetopo.layout import load_layout

    data = read_truth_yaml(path)
    if not isinstance(data, dict) or not isinstance(data.get("layout"), str):
        raise TruthError("truth must be a mapping naming its 'layout' (a path relative to it)", path)
    layout = load_layout(path.parent / data["layout"], merge_zero_length=True, crs=crs)
    visits = data.get("visits")
    truth = load_truth(path, layout, len(visits) if isinstance(visits, list) else 0)
    return [], {"layout": data["layout"], "visits": len(truth.visits)}


def validate_file(
    path: str | Path, kind: str | None = None, crs: str | None = None, config: Config | None = None
) -> Validation:
    """Check ``path`` against the contract as ``kind`` (detected from the file when None).

    A build-map output folder is checked as its map.json; map.graphml and the map's GeoJSON
    (map.geojson, map.survey.geojson) as maps; a mission folder, .mcap file or rosbag2 folder
    as a mission. ``crs`` is passed to the layout loader (lon/lat GeoJSON); a mission is read
    with ``config``'s ``mission`` settings (visit_gap_s, topics, pixel bounds), as build-map
    reads it with the same configuration; the defaults when None.

    Raises
    ------
    PipetopoError
        If ``path`` does not exist or ``kind`` is not one of :data:`KINDS`.
    """
    path = Path(path)
    if not path.exists():
        raise PipetopoError("no such file or folder", path)
    kind = kind or detect_kind(path)
    if kind not in KINDS:
        raise PipetopoError(f"unknown kind {kind!r}; one of {', '.join(KINDS)}", path)
    if kind == "map":
        return _check_map(path)
    if kind == "report":
        return _check_report(path)
    problems, summary = _check_loader(path, kind, crs, config)
    if problems and kind == "layout" and path.is_file() and looks_like_map_geojson(_peek_json(path)):
        problems.append(
            Problem(str(path), "this is a map's GeoJSON (nodes with exits_deg): check it with --kind map")
        )
    return Validation(path, kind, tuple(problems), summary)
