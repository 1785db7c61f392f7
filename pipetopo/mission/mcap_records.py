"""Reading MCAP files record by record, safely and in bounded memory.

The MCAP container (https://mcap.dev/spec) is parsed here rather than with the ``mcap``
package's reader because a mission reader must say *where* a damaged file is wrong and must
never allocate what a corrupt length field claims: every length is checked against the bytes
that remain before anything is read, chunks are decompressed only up to the size their record
states (itself bounded by ``mission.max_chunk_bytes``), and every CRC the writer stored (chunk,
data section, summary) is checked.

One pass over the data section (:func:`scan`) yields schemas, channels and messages with the
place of every message, so a message's data can be read again later (:class:`McapFile.message_data`)
by seeking to its chunk; only the chunk last used is kept decompressed.
"""

from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Iterator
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
    """An MCAP file is not well formed; ``offset`` is the byte where the problem was found."""

    def __init__(self, message: str, path: str | Path | None, offset: int):
        super().__init__(message, path)
        self.offset = offset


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


class _Fields:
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
        inner = _Fields(self._take(self.u32()), self.what, self.path, self.offset)
        found = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            found[key] = inner.string()
        return found


def _schema(fields: _Fields) -> Schema:
    return Schema(fields.u16(), fields.string(), fields.string(), fields.blob32())


def _channel(fields: _Fields) -> Channel:
    return Channel(fields.u16(), fields.u16(), fields.string(), fields.string(), fields.text_map())


