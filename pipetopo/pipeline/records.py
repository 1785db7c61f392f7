"""The per-visit geometry records: their schema, the panorama PNG codec, the digests.

For every visit: ``panoramas/<visit>.png`` (grey, with the valid mask as its alpha channel),
``visits/<visit>.stitch.json`` and ``visits/<visit>.exits.json``. A record carries the digest
of the configuration its stage depends on and a fingerprint of the visit's inputs (images,
pans, camera, heading), which :mod:`pipetopo.pipeline.resume` compares before reusing it. A
stitch record names the SHA-256 of its panorama PNG, and an exits record names the panorama it
was found on.

What the geometry stage returns is rebuilt from these records (values rounded as they are
stored, the panorama quantised to 8 bits as in its PNG), so a resumed run gives exactly what a
fresh run gives.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from isal import isal_zlib

from pipetopo.config import Config, config_to_dict
from pipetopo.geometry.detect_exits import Exit, Exits
from pipetopo.geometry.stitch import Panorama
from pipetopo.mission.model import Mission, Visit

# Bump when a change of the algorithms should invalidate records written before it.
# 2: uint8 images warped in uint8 (warped pixels within half a grey level; docs/speed.md).
# 3: the composite's products fused and its sub-pixel shift by filter2D (panorama pixels move by
#    float32 rounding, at most 3e-7; docs/speed.md, "Stitcher, fifth pass").
# 4: e73d0f2's repeat check (reverted in a10b56a); its records are redone too.
# 5: a pair alike without a shift is kept where, less what every image shows alike (an overlay,
#    the robot's body), it matches a pan step on or no longer alike (docs/benchmarks.md,
#    "Repeats and what every image shows").
# 6: views with a large static part (a big overlay) aligned less it, and the repeat check's
#    (a') rule (docs/benchmarks.md, "Overlays in the alignment"; the unseen-stall guard built
#    with them was taken out again).
# 7: those bursts' overlay pixels left out of the composite where another image sees past them,
#    with a flat field; the (a') pairs' kept warning quotes what decided (docs/benchmarks.md,
#    "A caption in the composite").
GEOMETRY_VERSION = 7
STITCH_FORMAT = "pipetopo.stitch/1"
EXITS_FORMAT = "pipetopo.exits/1"
DIGITS = 6
# ISA-L deflate level (0-3) of the panorama PNGs: 2 is the smallest, measured in docs/speed.md.
PNG_LEVEL = 2


@dataclass(frozen=True)
class VisitGeometry:
    """What the geometry stages made of one visit.

    Attributes
    ----------
    visit
        The visit's name.
    panorama, exits
        The results, or None where the stage failed (see ``error``) or was not run (or the
        panorama was dropped for ``kept``).
    heading_deg
        IMU heading at capture start (deg, mission frame), or None (headings are then relative
        to the body at capture start).
    error
        Why the visit could not be processed, or None.
    reused
        Whether the results were read back from earlier records.
    seconds
        Time spent on the visit in this run (s; not written to the per-visit records).
    kept
        What ``process_visits(keep=...)`` made of the panorama before dropping it (build-map:
        its appearance descriptor), or None.
    """

    visit: str
    panorama: Panorama | None
    exits: Exits | None
    heading_deg: float | None
    error: str | None
    reused: bool
    seconds: float
    kept: Any = None

    @property
    def ok(self) -> bool:
        """Whether the visit was processed without error."""
        return self.error is None


def _round(value: float) -> float:
    return round(float(value), DIGITS)


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:32]


def config_digests(config: Config) -> dict[str, str]:
    """Digest of the configuration each stage's records depend on (exits depend on stitch too)."""
    stitch_part = {"version": GEOMETRY_VERSION, "stitch": config_to_dict(config.stitch)}
    return {
        "stitch": _digest(stitch_part),
        "exits": _digest({**stitch_part, "exits": config_to_dict(config.exits)}),
    }


def input_fingerprint(
    mission: Mission, visit: Visit, heading_deg: float | None, data: Sequence[bytes | None] | None = None
) -> str:
    """Digest of everything of the mission a visit's geometry depends on, image bytes included.

    ``data``: the frames' bytes where already read (None entries, or None, are read here).
    """
    hasher = hashlib.sha256()
    hasher.update(
        json.dumps(
            {
                "camera": config_to_dict(mission.camera),
                "axis_offset_m": mission.capture.axis_offset_m,
                "pans_deg": [float(f.pan_deg) for f in visit.frames],
                "pan_logged": [bool(f.pan_logged) for f in visit.frames],
                "t": [None if f.t is None else repr(float(f.t)) for f in visit.frames],
                "heading_deg": None if heading_deg is None else repr(float(heading_deg)),
            },
            sort_keys=True,
        ).encode("utf-8")
    )
    for i, frame in enumerate(visit.frames):
        read = data[i] if data is not None else None
        if read is None:
            read = frame.source.read_bytes()
        hasher.update(len(read).to_bytes(8, "little"))
        hasher.update(read)
    return hasher.hexdigest()[:32]


