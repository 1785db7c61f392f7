"""CDR decoding and encoding of the ROS 2 messages a mission bag holds (contract section 1b).

Decoding follows the schema stored in the bag: ``ros2msg`` schemas through mcap-ros2-support's
dynamic decoder, ``ros2idl`` schemas through rosbags' type system (mcap-ros2-support cannot read
IDL; rosbags is imported only when such a schema is met). Encoding uses mcap-ros2-support with
the definitions of :mod:`pipetopo.mission.ros_schemas`, so writing needs no ROS installation.
Decoded messages are read through attribute access, which both libraries provide; arrays come
back as lists, bytes or numpy arrays, so callers pass them through ``np.asarray``/``bytes``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipetopo.errors import MissionError
from pipetopo.mission.mcap_records import Channel, Schema
from pipetopo.mission.ros_schemas import SCHEMAS

COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
RANGE = "sensor_msgs/msg/Range"

# The type each configured topic (pipetopo.config.McapTopics field) must carry.
ROLE_TYPES = {
    "image_compressed": COMPRESSED_IMAGE,
    "image_raw": IMAGE,
    "camera_info": CAMERA_INFO,
    "pan": JOINT_STATE,
    "imu": IMU,
    "odometry": ODOMETRY,
    "range_front": RANGE,
    "range_left": RANGE,
    "range_right": RANGE,
}
IDL_SEPARATOR = "=" * 80 + "\n"
NO_SCHEMA = "no schema"

Decode = Callable[[bytes], Any]


def full_type(name: str) -> str:
    """``pkg/msg/Type`` of a type name also written ``pkg/Type`` (ROS 1 style, some tools)."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def channel_type(channel: Channel, schemas: dict[int, Schema]) -> str:
    """The message type a channel carries (its schema's name), or :data:`NO_SCHEMA`."""
    schema = schemas.get(channel.schema_id)
    return full_type(schema.name) if schema is not None else NO_SCHEMA


def _idl_decoder(schema: Schema, topic: str, where: Path) -> Decode:
    try:
        from rosbags.typesys import Stores, get_types_from_idl, get_typestore
    except ImportError as err:
        raise MissionError(
            f"topic {topic}: its schema is ros2idl, which needs the rosbags package (pip install rosbags)",
            where,
        ) from err
    text = schema.data.decode("utf-8", errors="replace")
    # rosidl's .idl files start with #include lines, which rosbags' parser does not take; the
    # definitions they name follow in the same schema (each after an 'IDL:' separator).
    text = "\n".join("" if line.lstrip().startswith("#") else line for line in text.split("\n"))
    types: dict = {}
    try:
        if text.startswith(f"{IDL_SEPARATOR}IDL: "):
            for part in text.split(IDL_SEPARATOR)[1:]:
                _, idl = part.split("\n", 1)
                types.update(get_types_from_idl(idl))
        else:
            types.update(get_types_from_idl(text))
        store = get_typestore(Stores.EMPTY)
        store.register(types)
    except Exception as err:  # rosbags' parser raises its own errors for malformed IDL
        raise MissionError(
            f"topic {topic}: cannot read its ros2idl schema '{schema.name}': {err}", where
        ) from err
    name = full_type(schema.name)
    if name not in store.types:
        raise MissionError(f"topic {topic}: its ros2idl schema does not define '{name}'", where)
    return lambda data: store.deserialize_cdr(data, name)


def decoder(channel: Channel, schemas: dict[int, Schema], where: Path) -> Decode:
    """A function decoding one message of ``channel`` from its CDR bytes.

    Raises
    ------
    MissionError
        Naming the topic, when the channel has no schema, is not CDR, or its schema is in an
        encoding other than ``ros2msg`` / ``ros2idl`` or cannot be parsed.
    """
    topic = channel.topic
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise MissionError(
            f"topic {topic}: the channel has no schema, so its messages cannot be decoded", where
        )
    if channel.message_encoding != "cdr":
        raise MissionError(
            f"topic {topic}: message encoding '{channel.message_encoding}' is not cdr "
            "(a ROS 2 bag stores CDR)",
            where,
        )
    if schema.encoding == "ros2idl":
        return _idl_decoder(schema, topic, where)
    if schema.encoding != "ros2msg":
        raise MissionError(
            f"topic {topic}: schema encoding '{schema.encoding}' is not ros2msg or ros2idl", where
        )
    from mcap_ros2._dynamic import generate_dynamic

    try:
        decoders = generate_dynamic(schema.name, schema.data.decode("utf-8"))
    except Exception as err:  # the msg parser raises plain exceptions on bad text
        raise MissionError(
            f"topic {topic}: cannot read its ros2msg schema '{schema.name}': {err}", where
        ) from err
    found = decoders.get(schema.name) or decoders.get(full_type(schema.name))
    if found is None:
        raise MissionError(f"topic {topic}: its schema does not define '{schema.name}'", where)
    return found


def safe_decode(decode: Decode, data: bytes, topic: str, where: Path, index: int) -> Any:
    """Decode one message, turning a malformed payload into a :class:`MissionError`."""
    try:
        return decode(data)
    except Exception as err:  # both decoders raise IndexError/struct.error/ValueError on bad bytes
        raise MissionError(
            f"topic {topic}: message {index} cannot be decoded ({type(err).__name__}: {err})", where
        ) from err


def stamp_ns(message: Any) -> int:
    """``header.stamp`` in nanoseconds (0 when the message has no header or an unset stamp)."""
    header = getattr(message, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None:
        return 0
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# ---------------------------------------------------------------------------------------------
# Encoding
# ---------------------------------------------------------------------------------------------

_ENCODERS: dict[str, Callable[[Any], bytes]] = {}


def encode(type_name: str, message: dict[str, Any]) -> bytes:
    """CDR bytes of ``message`` (nested dicts; bytes for uint8[]) as ``type_name``."""
    encoder = _ENCODERS.get(type_name)
    if encoder is None:
        from mcap_ros2._dynamic import serialize_dynamic

        encoder = serialize_dynamic(type_name, SCHEMAS[type_name])[type_name]
        _ENCODERS[type_name] = encoder
    return encoder(message)


def header(t_ns: int, frame_id: str) -> dict[str, Any]:
    """A std_msgs/Header of a stamp in nanoseconds."""
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}, "frame_id": frame_id}
