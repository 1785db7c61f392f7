"""``pipetopo evaluate`` end to end: sample missions built and evaluated, exit codes, bad input."""

from __future__ import annotations

import json
import os
import resource
import shutil
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner
from pipetopo.cli.main import cli

from pipetopo.layout import layout_to_geojson, load_layout
from tests.evaluate import handmade

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_missions"


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, ["-q", *args])
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module", params=["tree6", "loop5"])
def built(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    name = request.param
    out = tmp_path_factory.mktemp(name) / "map"
    code, stdout, _ = run("build-map", str(SAMPLES / name), "--out", str(out), "--json")
    assert code == 0, stdout
    return name, out


def test_sample_missions_score_perfectly_with_and_without_truth(built: tuple[str, Path]) -> None:
    name, out = built
    layout, truth = SAMPLES / name / "layout.yaml", SAMPLES / name / "truth.yaml"
    code, stdout, stderr = run(
        "evaluate",
        str(out),
        "--layout",
        str(layout),
        "--truth",
        str(truth),
        "--json",
        "--fail-under",
        "visits_correct=1",
        "--fail-under",
        "edge_recall=1",
    )
    assert code == 0, stderr
    with_truth = json.loads(stdout)
    m = with_truth["metrics"]
    assert m["exact"] is True and m["visits_correct"] == 1.0 and m["isomorphic"] is True
    assert m["node_precision"] == m["node_recall"] == m["edge_precision"] == m["edge_recall"] == 1.0
    assert m["exit_count_accuracy"] == 1.0 and m["coverage"] == 1.0
    assert m["exit_heading_error_deg"]["max"] < 12.0 and m["position_rmse_m"] < 0.3
    # The default --out: beside the published map folder (its versions are never modified).
    written = {p.name for p in out.with_name(f"{out.name}-evaluation").iterdir()}
    assert written >= {"report.json", "report.md", "report.html", "map.survey.geojson"}
    assert not (out / "evaluation").exists()
    # From the survey alone: the same correspondence, not ambiguous, the same scores.
    code, stdout, stderr = run(
        "evaluate",
        str(out / "map.json"),
        "--layout",
        str(layout),
        "--json",
        "--out",
        str(out.with_name("survey")),
    )
    assert code == 0, stderr
    alone = json.loads(stdout)
    assert alone["correspondence"] == with_truth["correspondence"]
    assert alone["registration"]["method"] == "survey" and not alone["registration"]["ambiguous"]
    assert alone["metrics"]["visits_correct"] is None and alone["metrics"]["exact"] is None
    assert alone["metrics"]["edge_f1"] == 1.0
    # map.graphml works too (visits rebuilt from the nodes' lists).
    code, stdout, stderr = run(
        "evaluate",
        str(out / "map.graphml"),
        "--layout",
        str(layout),
        "--truth",
        str(truth),
        "--json",
        "--out",
        str(out.with_name("graphml")),
    )
    assert code == 0, stderr
    assert json.loads(stdout)["correspondence"] == with_truth["correspondence"]


def test_report_json_is_byte_identical_across_runs(built: tuple[str, Path]) -> None:
    name, out = built
    texts = []
    for k in range(2):
        target = out.with_name(f"again{k}")
        code, _, stderr = run(
            "evaluate", str(out), "--layout", str(SAMPLES / name / "layout.yaml"), "--out", str(target)
        )
        assert code == 0, stderr
        texts.append((target / "report.json").read_bytes())
        assert set(json.loads((target / "reports" / "evaluate.json").read_text())["timings_s"]) == {
            "register",
            "metrics",
            "pages",
            "total",
        }
    assert texts[0] == texts[1] and b"timings_s" not in texts[0]


@pytest.fixture
def case(tmp_path: Path) -> dict[str, Path]:
    """A hand-made map (map.json) of the seven-node tree, its layout and truth."""
    lay = handmade.layout()
    doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=37.0, offset=(5.0, 2.0))
    doc["config"] = {}
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "map.json").write_text(json.dumps(doc))
    (tmp_path / "layout.geojson").write_text(json.dumps(layout_to_geojson(lay)))
    truth = {
        "format": "pipetopo.truth/1",
        "layout": "layout.geojson",
        "visits": list(handmade.SMALL_ROUTE),
        "extra": 1,
    }
    (tmp_path / "truth.yaml").write_text(yaml.safe_dump(truth))
    return {
        "map": tmp_path / "m" / "map.json",
        "layout": tmp_path / "layout.geojson",
        "truth": tmp_path / "truth.yaml",
        "root": tmp_path,
    }


