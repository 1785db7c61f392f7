"""Reading a mission from MCAP files (contract section 1b): one streamed pass, images left in place.

The pass (:func:`index_bag`) decodes every message of the mission's types, keeps the logs as
arrays and, of every image, only where it lies and its size (each image's header and end are
checked, as the folder reader checks its files). :func:`build_mission` then picks the topics
(``mission.topics``), groups images into visits by the gap rule and builds the model; images
are read again, by seeking, only when a stage decodes them.
"""

from __future__ import annotations

import io
import json
import math
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipetopo.config import MissionConfig, parse_yaml
from pipetopo.errors import MissionError
from pipetopo.mission import fast_cdr, ros_messages
from pipetopo.mission.bag_source import BagImage, RawBagImage, check_encoding, image_kind
from pipetopo.mission.images import probe_image
from pipetopo.mission.mcap_records import (
    MAGIC,
    Channel,
    DamagedMcapError,
    McapFile,
    Message,
    Schema,
)
from pipetopo.mission.mcap_scan import ScanState, first_nonzero, scan
from pipetopo.mission.mission_yaml import TEXT_KEYS
from pipetopo.mission.model import Camera, Mission
from pipetopo.mission.ros_messages import ROLE_TYPES

METADATA_NAME = "pipetopo"  # the MCAP metadata record pipetopo's writer adds (mission.yaml, visit names)
NS = 1_000_000_000
MISSION_TYPES = frozenset(ROLE_TYPES.values())


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: its type, message count, mean rate (Hz, log time) and use (a
    ``mission.topics`` key, or '')."""

    topic: str
    type: str
    messages: int
    rate_hz: float
    use: str = ""


@dataclass(frozen=True)
class BagMission(Mission):
    """A mission read from MCAP: the model plus the form, the files and the topics found."""

    form: str = "mcap"
    files: tuple[str, ...] = ()
    topics: tuple[TopicInfo, ...] = ()


class _Memory:
    """An in-memory image, for checking a message's image with the folder reader's probe."""

    def __init__(self, data: bytes, name: str):
        self.data, self.name = data, name

    def read_bytes(self) -> bytes:
        return self.data

    def open_stream(self) -> io.BytesIO:
        return io.BytesIO(self.data)

    def read_ends(self, head: int, tail: int) -> tuple[bytes, bytes]:
        return self.data[:head], self.data[-tail:]


@dataclass
class _Topic:
    name: str
    type: str
    messages: int = 0
    first_ns: int = 0
    last_ns: int = 0
    problem: MissionError | None = None
    images: list[tuple[int, BagImage, tuple[int, int]]] = field(default_factory=list)
    columns: list[array] = field(default_factory=list)  # log samples: t (s), then the kept fields
    camera_info: Any = None


@dataclass
class BagIndex:
    """What one pass over a mission's MCAP files found."""

    files: list[Path]
    topics: dict[str, _Topic] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    attachments: int = 0
    damage: DamagedMcapError | None = None
    damage_in_data: bool = False
    # Why the damage is not a recording that stopped (intact data follows it), or '' for a cut.
    damage_inside: str = ""

    def listing(self) -> str:
        """``/topic (type, n messages), ...`` for messages."""
        if not self.topics:
            extra = (
                f" ({self.attachments} attachment{'s' * (self.attachments != 1)})" if self.attachments else ""
            )
            return "none" + extra
        return ", ".join(
            f"{t.name} ({t.type}, {t.messages} message{'s' * (t.messages != 1)})"
            for t in sorted(self.topics.values(), key=lambda t: t.name)
        )


def _time_ns(message: Any, log_time: int) -> int:
    stamp = ros_messages.stamp_ns(message)
    return stamp if stamp > 0 else log_time