def quantise(image: np.ndarray) -> np.ndarray:
    """The float image as its 8-bit PNG holds it (0..1 in steps of 1/255)."""
    return (np.clip(np.rint(image * 255.0), 0, 255) / 255.0).astype(np.float32)


def _levels(image: np.ndarray) -> np.ndarray:
    """(H, W) float64: the image x 255, rounded half to even, clipped to 0..255 (its PNG's 8 bits
    as floats), in place in one temporary, not four."""
    scaled = np.multiply(image, 255.0)
    np.rint(scaled, out=scaled)
    np.clip(scaled, 0, 255, out=scaled)
    return scaled


def quantise_grey(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`quantise` of the (H, W) float image and its PNG's 8 bits, (H, W) uint8, in one go.

    The same floats as ``quantise(image)`` and the same grey as the PNG of the quantised image
    (k / 255 x 255 rounds back to k for every k of 0..255), for a third of the passes."""
    scaled = _levels(image)
    grey = scaled.astype(np.uint8)
    np.divide(scaled, 255.0, out=scaled)
    return scaled.astype(np.float32, copy=False), grey


def _grey_alpha(panorama: Panorama, grey: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) uint8 grey and alpha (255 where valid, 0 elsewhere) of the panorama's PNG."""
    pixels = _interleaved(panorama, grey)
    return pixels[:, :, 0], pixels[:, :, 1]


def _interleaved(panorama: Panorama, grey: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 2) uint8: grey (the image x 255, rounded half to even, clipped; ``grey`` where the
    caller has it, from :func:`quantise_grey`) and alpha."""
    height, width = panorama.image.shape
    pixels = np.empty((height, width, 2), dtype=np.uint8)
    pixels[:, :, 0] = _levels(panorama.image) if grey is None else grey
    np.multiply(np.asarray(panorama.valid, dtype=bool), np.uint8(255), out=pixels[:, :, 1])
    return pixels


def panorama_png(panorama: Panorama) -> np.ndarray:
    """(H, W, 4) uint8 BGRA, as OpenCV decodes the panorama's PNG: grey three times, then alpha."""
    grey, alpha = _grey_alpha(panorama)
    return np.dstack([grey, grey, grey, alpha])


def read_panorama_png(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Image (float32 0..1) and valid mask of a panorama PNG (:func:`encode_png`, or OpenCV's BGRA)."""
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if decoded is None or decoded.ndim != 3 or decoded.shape[2] != 4:
        raise ValueError("not a panorama PNG (grey + alpha)")
    return decoded[:, :, 0].astype(np.float32) / np.float32(255.0), decoded[:, :, 3] > 127


@dataclass(frozen=True)
class PackedPanorama:
    """A quantised panorama (:func:`quantise`) as its PNG's 8-bit grey and a bit mask: what a
    worker is sent of it (1.1 MB at 640x480 images, not 4.9). :meth:`unpack` gives it back
    exactly, pixels and fields."""

    fields: Panorama  # the panorama, image and mask left out (None)
    grey: np.ndarray  # (H, W) uint8
    bits: np.ndarray  # the mask, np.packbits

    @staticmethod
    def of(panorama: Panorama, grey: np.ndarray | None = None) -> PackedPanorama:
        """``grey``: the panorama's 8 bits where the caller has them (:func:`quantise_grey`)."""
        grey = grey if grey is not None else _grey_alpha(panorama)[0]
        fields = dataclasses.replace(panorama, image=None, valid=None)
        return PackedPanorama(fields, np.ascontiguousarray(grey), np.packbits(panorama.valid, axis=None))

    def unpack(self) -> Panorama:
        # As read_panorama_png reads the PNG: the same floats as quantise() made.
        image = self.grey.astype(np.float32) / np.float32(255.0)
        valid = np.unpackbits(self.bits, count=self.grey.size).reshape(self.grey.shape).view(bool)
        return dataclasses.replace(self.fields, image=image, valid=valid)


def stitch_record(
    visit: str,
    panorama: Panorama | None,
    error: str | None,
    heading_deg: float | None,
    digest: str,
    fingerprint: str,
) -> dict[str, Any]:
    """The JSON record of one visit's stitch."""
    record: dict[str, Any] = {
        "format": STITCH_FORMAT,
        "visit": visit,
        "config_digest": digest,
        "input_fingerprint": fingerprint,
        "status": "error" if error else "ok",
        "error": error,
        "heading_deg": None if heading_deg is None else _round(heading_deg),
    }
    if panorama is not None:
        record.update(
            {
                "method": panorama.method,
                "width": int(panorama.image.shape[1]),
                "height": int(panorama.image.shape[0]),
                "px_per_deg": _round(panorama.px_per_deg),
                "heading_left_deg": _round(panorama.heading_left_deg),
                "image_yaw_deg": [_round(v) for v in panorama.image_yaw_deg],
                "loop_residual_deg": _round(panorama.loop_residual_deg),
                "warnings": list(panorama.warnings),
                "closes_circle": bool(panorama.closes_circle),
                "weight": _round(panorama.weight),
            }
        )
    return record


def panorama_from_record(record: dict[str, Any], image: np.ndarray, valid: np.ndarray) -> Panorama:
    """Rebuild a :class:`Panorama` from its record and PNG pixels."""
    if image.shape != (record["height"], record["width"]):
        raise ValueError("panorama PNG does not match its record")
    return Panorama(
        visit=record["visit"],
        image=image,
        valid=valid,
        px_per_deg=float(record["px_per_deg"]),
        heading_left_deg=float(record["heading_left_deg"]),
        image_yaw_deg=tuple(float(v) for v in record["image_yaw_deg"]),
        loop_residual_deg=float(record["loop_residual_deg"]),
        method=str(record["method"]),
        warnings=tuple(str(w) for w in record["warnings"]),
        closes_circle=bool(record.get("closes_circle", True)),
        weight=float(record.get("weight", 1.0)),
    )


def exits_record(
    visit: str, exits: Exits | None, error: str | None, digest: str, fingerprint: str
) -> dict[str, Any]:
    """The JSON record of one visit's exits."""
    record: dict[str, Any] = {
        "format": EXITS_FORMAT,
        "visit": visit,
        "config_digest": digest,
        "input_fingerprint": fingerprint,
        "status": "error" if error else "ok",
        "error": error,
    }
    if exits is not None:
        record.update(
            {
                "method": exits.method,
                "entry_heading_deg": None
                if exits.entry_heading_deg is None
                else _round(exits.entry_heading_deg),
                "count": exits.count,
                "dead_end": exits.dead_end,
                "exits": [
                    {
                        "heading_deg": _round(e.heading_deg),
                        "confidence": _round(e.confidence),
                        "width_deg": _round(e.width_deg),
                        "clock": None if e.clock is None else _round(e.clock),
                    }
                    for e in exits.exits
                ],
                "profile": [round(float(v), 4) for v in exits.profile],
            }
        )
    return record


def exits_from_record(record: dict[str, Any]) -> Exits:
    """Rebuild :class:`Exits` from its record."""
    entry = record["entry_heading_deg"]
    return Exits(
        visit=record["visit"],
        exits=tuple(
            Exit(
                float(e["heading_deg"]),
                float(e["confidence"]),
                float(e["width_deg"]),
                None if e["clock"] is None else float(e["clock"]),
            )
            for e in record["exits"]
        ),
        entry_heading_deg=None if entry is None else float(entry),
        profile=np.asarray(record["profile"], dtype=np.float32),
        method=str(record["method"]),
    )


def read_json(path: Any) -> dict[str, Any] | None:
    """A record of pipetopo's own as a dict, or None where it is missing or damaged (then the
    visit is recomputed); nested too deep for ``json`` (RecursionError) counts as damaged."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return data if isinstance(data, dict) else None


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def encode_png(panorama: Panorama, grey: np.ndarray | None = None) -> bytes:
    """The panorama's PNG bytes: 8-bit grey + alpha (colour type 4), alpha 255 where valid;
    ``grey`` its 8 bits where the caller has them (:func:`quantise_grey`).

    Written here rather than by ``cv2.imencode`` (which writes BGRA, grey three times): rows
    filtered "Up" (each minus the row above), deflated by ISA-L at level ``PNG_LEVEL`` (about
    zlib level 1's size in a quarter of its time, docs/speed.md). Lossless and deterministic
    for one ISA-L version; OpenCV decodes it as the same BGRA pixels as :func:`panorama_png`,
    so :func:`read_panorama_png` reads both, and PNGs deflated otherwise (records written by
    earlier versions) read back the same.
    """
    height, width = panorama.image.shape
    raw = _interleaved(panorama, grey).reshape(height, 2 * width)
    rows = np.empty((height, 1 + 2 * width), dtype=np.uint8)
    rows[:, 0] = 2  # PNG filter type 2, "Up" (uint8 differences wrap modulo 256, as PNG wants)
    rows[0, 1:] = raw[0]
    np.subtract(raw[1:], raw[:-1], out=rows[1:, 1:])
    header = struct.pack(">IIBBBBB", width, height, 8, 4, 0, 0, 0)
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            *_png_chunk(b"IHDR", header),
            *_png_chunk(b"IDAT", isal_zlib.compress(rows, PNG_LEVEL)),
            *_png_chunk(b"IEND", b""),
        ]
    )


def _png_chunk(kind: bytes, data: bytes) -> tuple[bytes, ...]:
    """A PNG chunk's four parts: length, type, data, CRC-32 of type and data."""
    crc = isal_zlib.crc32(data, isal_zlib.crc32(kind))
    return struct.pack(">I", len(data)), kind, data, struct.pack(">I", crc)
