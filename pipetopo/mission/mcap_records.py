"""Reading MCAP files record by record, safely and in bounded memory.

The MCAP container (https://mcap.dev/spec) is parsed here rather than with the ``mcap``
package's reader because a mission reader must say *where* a damaged file is wrong and must
never allocate what a corrupt length field claims: every length is checked against the bytes
that remain before anything is read, chunks are decompressed only up to the size their record
states (itself bounded by ``mission.max_chunk_bytes``), and every CRC the writer stored (chunk,
data section, summary) is checked.

One pass over the data section (:func:`pipetopo.mission.mcap_scan.scan`) yields schemas,
channels and messages with the place of every message, so a message's data can be read again
later (:class:`McapFile.message_data`) by seeking to its chunk; only the chunk last used is
kept decompressed. This module holds the records, their fields and the open file.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from pipetopo.errors import MissionError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
RECORD_HEAD = 9  # opcode (1) + content length (8)
RECORD = struct.Struct("<BQ")
MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
FOOTER_BYTES = RECORD_HEAD + 20
BLOCK = 1 << 20  # skipped records are read (for the data CRC) in blocks of this size
DEFAULT_MAX_CHUNK_BYTES = 256 * 1024 * 1024


class DamagedMcapError(MissionError):
    """An MCAP file is not well formed; ``offset`` is the byte where the problem was found.

    ``ends_at`` is the file offset where the damaged record ends, where known: the file's size
    when the file ends inside it (a cut), so a reader can tell a cut at the tail from damage
    that intact data follows.
    """

    def __init__(self, message: str, path: str | Path | None, offset: int, ends_at: int | None = None):
        super().__init__(message, path)
        self.offset = offset
        self.ends_at = ends_at


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class MessagePlace:
    """Where one message's data lies: in a chunk (``chunk`` = file offset of the chunk record,
    ``offset`` into its decompressed records) or, for ``chunk == -1``, at ``offset`` in the file."""

    chunk: int
    offset: int
    length: int


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    place: MessagePlace


@dataclass(frozen=True)
class Metadata:
    name: str
    entries: dict[str, str]


class RecordFields:
    """Sequential little-endian fields of one record, every read checked against its end."""

    def __init__(self, data: bytes | memoryview, what: str, path: Path, offset: int):
        self.data, self.pos, self.what, self.path, self.offset = data, 0, what, path, offset

    def _take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise DamagedMcapError(
                f"{self.what} record at byte {self.offset}: a field runs past the record's end",
                self.path,
                self.offset,
            )
        view = memoryview(self.data)[self.pos : self.pos + n]
        self.pos += n
        return view

    def u16(self) -> int:
        return struct.unpack("<H", self._take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self._take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self._take(8))[0]

    def string(self) -> str:
        raw = bytes(self._take(self.u32()))
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as err:
            raise DamagedMcapError(
                f"{self.what} record at byte {self.offset}: text that is not UTF-8", self.path, self.offset
            ) from err

    def blob32(self) -> bytes:
        return bytes(self._take(self.u32()))

    def blob64(self) -> memoryview:
        return self._take(self.u64())

    def rest(self) -> memoryview:
        return self._take(len(self.data) - self.pos)

    def text_map(self) -> dict[str, str]:
        inner = RecordFields(self._take(self.u32()), self.what, self.path, self.offset)
        found = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            found[key] = inner.string()
        return found


def schema_record(fields: RecordFields) -> Schema:
    return Schema(fields.u16(), fields.string(), fields.string(), fields.blob32())


def channel_record(fields: RecordFields) -> Channel:
    return Channel(fields.u16(), fields.u16(), fields.string(), fields.string(), fields.text_map())


class McapFile:
    """An open MCAP file: checked magic, bounded reads, and the data of messages a scan found
    (:func:`pipetopo.mission.mcap_scan.scan`).

    Parameters
    ----------
    path
        The file.
    max_chunk_bytes
        Largest decompressed chunk accepted (bytes).
    """

    def __init__(self, path: str | Path, max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES):
        self.path = Path(path)
        self.max_chunk_bytes = max_chunk_bytes
        try:
            self.size = os.stat(self.path).st_size
            with open(self.path, "rb") as handle:
                start = handle.read(len(MAGIC))
        except OSError as err:
            raise MissionError(f"cannot read the MCAP file: {err.strerror or err}", self.path) from err
        if self.size == 0:
            raise DamagedMcapError("empty file, not an MCAP file", self.path, 0, 0)
        if start != MAGIC[: len(start)] or len(start) < len(MAGIC):
            if start == MAGIC[: len(start)]:
                raise DamagedMcapError(
                    f"truncated: the file ends at byte {self.size}, inside the magic bytes",
                    self.path,
                    self.size,
                    self.size,
                )
            raise DamagedMcapError("not an MCAP file (its first bytes are not the MCAP magic)", self.path, 0)
        self._descriptor: int | None = None
        self._pid = -1
        self._cached: tuple[int, bytes] | None = None
        self.decoders: dict = {}  # built by pipetopo.mission.bag_source, per channel

    # -- bounded reading ---------------------------------------------------------------------

    def _fd(self) -> int:
        # One descriptor per process: a mission may be handed to worker processes.
        if self._descriptor is None or self._pid != os.getpid():
            self._descriptor = os.open(self.path, os.O_RDONLY)
            self._pid = os.getpid()
        return self._descriptor

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.update(_descriptor=None, _pid=-1, _cached=None, decoders={})
        return state

    def __del__(self) -> None:
        # A batch reads thousands of bags in one worker: each file's descriptor goes with it.
        descriptor = getattr(self, "_descriptor", None)
        if descriptor is not None and getattr(self, "_pid", -1) == os.getpid():
            with contextlib.suppress(OSError):
                os.close(descriptor)

    def close(self) -> None:
        if self._descriptor is not None and self._pid == os.getpid():
            os.close(self._descriptor)
        self._descriptor, self._cached = None, None

    def read_at(self, offset: int, length: int, what: str) -> bytes:
        """``length`` bytes at ``offset``; a range past the end of the file is damage, not a read."""
        if offset < 0 or length < 0 or offset + length > self.size:
            raise DamagedMcapError(
                f"truncated: {what} at byte {offset} needs {length} bytes, the file ends at byte {self.size}",
                self.path,
                offset,
                self.size,
            )
        data = os.pread(self._fd(), length, offset)
        if len(data) != length:
            raise DamagedMcapError(
                f"the file shrank while being read ({what} at byte {offset})", self.path, offset
            )
        return data

    # -- chunks --------------------------------------------------------------------------------

    def chunk_records(self, offset: int, content: bytes | memoryview | None = None) -> bytes:
        """The decompressed records of the chunk record at file ``offset`` (CRC checked)."""
        if self._cached is not None and self._cached[0] == offset:
            return self._cached[1]
        if content is None:
            head = self.read_at(offset, RECORD_HEAD, "chunk record")
            opcode, length = struct.unpack("<BQ", head)
            if opcode != OP_CHUNK:
                raise DamagedMcapError(f"no chunk record at byte {offset}", self.path, offset)
            self.check_length(offset, length, "chunk")
            content = self.read_at(offset + RECORD_HEAD, length, "chunk record")
        fields = RecordFields(content, "chunk", self.path, offset)
        fields.u64(), fields.u64()  # message start and end time
        size, crc = fields.u64(), fields.u32()
        compression = fields.string()
        payload = fields.blob64()
        if size > self.max_chunk_bytes:
            raise DamagedMcapError(
                f"chunk at byte {offset} claims {size} bytes decompressed, above "
                f"mission.max_chunk_bytes ({self.max_chunk_bytes})",
                self.path,
                offset,
            )
        records = decompress(payload, compression, size, self.path, offset)
        if crc != 0 and zlib.crc32(records) != crc:
            raise DamagedMcapError(
                f"chunk at byte {offset}: CRC mismatch (the chunk is corrupt)", self.path, offset
            )
        self._cached = (offset, records)
        return records

    def message_data(self, place: MessagePlace) -> bytes:
        """The data of a message found by :func:`~pipetopo.mission.mcap_scan.scan`."""
        if place.chunk < 0:
            return self.read_at(place.offset, place.length, "message data")
        records = self.chunk_records(place.chunk)
        if place.offset + place.length > len(records):
            raise DamagedMcapError(
                f"message beyond the end of the chunk at byte {place.chunk}", self.path, place.chunk
            )
        return records[place.offset : place.offset + place.length]

    def closed(self) -> bool:
        """Whether the file ends with the closing magic: its writer finished it (not cut short)."""
        if self.size < 2 * len(MAGIC) + FOOTER_BYTES:
            return False
        return os.pread(self._fd(), len(MAGIC), self.size - len(MAGIC)) == MAGIC

    def check_length(self, offset: int, length: int, what: str) -> None:
        end = offset + RECORD_HEAD + length
        if end > self.size:
            raise DamagedMcapError(
                f"truncated or corrupt: the {what} record at byte {offset} claims {length} bytes, "
                f"the file ends at byte {self.size}",
                self.path,
                offset,
                self.size,
            )


def decompress(payload: bytes | memoryview, compression: str, size: int, path: Path, offset: int) -> bytes:
    """Decompress a chunk's records to exactly ``size`` bytes, never allocating more."""
    try:
        if compression == "":
            data = bytes(payload)
        elif compression == "zstd":
            import zstandard

            with zstandard.ZstdDecompressor().stream_reader(bytes(payload)) as reader:
                data = reader.read(size) if size else b""
                extra = reader.read(1)
            if extra:
                raise DamagedMcapError(
                    f"chunk at byte {offset} decompresses to more than its stated {size} bytes", path, offset
                )
        elif compression == "lz4":
            import lz4.frame

            data = lz4.frame.LZ4FrameDecompressor().decompress(bytes(payload), max_length=size)
        else:
            raise DamagedMcapError(
                f"chunk at byte {offset}: unknown compression '{compression}'", path, offset
            )
    except DamagedMcapError:
        raise
    except Exception as err:  # zstandard.ZstdError, RuntimeError of lz4: a corrupt stream
        message = f"chunk at byte {offset}: corrupt {compression} data ({err})"
        raise DamagedMcapError(message, path, offset) from err
    if len(data) != size:
        raise DamagedMcapError(
            f"chunk at byte {offset}: decompressed to {len(data)} bytes, its record says {size}", path, offset
        )
    return data
