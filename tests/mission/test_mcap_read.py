"""Reading bags pipetopo did not write: rosbags' writer, raw images, IDL schemas, bad topics.

The bags are made here with rosbags (the independent writer) or with the mcap package's writer
and CDR from mcap-ros2-support, from synthetic images and motions whose true values are known.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission import ros_messages as rm
from pipetopo.mission.images import decode_grey
from pipetopo.mission.ros_schemas import SCHEMAS

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

CONFIG = default_config().mission
EPOCH = 1_734_000_000  # a recording's clock: seconds since 1970
W, H = 48, 32


def pattern(seed: int) -> np.ndarray:
    """A (H, W, 3) uint8 colour image with structure in every channel."""
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)


def _stamp(store, t_ns: int):
    time = store.types["builtin_interfaces/msg/Time"]
    header = store.types["std_msgs/msg/Header"]
    return header(stamp=time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="cam")


def write_rosbags_bag(path: Path, encodings: list[str]) -> dict:
    """A rosbag2 (mcap) bag by rosbags: one visit of 4 raw images per encoding, CameraInfo, an IMU
    with orientation marked unknown (heading from angular_velocity.z = 0.1 rad/s), odometry along
    x at 0.5 m/s, and front/left/right ranges. Returns the truth."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    truth = {"grey": [], "times": []}
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        topics = {
            name: writer.add_connection(name, kind, typestore=store)
            for name, kind in (
                ("/camera/image_raw", rm.IMAGE),
                ("/camera/camera_info", rm.CAMERA_INFO),
                ("/imu", rm.IMU),
                ("/odom", rm.ODOMETRY),
                ("/range/front", rm.RANGE),
                ("/range/left", rm.RANGE),
                ("/range/right", rm.RANGE),
            )
        }

        def put(topic: str, message, t_ns: int) -> None:
            writer.write(topics[topic], t_ns, store.serialize_cdr(message, message.__msgtype__))

        start = EPOCH * 10**9
        for second in range(0, 10 * len(encodings) + 1):
            t_ns = start + second * 10**9
            q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
            v = t["geometry_msgs/msg/Vector3"]
            cov = np.zeros(9)
            put(
                "/imu",
                t["sensor_msgs/msg/Imu"](
                    header=_stamp(store, t_ns),
                    orientation=q,
                    orientation_covariance=np.r_[-1.0, np.zeros(8)],
                    angular_velocity=v(x=0.0, y=0.0, z=0.1),
                    angular_velocity_covariance=cov,
                    linear_acceleration=v(x=0.0, y=0.0, z=0.0),
                    linear_acceleration_covariance=cov,
                ),
                t_ns,
            )
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=0.5 * second, y=0.0, z=0.0), orientation=q
            )
            twist = t["geometry_msgs/msg/Twist"](
                linear=v(x=0.0, y=0.0, z=0.0), angular=v(x=0.0, y=0.0, z=0.0)
            )
            put(
                "/odom",
                t["nav_msgs/msg/Odometry"](
                    header=_stamp(store, t_ns),
                    child_frame_id="base",
                    pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                    twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
                ),
                t_ns,
            )
            for k, name in enumerate(("/range/front", "/range/left", "/range/right")):
                value = math.inf if (name == "/range/left" and second % 2) else 1.0 + k + 0.01 * second
                put(
                    name,
                    t["sensor_msgs/msg/Range"](
                        header=_stamp(store, t_ns),
                        radiation_type=1,
                        field_of_view=0.4,
                        min_range=0.0,
                        max_range=5.0,
                        range=value,
                    ),
                    t_ns,
                )
        for visit, encoding in enumerate(encodings):
            for i in range(4):
                t_ns = start + (10 * visit + 2) * 10**9 + i * 400_000_000
                colour = pattern(10 * visit + i)  # RGB order
                if encoding == "mono8":
                    pixels, grey = colour[:, :, 0], colour[:, :, 0]
                elif encoding == "mono16":
                    grey = colour[:, :, 0]
                    pixels = (grey.astype(">u2") << 8 | colour[:, :, 1]).astype(">u2")
                elif encoding == "rgb8":
                    pixels, grey = colour, cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)
                else:  # bgr8
                    pixels, grey = colour[:, :, ::-1], cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)
                raw = np.ascontiguousarray(pixels).view(np.uint8).reshape(H, -1)
                pad = 5 if visit % 2 == 0 else 0  # row padding: step wider than a row
                rows = np.zeros((H, raw.shape[1] + pad), dtype=np.uint8)
                rows[:, : raw.shape[1]] = raw
                put(
                    "/camera/image_raw",
                    t["sensor_msgs/msg/Image"](
                        header=_stamp(store, t_ns),
                        height=H,
                        width=W,
                        encoding=encoding,
                        is_bigendian=1 if encoding == "mono16" else 0,
                        step=rows.shape[1],
                        data=rows.ravel(),
                    ),
                    t_ns,
                )
                roi = t["sensor_msgs/msg/RegionOfInterest"](
                    x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                )
                put(
                    "/camera/camera_info",
                    t["sensor_msgs/msg/CameraInfo"](
                        header=_stamp(store, t_ns),
                        height=H,
                        width=W,
                        distortion_model="plumb_bob",
                        d=np.array([0.01, 0.0, 0.0, 0.0, 0.0]),
                        k=np.array([40.0, 0, 23.5, 0, 41.0, 15.5, 0, 0, 1]),
                        r=np.eye(3).ravel(),
                        p=np.zeros(12),
                        binning_x=0,
                        binning_y=0,
                        roi=roi,
                    ),
                    t_ns,
                )
                truth["grey"].append(grey)
                truth["times"].append(t_ns)
    return truth


