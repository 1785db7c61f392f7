"""Writing a mission as ROS 2 MCAP (contract section 1b), as ``ros2 bag record -s mcap`` does.

Profile ``ros2``, CDR messages, ``ros2msg`` schemas, chunked with message indexes, chunk indexes,
statistics and summary offsets (rosbag2's default MCAP layout); chunks zstd-compressed with
CRCs by default (rosbag2's ``zstd_fast`` preset) or uncompressed. Messages are written in time
order, images read one at a time from their sources, so memory stays at about one chunk.

What maps to what (and back, :mod:`pipetopo.mission.forms`):

- each image: CompressedImage (its PNG/JPEG bytes unchanged; raw Image sources stay Image),
  a CameraInfo and, where the pan was logged, a JointState, all stamped with the capture time;
- the IMU heading: Imu.orientation as a yaw quaternion (angular_velocity.z its derivative);
- the odometry: Odometry poses along a track whose segment lengths are the distance increments,
  turned by the IMU heading, so the track's length is the logged distance;
- ranges: three Range topics with one stamp per row; no return is +inf (REP 117);
- mission.yaml (camera, capture, name) and the visit names: MCAP metadata ``pipetopo``.

Stamps are ``round(t * 1e9)`` ns of the capture and log times; a mission is refused where a bag
could not hold it faithfully (no capture times, visits not separated by ``visit_gap_s``).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import yaml

from pipetopo.config import McapTopics
from pipetopo.errors import MissionError
from pipetopo.mission import ros_messages as rm
from pipetopo.mission.bag_source import RawBagImage
from pipetopo.mission.images import PNG_SIGNATURE
from pipetopo.mission.logs import heading_deg_at
from pipetopo.mission.model import Mission
from pipetopo.mission.ros_schemas import SCHEMAS
from pipetopo.mission.targets import CHUNK_BYTES

NS = 1_000_000_000
IDENTITY = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
FRAME_CAMERA, FRAME_BODY, FRAME_ODOM = "camera", "base_link", "odom"


@dataclass(frozen=True)
class WriteOptions:
    """``compression``: ``zstd`` or ``none``; ``chunk_bytes``: chunk size before compression;
    ``split_bytes``: start a new file past this size (rosbag2 ``--max-bag-size``), 0 = one file;
    ``embed``: store mission.yaml and the visit names as MCAP metadata."""

    compression: str = "zstd"
    chunk_bytes: int = CHUNK_BYTES
    split_bytes: int = 0
    embed: bool = True


def stamp_ns(t: float) -> int:
    """Nanoseconds of a time in seconds (exact for the clock's float, below about 10^6 s)."""
    return int(round(t * NS))


def check_faithful(mission: Mission, gap_s: float, topic: str = "the image topic") -> None:
    """Refuse a mission a bag cannot hold faithfully: visits are found again by the gap rule.

    A bag keeps images in time order on one ``topic``: a visit's images out of time order, two
    of its images more than ``gap_s`` apart, visits out of time order or not more than ``gap_s``
    apart would come back otherwise; each is named with the images' or visits' times (s).
    """
    untimed = [visit.name for visit in mission.visits if not visit.has_times]
    if untimed:
        raise MissionError(
            f"visit {untimed[0]} has no capture times (frames.csv t): a bag orders images "
            "by time, so this mission cannot be put in a bag",
            mission.root,
        )
    previous = None
    for visit in mission.visits:
        for a, b in itertools.pairwise(visit.frames):
            if b.t < a.t:
                raise MissionError(
                    f"visit {visit.name}: its images are not in time order: image {b.index} at "
                    f"t={b.t:.9g} s comes before image {a.index} at t={a.t:.9g} s; a bag's {topic} holds "
                    "images by time, so their order would change",
                    mission.root,
                )
            if b.t - a.t > gap_s:
                raise MissionError(
                    f"visit {visit.name}: images {a.index} (t={a.t:.9g} s) and {b.index} "
                    f"(t={b.t:.9g} s) lie {b.t - a.t:.3g} s apart, more than visit_gap_s "
                    f"({gap_s:g} s), so a bag would split it",
                    mission.root,
                )
        start, end = visit.frames[0].t, visit.frames[-1].t
        if previous is not None and start < previous[2]:
            raise MissionError(
                f"visits are not in time order: visit {visit.name} (t={start:.9g} to {end:.9g} s) "
                f"starts before visit {previous[0]} (t={previous[1]:.9g} to {previous[2]:.9g} s) "
                f"ends; a bag's {topic} holds images by time, so the visits would change",
                mission.root,
            )
        if previous is not None and start - previous[2] <= gap_s:
            raise MissionError(
                f"visit {visit.name} starts {start - previous[2]:.3g} s after visit {previous[0]} "
                f"ends (t={previous[2]:.9g} s to t={start:.9g} s), not more than visit_gap_s "
                f"({gap_s:g} s): a bag would merge them",
                mission.root,
            )
        previous = (visit.name, start, end)


def mission_yaml_data(mission: Mission) -> dict[str, Any]:
    """mission.yaml's content for ``mission``: camera as fx, fy, cx, cy (exact), capture, names."""
    camera = mission.camera
    data: dict[str, Any] = {"format": "pipetopo.mission/1", "name": mission.name, "robot": mission.robot}
    if mission.pipe_diameter_m is not None:
        data["pipe_diameter_m"] = float(mission.pipe_diameter_m)
    data["camera"] = {
        "width": camera.width,
        "height": camera.height,
        "fx": float(camera.fx),
        "fy": float(camera.fy),
        "cx": float(camera.cx),
        "cy": float(camera.cy),
        "distortion": [float(d) for d in camera.distortion],
        "occluded_bottom": float(camera.occluded_bottom),
    }
    data["capture"] = {
        "yaw_step_deg": float(mission.capture.yaw_step_deg),
        "axis_offset_m": float(mission.capture.axis_offset_m),
    }
    return data


def dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100, default_flow_style=None)


