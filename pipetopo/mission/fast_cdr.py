"""Reading the few fields a mission needs straight from CDR bytes, for the standard message types.

The generic decoders build a Python object per field (an Odometry with its two 36-value
covariances costs ~35 µs); a bag of hours holds millions of IMU and odometry messages. Where a
channel's ros2msg schema declares exactly the standard fields of its type (comments, constants
and spacing aside: :func:`standard_layout`), the fields are read here with ``struct`` at their
CDR offsets instead (tests/mission/test_mcap_read.py checks both paths agree on every message).

Each reader returns what :mod:`pipetopo.mission.mcap_read` keeps of a message:

- CompressedImage: (stamp_ns, format, data)     - Image: (stamp_ns, width, height, encoding)
- Imu: (stamp_ns, qw, qx, qy, qz, orientation_covariance[0], angular_velocity.z)
- Odometry: (stamp_ns, x, y, z)                 - Range: (stamp_ns, range)
- JointState: (stamp_ns, position[0] or None)
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from pipetopo.mission import ros_messages as rm
from pipetopo.mission.mcap_records import Schema
from pipetopo.mission.ros_schemas import SCHEMAS

_F64 = struct.Struct("<d")
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_Q4 = struct.Struct("<4d")
_V3 = struct.Struct("<3d")
NS = 1_000_000_000


def plain_le(data: bytes | memoryview) -> bool:
    """Whether ``data`` is plain little-endian CDR (encapsulation 0x0001), the only one read here;
    big-endian or parameter-list CDR goes to the schema's decoder."""
    return len(data) >= 4 and data[0] == 0 and data[1] == 1


class _Cursor:
    """Little-endian CDR: alignment counted from the end of the 4-byte encapsulation header."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes):
        if not plain_le(data):
            raise ValueError("not little-endian CDR")
        self.data, self.pos = data, 4

    def align(self, size: int) -> None:
        self.pos += -(self.pos - 4) % size

    def u32(self) -> int:
        self.align(4)
        value = _U32.unpack_from(self.data, self.pos)[0]
        self.pos += 4
        return value

    def string(self) -> str:
        size = self.u32()
        if self.pos + size > len(self.data):
            raise ValueError("string beyond the message")
        text = self.data[self.pos : self.pos + max(size - 1, 0)].decode("utf-8", "replace")
        self.pos += size
        return text

    def stamp(self) -> int:
        sec, nanosec = _I32U32.unpack_from(self.data, self.pos)
        self.pos += 8
        self.string()  # frame_id
        return sec * NS + nanosec

    def f64s(self, layout: struct.Struct) -> tuple[float, ...]:
        self.align(8)
        values = layout.unpack_from(self.data, self.pos)
        self.pos += layout.size
        return values

    def skip(self, size: int, align: int) -> None:
        self.align(align)
        self.pos += size


def _compressed(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp, fmt = c.stamp(), c.string()
    size = c.u32()
    if c.pos + size > len(data):
        raise ValueError("image data beyond the message")
    return stamp, fmt, data[c.pos : c.pos + size]


def _image(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp = c.stamp()
    height, width = c.u32(), c.u32()
    return stamp, width, height, c.string()


def _imu(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp = c.stamp()
    x, y, z, w = c.f64s(_Q4)
    covariance = c.f64s(_F64)[0]
    c.skip(64, 8)
    return stamp, w, x, y, z, covariance, c.f64s(_V3)[2]


def _odometry(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp = c.stamp()
    c.string()  # child_frame_id
    return (stamp, *c.f64s(_V3))


def _range(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp = c.stamp()
    c.pos += 1  # radiation_type
    c.skip(12, 4)  # field_of_view, min_range, max_range
    c.align(4)
    return stamp, _F32.unpack_from(data, c.pos)[0]


def _joint_state(data: bytes) -> tuple:
    c = _Cursor(data)
    stamp = c.stamp()
    for _ in range(c.u32()):
        c.string()
    count = c.u32()
    return stamp, (c.f64s(_F64)[0] if count else None)


FAST: dict[str, Callable[[bytes], tuple]] = {
    rm.COMPRESSED_IMAGE: _compressed,
    rm.IMAGE: _image,
    rm.IMU: _imu,
    rm.ODOMETRY: _odometry,
    rm.RANGE: _range,
    rm.JOINT_STATE: _joint_state,
}


def _fields(text: str) -> list[tuple[str, str]]:
    """(type, name) of the top-level fields of a ros2msg text: comments, constants, blanks out."""
    top = text.split("\n" + "=" * 80)[0].split("\n=====")[0]
    found = []
    for line in top.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[-1] or len(line.split()) < 2 or "=" in line:
            continue
        kind, name = line.split()[:2]
        kind = kind.replace("/msg/", "/")
        if kind == "Header":
            kind = "std_msgs/Header"
        found.append((kind, name))
    return found


_STANDARD = {name: _fields(text) for name, text in SCHEMAS.items()}


def standard_layout(schema: Schema) -> bool:
    """Whether a ros2msg schema declares exactly the standard fields of its type, in order."""
    name = rm.full_type(schema.name)
    if schema.encoding != "ros2msg" or name not in FAST:
        return False
    try:
        return _fields(schema.data.decode("utf-8")) == _STANDARD[name]
    except UnicodeDecodeError:
        return False


def generic(type_name: str, message: Any) -> tuple:
    """The same tuple as the fast reader, from a message a generic decoder built."""
    stamp = rm.stamp_ns(message)
    if type_name == rm.COMPRESSED_IMAGE:
        return stamp, str(message.format), bytes(message.data)
    if type_name == rm.IMAGE:
        return stamp, int(message.width), int(message.height), str(message.encoding)
    if type_name == rm.IMU:
        o = message.orientation
        return (
            stamp,
            float(o.w),
            float(o.x),
            float(o.y),
            float(o.z),
            float(next(iter(message.orientation_covariance))),
            float(message.angular_velocity.z),
        )
    if type_name == rm.ODOMETRY:
        p = message.pose.pose.position
        return stamp, float(p.x), float(p.y), float(p.z)
    if type_name == rm.RANGE:
        return stamp, float(message.range)
    if type_name == rm.JOINT_STATE:
        position = list(message.position)
        return stamp, (float(position[0]) if position else None)
    raise KeyError(type_name)