def test_a_bag_written_by_rosbags_is_read(tmp_path: Path) -> None:
    encodings = ["mono8", "bgr8", "rgb8", "mono16"]
    truth = write_rosbags_bag(tmp_path / "bag", encodings)
    mission = load_mission(tmp_path / "bag", CONFIG)
    assert mission.form == "rosbag2"
    assert [len(v.frames) for v in mission.visits] == [4] * len(encodings)
    assert (mission.camera.fx, mission.camera.fy, mission.camera.cx, mission.camera.cy) == (
        40.0,
        41.0,
        23.5,
        15.5,
    )
    assert mission.camera.distortion == (0.01, 0.0, 0.0, 0.0, 0.0)
    frames = [f for v in mission.visits for f in v.frames]
    for frame, grey, t_ns in zip(frames, truth["grey"], truth["times"], strict=True):
        assert frame.t == t_ns / 10**9
        np.testing.assert_array_equal(decode_grey(frame.source, "uint8", (W, H)), grey)
        assert frame.load("float32").dtype == np.float32
    assert any("estimated from the images" in w for w in mission.warnings)
    assert [f.pan_deg for f in mission.visits[0].frames] == [0.0, 90.0, 180.0, 270.0]
    # Heading from angular_velocity.z (orientation unknown): 0.1 rad/s.
    assert mission.imu.source == "gyro_z"
    np.testing.assert_allclose(mission.imu.yaw_rad, 0.1 * (mission.imu.t - mission.imu.t[0]), atol=1e-9)
    np.testing.assert_allclose(
        mission.odometry.distance_m, 0.5 * (mission.odometry.t - mission.odometry.t[0]), atol=1e-9
    )
    assert np.isnan(mission.range.left_m[1]) and mission.range.left_m[2] == pytest.approx(2.02, abs=1e-6)
    np.testing.assert_allclose(mission.range.right_m[:3], [3.0, 3.01, 3.02], atol=1e-6)
    uses = {t.topic: t.use for t in mission.topics}
    assert uses["/camera/image_raw"] == "image_raw" and uses["/imu"] == "imu"


