"""The build-map pipeline as a library call (what the CLI, the benchmarks and batch runs use)."""

from __future__ import annotations

import json
import os
import weakref
from pathlib import Path
from types import SimpleNamespace

import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.pipeline import GeometryResult, VisitGeometry, build_map_mission, summarise_stitch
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


def test_an_out_path_that_is_not_utf8_is_written_in_its_reports(tmp_path: Path) -> None:
    # --out o<0xFD>: "internal error: UnicodeEncodeError ... surrogates not allowed", exit 3.
    from tests.conftest import TINY_MISSION

    out = Path(os.fsdecode(os.fsencode(tmp_path) + b"/o\xfd"))
    try:
        out.mkdir()
        out.rmdir()
    except (OSError, UnicodeError):
        pytest.skip("this file system does not take file names that are not UTF-8")
    built = build_map_mission(TINY_MISSION, out, default_config())
    shown = f"{tmp_path}/o\\xfd"  # the byte that is not UTF-8 as a backslash escape
    assert built.report["out"] == shown
    written = (out / "reports" / "build_map.json").read_bytes().decode("utf-8")  # strict
    assert json.loads(written)["out"] == shown
    assert (out / "map.json").is_file()


def test_a_bad_mission_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(MissionError):
        build_map_mission(tmp_path / "missing", tmp_path / "out", default_config())
    assert not (tmp_path / "out").exists()


def _visit(name: str, warnings: tuple[str, ...] = (), error: str | None = None) -> VisitGeometry:
    panorama = None if error else SimpleNamespace(warnings=warnings, closes_circle=True)
    return VisitGeometry(name, panorama, None, None, error, False, 0.0)


def test_a_geometry_run_counts_its_stitch_warnings_in_one_line() -> None:
    visits = [
        _visit("0000", ("image 3: no reliable match (NCC 0.21); its yaw is interpolated",)),
        _visit("0001"),
        _visit("0002", ("loop residual 4.1° over 3°", "image 5: no reliable match (NCC 0.3)")),
        _visit("0003", error="1 image; a burst needs at least 2"),
    ]
    made = GeometryResult(visits, ("mission: range.csv absent",), None)
    assert list(made.stitch_warnings) == ["0000", "0002"]
    assert made.failed == [{"visit": "0003", "error": "1 image; a burst needs at least 2"}]
    line = (
        "stitch: 2 of the visits have warnings (2 unreliable matches, 1 loop residual over the "
        "limit); -v lists them"
    )
    assert made.all_warnings() == ["mission: range.csv absent", line]
    assert summarise_stitch(made.stitch_warnings) == line
    assert GeometryResult([_visit("0000")], (), None).all_warnings() == []


def test_versions_are_read_once_and_handed_out_as_copies() -> None:
    import pipetopo
    from pipetopo.pipeline import PACKAGES, versions

    first = versions()
    assert first["pipetopo"] == pipetopo.__version__ and set(PACKAGES) <= set(first)
    first["numpy"] = "changed"
    assert versions()["numpy"] != "changed"


def test_the_package_names_its_exports_without_importing_them_all() -> None:
    import subprocess
    import sys

    script = (
        "import sys, pipetopo.pipeline.geometry_stage as g\n"
        "print('pipetopo.pipeline.run' in sys.modules, 'importlib.metadata' in sys.modules)\n"
        "from pipetopo.pipeline import build_map_mission, STAGES, RecordCache, VisitGeometry\n"
        "import pipetopo\n"
        "print('pipetopo.pipeline.run' in sys.modules, STAGES == g.STAGES, bool(pipetopo.__version__))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["False", "False", "True", "True", "True"]
    import pipetopo.pipeline

    with pytest.raises(AttributeError):
        pipetopo.pipeline.no_such_name  # noqa: B018
    with pytest.raises(AttributeError):
        pipetopo.no_such_name  # noqa: B018


def test_a_name_patched_on_its_module_is_what_the_package_gives_and_only_while_patched(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import pipetopo.pipeline as package
    from pipetopo.pipeline import run

    real = run.versions

    def fake() -> dict[str, str]:
        return {"fake": "1"}

    with monkeypatch.context() as patched:
        patched.setattr(run, "versions", fake)
        assert package.versions is fake  # first reached through the package while patched
    assert package.versions is real and run.versions is real


def test_the_package_lists_and_reaches_its_exports_and_modules() -> None:
    import subprocess
    import sys

    import pipetopo.pipeline as package

    modules = sorted(p.stem for p in Path(package.__file__).parent.glob("*.py") if p.stem != "__init__")
    assert set(package.__all__) | set(modules) <= set(dir(package))
    # A bare import, then a module as an attribute (as before the exports were loaded lazily).
    script = "import pipetopo.pipeline as p\nprint(p.run.versions is p.versions, p.records.__name__)\n"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["True", "pipetopo.pipeline.records"]


def test_mapping_gets_each_visit_without_its_geometry_records(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Issue 16: what build-map keeps of a visit while it maps is its appearance and its exits;
    # the geometry results (and each exit set's profile, one value per panorama column) are
    # dropped once the mapping has its inputs, and the heap kept for the visits' loop is
    # given back before the mapping and again before the drawing.
    from pipetopo.mapping import mission_map, plot
    from pipetopo.pipeline import run

    made: list[weakref.ref[VisitGeometry]] = []
    seen: dict[str, object] = {}
    events: list[str] = []
    process, mapping, render = run.process_visits, mission_map.run, plot.render_map

    def tracked(*args: object, **kwargs: object) -> list[VisitGeometry]:
        found = process(*args, **kwargs)
        made.extend(weakref.ref(g) for g in found)
        events.append("geometry")
        return found

    def checked(mission: object, panoramas: list[object], exits: list[object], config: object) -> object:
        seen["alive"] = sum(ref() is not None for ref in made)
        seen["profiles"] = [e.profile.size for e in exits if e is not None]
        events.append("mapping")
        return mapping(mission, panoramas, exits, config)

    def drawn(*args: object) -> object:
        events.append("plot")
        return render(*args)

    monkeypatch.setattr(run, "process_visits", tracked)
    monkeypatch.setattr(mission_map, "run", checked)
    monkeypatch.setattr(plot, "render_map", drawn)
    monkeypatch.setattr(run, "trim_heap", lambda: events.append("trim") or True)
    built = build_map_mission(REPO / "sample_missions" / "tree6", tmp_path / "out", default_config())
    assert len(made) == built.report["visits"] == 11
    assert seen["alive"] == 0
    assert seen["profiles"] == [0] * 11
    assert events == ["geometry", "trim", "mapping", "trim", "plot"]
    # The records on disk still have every profile.
    record = json.loads((tmp_path / "out" / "visits" / "0000.exits.json").read_text())
    assert len(record["profile"]) > 100