def test_bounds_exit_one_and_null_bound_exits_two(case: dict[str, Path]) -> None:
    base = ["evaluate", str(case["map"]), "--layout", str(case["layout"])]
    code, _, stderr = run(*base, "--fail-over", "exit_heading_error_deg.p95=-1")
    assert code == 1 and "exit_heading_error_deg.p95" in stderr
    code, _, stderr = run(*base, "--fail-under", "coverage=1", "--fail-over", "position_rmse_m=0.001")
    assert code == 0, stderr
    assert (case["root"] / "m" / "evaluation" / "report.json").is_file()  # the default --out
    code, _, stderr = run(*base, "--fail-under", "visits_correct=0.9")
    assert code == 2 and "null" in stderr
    code, stdout, _ = run(*base, "--fail-under", "nonsense=1", "--json")
    assert code == 2 and "unknown metric" in json.loads(stdout)["error"]
    code, _, stderr = run(*base, "--truth", str(case["truth"]), "--fail-under", "exact=1")
    assert code == 0, stderr


def test_bad_input_is_one_line_naming_the_file(case: dict[str, Path], tmp_path: Path) -> None:
    base = ["evaluate", str(case["map"]), "--layout", str(case["layout"])]
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text(yaml.safe_dump({"visits": ["A", "Z9", *handmade.SMALL_ROUTE[2:]]}))
    shorter = tmp_path / "short.yaml"
    shorter.write_text(yaml.safe_dump({"visits": ["A", "B"]}))
    empty = tmp_path / "empty.yaml"
    empty.write_text(yaml.safe_dump({"format": "pipetopo.layout/1", "nodes": [], "pipes": []}))
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"format": "pipetopo.map/1", "nodes": []}))
    # As deep as json's own recursion fails on (an internal error, exit 3, before the bound).
    nested = "[" * 100_000 + "]" * 100_000
    deep_map, deep_layout = tmp_path / "deep.json", tmp_path / "deep.geojson"
    deep_map.write_text(case["map"].read_text().rstrip()[:-1] + f', "extra": {nested}}}')
    deep_layout.write_text('{"type": "FeatureCollection", "features": ' + nested + "}")
    deep = "JSON nested more than 64 levels deep; not a pipetopo file"
    cases = [
        (["evaluate", str(deep_map), "--layout", str(case["layout"])], "deep.json", deep),
        (["evaluate", str(case["map"]), "--layout", str(deep_layout)], "deep.geojson", deep),
        ([*base, "--truth", str(unknown)], "unknown.yaml", "Z9"),
        ([*base, "--truth", str(shorter)], "short.yaml", "2 visits in the truth but 13"),
        (["evaluate", str(case["map"]), "--layout", str(empty)], "empty.yaml", "non-empty"),
        (["evaluate", str(broken), "--layout", str(case["layout"])], "broken.json", "missing key"),
        ([*base, "--entry", "NOPE"], "--entry", "NOPE"),
    ]
    for args, where, what in cases:
        code, _, stderr = run(*args)
        assert code == 2, (args, stderr)
        assert stderr.count("\n") == 1 and where in stderr and what in stderr, stderr


