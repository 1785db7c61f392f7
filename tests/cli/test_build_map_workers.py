"""build-map's early workers: how many a mission's folders pay for, counted before it is loaded."""

from __future__ import annotations

from pathlib import Path

from pipetopo.cli.build_map import visit_folders

from tests.conftest import REPO


def test_visit_folders_counts_a_folder_missions_junctions(tmp_path: Path) -> None:
    tree6 = REPO / "sample_missions" / "tree6"
    assert visit_folders(tree6) == len([p for p in (tree6 / "junctions").iterdir() if p.is_dir()]) == 11
    (tmp_path / "junctions" / "0000").mkdir(parents=True)
    (tmp_path / "junctions" / "notes.txt").write_text("not a visit")
    assert visit_folders(tmp_path) == 1
    # Another form (a bag file) or no mission at all: none counted, the loader decides later.
    (tmp_path / "mission.mcap").write_bytes(b"")
    assert visit_folders(tmp_path / "mission.mcap") == 0
    assert visit_folders(tmp_path / "missing") == 0
