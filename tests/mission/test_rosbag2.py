"""rosbags, the independent reader, opens what pipetopo writes; rosbag2 metadata is checked."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from pipetopo.mission.mcap_write import WriteOptions
from pipetopo.mission.ros_schemas import RIHS01, SCHEMAS
from tests.conftest import REPO

rosbags = pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

CONFIG = default_config().mission
TREE6 = REPO / "sample_missions" / "tree6"


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    folder = load_mission(TREE6)
    root = tmp_path_factory.mktemp("written")
    convert(folder, root / "bag", "rosbag2", CONFIG, options=WriteOptions(split_bytes=1_000_000))
    convert(folder, root / "bare.mcap", "mcap", CONFIG, options=WriteOptions(compression="none"))
    return root, folder


def test_the_schemas_and_hashes_are_rosbags_own() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in SCHEMAS.items():
        assert text == store.generate_msgdef(name, ros_version=2)[0]
        assert RIHS01[name] == store.hash_rihs01(name)


@pytest.mark.parametrize("name", ["bag", "bare.mcap"])
def test_rosbags_decodes_every_message_pipetopo_wrote(written: tuple, name: str) -> None:
    root, folder = written
    counts: Counter = Counter()
    images = []
    with AnyReader([root / name]) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic == CONFIG.topics.image_compressed:
                images.append(
                    (message.header.stamp.sec * 10**9 + message.header.stamp.nanosec, bytes(message.data))
                )
            if connection.topic == CONFIG.topics.imu and counts[connection.topic] == 100:
                q = message.orientation
                yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
                assert yaw == pytest.approx(math.remainder(folder.imu.yaw_rad[99], 2 * math.pi), abs=1e-12)
    frames = [f for v in folder.visits for f in v.frames]
    assert [t for t, _ in images] == [round(f.t * 1e9) for f in frames]
    assert images[0][1] == frames[0].source.read_bytes() and images[-1][1] == frames[-1].source.read_bytes()
    assert counts[CONFIG.topics.imu] == folder.imu.t.size
    assert counts[CONFIG.topics.odometry] == folder.odometry.t.size
    assert counts[CONFIG.topics.range_left] == folder.range.t.size
    assert counts[CONFIG.topics.pan] == len(frames) == counts[CONFIG.topics.camera_info]


def test_the_split_bag_lists_its_files_and_counts(written: tuple) -> None:
    root, folder = written
    info = yaml.safe_load((root / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = info["relative_file_paths"]
    assert len(files) > 1 and all((root / "bag" / f).is_file() for f in files)
    per_topic = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert per_topic[CONFIG.topics.image_compressed] == sum(len(v.frames) for v in folder.visits)
    assert info["message_count"] == sum(f["message_count"] for f in info["files"]) == sum(per_topic.values())
    mission = load_mission(root / "bag", CONFIG)
    assert len(mission.files) == len(files) and len(mission.visits) == len(folder.visits)
    assert np.array_equal(mission.imu.t, folder.imu.t)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"storage_identifier": "sqlite3"}, "stores 'sqlite3'"),
        ({"compression_mode": "FILE", "compression_format": "zstd"}, "compressed per file"),
        ({"relative_file_paths": ["missing_0.mcap"]}, "does not exist"),
        ({"relative_file_paths": ["../outside.mcap"]}, "leads outside"),
    ],
)
def test_rosbag2_metadata_problems_are_named(
    written: tuple, tmp_path: Path, change: dict, message: str
) -> None:
    root, _ = written
    info = yaml.safe_load((root / "bag" / "metadata.yaml").read_text())
    info["rosbag2_bagfile_information"].update(change)
    (tmp_path / "metadata.yaml").write_text(yaml.safe_dump(info))
    with pytest.raises(MissionError, match=message):
        load_mission(tmp_path, CONFIG)


def test_a_file_listed_twice_is_refused_not_read_twice(written: tuple, tmp_path: Path) -> None:
    import shutil

    root, _ = written
    shutil.copytree(root / "bag", tmp_path / "bag")
    path = tmp_path / "bag" / "metadata.yaml"
    info = yaml.safe_load(path.read_text())
    names = info["rosbag2_bagfile_information"]["relative_file_paths"]
    for twice in ([names[0], *names], [*names, f"./{names[-1]}"]):
        info["rosbag2_bagfile_information"]["relative_file_paths"] = twice
        path.write_text(yaml.safe_dump(info))
        with pytest.raises(MissionError, match=r"listed twice in metadata\.yaml"):
            load_mission(tmp_path / "bag", CONFIG)