def _collect(
    topic: _Topic,
    fields: tuple,
    log_time: int,
    file: McapFile,
    channel: Channel,
    schema: Schema,
    record: Message,
) -> None:
    """Keep what the mission needs of one message (``fields``: :mod:`pipetopo.mission.fast_cdr`'s tuple).

    Log samples go into float64 arrays (8 bytes a value), images keep only where they lie.
    """
    number = topic.messages - 1
    t_ns = fields[0] if fields[0] > 0 else log_time
    kind = topic.type
    if kind == ros_messages.COMPRESSED_IMAGE:
        source = BagImage(file, channel, schema, record.place, number)
        data = bytes(fields[2])
        image_kind(data, fields[1], topic.name, source.name)
        topic.images.append((t_ns, source, probe_image(_Memory(data, source.name))))
    elif kind == ros_messages.IMAGE:
        source = RawBagImage(file, channel, schema, record.place, number)
        check_encoding(fields[3], topic.name, source.name)
        topic.images.append((t_ns, source, (fields[1], fields[2])))
    elif not (kind == ros_messages.JOINT_STATE and fields[1] is None):
        if not topic.columns:
            topic.columns = [array("d") for _ in fields]
        topic.columns[0].append(t_ns / NS)
        for column, value in zip(topic.columns[1:], fields[1:], strict=True):
            column.append(value)


def _reader(channel: Channel, schemas: dict[int, Schema], path: Path) -> Callable[[bytes], tuple]:
    """Bytes -> the fields kept: struct at CDR offsets for a standard layout, else the schema's decoder."""
    schema = schemas.get(channel.schema_id)
    type_name = ros_messages.channel_type(channel, schemas)
    if schema is not None and channel.message_encoding == "cdr" and fast_cdr.standard_layout(schema):
        fast = fast_cdr.FAST[type_name]
        slow: list[Callable[[bytes], Any]] = []

        def read(data: bytes) -> tuple:
            if fast_cdr.plain_le(data):
                return fast(data)
            if not slow:  # big-endian CDR, valid if rare: the schema's decoder, built once
                slow.append(ros_messages.decoder(channel, schemas, path))
            return fast_cdr.generic(type_name, slow[0](data))

        return read
    decode = ros_messages.decoder(channel, schemas, path)
    return lambda data: fast_cdr.generic(type_name, decode(data))


def _scan_file(index: BagIndex, path: Path, config: MissionConfig) -> None:
    state = ScanState()
    try:
        file = McapFile(path, config.max_chunk_bytes)
    except DamagedMcapError as err:  # empty, or cut inside the magic: as a cut at its first byte
        if err.ends_at is None:  # not MCAP at all: nothing of it can be a recording that stopped
            raise
        index.damage, index.damage_in_data = err, True
        return
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    readers: dict[int, Callable[[bytes], tuple]] = {}
    try:
        for event in scan(file, state):
            if isinstance(event, Schema):
                schemas[event.id] = event
            elif isinstance(event, Channel):
                channels[event.id] = event
                type_name = ros_messages.channel_type(event, schemas)
                if event.topic not in index.topics:
                    index.topics[event.topic] = _Topic(event.topic, type_name)
            else:
                channel = channels.get(event.channel_id)
                if channel is None:
                    raise DamagedMcapError(
                        f"a message on channel {event.channel_id}, which no channel record defines",
                        path,
                        event.place.offset,
                    )
                topic = index.topics[channel.topic]
                topic.messages += 1
                topic.first_ns = (
                    event.log_time if topic.messages == 1 else min(topic.first_ns, event.log_time)
                )
                topic.last_ns = max(topic.last_ns, event.log_time)
                if topic.type not in MISSION_TYPES or topic.problem is not None:
                    continue
                if topic.type == ros_messages.CAMERA_INFO:
                    if topic.camera_info is None:
                        _first_camera_info(topic, channel, schemas, file, event, path)
                    continue
                if channel.id not in readers:
                    try:
                        readers[channel.id] = _reader(channel, schemas, path)
                    except MissionError as err:
                        topic.problem = err
                        continue
                data = file.message_data(event.place)
                try:
                    fields = readers[channel.id](data)
                except Exception as err:  # struct.error, ValueError, IndexError of a malformed payload
                    topic.problem = MissionError(
                        f"topic {topic.name}: message {topic.messages - 1} cannot be "
                        f"decoded ({type(err).__name__}: {err})",
                        path,
                    )
                    continue
                try:
                    _collect(topic, fields, event.log_time, file, channel, schemas[channel.schema_id], event)
                except MissionError as err:
                    topic.problem = err
    except DamagedMcapError as err:
        index.damage, index.damage_in_data = err, not state.data_end
        index.damage_inside = _damage_inside(err, file, state)
    index.attachments += state.attachments
    for record in state.metadata:
        if record.name == METADATA_NAME:
            index.metadata.update(record.entries)


