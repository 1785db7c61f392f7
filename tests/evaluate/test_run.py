"""evaluate_map's outputs: published together (a failed write leaves the old evaluation whole),
where they go by default, and the folders it refuses."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.errors import EvaluationError, OutputError, PipetopoError
from pipetopo.evaluate import run as evaluate_run
from pipetopo.evaluate.run import default_out, evaluate_map
from pipetopo.io.publish import Publisher
from pipetopo.io.versions import versions_dir
from pipetopo.layout import layout_to_geojson
from tests.evaluate import handmade


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def case(tmp_path: Path) -> dict[str, Path]:
    """Two hand-made maps of the seven-node tree (turned 37° and 80°) and its layout."""
    lay = handmade.layout()
    maps = {}
    for name, rotation in (("m", 37.0), ("turned", 80.0)):
        doc = handmade.map_doc(lay, handmade.SMALL_ROUTE, rotation_deg=rotation, offset=(5.0, 2.0))
        doc["config"] = {}
        (tmp_path / name).mkdir()
        (tmp_path / name / "map.json").write_text(json.dumps(doc))
        maps[name] = tmp_path / name / "map.json"
    (tmp_path / "layout.geojson").write_text(json.dumps(layout_to_geojson(lay)))
    return {**maps, "layout": tmp_path / "layout.geojson", "root": tmp_path}


def _evaluate(
    case: dict[str, Path], name: str, out: Path | None, **kwargs: object
) -> evaluate_run.EvaluationResult:
    return evaluate_map(case[name], case["layout"], default_config(), out_dir=out, **kwargs)


def test_a_failed_write_leaves_the_previous_evaluation_whole(
    case: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = case["root"] / "ev"
    first = _evaluate(case, "m", out)
    assert out.is_symlink() and first.report["registration"]["rotation_deg"] == pytest.approx(37.0, abs=0.01)
    before = _files(out)
    assert {"report.json", "report.md", "report.html", "map.survey.geojson"} <= set(before)
    real_write_text = evaluate_run.write_text

    def too_large(path: Path, text: str) -> None:  # report.json is written last: the others are done
        if Path(path).name == "report.json":
            raise OSError(errno.EFBIG, "File too large", str(path))
        real_write_text(path, text)

    monkeypatch.setattr(evaluate_run, "write_text", too_large)
    with pytest.raises(EvaluationError) as info:
        _evaluate(case, "turned", out)
    assert "File too large" in str(info.value) and "unchanged" in str(info.value)
    assert _files(out) == before  # not one file of the failed run (survey, pages) shows
    assert not [p for p in versions_dir(out).iterdir() if p.name.startswith("staging-")]
    monkeypatch.undo()
    again = _evaluate(case, "turned", out)
    assert json.loads((out / "report.json").read_text()) == again.report
    assert again.report["registration"]["rotation_deg"] == pytest.approx(80.0, abs=0.01)


def test_the_default_out_is_beside_a_published_map_never_inside(case: dict[str, Path]) -> None:
    published = case["root"] / "out" / "tree"
    with Publisher(published).run() as run:
        (run.staging / "map.json").write_bytes(case["m"].read_bytes())
        version = run.publish()
    inside = _files(version)
    for given in (published, published / "map.json", version):
        assert default_out(given) == published.with_name("tree-evaluation"), given
    result = evaluate_map(published, case["layout"], default_config())
    assert result.out == published.with_name("tree-evaluation")
    assert (result.out / "report.json").is_file() and _files(version) == inside
    # A map in a folder of the user's: evaluation/ in it, as before.
    assert default_out(case["m"]) == case["m"].parent / "evaluation"
    assert default_out(case["m"].parent) == case["m"].parent / "evaluation"


def test_an_out_inside_a_staging_folder_is_written_directly(case: dict[str, Path]) -> None:
    # batch's evaluation of a map it has staged: published with the map by the map's run.
    with Publisher(case["root"] / "mapped").run() as run:
        result = _evaluate(case, "m", run.staging / "evaluation")
        assert (run.staging / "evaluation" / "report.json").is_file()
        assert not (run.staging / "evaluation").is_symlink()
        assert not versions_dir(run.staging / "evaluation").exists()
        run.publish()
    assert json.loads((case["root"] / "mapped" / "evaluation" / "report.json").read_text()) == result.report


def test_folders_an_evaluation_must_not_be_written_to(case: dict[str, Path]) -> None:
    root = case["root"]
    recording = root / "mission"
    (recording / "junctions").mkdir(parents=True)
    (recording / "mission.yaml").write_text("format: pipetopo.mission/1\n")
    bag = root / "bag"  # a rosbag2 recording: metadata.yaml and its .mcap files
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    published = root / "pub"
    with Publisher(published).run() as run:
        (run.staging / "map.json").write_bytes(case["m"].read_bytes())
        run.publish()
    mine = root / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("x")
    cases = [
        (recording, "is the mission folder"),
        (recording / "eval", "lies inside the mission folder"),
        (bag / "eval", "it holds metadata.yaml"),
        (case["m"].parent, "holds the map being evaluated"),
        (published / "eval", "versions are never modified"),
        (versions_dir(published) / "eval", "never modified"),
        (mine, "did not write"),
    ]
    for out, message in cases:
        with pytest.raises(PipetopoError) as info:
            _evaluate(case, "m", out)
        assert message in str(info.value), (out, str(info.value))
    # Another map's published folder: an evaluation never replaces a map.
    with pytest.raises(OutputError, match="holds a map"):
        _evaluate(case, "turned", published)
    assert sorted(p.name for p in recording.iterdir()) == ["junctions", "mission.yaml"]
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml"]
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert (published / "map.json").read_bytes() == case["m"].read_bytes()


def test_an_evaluation_folder_of_older_versions_is_taken_over(case: dict[str, Path]) -> None:
    old = case["root"] / "old"
    written = _evaluate(case, "m", case["root"] / "fresh")
    old.mkdir()
    for name, data in _files(written.out).items():  # a real folder, as evaluate wrote before publishing
        (old / name).parent.mkdir(parents=True, exist_ok=True)
        (old / name).write_bytes(data)
    result = _evaluate(case, "turned", old)
    assert old.is_symlink() and result.report["registration"]["rotation_deg"] == pytest.approx(80.0, abs=0.01)


def test_a_second_run_on_out_is_refused_before_it_evaluates(
    case: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    """OUT's lock is taken before the work, as build-map's: the second run does none of it
    (it once evaluated in full, then published too or failed at the end)."""
    out = case["root"] / "ev"
    first = _evaluate(case, "m", out)
    before = _files(out)
    evaluated: list[str] = []
    real_evaluate = evaluate_run.evaluate

    def counted(*args: object, **kwargs: object) -> dict:
        evaluated.append("evaluate")
        return real_evaluate(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(evaluate_run, "evaluate", counted)
    # A first run still at work on OUT:
    holding = Publisher(out, kind="evaluation").run()
    with holding, pytest.raises(OutputError, match="in use by another pipetopo run"):
        _evaluate(case, "turned", out)
    assert evaluated == [] and _files(out) == before
    assert sorted(p.name for p in versions_dir(out).iterdir() if p.name.startswith("v")) == ["v000001"]
    again = _evaluate(case, "turned", out)  # the lock released: the next run goes ahead
    assert evaluated == ["evaluate"] and again.report != first.report


def test_a_bound_that_needs_truth_is_refused_before_out_is_touched(case: dict[str, Path]) -> None:
    """Without --truth, visits_correct is null whatever the map: said before the lock and the
    evaluation, so a fresh OUT is not even created (no .OUT.pipetopo/ left behind)."""
    out = case["root"] / "fresh"
    bounds = [evaluate_run.Bound("visits_correct", 1.0, "under")]
    with pytest.raises(EvaluationError, match=r"visits_correct: the metric is null .*needs --truth"):
        _evaluate(case, "m", out, bounds=bounds)
    assert not out.exists() and not versions_dir(out).exists()


@pytest.mark.parametrize("failure", [EvaluationError("a refusal found under the lock"), KeyboardInterrupt()])
def test_a_run_that_publishes_nothing_leaves_a_new_out_as_it_found_it(
    case: dict[str, Path], monkeypatch: pytest.MonkeyPatch, failure: BaseException
) -> None:
    """An error found once OUT is locked (a bound on a metric this map cannot give), or Ctrl-C,
    left a new OUT's ``.OUT.pipetopo/lock`` (and the parent folders the run made) behind."""
    seen: list[bool] = []

    def failing(*args: object, **kwargs: object) -> dict:
        seen.append(versions_dir(out).is_dir())  # under the lock: the folder is there
        raise failure

    monkeypatch.setattr(evaluate_run, "evaluate", failing)
    out = case["root"] / "new" / "deeper" / "ev"
    with pytest.raises(type(failure)):
        _evaluate(case, "m", out)
    assert seen == [True]
    assert sorted(p.name for p in case["root"].iterdir()) == ["layout.geojson", "m", "turned"]


