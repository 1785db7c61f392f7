"""The build-map pipeline as a library call (what the CLI, the benchmarks and batch runs use)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.pipeline import build_map_mission
from tests.conftest import REPO


def test_build_map_mission_writes_the_map_and_its_records(tmp_path: Path) -> None:
    built = build_map_mission(REPO / "sample_missions" / "tree6", tmp_path / "out", default_config())
    # tree6: six junctions in a tree, explored there and back (11 visits, 5 pipes).
    assert (built.report["visits"], built.report["nodes"], built.report["edges"]) == (11, 6, 5)
    for name in ("map.json", "map.graphml", "map.geojson", "map.png", "run.json"):
        assert (tmp_path / "out" / name).is_file()
    written = json.loads((tmp_path / "out" / "reports" / "build_map.json").read_text())
    assert written == json.loads(json.dumps(built.report))
    assert set(built.report["timings_s"]) >= {"load", "geometry", "identify", "write"}


def test_a_bad_mission_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(MissionError):
        build_map_mission(tmp_path / "missing", tmp_path / "out", default_config())
    assert not (tmp_path / "out").exists()
