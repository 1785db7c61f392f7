"""Which form a mission path is: the errors for paths that are no form at all name what they are."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipetopo.errors import MissionError
from pipetopo.mission import load_mission


def test_a_sqlite3_bag_without_metadata_is_named(tmp_path: Path) -> None:
    (tmp_path / "rosbag2_2024_0.db3").write_bytes(b"SQLite format 3\x00")
    with pytest.raises(MissionError, match=r"\.db3 files.*sqlite3.*ros2 bag convert"):
        load_mission(tmp_path)


def test_a_missing_mcap_file_is_called_a_file(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="MCAP file not found") as info:
        load_mission(tmp_path / "run.mcap")
    assert "folder" not in info.value.message