def _damage_inside(err: DamagedMcapError, file: McapFile, state: ScanState) -> str:
    """Why damage in a file is not where a recording stopped ('' when it may be: a cut at the tail).

    A recorder killed mid-write leaves a file without its closing magic whose last record runs to
    the end (or to zeros a crash left); damage with data after it, or in a finished file, is
    corruption.
    """
    if state.data_end:
        if state.data_crc_bad and state.unchecked:
            return "some messages lie outside CRC-checked chunks, so which of them are damaged cannot be told"
        return ""
    closed = file.closed()
    if err.ends_at is not None and not closed and first_nonzero(file.path, err.ends_at) >= file.size:
        return ""
    # A record claiming to run past the end (ends_at is then the size) has nothing after it.
    after = err.ends_at is not None and err.ends_at < file.size
    if closed and after:
        return (
            f"the file goes on after it, from byte {err.ends_at} to its footer (it ends at byte {file.size})"
        )
    if closed:
        return "the file still has its footer and closing magic"
    if after:
        return f"the file goes on after it, from byte {err.ends_at} to byte {file.size}"
    return f"the file goes on after it (to byte {file.size})"


def _first_camera_info(
    topic: _Topic, channel: Channel, schemas: dict[int, Schema], file: McapFile, event: Message, path: Path
) -> None:
    """Decode the first CameraInfo of a topic (the camera); later ones are only counted."""
    try:
        decode = ros_messages.decoder(channel, schemas, path)
        topic.camera_info = ros_messages.safe_decode(
            decode, file.message_data(event.place), topic.name, path, 0
        )
    except MissionError as err:
        topic.problem = err


def index_bag(files: list[Path], config: MissionConfig) -> BagIndex:
    """One pass over every file of a bag, in order (split bags: their files in sequence).

    Damage inside a file's data ends the pass there (``damage``); what came before is kept.
    Where intact data follows the damage (``damage_inside`` says how: later bytes of the file,
    its footer, later split files), the bag is corrupt rather than cut short.
    """
    index = BagIndex(files=list(files))
    for number, path in enumerate(files):
        _scan_file(index, path, config)
        if index.damage is not None and index.damage_in_data:
            later = [p.name for p in files[number + 1 :] if _holds_records(p)]
            if later and not index.damage_inside:
                index.damage_inside = (
                    f"{len(later)} more bag file{'s' * (len(later) != 1)} follow{'s' * (len(later) == 1)} it "
                    f"({', '.join(later[:3])})"
                )
            break
    return index


def _holds_records(path: Path) -> bool:
    """Whether a split file holds more than the magic bytes (an empty one is where a recording stopped)."""
    try:
        return path.stat().st_size > len(MAGIC)
    except OSError:
        return True


# ---------------------------------------------------------------------------------------------
# Topics, camera, visits
# ---------------------------------------------------------------------------------------------


def resolve_topics(index: BagIndex, config: MissionConfig, where: Path) -> tuple[dict[str, str], list[str]]:
    """The topic of every ``mission.topics`` key found in the bag, and notes on fallbacks.

    A configured name that is absent is replaced by the only topic of its type, if there is
    exactly one (said in the notes); several make an error that lists the topics found.
    """
    chosen: dict[str, str] = {}
    notes: list[str] = []
    roles = list(ROLE_TYPES)
    for role in roles:
        wanted = getattr(config.topics, role)
        expected = ROLE_TYPES[role]
        if role == "image_raw" and "image_compressed" in chosen:
            if index.topics[chosen["image_compressed"]].messages:
                continue
            del chosen["image_compressed"]  # a channel recorded empty gives way to raw images
        found = index.topics.get(wanted)
        if found is not None:
            if found.problem is not None and found.type in (expected, ros_messages.NO_SCHEMA):
                raise found.problem
            if found.type == ros_messages.NO_SCHEMA:
                raise MissionError(
                    f"topic {wanted} (mission.topics.{role}): the channel has no schema, so its "
                    "messages cannot be decoded",
                    where,
                )
            if found.type != expected:
                raise MissionError(
                    f"topic {wanted} (mission.topics.{role}) carries {found.type}, not {expected}; "
                    f"topics found: {index.listing()}",
                    where,
                )
            chosen[role] = wanted
            continue
        if role.startswith("range_"):
            continue  # three topics of one type: only their names can tell them apart
        taken = set(chosen.values())
        candidates = sorted(
            t.name for t in index.topics.values() if t.type == expected and t.name not in taken and t.messages
        )
        if len(candidates) == 1:
            chosen[role] = candidates[0]
            notes.append(
                f"topic {wanted} (mission.topics.{role}) is absent; using {candidates[0]}, the only "
                f"{expected} topic"
            )
        elif len(candidates) > 1:
            raise MissionError(
                f"mission.topics.{role}: {wanted} is absent and {len(candidates)} {expected} topics "
                f"could take its place ({', '.join(candidates)}); name one with --set "
                f"mission.topics.{role}=TOPIC; topics found: {index.listing()}",
                where,
            )
    unused = sorted(
        t.name
        for t in index.topics.values()
        if t.type == ros_messages.RANGE and t.name not in chosen.values()
    )
    if unused:
        notes.append(
            f"Range topics not used ({', '.join(unused)}): name them in mission.topics.range_front, "
            "range_left, range_right"
        )
    for name in chosen.values():
        if index.topics[name].problem is not None:
            raise index.topics[name].problem
    return chosen, notes


