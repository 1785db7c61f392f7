"""Images that live inside an MCAP file: an :class:`~pipetopo.mission.images.ImageSource` per message.

A source holds only where its message lies (a few integers) and the channel's schema; its bytes
are read when a stage asks, by seeking to the message's chunk (:class:`McapFile.message_data`).
Raw ``sensor_msgs/msg/Image`` sources also offer ``decode_grey``, which
:func:`pipetopo.mission.images.decode_grey` uses in place of an image decoder.
"""

from __future__ import annotations

import functools
import io
import struct
from dataclasses import dataclass
from typing import Any, BinaryIO

import cv2
import numpy as np

from pipetopo.errors import MissionError
from pipetopo.mission import fast_cdr, ros_messages
from pipetopo.mission.images import PNG_SIGNATURE
from pipetopo.mission.mcap_records import Channel, McapFile, MessagePlace, Schema

# Raw encodings read: channels and bytes per channel value (sensor_msgs/image_encodings.hpp).
RAW_ENCODINGS = {"mono8": (1, 1), "rgb8": (3, 1), "bgr8": (3, 1), "mono16": (1, 2)}


def cached_decoder(file: McapFile, channel: Channel, schema: Schema) -> ros_messages.Decode:
    """The channel's decoder, built once per open file (sources are pickled without it)."""
    key = (channel.id, channel.topic, schema)
    found = file.decoders.get(key)
    if found is None:
        found = ros_messages.decoder(channel, {schema.id: schema}, file.path)
        file.decoders[key] = found
    return found


@functools.lru_cache(maxsize=64)
def _standard(schema: Schema) -> bool:
    return fast_cdr.standard_layout(schema)


def image_kind(data: bytes, format_string: str, topic: str, name: str) -> str:
    """``png`` or ``jpeg`` from the image's first bytes, checked against the format string.

    ``format_string`` is CompressedImage.format: ``png``, ``jpeg``, or image_transport's
    ``<encoding>; <png|jpeg> compressed <encoding>``.
    """
    declared = format_string.split(";")[-1].strip().split(" ")[0].lower() if format_string else ""
    if "compresseddepth" in format_string.lower().replace(" ", ""):
        raise MissionError(
            f"topic {topic}: format '{format_string}' is a depth image, not a camera image", name
        )
    if data.startswith(PNG_SIGNATURE):
        found = "png"
    elif data.startswith(b"\xff\xd8"):
        found = "jpeg"
    else:
        raise MissionError(
            f"topic {topic}: unknown image format '{format_string}' (the data is neither PNG nor JPEG)", name
        )
    if declared in ("png", "jpeg", "jpg") and declared.replace("jpg", "jpeg") != found:
        raise MissionError(f"topic {topic}: format says '{format_string}' but the data is {found}", name)
    return found


@dataclass(frozen=True, eq=False)
class BagImage:
    """A sensor_msgs/msg/CompressedImage (png or jpeg) inside an MCAP file."""

    file: McapFile
    channel: Channel
    schema: Schema
    place: MessagePlace
    number: int

    @property
    def name(self) -> str:
        """The file, topic and message number, for messages."""
        return f"{self.file.path}:{self.channel.topic}#{self.number}"

    def message(self) -> Any:
        data = self.file.message_data(self.place)
        decode = cached_decoder(self.file, self.channel, self.schema)
        return ros_messages.safe_decode(decode, data, self.channel.topic, self.file.path, self.number)

    def read_bytes(self) -> bytes:
        """The encoded image (CompressedImage.data)."""
        data = self.file.message_data(self.place)
        if _standard(self.schema) and fast_cdr.plain_le(data):
            try:
                return bytes(fast_cdr.FAST[ros_messages.COMPRESSED_IMAGE](data)[2])
            except (ValueError, IndexError, struct.error) as err:
                raise MissionError(
                    f"topic {self.channel.topic}: message {self.number} cannot be decoded "
                    f"({type(err).__name__}: {err})",
                    self.file.path,
                ) from err
        decode = cached_decoder(self.file, self.channel, self.schema)
        topic, path = self.channel.topic, self.file.path
        return bytes(ros_messages.safe_decode(decode, data, topic, path, self.number).data)

    def open_stream(self) -> BinaryIO:
        return io.BytesIO(self.read_bytes())

    def read_ends(self, head: int, tail: int) -> tuple[bytes, bytes]:
        data = self.read_bytes()
        return data[:head], data[-tail:] if tail else b""