def _mcap(
    path: Path,
    items: list[tuple[str, str, dict, int]],
    schemas: dict[str, tuple[str, str, bytes]] | None = None,
) -> Path:
    """An MCAP file by the mcap package's writer: (topic, type, message, t_ns) items; ``schemas``
    overrides a topic's schema (name, encoding, data), encoding '' meaning no schema."""
    from mcap.writer import Writer as McapWriter

    schemas = schemas or {}
    with path.open("wb") as handle:
        writer = McapWriter(handle)
        writer.start(profile="ros2", library="test")
        channels: dict[str, int] = {}
        for topic, type_name, message, t_ns in items:
            if topic not in channels:
                name, encoding, data = schemas.get(topic, (type_name, "ros2msg", SCHEMAS[type_name].encode()))
                schema = writer.register_schema(name, encoding, data) if encoding else 0
                channels[topic] = writer.register_channel(topic, "cdr", schema)
            writer.add_message(channels[topic], t_ns, rm.encode(type_name, message), t_ns)
        writer.finish()
    return path


def _images(topic: str, count: int = 8, fmt: str = "png", stamp: bool = True) -> list:
    items = []
    for i in range(count):
        t_ns = (100 + i // 4 * 10) * 10**9 + (i % 4) * 10**8
        _, data = cv2.imencode(".png" if fmt == "png" else ".jpg", pattern(i)[:, :, 0])
        header = rm.header(t_ns if stamp else 0, "cam")
        items.append(
            (
                topic,
                rm.COMPRESSED_IMAGE,
                {"header": header, "format": fmt, "data": data.tobytes()},
                t_ns + (0 if stamp else 5),
            )
        )
    return items


YAML = "camera: {width: 48, height: 32, hfov_deg: 90}\ncapture: {yaw_step_deg: 90}\n"


def test_image_transport_format_renamed_topic_and_log_time(tmp_path: Path) -> None:
    folder = tmp_path / "m"
    folder.mkdir()
    _mcap(folder / "mission.mcap", _images("/cam/compressed", fmt="bgr8; jpeg compressed bgr8", stamp=False))
    (folder / "mission.yaml").write_text(YAML)
    mission = load_mission(folder, CONFIG)
    assert mission.form == "mcap-folder" and [len(v.frames) for v in mission.visits] == [4, 4]
    assert any("using /cam/compressed, the only" in w for w in mission.warnings)
    assert mission.visits[1].frames[0].t == (110 * 10**9 + 5) / 10**9  # no stamp: the log time
    assert mission.visits[0].frames[2].pan_deg == 180.0 and not mission.visits[0].frames[2].pan_logged


def test_two_candidate_topics_are_an_error_listing_them(tmp_path: Path) -> None:
    _mcap(tmp_path / "mission.mcap", _images("/a/compressed") + _images("/b/compressed"))
    (tmp_path / "mission.yaml").write_text(YAML)
    with pytest.raises(MissionError, match=r"/a/compressed, /b/compressed.*topics found: /a/compressed \("):
        load_mission(tmp_path, CONFIG)
    chosen = dataclasses.replace(
        CONFIG, topics=dataclasses.replace(CONFIG.topics, image_compressed="/b/compressed")
    )
    mission = load_mission(tmp_path, chosen)
    assert mission.topics[[t.topic for t in mission.topics].index("/b/compressed")].use == "image_compressed"


IDL = "\n".join(
    [
        "=" * 80,
        "IDL: sensor_msgs/msg/CompressedImage",
        '#include "std_msgs/msg/Header.idl"',
        "module sensor_msgs { module msg { struct CompressedImage {",
        "  std_msgs::msg::Header header; string format; sequence<uint8> data; }; }; };",
        "=" * 80,
        "IDL: std_msgs/msg/Header",
        '#include "builtin_interfaces/msg/Time.idl"',
        "module std_msgs { module msg { struct Header {",
        "  builtin_interfaces::msg::Time stamp; string frame_id; }; }; };",
        "=" * 80,
        "IDL: builtin_interfaces/msg/Time",
        "module builtin_interfaces { module msg { struct Time { int32 sec; uint32 nanosec; }; }; };",
        "",
    ]
)


def test_a_ros2idl_schema_is_read_with_rosbags(tmp_path: Path) -> None:
    topic = CONFIG.topics.image_compressed
    _mcap(tmp_path / "idl.mcap", _images(topic), {topic: (rm.COMPRESSED_IMAGE, "ros2idl", IDL.encode())})
    (tmp_path / "mission.yaml").write_text(YAML)
    mission = load_mission(tmp_path, CONFIG)
    assert mission.form == "mcap-folder"
    np.testing.assert_array_equal(
        decode_grey(mission.visits[1].frames[3].source, "uint8"), pattern(7)[:, :, 0]
    )


@pytest.mark.parametrize(
    ("schema", "message"),
    [
        (
            (rm.COMPRESSED_IMAGE, "jsonschema", b"{}"),
            "schema encoding 'jsonschema' is not ros2msg or ros2idl",
        ),
        ((rm.COMPRESSED_IMAGE, "", b""), "has no schema"),
        ((rm.COMPRESSED_IMAGE, "ros2msg", b"this is not a message definition"), "cannot"),
    ],
)
def test_unreadable_schemas_name_the_topic(tmp_path: Path, schema: tuple, message: str) -> None:
    topic = CONFIG.topics.image_compressed
    path = _mcap(tmp_path / "bad.mcap", _images(topic), {topic: schema})
    with pytest.raises(MissionError, match=message) as info:
        load_mission(path, CONFIG)
    assert topic in str(info.value)


def test_an_unknown_raw_encoding_names_the_topic(tmp_path: Path) -> None:
    topic = CONFIG.topics.image_raw
    message = {
        "header": rm.header(10**9, "cam"),
        "height": H,
        "width": W,
        "encoding": "yuv422",
        "is_bigendian": 0,
        "step": 2 * W,
        "data": bytes(2 * W * H),
    }
    path = _mcap(tmp_path / "yuv.mcap", [(topic, rm.IMAGE, message, 10**9)])
    with pytest.raises(MissionError, match="image encoding 'yuv422' is not one of mono8") as info:
        load_mission(path, CONFIG)
    assert topic in str(info.value)


def test_a_bag_without_camera_says_so(tmp_path: Path) -> None:
    path = _mcap(tmp_path / "nocam.mcap", _images(CONFIG.topics.image_compressed))
    with pytest.raises(MissionError, match=r"no camera: mission.yaml gives none.*topics found"):
        load_mission(path, CONFIG)


def test_the_fast_field_reader_agrees_with_the_schema_decoders(tmp_path: Path) -> None:
    from pipetopo.mission import fast_cdr
    from pipetopo.mission.mcap_records import Channel, McapFile, Message, Schema
    from pipetopo.mission.mcap_scan import ScanState, scan

    write_rosbags_bag(tmp_path / "bag", ["mono16"])
    items = _images(CONFIG.topics.image_compressed, count=2, fmt="bgr8; png compressed bgr8")
    joint = {
        "header": rm.header(5, "j"),
        "name": ["a", "bc"],
        "position": [1.25, 2.0],
        "velocity": [],
        "effort": [],
    }
    items += [("/pan", rm.JOINT_STATE, joint, 5), ("/pan", rm.JOINT_STATE, {**joint, "position": []}, 6)]
    _mcap(tmp_path / "more.mcap", items)
    checked: dict[str, int] = {}
    for path in [*sorted((tmp_path / "bag").glob("*.mcap")), tmp_path / "more.mcap"]:
        file, schemas, channels = McapFile(path), {}, {}
        for event in scan(file, ScanState()):
            if isinstance(event, Schema):
                schemas[event.id] = event
            elif isinstance(event, Channel):
                channels[event.id] = event
            elif isinstance(event, Message):
                channel = channels[event.channel_id]
                name = rm.channel_type(channel, schemas)
                if name not in fast_cdr.FAST:
                    continue
                assert fast_cdr.standard_layout(schemas[channel.schema_id])
                data = file.message_data(event.place)
                slow = fast_cdr.generic(name, rm.decoder(channel, schemas, path)(data))
                fast = fast_cdr.FAST[name](data)
                assert tuple(bytes(v) if isinstance(v, (bytes, memoryview)) else v for v in fast) == slow
                checked[name] = checked.get(name, 0) + 1
    assert set(checked) == set(fast_cdr.FAST)
    commented = Schema(
        1,
        rm.RANGE,
        "ros2msg",
        (
            b"# Single range reading\nuint8 ULTRASOUND=0\nstd_msgs/msg/Header header  # stamp\n"
            b"uint8 radiation_type\n"
            b"float32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range\n"
        ),
    )
    assert fast_cdr.standard_layout(commented)
    extra = Schema(1, rm.RANGE, "ros2msg", commented.data + b"float32 variance\n")
    assert not fast_cdr.standard_layout(extra)


def test_impossible_poses_and_headings_are_dropped_as_the_csv_reader_drops_them(tmp_path: Path) -> None:
    q = {"x": 0.0, "y": 0.0}
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    items = _images(CONFIG.topics.image_compressed)
    for i in range(200):  # 10 Hz from 99 s: 0.2 m/s along x, one pose 50 m away at i = 80
        t_ns = 99 * 10**9 + i * 10**8
        x = 50.0 if i == 80 else 0.02 * i
        yaw = 0.001 * i + (2.5 if i == 120 else 0.0)  # one heading 2.5 rad off at i = 120
        pose = {"position": {"x": x, "y": 0.0, "z": 0.0}, "orientation": {**q, "z": 0.0, "w": 1.0}}
        items.append(
            (
                CONFIG.topics.odometry,
                rm.ODOMETRY,
                {
                    "header": rm.header(t_ns, "odom"),
                    "child_frame_id": "base",
                    "pose": {"pose": pose, "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": zero, "angular": zero}, "covariance": [0.0] * 36},
                },
                t_ns,
            )
        )
        items.append(
            (
                CONFIG.topics.imu,
                rm.IMU,
                {
                    "header": rm.header(t_ns, "imu"),
                    "orientation": {**q, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
                    "orientation_covariance": [0.0] * 9,
                    "angular_velocity": zero,
                    "angular_velocity_covariance": [0.0] * 9,
                    "linear_acceleration": zero,
                    "linear_acceleration_covariance": [0.0] * 9,
                },
                t_ns,
            )
        )
    items.sort(key=lambda item: item[3])
    _mcap(tmp_path / "mission.mcap", items)
    (tmp_path / "mission.yaml").write_text(YAML)
    mission = load_mission(tmp_path, CONFIG)
    assert mission.odometry.t.size == 199 and mission.imu.t.size == 199
    assert mission.odometry.distance_m[-1] == pytest.approx(0.02 * 199, abs=1e-9)
    np.testing.assert_allclose(mission.imu.yaw_rad, 0.001 * np.delete(np.arange(200), 120), atol=1e-12)
    assert sum("1 impossible sample(s) dropped" in w for w in mission.warnings) == 2


def _raw_images(topic: str, count: int = 8) -> list:
    """``count`` mono8 Images in bursts of 4, 10 s apart, pixels ``pattern(i)[:, :, 0]``."""
    items = []
    for i in range(count):
        t_ns = (100 + i // 4 * 10) * 10**9 + (i % 4) * 10**8
        message = {
            "header": rm.header(t_ns, "cam"),
            "height": H,
            "width": W,
            "encoding": "mono8",
            "is_bigendian": 0,
            "step": W,
            "data": pattern(i)[:, :, 0].tobytes(),
        }
        items.append((topic, rm.IMAGE, message, t_ns))
    return items


def test_an_empty_compressed_channel_gives_way_to_raw_images(tmp_path: Path) -> None:
    # ros2 bag record registers a channel for every topic it subscribed to, published or not.
    from mcap.writer import Writer as McapWriter

    path = tmp_path / "mission.mcap"
    with path.open("wb") as handle:
        writer = McapWriter(handle)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(rm.COMPRESSED_IMAGE, "ros2msg", SCHEMAS[rm.COMPRESSED_IMAGE].encode())
        writer.register_channel(CONFIG.topics.image_compressed, "cdr", schema)
        raw_schema = writer.register_schema(rm.IMAGE, "ros2msg", SCHEMAS[rm.IMAGE].encode())
        raw = writer.register_channel(CONFIG.topics.image_raw, "cdr", raw_schema)
        for _, type_name, message, t_ns in _raw_images(CONFIG.topics.image_raw):
            writer.add_message(raw, t_ns, rm.encode(type_name, message), t_ns)
        writer.finish()
    (tmp_path / "mission.yaml").write_text(YAML)
    mission = load_mission(tmp_path, CONFIG)
    assert [len(v.frames) for v in mission.visits] == [4, 4]
    grey = decode_grey(mission.visits[1].frames[2].source, "uint8")
    np.testing.assert_array_equal(grey, pattern(6)[:, :, 0])
    uses = {t.topic: t.use for t in mission.topics}
    assert uses == {CONFIG.topics.image_compressed: "", CONFIG.topics.image_raw: "image_raw"}


def test_big_endian_cdr_is_read_as_the_schema_decoder_reads_it(tmp_path: Path) -> None:
    # CDR_BE (encapsulation 0x0000) is valid CDR; the struct fast path reads only CDR_LE.
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        image = writer.add_connection(CONFIG.topics.image_compressed, rm.COMPRESSED_IMAGE, typestore=store)
        imu = writer.add_connection(CONFIG.topics.imu, rm.IMU, typestore=store)
        v = t["geometry_msgs/msg/Vector3"]
        for k in range(40):
            t_ns = 99 * 10**9 + k * 10**8
            message = t[rm.IMU](
                header=_stamp(store, t_ns),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.r_[-1.0, np.zeros(8)],
                angular_velocity=v(x=0.0, y=0.0, z=0.2),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=v(x=0.0, y=0.0, z=0.0),
                linear_acceleration_covariance=np.zeros(9),
            )
            writer.write(imu, t_ns, bytes(store.serialize_cdr(message, rm.IMU, little_endian=False)))
        for _, _, fields, t_ns in _images(CONFIG.topics.image_compressed):
            message = t[rm.COMPRESSED_IMAGE](
                header=_stamp(store, t_ns), format="png", data=np.frombuffer(fields["data"], np.uint8)
            )
            data = store.serialize_cdr(message, rm.COMPRESSED_IMAGE, little_endian=False)
            writer.write(image, t_ns, bytes(data))
    (tmp_path / "bag" / "mission.yaml").write_text(YAML)
    mission = load_mission(tmp_path / "bag", CONFIG)
    assert [len(v.frames) for v in mission.visits] == [4, 4]
    grey = decode_grey(mission.visits[1].frames[1].source, "uint8")
    np.testing.assert_array_equal(grey, pattern(5)[:, :, 0])
    assert mission.imu.source == "gyro_z" and mission.imu.t.size == 40
    np.testing.assert_allclose(mission.imu.yaw_rad, 0.2 * (mission.imu.t - mission.imu.t[0]), atol=1e-9)


@pytest.mark.parametrize(
    ("stored", "names"),
    [
        ('["a", "b"]', ["a", "b"]),
        ('["a", "b"', ["0000", "0001"]),  # malformed
        ("[" * 100_000 + "]" * 100_000, ["0000", "0001"]),  # past json's recursion limit
        ('["a", "a"]', ["0000", "0001"]),
    ],
)
def test_the_visit_names_metadata_is_used_only_when_it_fits(stored: str, names: list[str]) -> None:
    from types import SimpleNamespace

    from pipetopo.mission.mcap_read import visit_names

    index = SimpleNamespace(metadata={"visits": stored}, damage_in_data=False)
    assert visit_names(index, 2) == names  # type: ignore[arg-type]


def test_visit_names_made_up_sort_as_text_past_9999_visits() -> None:
    # Before: 0000 ... 9999, 10000: "10000" sorts between "1000" and "1001" as text, and maps
    # are read back (GraphML) with their visits in name order (REVFIX 3).
    from types import SimpleNamespace

    from pipetopo.mission.mcap_read import visit_names

    index = SimpleNamespace(metadata={}, damage_in_data=False)
    names = visit_names(index, 10_001)  # type: ignore[arg-type]
    assert names == sorted(names) and names[0] == "00000" and names[-1] == "10000"
    assert visit_names(index, 10_000)[-1] == "9999"  # type: ignore[arg-type]
