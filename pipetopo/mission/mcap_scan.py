"""One pass over an MCAP file's data section: schemas, channels and messages, every CRC checked.

:func:`scan` walks the records of :class:`pipetopo.mission.mcap_records.McapFile` in order,
into chunks (decompressed up to their stated, bounded size), and checks the summary and the
footer; what it finds besides messages goes into a :class:`ScanState`. Damage is one
``DamagedMcapError`` naming the byte offset.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pipetopo.mission.mcap_records import (
    BLOCK,
    FOOTER_BYTES,
    MAGIC,
    MESSAGE_HEAD,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    RECORD,
    RECORD_HEAD,
    Channel,
    DamagedMcapError,
    McapFile,
    Message,
    MessagePlace,
    Metadata,
    RecordFields,
    Schema,
    channel_record,
    schema_record,
)


@dataclass
class ScanState:
    """What one pass found besides messages: header, metadata, the footer and damage."""

    profile: str = ""
    library: str = ""
    attachments: int = 0
    metadata: tuple[Metadata, ...] = ()
    complete: bool = False
    summary_checked: bool = False
    data_end: bool = False  # the data end record was reached: every message was read
    unchecked: bool = False  # a message lay outside any CRC-checked chunk
    data_crc_bad: bool = False  # the data section's CRC is wrong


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
                raise DamagedMcapError(
                    f"chunk at byte {chunk_offset}: a message record of {length} bytes",
                    mcap.path,
                    chunk_offset,
                )
            channel, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(records, start)
            place = MessagePlace(chunk_offset, start + MESSAGE_HEAD.size, length - MESSAGE_HEAD.size)
            yield Message(channel, sequence, log_time, publish_time, place)
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            fields = RecordFields(
                memoryview(records)[start : start + length], "schema", mcap.path, chunk_offset
            )
            yield schema_record(fields) if opcode == OP_SCHEMA else channel_record(fields)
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
                    size,
                )
            if pos + RECORD_HEAD > size:
                raise DamagedMcapError(
                    f"truncated: the file ends at byte {size}, inside the record at byte {pos}",
                    path,
                    pos,
                    size,
                )
            head = handle.read(RECORD_HEAD)
            opcode, length = struct.unpack("<BQ", head)
            if opcode == 0 and length == 0:
                # Zeros where a record starts (opcode 0 is reserved): a crash that lost the last
                # writes if only zeros follow, else damage that the data after them follows.
                data_after = first_nonzero(path, pos)
                if data_after == size:
                    raise DamagedMcapError(
                        f"truncated: the file holds only zero bytes from byte {pos} to its end "
                        f"(byte {size}), as a crash that lost the last writes leaves",
                        path,
                        pos,
                        pos,
                    )
                raise DamagedMcapError(
                    f"zero bytes where a record should start, at byte {pos} (to byte {data_after})",
                    path,
                    pos,
                    data_after,
                )
            if pos == len(MAGIC) and opcode != OP_HEADER:
                raise DamagedMcapError(f"no header record at byte {pos} (opcode {opcode:#04x})", path, pos)
            mcap.check_length(pos, length, _opcode_name(opcode))
            if opcode == OP_DATA_END:
                content = handle.read(length)
                stored = struct.unpack_from("<I", content)[0] if length >= 4 else 0
                state.data_end = True
                if stored != 0 and stored != crc:
                    state.data_crc_bad = True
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
                    raise DamagedMcapError(f"truncated: the record at byte {pos} is cut off", path, pos, size)
                crc = zlib.crc32(content, crc)
                try:
                    yield from _record(mcap, opcode, pos, content, state)
                except DamagedMcapError as err:
                    if err.ends_at is None:  # damage inside a whole record: the file goes on after it
                        err.ends_at = pos + RECORD_HEAD + length
                    raise
            else:
                if opcode == OP_ATTACHMENT:
                    state.attachments += 1
                left = length
                while left:
                    block = handle.read(min(left, BLOCK))
                    if not block:
                        raise DamagedMcapError(
                            f"truncated: the record at byte {pos} is cut off", path, pos, size
                        )
                    crc = zlib.crc32(block, crc)
                    left -= len(block)
            pos += RECORD_HEAD + length


def first_nonzero(path: Path, start: int) -> int:
    """The offset of the first non-zero byte at or after ``start``; the file's size if none."""
    with open(path, "rb") as handle:
        handle.seek(start)
        at = start
        while block := handle.read(1 << 20):
            zeros = len(block) - len(block.lstrip(b"\0"))
            if zeros < len(block):
                return at + zeros
            at += len(block)
    return at


def _record(
    mcap: McapFile, opcode: int, pos: int, content: bytes, state: ScanState
) -> Iterator[Schema | Channel | Message]:
    fields = RecordFields(content, _opcode_name(opcode), mcap.path, pos)
    if opcode == OP_HEADER:
        state.profile, state.library = fields.string(), fields.string()
    elif opcode == OP_SCHEMA:
        yield schema_record(fields)
    elif opcode == OP_CHANNEL:
        yield channel_record(fields)
    elif opcode == OP_MESSAGE:
        state.unchecked = True
        channel, sequence, log_time, publish_time = fields.u16(), fields.u32(), fields.u64(), fields.u64()
        data_start = pos + RECORD_HEAD + fields.pos
        yield Message(
            channel, sequence, log_time, publish_time, MessagePlace(-1, data_start, len(content) - fields.pos)
        )
    elif opcode == OP_CHUNK:
        # The chunk's CRC (after its start and end times and size): 0 means the writer stored none.
        state.unchecked = state.unchecked or len(content) < 28 or not struct.unpack_from("<I", content, 24)[0]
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
