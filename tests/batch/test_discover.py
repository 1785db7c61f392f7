"""Finding missions in an archive: every form at any depth, never inside a mission, with the
configuration chain, truth and layouts that apply."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipetopo.batch.discover import ROSBAG2_METADATA, discover, discover_all
from pipetopo.errors import BatchError
from tests.batch.archives import as_mcap, as_rosbag2, corrupt_mcap, short_tree6, tiny


@pytest.fixture(scope="module")
def archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("archive")
    short = short_tree6(root / "siteA" / "2026" / "run1", visits=2)
    as_rosbag2(short, root / "siteA" / "2026" / "run2")
    as_mcap(short, root / "siteB" / "run3.mcap")
    corrupt_mcap(root / "siteB" / "broken.mcap")
    tiny(root / "siteB" / "deeper" / "tiny")
    (root / "siteB" / "layout.yaml").write_text((short / "layout.yaml").read_text())
    (root / "pipetopo.yaml").write_text("map: {}\n")
    (root / "siteB" / "pipetopo.yaml").write_text("identify: {}\n")
    (root / "siteB" / "deeper" / "tiny" / "pipetopo.yaml").write_text("stitch: {}\n")
    tiny(root / ".hidden" / "tiny")
    tiny(root / "out" / "tiny")  # the batch's own output tree, inside the archive
    # a mission is never searched inside: a mission folder holding another mission
    tiny(root / "siteA" / "2026" / "run1" / "junk" / "tiny")
    return root


def test_every_form_at_any_depth_once(archive: Path) -> None:
    found = {m.key: m for m in discover(archive, skip=(archive / "out",))}
    assert sorted(found) == [
        "siteA/2026/run1",
        "siteA/2026/run2",
        "siteB/broken.mcap",
        "siteB/deeper/tiny",
        "siteB/run3.mcap",
    ]
    assert {k: m.form for k, m in found.items()} == {
        "siteA/2026/run1": "folder",
        "siteA/2026/run2": "rosbag2",
        "siteB/broken.mcap": "mcap",
        "siteB/deeper/tiny": "folder",
        "siteB/run3.mcap": "mcap",
    }
    bag = archive / "siteA" / "2026" / "run2"
    assert len(list(bag.glob("*.mcap"))) > 1  # a split bag: several files, one mission
    assert all(m.problem is None for m in found.values())


def test_out_inside_the_archive_is_searched_unless_skipped(archive: Path) -> None:
    keys = {m.key for m in discover(archive)}
    assert "out/tiny" in keys and ".hidden/tiny" not in keys


def test_truth_layouts_and_configuration_chain(archive: Path) -> None:
    found = {m.key: m for m in discover(archive, skip=(archive / "out",))}
    run1 = found["siteA/2026/run1"]
    assert run1.truth == archive / "siteA/2026/run1/truth.yaml"
    assert run1.layout == (archive / "siteA/2026/run1/layout.yaml").resolve()
    assert run1.configs == (archive / "pipetopo.yaml",)
    bare = found["siteB/run3.mcap"]
    assert bare.truth == archive / "siteB/run3.truth.yaml"
    assert bare.layout == (archive / "siteB/run3.layout.yaml").resolve()
    deep = found["siteB/deeper/tiny"]
    assert deep.truth is None and deep.layout == archive / "siteB/layout.yaml"  # the site's survey
    assert deep.configs == (
        archive / "pipetopo.yaml",
        archive / "siteB/pipetopo.yaml",
        archive / "siteB/deeper/tiny/pipetopo.yaml",
    )
    assert found["siteB/broken.mcap"].layout == archive / "siteB/layout.yaml"


def test_an_archive_that_is_not_a_folder_or_is_a_mission(tmp_path: Path) -> None:
    with pytest.raises(BatchError, match="not a folder"):
        discover(tmp_path / "nowhere")
    with pytest.raises(BatchError, match="itself a mission"):
        discover(tiny(tmp_path / "m"))


def test_two_bare_mcaps_in_one_folder_are_two_missions(tmp_path: Path) -> None:
    corrupt_mcap(tmp_path / "a" / "one.mcap")
    corrupt_mcap(tmp_path / "a" / "two.mcap")
    assert [m.key for m in discover(tmp_path)] == ["a/one.mcap", "a/two.mcap"]


@pytest.mark.parametrize("layout", ["nosuch.yaml", "null", None])
def test_a_truth_naming_no_or_a_missing_layout_is_the_missions_problem(
    tmp_path: Path,
    layout: str | None,
) -> None:
    mission = short_tree6(tmp_path / "site" / "run1", visits=2)
    (tmp_path / "site" / "layout.yaml").write_text((mission / "layout.yaml").read_text())  # a site survey
    (mission / "layout.yaml").unlink()
    truth = mission / "truth.yaml"
    lines = [line for line in truth.read_text().splitlines() if not line.startswith("layout:")]
    truth.write_text("\n".join(lines + ([f"layout: {layout}"] if layout else [])) + "\n")
    (found,) = discover(tmp_path)
    assert found.layout is None and found.problem is not None  # never the site's survey instead
    expected = "not there" if layout == "nosuch.yaml" else "no layout"
    assert str(truth) in found.problem and expected in found.problem


@pytest.mark.parametrize("first", [True, False], ids=["layout-line-first", "layout-line-indented"])
@pytest.mark.parametrize("name", ["2024-03-02", "0012", "yes"])
def test_a_truths_layout_is_found_by_its_name_as_written(tmp_path: Path, name: str, first: bool) -> None:
    # YAML would read these as a date, the octal number 10 and a boolean: the file is the text.
    mission = short_tree6(tmp_path / "run1", visits=2)
    (mission / "layout.yaml").rename(mission / name)
    truth = mission / "truth.yaml"
    lines = [line for line in truth.read_text().splitlines() if not line.startswith("layout:")]
    # Without a top-level ``layout:`` line the regular expression misses it: the whole file is read.
    layout = f"layout: {name}" if first else f"layout:\n  {name}"
    truth.write_text("\n".join([layout, *lines]) + "\n")
    (found,) = discover(tmp_path)
    assert found.problem is None and found.layout == (mission / name).resolve()


def test_the_names_batch_keeps_to_stay_light_agree_with_their_owners() -> None:
    from pipetopo.cli import batch

    from pipetopo.batch import run
    from pipetopo.mission import rosbag2

    assert ROSBAG2_METADATA == rosbag2.METADATA
    assert batch.EXECUTORS == run.EXECUTORS


def test_links_to_folders_are_named_not_followed(tmp_path: Path) -> None:
    tiny(tmp_path / "real" / "tiny")
    (tmp_path / "linked").symlink_to(tmp_path / "real", target_is_directory=True)
    found = discover_all(tmp_path)
    assert [m.key for m in found.missions] == ["real/tiny"]
    (note,) = found.skipped
    assert note.startswith(f"{tmp_path / 'linked'}: not searched, a symbolic link")


def test_a_dangling_mcap_link_is_named_and_not_searched(tmp_path: Path) -> None:
    tiny(tmp_path / "site" / "tiny")
    (tmp_path / "site" / "gone.mcap").symlink_to(tmp_path / "nowhere.mcap")
    found = discover_all(tmp_path)
    assert [m.key for m in found.missions] == ["site/tiny"]
    (note,) = found.skipped
    assert note.startswith(f"{tmp_path / 'site' / 'gone.mcap'}: not searched") and "not there" in note
    assert found.hidden(tmp_path / "site" / "gone.mcap") and not found.hidden(tmp_path / "site" / "tiny")