def camera_from_info(message: Any, topic: str, where: Path) -> Camera:
    """The pinhole camera of a sensor_msgs/CameraInfo: K's fx, fy, cx, cy, D, width, height."""
    k = [float(v) for v in list(message.k)]
    d = [float(v) for v in list(message.d)]
    width, height = int(message.width), int(message.height)
    if len(k) != 9 or k[0] <= 0 or k[4] <= 0 or width <= 0 or height <= 0:
        raise MissionError(
            f"topic {topic}: CameraInfo has no calibration (K or the size is zero); give the "
            "camera in mission.yaml",
            where,
        )
    if not all(math.isfinite(v) for v in k + d):
        raise MissionError(f"topic {topic}: CameraInfo holds a value that is not finite", where)
    if not d:
        d = [0.0] * 5
    if len(d) not in (4, 5, 8, 12, 14):
        raise MissionError(
            f"topic {topic}: CameraInfo has {len(d)} distortion values; OpenCV's model takes "
            "4, 5, 8, 12 or 14",
            where,
        )
    model = str(getattr(message, "distortion_model", "")).strip()
    if model not in ("", "plumb_bob", "rational_polynomial"):
        raise MissionError(
            f"topic {topic}: distortion model '{model}' is not plumb_bob or rational_polynomial; "
            "give the camera in mission.yaml",
            where,
        )
    return Camera(width, height, k[0], k[4], k[2], k[5], tuple(d))


def group_visits(times_ns: list[int], gap_s: float) -> list[tuple[int, int]]:
    """``(start, end)`` index ranges of visits: a new visit begins where two consecutive images
    are more than ``gap_s`` apart."""
    groups, start = [], 0
    for i in range(1, len(times_ns)):
        if times_ns[i] - times_ns[i - 1] > gap_s * NS:
            groups.append((start, i))
            start = i
    if times_ns:
        groups.append((start, len(times_ns)))
    return groups


def embedded_yaml(index: BagIndex, where: Path) -> dict[str, Any]:
    """mission.yaml as pipetopo's writer embedded it in the bag's metadata (empty when absent)."""
    text = index.metadata.get("mission.yaml")
    if not text:
        return {}
    try:
        data = parse_yaml(text, where, MissionError, TEXT_KEYS)
    except MissionError as err:
        raise MissionError(f"the bag's '{METADATA_NAME}' metadata: {err.message}", where) from err
    if not isinstance(data, dict):
        raise MissionError(f"the bag's '{METADATA_NAME}' metadata is not a mapping", where)
    return data


def visit_names(index: BagIndex, count: int) -> list[str]:
    """The visit names the writer stored, when they fit the visits found (the first ``count`` of
    them in a bag cut inside its data); else 0000, 0001, ... (as wide as the count needs, so
    that they sort in visit order as text, as visit folders do: 10000 would sort before 9999)."""
    try:
        names = json.loads(index.metadata.get("visits", "null"))
    except (ValueError, RecursionError):  # damaged (or nested past json's limit): 0000, 0001, ...
        names = None
    if isinstance(names, list) and index.damage_in_data and len(names) > count:
        names = names[:count]  # the metadata record comes first: the cut took the last visits
    if (
        isinstance(names, list)
        and len(names) == count
        and all(isinstance(n, str) and n for n in names)
        and len(set(names)) == count
    ):
        return names
    width = max(4, len(str(count - 1)))
    return [f"{i:0{width}d}" for i in range(count)]
