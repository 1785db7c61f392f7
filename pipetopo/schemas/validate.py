"""Checking a file against the contract (docs/mission-format.md): map, report, layout, truth, mission.

map.json and report.json are checked against their JSON Schemas (draft 2020-12, in this
package and in docs/schemas/) and then for what a schema cannot say (every edge's ends and
every visit's node are nodes of the map). Layouts, truth files and missions are checked by the
loaders the commands use, so ``validate`` accepts exactly what ``build-map`` and ``evaluate``
accept.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from pipetopo.errors import PipetopoError

KINDS = ("map", "report", "layout", "truth", "mission")
SCHEMA_FILES = {"map": "map.schema.json", "report": "report.schema.json"}


@dataclass(frozen=True)
class Problem:
    """One thing wrong: where (a JSON path like ``nodes[3].kind``, or ``file:line``) and what."""

    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}" if self.where else self.message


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


def detect_kind(path: Path) -> str:
    """The kind of ``path`` from its name and content (a folder: a mission, or a build-map OUT)."""
    if path.is_dir():
        if (path / "map.json").is_file() and not (path / "mission.yaml").is_file():
            return "map"
        return "mission"
    name = path.name.lower()
    if name.endswith(".mcap"):
        return "mission"
    if name.endswith(".json"):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return "report" if "report" in name else "map"
        form = str(data.get("format", "")) if isinstance(data, dict) else ""
        return "report" if form.startswith("pipetopo.report") or "report" in name else "map"
    if name.endswith((".geojson", ".gpkg")) or "layout" in name:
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


def check_json(data: Any, kind: str) -> list[Problem]:
    """Schema errors of a parsed map.json or report.json, then the cross-references of a map."""
    from jsonschema import Draft202012Validator

    validator = Draft202012Validator(schema(kind))
    problems = [
        Problem(_json_path(e.absolute_path), e.message)
        for e in sorted(
            validator.iter_errors(data), key=lambda e: (list(map(str, e.absolute_path)), e.message)
        )
    ]
    if kind == "map" and not problems:
        problems += _map_references(data)
    return problems


def _map_references(data: dict[str, Any]) -> list[Problem]:
    """What the schema cannot say: ids unique, edges and visits naming nodes, exits naming edges."""
    problems = []
    nodes = [n["id"] for n in data["nodes"]]
    edges = [e["id"] for e in data["edges"]]
    for what, ids in (("nodes", nodes), ("edges", edges)):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            problems.append(Problem(what, f"ids repeated: {', '.join(repeated)}"))
    known_nodes, known_edges = set(nodes), set(edges)
    for i, edge in enumerate(data["edges"]):
        for end in ("source", "target"):
            if edge[end] not in known_nodes:
                problems.append(Problem(f"edges[{i}].{end}", f"{edge[end]!r} is not a node of the map"))
    for i, visit in enumerate(data["visits"]):
        if visit["node"] not in known_nodes:
            problems.append(Problem(f"visits[{i}].node", f"{visit['node']!r} is not a node of the map"))
    for i, node in enumerate(data["nodes"]):
        for j, exit_ in enumerate(node.get("exits", [])):
            if exit_["pipe"] is not None and exit_["pipe"] not in known_edges:
                problems.append(Problem(f"nodes[{i}].exits[{j}].pipe", f"{exit_['pipe']!r} is not an edge"))
    return problems


def _summary(data: dict[str, Any], kind: str) -> dict[str, Any]:
    if kind == "map":
        return {
            "format": data.get("format"),
            "nodes": len(data.get("nodes", [])),
            "edges": len(data.get("edges", [])),
            "visits": len(data.get("visits", [])),
        }
    return {"format": data.get("format"), "metrics": len(data.get("metrics", {}))}


def _check_loader(path: Path, kind: str, crs: str | None) -> tuple[list[Problem], dict[str, Any]]:
    """Layouts, truth and missions: the commands' own loaders, their first error as the problem."""
    try:
        if kind == "layout":
            from pipetopo.layout import load_layout

            layout = load_layout(path, crs=crs)
            return [], {"name": layout.name, "nodes": len(layout.nodes), "pipes": len(layout.pipes)}
        if kind == "truth":
            return _check_truth(path, crs)
        from pipetopo.mission import load_mission

        mission = load_mission(path)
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
    layout = load_layout(path.parent / data["layout"], crs=crs)
    visits = data.get("visits")
    truth = load_truth(path, layout, len(visits) if isinstance(visits, list) else 0)
    return [], {"layout": data["layout"], "visits": len(truth.visits)}


def validate_file(path: str | Path, kind: str | None = None, crs: str | None = None) -> Validation:
    """Check ``path`` against the contract as ``kind`` (detected from the file when None).

    A build-map output folder is checked as its map.json; a mission folder, .mcap file or
    rosbag2 folder as a mission. ``crs`` is passed to the layout loader (lon/lat GeoJSON).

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
    if kind in SCHEMA_FILES:
        target = path / f"{kind}.json" if path.is_dir() else path
        try:
            data = json.loads(target.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as err:
            return Validation(target, kind, (Problem(str(target), f"cannot read: {err}"),))
        except ValueError as err:
            return Validation(target, kind, (Problem(str(target), f"not JSON: {err}"),))
        summary = _summary(data, kind) if isinstance(data, dict) else {}
        return Validation(target, kind, tuple(check_json(data, kind)), summary)
    problems, summary = _check_loader(path, kind, crs)
    return Validation(path, kind, tuple(problems), summary)