def test_a_refusal_under_the_lock_leaves_an_existing_out_and_its_parent_alone(
    case: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = case["root"] / "ev"
    _evaluate(case, "m", out)
    before = _files(out)
    (case["root"] / "keep").mkdir()  # an empty folder of the user's beside it
    monkeypatch.setattr(evaluate_run, "check_bounds", lambda *a: (_ for _ in ()).throw(EvaluationError("no")))
    with pytest.raises(EvaluationError):
        _evaluate(case, "turned", out)
    assert _files(out) == before and (versions_dir(out) / "lock").exists()
    assert (case["root"] / "keep").is_dir()


def test_a_schematic_map_with_a_position_bound_is_refused_leaving_nothing(case: dict[str, Path]) -> None:
    """position_rmse_m is null for a map without positions: found after the evaluation, under
    the lock, the exit-2 refusal once left ``.fresh.pipetopo/lock`` for an OUT never made."""
    doc = json.loads(case["m"].read_text())
    doc["metric"] = False
    case["m"].write_text(json.dumps(doc))
    out = case["root"] / "fresh"
    bounds = [evaluate_run.Bound("position_rmse_m", 1.0, "over")]
    with pytest.raises(EvaluationError, match=r"position_rmse_m: the metric is null .*schematic"):
        _evaluate(case, "m", out, bounds=bounds)
    assert not out.exists() and not versions_dir(out).exists()


def test_an_out_holding_a_deeply_nested_map_json_is_a_folder_pipetopo_did_not_write(
    case: dict[str, Path],
) -> None:
    """Its ownership check read map.json with json alone: a RecursionError (exit 3)."""
    mine = case["root"] / "mine"
    mine.mkdir()
    (mine / "map.json").write_text('{"format": "pipetopo.map/1", "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(OutputError, match="names a folder that pipetopo did not write"):
        _evaluate(case, "m", mine)
    assert sorted(p.name for p in mine.iterdir()) == ["map.json"]
