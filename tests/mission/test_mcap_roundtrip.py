"""Folder -> MCAP -> folder and folder -> rosbag2 -> folder keep the mission (contract 1b).

Tolerances, stated: image bytes and decoded pixels exact; capture and log times exact as floats
(they go through integer nanoseconds, exact below about 10^6 s of mission clock); pans within
1e-9 deg (degrees -> radians -> degrees); IMU heading within 1e-12 rad (a yaw goes through a
quaternion and back); odometry distance steps within 1e-9 m (through a pose track whose segment
lengths are the steps); ranges within float32 rounding (Range.range is float32).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from pipetopo.mission.images import decode_grey
from pipetopo.mission.model import Mission
from tests.conftest import REPO, TINY_MISSION

TREE6 = REPO / "sample_missions" / "tree6"
CONFIG = default_config().mission


def assert_same_mission(a: Mission, b: Mission, *, names: bool = True) -> None:
    """Every visit, frame, image and log of ``a`` is in ``b`` within the stated tolerances."""
    assert len(a.visits) == len(b.visits)
    assert a.camera == b.camera and a.capture == b.capture and a.name == b.name
    for va, vb in zip(a.visits, b.visits, strict=True):
        assert not names or va.name == vb.name
        assert len(va.frames) == len(vb.frames)
        for fa, fb in zip(va.frames, vb.frames, strict=True):
            assert fa.t == fb.t
            assert fa.pan_logged == fb.pan_logged
            assert abs(fa.pan_deg - fb.pan_deg) < 1e-9
            assert fa.source.read_bytes() == fb.source.read_bytes()
    first, last = a.visits[0].frames[0], a.visits[-1].frames[-1]
    for fa, fb in ((first, b.visits[0].frames[0]), (last, b.visits[-1].frames[-1])):
        np.testing.assert_array_equal(decode_grey(fa.source, "uint8"), decode_grey(fb.source, "uint8"))
    for log in ("imu", "odometry", "range"):
        assert (getattr(a, log) is None) == (getattr(b, log) is None)
    if a.imu is not None:
        np.testing.assert_array_equal(a.imu.t, b.imu.t)
        np.testing.assert_allclose(b.imu.yaw_rad, a.imu.yaw_rad, rtol=0, atol=1e-12)
    if a.odometry is not None:
        np.testing.assert_array_equal(a.odometry.t, b.odometry.t)
        np.testing.assert_allclose(
            np.diff(b.odometry.distance_m), np.diff(a.odometry.distance_m), rtol=0, atol=1e-9
        )
    if a.range is not None:
        np.testing.assert_array_equal(a.range.t, b.range.t)
        for key in ("front_m", "left_m", "right_m"):
            x, y = getattr(a.range, key), getattr(b.range, key)
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
            np.testing.assert_allclose(y[~np.isnan(y)], x[~np.isnan(x)], rtol=1.2e-7, atol=0)


@pytest.fixture(scope="module")
def tree6() -> Mission:
    return load_mission(TREE6)


@pytest.mark.parametrize(
    ("target", "name", "form"),
    [
        ("mcap", "bag", "mcap-folder"),
        ("mcap", "bag.mcap", "mcap"),
        ("rosbag2", "bag", "rosbag2"),
    ],
)
def test_folder_to_bag_and_back_keeps_everything(
    tree6: Mission, tmp_path: Path, target: str, name: str, form: str
) -> None:
    done = convert(tree6, tmp_path / name, target, CONFIG)
    bag = load_mission(tmp_path / name, CONFIG)
    assert done.form == form and bag.form == form
    assert_same_mission(tree6, bag)
    back = load_mission(convert(bag, tmp_path / "back", "folder", CONFIG).out, CONFIG)
    assert_same_mission(tree6, back)
    assert back.imu.source == "yaw_rad"
    if form != "mcap":
        assert (tmp_path / name / "truth.yaml").read_bytes() == (TREE6 / "truth.yaml").read_bytes()


def test_uncompressed_split_rosbag2_reads_the_same(tree6: Mission, tmp_path: Path) -> None:
    from pipetopo.mission.mcap_records import McapFile
    from pipetopo.mission.mcap_scan import ScanState, scan
    from pipetopo.mission.mcap_write import WriteOptions

    convert(
        tree6,
        tmp_path / "split",
        "rosbag2",
        CONFIG,
        options=WriteOptions(compression="none", chunk_bytes=64 * 1024, split_bytes=600_000),
    )
    files = sorted((tmp_path / "split").glob("*.mcap"))
    assert len(files) >= 3
    bag = load_mission(tmp_path / "split", CONFIG)
    assert bag.form == "rosbag2" and len(bag.files) == len(files)
    assert_same_mission(tree6, bag)
    # Uncompressed chunks: every chunk record's compression field is empty.
    file = McapFile(files[0])
    list(scan(file, ScanState()))
    content = file.read_at(file._cached[0] + 9, 40, "chunk")
    assert content[28:32] == b"\x00\x00\x00\x00"  # compression string of length 0


def test_a_mission_without_times_or_with_close_visits_is_refused(tmp_path: Path) -> None:
    tiny = load_mission(TINY_MISSION)  # its third visit has no frames.csv times
    with pytest.raises(MissionError, match="no capture times"):
        convert(tiny, tmp_path / "a.mcap", "mcap", CONFIG)
    assert not (tmp_path / "a.mcap").exists()
    tree = load_mission(TREE6)
    gap = tree.visits[1].frames[0].t - tree.visits[0].frames[-1].t
    config = default_config().mission
    import dataclasses

    close = dataclasses.replace(config, visit_gap_s=gap + 0.5)
    with pytest.raises(MissionError, match="would merge them"):
        convert(tree, tmp_path / "b", "rosbag2", close)
    assert not (tmp_path / "b").exists()
    wide = dataclasses.replace(config, visit_gap_s=0.1)
    with pytest.raises(MissionError, match="would split it"):
        convert(tree, tmp_path / "c", "mcap", wide)