def test_read_only_default_out_fails_clearly(case: dict[str, Path]) -> None:
    folder = case["map"].parent
    if os.geteuid() == 0:
        pytest.skip("root writes into a 0555 folder; test_unwritable_out_exits_two covers root")
    os.chmod(folder, 0o555)
    try:
        code, _, stderr = run("evaluate", str(case["map"]), "--layout", str(case["layout"]))
    finally:
        os.chmod(folder, 0o755)
    assert code == 2 and "read-only" in stderr and "--out" in stderr
    assert not (folder / "evaluation").exists()


def test_unwritable_out_exits_two(case: dict[str, Path], tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    base = ["evaluate", str(case["map"]), "--layout", str(case["layout"])]
    targets = [
        (str(afile / "sub"), "afile is a file, not a folder"),  # as every command says it
        ("/proc/evalout", "/proc"),
        (str(afile), "the output folder is not a folder"),
    ]
    if Path("/sys").is_dir():
        targets.append(("/sys/evalout", "/sys"))
    for out, what in targets:
        code, _, stderr = run(*base, "--out", out)
        assert code == 2 and stderr.startswith("error: ") and what in stderr, stderr
        assert "Traceback" not in stderr and stderr.count("\n") == 1
    code, _, stderr = run(*base, "--out", "")
    assert code == 2 and "--out" in stderr and "empty" in stderr


def test_entry_is_checked_with_truth_too(case: dict[str, Path], tmp_path: Path) -> None:
    code, _, stderr = run(
        "evaluate",
        str(case["map"]),
        "--layout",
        str(case["layout"]),
        "--truth",
        str(case["truth"]),
        "--entry",
        "ZZ",
        "--out",
        str(tmp_path / "o"),
    )
    assert code == 2 and "--entry ZZ" in stderr and "layout.geojson" in stderr
    assert not (tmp_path / "o").exists()


def test_bound_messages_name_the_reason(case: dict[str, Path], tmp_path: Path) -> None:
    base = ["evaluate", str(case["map"]), "--layout", str(case["layout"]), "--out", str(tmp_path / "o")]
    code, _, stderr = run(*base, "--fail-under", "decisions.new_right=1")
    assert code == 2 and "null" in stderr and "--truth" in stderr
    code, _, stderr = run(*base, "--fail-under", "nonsense=1")
    assert code == 2 and "unknown metric" in stderr
    assert "length_error_m.p95" in stderr and "decisions.new_right" in stderr
    assert not (tmp_path / "o").exists()  # names checked before the evaluation


def test_crs_files_of_an_earlier_run_are_removed(case: dict[str, Path], tmp_path: Path) -> None:
    pytest.importorskip("pyproj")
    pytest.importorskip("pyogrio")
    lay = handmade.layout(origin=(500_000.0, 5_700_000.0))
    utm = tmp_path / "utm.geojson"
    utm.write_text(json.dumps(layout_to_geojson(lay)))
    out = tmp_path / "o"
    base = ["evaluate", str(case["map"]), "--layout", str(utm), "--out", str(out)]
    assert run(*base, "--crs", "+proj=utm +zone=30 +datum=WGS84")[0] == 0  # a PROJ string: named by its code
    assert (out / "map.survey.gpkg").is_file() and (out / "map.survey.wgs84.geojson").is_file()
    member = json.loads((out / "map.survey.geojson").read_text())["crs"]
    assert member["properties"]["name"] == "urn:ogc:def:crs:EPSG::32630"
    code, _, stderr = run(*base)
    assert code == 0, stderr
    assert not (out / "map.survey.gpkg").exists() and not (out / "map.survey.wgs84.geojson").exists()
    assert (out / "map.survey.geojson").is_file()


def test_lonlat_geojson_needs_a_crs(case: dict[str, Path], tmp_path: Path) -> None:
    pyproj = pytest.importorskip("pyproj")
    crs = "EPSG:32630"  # UTM zone 30N
    to_lonlat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lay = handmade.layout(origin=(500_000.0, 5_700_000.0))
    data = layout_to_geojson(lay)
    for feature in data["features"]:
        geometry = feature["geometry"]
        if geometry["type"] == "Point":
            geometry["coordinates"] = list(to_lonlat.transform(*geometry["coordinates"]))
        else:
            geometry["coordinates"] = [list(to_lonlat.transform(*c)) for c in geometry["coordinates"]]
        for key in ("length_m", "heading_from_deg", "heading_to_deg"):
            feature["properties"].pop(key, None)
    lonlat = tmp_path / "lonlat.geojson"
    lonlat.write_text(json.dumps(data))
    code, _, stderr = run("evaluate", str(case["map"]), "--layout", str(lonlat), "--out", str(tmp_path / "x"))
    assert code == 2 and "--crs" in stderr and "lonlat.geojson" in stderr
    projected = load_layout(lonlat, crs=crs)
    for node in lay.nodes:
        assert (projected.node(node.id).x, projected.node(node.id).y) == (
            pytest.approx(node.x, abs=1e-3),
            pytest.approx(node.y, abs=1e-3),
        )
    code, stdout, stderr = run(
        "evaluate",
        str(case["map"]),
        "--layout",
        str(lonlat),
        "--crs",
        crs,
        "--truth",
        str(case["truth"]),
        "--json",
        "--out",
        str(tmp_path / "y"),
    )
    assert code == 0, stderr
    assert json.loads(stdout)["metrics"]["exact"] is True


def test_folded_nodes_are_named(tmp_path: Path) -> None:
    shutil.copy(REPO / "sample_missions" / "tree6" / "layout.yaml", tmp_path / "layout.yaml")
    data = yaml.safe_load((tmp_path / "layout.yaml").read_text())
    # A pump: T1b at T1's place, joined by a zero-length pipe; B1's pipe now leaves T1b.
    data["nodes"].append({"id": "T1b", "x": 3.0, "y": 0.0, "kind": "junction"})
    data["pipes"].append(
        {
            "id": "PUMP",
            "from": "T1",
            "to": "T1b",
            "diameter_m": 0.15,
            "length_m": 0.0,
            "heading_from_deg": 0.0,
            "heading_to_deg": 180.0,
        }
    )
    for pipe in data["pipes"]:
        if pipe["id"] != "PUMP" and "T1" in (pipe["from"], pipe["to"]) and "B1" in (pipe["from"], pipe["to"]):
            pipe["from" if pipe["from"] == "T1" else "to"] = "T1b"
    (tmp_path / "layout.yaml").write_text(yaml.safe_dump(data))
    layout = load_layout(tmp_path / "layout.yaml", merge_zero_length=True)
    assert layout.folded == {"T1b": "T1"} and layout.degree("T1") == 3


def test_a_file_size_limit_leaves_the_previous_evaluation_whole(
    case: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The user's report: `ulimit -f 100` left the new map.survey.geojson beside the old pages.
    from pipetopo.evaluate import run as evaluate_run

    out = tmp_path / "ev"
    code, _, stderr = run(
        "evaluate",
        str(case["map"]),
        "--layout",
        str(case["layout"]),
        "--truth",
        str(case["truth"]),
        "--out",
        str(out),
    )
    assert code == 0, stderr
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real = evaluate_run._write
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)

    def limited(*args: object) -> None:
        # Writes past RLIMIT_FSIZE fail with EFBIG (SIGXFSZ ignored by the command), as a full disk does.
        resource.setrlimit(resource.RLIMIT_FSIZE, (6000, hard))
        try:
            real(*args)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))

    monkeypatch.setattr(evaluate_run, "_write", limited)
    code, _, stderr = run("evaluate", str(case["map"]), "--layout", str(case["layout"]), "--out", str(out))
    assert code == 2 and stderr.count("\n") == 1
    assert "File too large" in stderr and "the previous evaluation is unchanged" in stderr
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert json.loads((out / "report.json").read_text())["registration"]["method"] == "truth"