def _quaternion(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def _camera_info(mission: Mission, t_ns: int) -> dict[str, Any]:
    c = mission.camera
    return {
        "header": rm.header(t_ns, FRAME_CAMERA),
        "height": c.height,
        "width": c.width,
        "distortion_model": "plumb_bob" if len(c.distortion) <= 5 else "rational_polynomial",
        "d": [float(v) for v in c.distortion],
        "k": [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        "r": IDENTITY,
        "p": [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def _image(source: Any, t_ns: int) -> tuple[str, dict[str, Any]]:
    if isinstance(source, RawBagImage):
        m = source.message()
        return rm.IMAGE, {
            "header": rm.header(t_ns, FRAME_CAMERA),
            "height": int(m.height),
            "width": int(m.width),
            "encoding": str(m.encoding),
            "is_bigendian": int(m.is_bigendian),
            "step": int(m.step),
            "data": bytes(m.data),
        }
    data = source.read_bytes()
    kind = "png" if data.startswith(PNG_SIGNATURE) else "jpeg"
    return rm.COMPRESSED_IMAGE, {"header": rm.header(t_ns, FRAME_CAMERA), "format": kind, "data": data}


def _track(mission: Mission) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y (m) and yaw (rad) of a pose track whose segments are the odometry's distance steps."""
    odometry = mission.odometry
    assert odometry is not None
    yaw = np.zeros(odometry.t.size)
    if mission.imu is not None:
        yaw = np.array([math.radians(heading_deg_at(mission.imu, t) or 0.0) for t in odometry.t])
    steps = np.diff(odometry.distance_m)
    x = np.concatenate([[0.0], np.cumsum(steps * np.cos(yaw[1:]))])
    y = np.concatenate([[0.0], np.cumsum(steps * np.sin(yaw[1:]))])
    return x, y, yaw


def events(mission: Mission, topics: McapTopics) -> Iterator[tuple[int, str, str, dict[str, Any]]]:
    """``(stamp ns, topic, type, message)`` of the whole mission, in time order (messages built lazily)."""
    keyed: list[tuple[int, int, str, int, int]] = []
    for visit in mission.visits:
        for frame in visit.frames:
            assert frame.t is not None
            keyed.append((stamp_ns(frame.t), 0, "image", visit.index, frame.index))
    logs = (("imu", mission.imu, 1), ("odometry", mission.odometry, 2), ("range", mission.range, 3))
    for name, log, order in logs:
        if log is not None:
            keyed.extend((stamp_ns(t), order, name, i, 0) for i, t in enumerate(log.t.tolist()))
    keyed.sort()
    gyro = (
        np.gradient(mission.imu.yaw_rad, mission.imu.t)
        if mission.imu is not None and mission.imu.t.size > 1
        else None
    )
    track = _track(mission) if mission.odometry is not None else None
    for t_ns, _, kind, i, j in keyed:
        if kind == "image":
            yield from _image_messages(mission, mission.visits[i].frames[j], topics, t_ns)
        elif kind == "imu":
            z = float(gyro[i]) if gyro is not None else 0.0
            yield t_ns, topics.imu, rm.IMU, _imu_message(float(mission.imu.yaw_rad[i]), z, t_ns)
        elif kind == "odometry":
            x, y, yaw = (float(values[i]) for values in track)
            yield t_ns, topics.odometry, rm.ODOMETRY, _odometry_message(x, y, yaw, t_ns)
        else:
            rows = mission.range
            for topic, values in (
                (topics.range_front, rows.front_m),
                (topics.range_left, rows.left_m),
                (topics.range_right, rows.right_m),
            ):
                yield t_ns, topic, rm.RANGE, _range_message(topic, float(values[i]), t_ns)


def _image_messages(
    mission: Mission, frame: Any, topics: McapTopics, t_ns: int
) -> Iterator[tuple[int, str, str, dict[str, Any]]]:
    """A frame's image, the CameraInfo and, where the pan was logged, its JointState."""
    type_name, message = _image(frame.source, t_ns)
    topic = topics.image_compressed if type_name == rm.COMPRESSED_IMAGE else topics.image_raw
    yield t_ns, topic, type_name, message
    yield t_ns, topics.camera_info, rm.CAMERA_INFO, _camera_info(mission, t_ns)
    if frame.pan_logged:
        joint = {
            "header": rm.header(t_ns, FRAME_BODY),
            "name": ["camera_pan"],
            "position": [math.radians(frame.pan_deg)],
            "velocity": [],
            "effort": [],
        }
        yield t_ns, topics.pan, rm.JOINT_STATE, joint


def _imu_message(yaw_rad: float, gyro_z: float, t_ns: int) -> dict[str, Any]:
    """sensor_msgs/Imu: the yaw as orientation, its derivative (rad/s) as angular_velocity.z."""
    return {
        "header": rm.header(t_ns, FRAME_BODY),
        "orientation": _quaternion(yaw_rad),
        "orientation_covariance": [0.0] * 9,
        "angular_velocity": {"x": 0.0, "y": 0.0, "z": gyro_z},
        "angular_velocity_covariance": [0.0] * 9,
        "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 0.0},
        "linear_acceleration_covariance": [-1.0] + [0.0] * 8,
    }


def _odometry_message(x: float, y: float, yaw_rad: float, t_ns: int) -> dict[str, Any]:
    """nav_msgs/Odometry at (x, y) m in the odometry frame, heading ``yaw_rad``."""
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    return {
        "header": rm.header(t_ns, FRAME_ODOM),
        "child_frame_id": FRAME_BODY,
        "pose": {
            "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quaternion(yaw_rad)},
            "covariance": [0.0] * 36,
        },
        "twist": {"twist": {"linear": zero, "angular": dict(zero)}, "covariance": [0.0] * 36},
    }


def _range_message(topic: str, value: float, t_ns: int) -> dict[str, Any]:
    """sensor_msgs/Range in metres; no return (NaN) is +inf (REP 117)."""
    return {
        "header": rm.header(t_ns, f"range_{topic.rsplit('/', 1)[-1]}"),
        "radiation_type": 1,
        "field_of_view": 0.44,
        "min_range": 0.0,
        "max_range": 10.0,
        "range": value if math.isfinite(value) else math.inf,
    }


class _File:
    """One MCAP file being written with the mcap package's writer."""

    def __init__(self, stream: BinaryIO, options: WriteOptions, metadata: dict[str, str] | None):
        from mcap.writer import CompressionType, IndexType, Writer

        compression = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}[options.compression]
        self.stream = stream
        self.writer = Writer(
            stream,
            chunk_size=options.chunk_bytes,
            compression=compression,
            index_types=IndexType.ALL,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self.writer.start(profile="ros2", library="pipetopo")
        if metadata:
            self.writer.add_metadata("pipetopo", metadata)
        self.channels: dict[str, int] = {}
        self.schemas: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.first = self.last = None

    def add(self, t_ns: int, topic: str, type_name: str, data: bytes) -> None:
        if topic not in self.channels:
            if type_name not in self.schemas:
                self.schemas[type_name] = self.writer.register_schema(
                    name=type_name, encoding="ros2msg", data=SCHEMAS[type_name].encode("utf-8")
                )
            self.channels[topic] = self.writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=self.schemas[type_name],
                metadata={"offered_qos_profiles": "[]"},
            )
        sequence = self.counts.get(topic, 0)
        self.writer.add_message(
            channel_id=self.channels[topic], log_time=t_ns, publish_time=t_ns, sequence=sequence, data=data
        )
        self.counts[topic] = sequence + 1
        self.first = t_ns if self.first is None else self.first
        self.last = t_ns

    def finish(self) -> None:
        self.writer.finish()


@dataclass(frozen=True)
class WrittenFile:
    """One file written: its path, first and last stamp (ns) and messages per topic."""

    path: Path
    start_ns: int
    end_ns: int
    counts: dict[str, int]


def write_mcap(
    mission: Mission, paths: Iterator[Path], topics: McapTopics, options: WriteOptions
) -> tuple[list[WrittenFile], dict[str, str]]:
    """Write ``mission`` into MCAP files (a new one from ``paths`` each ``split_bytes``).

    Returns the files written and the type of every topic.
    """
    if options.compression not in ("zstd", "none"):
        raise MissionError(f"compression must be zstd or none, got '{options.compression}'")
    metadata = None
    if options.embed:
        metadata = {
            "mission.yaml": dump_yaml(mission_yaml_data(mission)),
            "visits": json.dumps([v.name for v in mission.visits]),
        }
    written: list[WrittenFile] = []
    types: dict[str, str] = {}
    current: _File | None = None
    path: Path | None = None
    handle = None
    try:
        for t_ns, topic, type_name, message in events(mission, topics):
            split = (
                current is not None
                and options.split_bytes > 0
                and type_name in (rm.COMPRESSED_IMAGE, rm.IMAGE)
                and current.stream.tell() > options.split_bytes
            )
            if current is None or split:
                if current is not None:
                    current.finish()
                    handle.close()
                    written.append(WrittenFile(path, current.first, current.last, dict(current.counts)))
                path = next(paths)
                handle = path.open("wb")
                current = _File(handle, options, metadata)
            types[topic] = type_name
            current.add(t_ns, topic, type_name, rm.encode(type_name, message))
        if current is None:
            raise MissionError("the mission has no images to write", mission.root)
        current.finish()
        handle.close()
        written.append(WrittenFile(path, current.first, current.last, dict(current.counts)))
    finally:
        if handle is not None and not handle.closed:
            handle.close()
    return written, types