class McapFile:
    """An open MCAP file: checked magic, bounded reads, and the data of messages found by :func:`scan`.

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
            raise DamagedMcapError("empty file, not an MCAP file", self.path, 0)
        if start != MAGIC[: len(start)] or len(start) < len(MAGIC):
            if start == MAGIC[: len(start)]:
                raise DamagedMcapError(
                    f"truncated: the file ends at byte {self.size}, inside the magic bytes",
                    self.path,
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
            )
        data = os.pread(self._fd(), length, offset)
        if len(data) != length:
            raise DamagedMcapError(f"the file shrank while being read ({what} at byte {offset})", self.path,
                                   offset)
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
        fields = _Fields(content, "chunk", self.path, offset)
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
        """The data of a message found by :func:`scan`."""
        if place.chunk < 0:
            return self.read_at(place.offset, place.length, "message data")
        records = self.chunk_records(place.chunk)
        if place.offset + place.length > len(records):
            raise DamagedMcapError(
                f"message beyond the end of the chunk at byte {place.chunk}", self.path, place.chunk
            )
        return records[place.offset : place.offset + place.length]

    def check_length(self, offset: int, length: int, what: str) -> None:
        end = offset + RECORD_HEAD + length
        if end > self.size:
            raise DamagedMcapError(
                f"truncated or corrupt: the {what} record at byte {offset} claims {length} bytes, "
                f"the file ends at byte {self.size}",
                self.path,
                offset,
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
            raise DamagedMcapError(f"chunk at byte {offset}: unknown compression '{compression}'", path,
                                   offset)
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


@dataclass
class ScanState:
    """What one pass found besides messages: header, metadata, the footer and damage."""

    profile: str = ""
    library: str = ""
    attachments: int = 0
    metadata: tuple[Metadata, ...] = ()
    complete: bool = False
    summary_checked: bool = False


def _inner_records(mcap: McapFile, chunk_offset: int, records: bytes) -> Iterator[Schema | Channel | Message]:
    pos = 0
    while pos < len(records):
        if pos + RECORD_HEAD > len(records):
            raise DamagedMcapError(
                f"chunk at byte {chunk_offset}: a record header runs past its end", mcap.path, chunk_offset
            )
        opcode, length = RECORD.unpack_from(records, pos)
        start = pos + RECORD_HEAD
        if start + length > len(records):
            raise DamagedMcapError(
                f"chunk at byte {chunk_offset}: a record claims {length} bytes beyond the chunk's end",
                mcap.path,
                chunk_offset,
            )
        if opcode == OP_MESSAGE:
            if length < MESSAGE_HEAD.size:
                raise DamagedMcapError(f"chunk at byte {chunk_offset}: a message record of {length} bytes",
                                       mcap.path, chunk_offset)
            channel, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(records, start)
            place = MessagePlace(chunk_offset, start + MESSAGE_HEAD.size, length - MESSAGE_HEAD.size)
            yield Message(channel, sequence, log_time, publish_time, place)
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            fields = _Fields(memoryview(records)[start : start + length], "schema", mcap.path, chunk_offset)
            yield _schema(fields) if opcode == OP_SCHEMA else _channel(fields)
        pos = start + length


def scan(mcap: McapFile, state: ScanState) -> Iterator[Schema | Channel | Message]:
    """One pass over the data section, yielding schemas, channels and messages in file order.

    ``state`` is filled as the pass goes (header, metadata, whether the footer and summary were
    reached and checked). Damage raises :class:`DamagedMcapError` naming the byte; what was yielded
    before it stays valid.
    """
    path, size = mcap.path, mcap.size
    pos = len(MAGIC)
    crc = zlib.crc32(MAGIC)
    with open(path, "rb", buffering=BLOCK) as handle:
        handle.seek(pos)
        while True:
            if pos == size:
                raise DamagedMcapError(
                    f"truncated: the file ends at byte {size} without a footer (no closing records)",
                    path,
                    pos,
                )
            if pos + RECORD_HEAD > size:
                raise DamagedMcapError(
                    f"truncated: the file ends at byte {size}, inside the record at byte {pos}", path, pos
                )
            head = handle.read(RECORD_HEAD)
            opcode, length = struct.unpack("<BQ", head)
            if pos == len(MAGIC) and opcode != OP_HEADER:
                raise DamagedMcapError(f"no header record at byte {pos} (opcode {opcode:#04x})", path, pos)
            mcap.check_length(pos, length, _opcode_name(opcode))
            if opcode == OP_DATA_END:
                content = handle.read(length)
                stored = struct.unpack_from("<I", content)[0] if length >= 4 else 0
                if stored != 0 and stored != crc:
                    raise DamagedMcapError(
                        f"data section CRC mismatch (checked at byte {pos}): the file is corrupt", path, pos
                    )
                _check_summary(mcap, pos + RECORD_HEAD + length, state)
                state.complete = True
                return
            if opcode == OP_FOOTER:
                # No data end record: a file that ends its data with the footer (old writers).
                state.complete = True
                return
            wanted = opcode in (OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA)
            crc = zlib.crc32(head, crc)
            if wanted:
                if opcode == OP_CHUNK and length > mcap.max_chunk_bytes + 4096:
                    raise DamagedMcapError(
                        f"chunk record at byte {pos} of {length} bytes exceeds "
                        f"mission.max_chunk_bytes ({mcap.max_chunk_bytes})",
                        path,
                        pos,
                    )
                content = handle.read(length)
                if len(content) != length:
                    raise DamagedMcapError(f"truncated: the record at byte {pos} is cut off", path, pos)
                crc = zlib.crc32(content, crc)
                yield from _record(mcap, opcode, pos, content, state)
            else:
                if opcode == OP_ATTACHMENT:
                    state.attachments += 1
                left = length
                while left:
                    block = handle.read(min(left, BLOCK))
                    if not block:
                        raise DamagedMcapError(f"truncated: the record at byte {pos} is cut off", path, pos)
                    crc = zlib.crc32(block, crc)
                    left -= len(block)
            pos += RECORD_HEAD + length


def _record(
    mcap: McapFile, opcode: int, pos: int, content: bytes, state: ScanState
) -> Iterator[Schema | Channel | Message]:
    fields = _Fields(content, _opcode_name(opcode), mcap.path, pos)
    if opcode == OP_HEADER:
        state.profile, state.library = fields.string(), fields.string()
    elif opcode == OP_SCHEMA:
        yield _schema(fields)
    elif opcode == OP_CHANNEL:
        yield _channel(fields)
    elif opcode == OP_MESSAGE:
        channel, sequence, log_time, publish_time = fields.u16(), fields.u32(), fields.u64(), fields.u64()
        data_start = pos + RECORD_HEAD + fields.pos
        yield Message(
            channel, sequence, log_time, publish_time, MessagePlace(-1, data_start, len(content) - fields.pos)
        )
    elif opcode == OP_CHUNK:
        records = mcap.chunk_records(pos, content)
        yield from _inner_records(mcap, pos, records)
    elif opcode == OP_METADATA:
        state.metadata = (*state.metadata, Metadata(fields.string(), fields.text_map()))


def _check_summary(mcap: McapFile, summary_start_guess: int, state: ScanState) -> None:
    """Check the footer, the closing magic and the summary's CRC (the summary itself is not needed)."""
    path, size = mcap.path, mcap.size
    if size - len(MAGIC) - FOOTER_BYTES < summary_start_guess:
        raise DamagedMcapError(f"truncated: the file ends at byte {size}, before its footer", path, size)
    tail = mcap.read_at(size - len(MAGIC), len(MAGIC), "closing magic")
    if tail != MAGIC:
        raise DamagedMcapError(
            f"truncated or corrupt: no closing magic at byte {size - len(MAGIC)}", path, size - len(MAGIC)
        )
    footer_at = size - len(MAGIC) - FOOTER_BYTES
    footer = mcap.read_at(footer_at, FOOTER_BYTES, "footer")
    opcode, length, summary_start, _, summary_crc = struct.unpack("<BQQQI", footer)
    if opcode != OP_FOOTER or length != 20:
        raise DamagedMcapError(f"corrupt footer at byte {footer_at}", path, footer_at)
    if summary_start and not summary_start_guess <= summary_start <= footer_at:
        raise DamagedMcapError(
            f"corrupt footer at byte {footer_at}: summary start {summary_start} outside the file",
            path,
            footer_at,
        )
    if summary_crc:
        start = summary_start or footer_at
        crc = 0
        with open(path, "rb", buffering=BLOCK) as handle:
            handle.seek(start)
            left = footer_at + FOOTER_BYTES - 4 - start
            while left:
                block = handle.read(min(left, BLOCK))
                if not block:
                    break
                crc = zlib.crc32(block, crc)
                left -= len(block)
        if crc != summary_crc:
            raise DamagedMcapError(
                f"summary CRC mismatch (footer at byte {footer_at}): the summary is corrupt", path, footer_at
            )
    state.summary_checked = True


def _opcode_name(opcode: int) -> str:
    names = {
        OP_HEADER: "header",
        OP_FOOTER: "footer",
        OP_SCHEMA: "schema",
        OP_CHANNEL: "channel",
        OP_MESSAGE: "message",
        OP_CHUNK: "chunk",
        OP_MESSAGE_INDEX: "message index",
        OP_CHUNK_INDEX: "chunk index",
        OP_ATTACHMENT: "attachment",
        OP_ATTACHMENT_INDEX: "attachment index",
        OP_STATISTICS: "statistics",
        OP_METADATA: "metadata",
        OP_METADATA_INDEX: "metadata index",
        OP_SUMMARY_OFFSET: "summary offset",
        OP_DATA_END: "data end",
    }
    return names.get(opcode, f"unknown (opcode {opcode:#04x})")