@dataclass(frozen=True, eq=False)
class RawBagImage(BagImage):
    """A sensor_msgs/msg/Image (mono8, rgb8, bgr8, mono16; rows may be padded) inside an MCAP file.

    ``read_bytes`` gives the message's CDR bytes (what fingerprints hash); ``decode_grey`` gives
    the pixels.
    """

    def read_bytes(self) -> bytes:
        return self.file.message_data(self.place)

    def decode_grey(
        self,
        mode: str = "float32",
        expected_size: tuple[int, int] | None = None,
        max_pixels: int = 25_000_000,
    ) -> np.ndarray:
        """The image as greyscale, shape (height, width): uint8, or float32 0..1 for ``mode='float32'``."""
        grey = raw_to_grey(self.message(), self.channel.topic, self.name, expected_size, max_pixels)
        if mode == "float32":
            return grey.astype(np.float32) * np.float32(1.0 / 255.0)
        return grey


def check_encoding(encoding: str, topic: str, name: str) -> str:
    """The raw Image encoding, lower case, checked to be one that is read."""
    found = str(encoding).strip().lower()
    if found not in RAW_ENCODINGS:
        raise MissionError(
            f"topic {topic}: image encoding '{encoding}' is not one of {', '.join(RAW_ENCODINGS)}", name
        )
    return found


def raw_layout(message: Any, topic: str, name: str) -> tuple[int, int, str]:
    """Width, height and encoding of a raw Image, the encoding checked to be one that is read."""
    return int(message.width), int(message.height), check_encoding(message.encoding, topic, name)


def raw_to_grey(
    message: Any, topic: str, name: str, expected_size: tuple[int, int] | None, max_pixels: int
) -> np.ndarray:
    """Greyscale uint8 pixels of a raw Image; mono16 keeps its high byte, as OpenCV reads 16-bit PNGs."""
    width, height, encoding = raw_layout(message, topic, name)
    if expected_size is not None and (width, height) != tuple(expected_size):
        raise MissionError(
            f"image is {width}x{height}, the mission's camera is {expected_size[0]}x{expected_size[1]}", name
        )
    if width * height > max_pixels or width <= 0 or height <= 0:
        raise MissionError(
            f"image of {width}x{height} pixels is empty or exceeds the limit of {max_pixels}", name
        )
    channels, depth = RAW_ENCODINGS[encoding]
    row = width * channels * depth
    step = int(message.step)
    data = np.frombuffer(bytes(message.data), dtype=np.uint8)
    if step < row:
        raise MissionError(
            f"image step {step} is shorter than a row of {width} {encoding} pixels ({row} bytes)", name
        )
    if data.size < step * (height - 1) + row:
        raise MissionError(
            f"image data of {data.size} bytes is too short for {height} rows of step {step}", name
        )
    padded = np.zeros(step * height, dtype=np.uint8)
    padded[: min(data.size, padded.size)] = data[: padded.size]
    rows = padded.reshape(height, step)[:, :row]
    if encoding == "mono16":
        order = ">u2" if int(message.is_bigendian) else "<u2"
        values = np.ascontiguousarray(rows).view(order).reshape(height, width)
        return (values >> 8).astype(np.uint8)
    if encoding == "mono8":
        return np.ascontiguousarray(rows)
    colour = np.ascontiguousarray(rows).reshape(height, width, 3)
    return cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY if encoding == "rgb8" else cv2.COLOR_BGR2GRAY)
