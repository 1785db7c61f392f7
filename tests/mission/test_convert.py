"""``convert`` never destroys what it was not asked to write: the mission, or an unrelated folder."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from tests.conftest import REPO

CONFIG = default_config().mission


@pytest.fixture
def mission(tmp_path: Path):
    shutil.copytree(REPO / "sample_missions" / "tree6", tmp_path / "data" / "tree6")
    return load_mission(tmp_path / "data" / "tree6", CONFIG)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("target", ["folder", "rosbag2"])
def test_the_folder_holding_the_mission_is_not_replaced(mission, tmp_path: Path, target: str) -> None:
    before = _tree(tmp_path / "data")
    with pytest.raises(MissionError, match="must not be the mission, lie inside it or hold it"):
        convert(mission, tmp_path / "data", target, CONFIG, overwrite=True)
    assert _tree(tmp_path / "data") == before


def test_overwrite_replaces_a_mission_but_not_another_folder(mission, tmp_path: Path) -> None:
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("months of work")
    with pytest.raises(MissionError, match="not a mission"):
        convert(mission, other, "rosbag2", CONFIG, overwrite=True)
    assert (other / "thesis.tex").read_text() == "months of work"
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(MissionError, match="not a mission"):
        convert(mission, tmp_path / "notes.txt", "folder", CONFIG, overwrite=True)
    convert(mission, tmp_path / "bag", "rosbag2", CONFIG)
    done = convert(mission, tmp_path / "bag", "folder", CONFIG, overwrite=True)
    assert done.form == "folder" and (tmp_path / "bag" / "mission.yaml").is_file()
    convert(mission, tmp_path / "m.mcap", "mcap", CONFIG)
    assert convert(mission, tmp_path / "m.mcap", "mcap", CONFIG, overwrite=True).form == "mcap"


@pytest.mark.parametrize("name", ["2024-03-02", "0012"])
def test_the_layout_a_truth_names_is_copied_by_its_name_as_written(tmp_path: Path, name: str) -> None:
    # YAML would read these as a date and the octal number 10: the file is the text written.
    source = tmp_path / "data" / "tree6"
    shutil.copytree(REPO / "sample_missions" / "tree6", source)
    (source / "layout.yaml").rename(source / name)
    truth = source / "truth.yaml"
    lines = [line for line in truth.read_text().splitlines() if not line.startswith("layout:")]
    truth.write_text("\n".join([f"layout: {name}", *lines]) + "\n")
    convert(load_mission(source, CONFIG), tmp_path / "out", "folder", CONFIG)
    assert (tmp_path / "out" / name).read_bytes() == (source / name).read_bytes()


@pytest.mark.parametrize("given", [".", "ABSOLUTE", ".."])
def test_the_working_directory_is_never_the_output(
    mission, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, given: str
) -> None:
    # Before: "--out ." gave "Device or resource busy" and left an empty "..*.old" folder in it;
    # an absolute path to it was replaced, leaving the shell in a removed folder.
    here = tmp_path / "work" / "m"
    convert(mission, here, "folder", CONFIG)
    before = _tree(tmp_path / "work")
    monkeypatch.chdir(here)
    out = Path(str(here) if given == "ABSOLUTE" else given)
    which = "holds" if given == ".." else "is"
    with pytest.raises(MissionError, match=f"the output {which} the working directory") as raised:
        convert(mission, out, "folder", CONFIG, overwrite=True)
    assert "cd .." in str(raised.value)
    assert _tree(tmp_path / "work") == before
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["m"]
    assert sorted(p.name for p in here.iterdir()) == sorted(p.name for p in mission.root.iterdir())


def test_file_browser_clutter_does_not_block_overwrite(mission, tmp_path: Path) -> None:
    # Before: "the output holds what a mission does not (.DS_Store)", exit 2.
    out = tmp_path / "m"
    convert(mission, out, "folder", CONFIG)
    written = _tree(out)
    visit = next(p for p in (out / "junctions").iterdir() if p.is_dir())
    clutter = [out / ".DS_Store", out / "junctions" / "Thumbs.db", visit / "desktop.ini", visit / ".DS_Store"]
    clutter += [out / "THUMBS.DB", out / "._mission.yaml", visit / "._000.png"]  # any case; AppleDouble
    for path in clutter:
        path.write_bytes(b"\x00\x00\x00\x01Bud1")
    # A NAS's thumbnails, a macOS zip's forks: folders that hold only what the OS puts there.
    for folder, held in (("@eaDir", "000.png/SYNOFILE_THUMB_M.jpg"), ("__MACOSX", "0000/._000.png")):
        (out / "junctions" / folder / held).parent.mkdir(parents=True)
        (out / "junctions" / folder / held).write_bytes(b"fork")
        clutter.append(out / "junctions" / folder)
    convert(mission, out, "folder", CONFIG, overwrite=True)
    assert not any(p.exists() for p in clutter)
    assert _tree(out) == written  # the mission, nothing else
    # Only those names, only as plain files: anything else still blocks, and is kept.
    (out / ".DS_Store").write_text("x")
    (out / "thumbs.db.bak").write_text("mine")
    (visit / "Thumbs.db").mkdir()
    (out / "junctions" / "@eaDir").mkdir()
    (out / "junctions" / "@eaDir" / "notes.txt").write_text("mine")  # a user's file in a litter folder
    with pytest.raises(
        MissionError, match=r"does not \(junctions/\w+/Thumbs.db, junctions/@eaDir/notes.txt, thumbs.db.bak\)"
    ):
        convert(mission, out, "folder", CONFIG, overwrite=True)
    assert (out / "thumbs.db.bak").read_text() == "mine"
    assert (out / "junctions" / "@eaDir" / "notes.txt").read_text() == "mine"
