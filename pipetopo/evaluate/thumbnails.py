"""The report's panorama strip: small JPEG thumbnails of visit panoramas with their exits drawn.

Reads the build-map output folder (``panoramas/<visit>.png``, ``visits/<visit>.stitch.json`` and
``visits/<visit>.exits.json``, written by :mod:`pipetopo.pipeline.records`). A panorama column
``x`` looks at mission-frame heading ``heading_left_deg - x / px_per_deg`` (stitch record), so a
heading ``h`` sits at column ``(heading_left_deg - h) mod 360 * px_per_deg``. Detected exits are
drawn as solid ticks, the exits of the layout node the visit should be at (moved into the map's
frame by the registration, then into the panorama's by the heading drift the map removed from
that visit) as dashed ones. The strip is capped: the wrong visits first, then an
even sample of the rest, so a 2,000-visit mission stays a small page.
"""

from __future__ import annotations

import base64
import io
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image

from pipetopo.layout import Layout, wrap_deg

# The per-visit records are read as the resuming stage reads them (None when absent or broken).
from pipetopo.pipeline.records import read_json

MAX_THUMBNAILS = 40
THUMB_WIDTH = 320
JPEG_QUALITY = 70
# Panoramas are made by build-map (~1000 x 240 px); anything far larger is not one of them.
MAX_PANORAMA_PIXELS = 40_000_000
UNCOVERED_GREY = 215
DETECTED_BGR = (40, 40, 214)  # red: detected exits
LAYOUT_BGR = (157, 157, 42)  # teal: the layout node's exits, after registration


def pick_visits(rows: list[dict[str, Any]], limit: int = MAX_THUMBNAILS) -> list[dict[str, Any]]:
    """The visit rows to show: wrong ones first (in mission order), then an even sample of the
    others, at most ``limit`` in all."""
    wrong = [r for r in rows if r.get("correct") is False][:limit]
    rest = [r for r in rows if r.get("correct") is not False]
    room = limit - len(wrong)
    if room <= 0 or not rest:
        return wrong
    if len(rest) <= room:
        return wrong + rest
    step = len(rest) / room
    return wrong + [rest[int(k * step)] for k in range(room)]


def _read_panorama(path: Path) -> np.ndarray | None:
    """(H, W) uint8 grey panorama, or None when absent, unreadable or implausibly large."""
    try:
        data = path.read_bytes()
        with Image.open(io.BytesIO(data)) as probe:
            width, height = probe.size
    except (OSError, ValueError):
        return None
    if width * height > MAX_PANORAMA_PIXELS:
        return None
    # Decoded from bytes, not cv2.imread: a path that is not UTF-8 (a str with lone
    # surrogates) makes cv2.imread crash the process (segfault, OpenCV 4.x).
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or not image.size:
        return None
    if image.ndim == 3 and image.shape[2] == 4:
        # build-map's panoramas carry what no image covered as alpha 0: shown a light grey, not black.
        grey = cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
        return np.where(image[:, :, 3] > 127, grey, np.uint8(UNCOVERED_GREY))
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image.astype(np.uint8) if image.dtype != np.uint8 else image


def _column(heading_deg: float, heading_left_deg: float, px_per_deg: float) -> float:
    return ((heading_left_deg - heading_deg) % 360.0) * px_per_deg


def _dashed_vline(image: np.ndarray, x: int, colour: tuple[int, int, int], dash: int = 6) -> None:
    for y in range(0, image.shape[0], 2 * dash):
        cv2.line(image, (x, y), (x, min(y + dash, image.shape[0] - 1)), colour, 2)


def _wrap180(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def frame_correction_deg(
    map_visit: dict[str, Any] | None, stitch: dict[str, Any], record: dict[str, Any]
) -> float:
    """Degrees the map turned this visit's headings by (map frame = panorama frame + this).

    The panorama and its exits record are in the raw heading frame of the visit; build-map
    removes heading drift per visit, so a map heading sits this far from the panorama's. Taken
    from the two visit headings where both are known, else from the exits (same count, same
    order: the map's are the record's, corrected), else 0.
    """
    if not map_visit:
        return 0.0
    if map_visit.get("heading_deg") is not None and stitch.get("heading_deg") is not None:
        return _wrap180(float(map_visit["heading_deg"]) - float(stitch["heading_deg"]))
    raw = [float(e["heading_deg"]) for e in record.get("exits") or [] if e.get("heading_deg") is not None]
    mapped = [float(h) for h in map_visit.get("exits_deg") or [] if h is not None]
    if raw and len(raw) == len(mapped):
        angles = np.radians([m - r for m, r in zip(mapped, raw, strict=True)])
        return math.degrees(math.atan2(float(np.mean(np.sin(angles))), float(np.mean(np.cos(angles)))))
    return 0.0


def marks(
    stitch: dict[str, Any],
    record: dict[str, Any],
    expected_deg: list[float],
    map_visit: dict[str, Any] | None,
) -> tuple[list[float], list[float]]:
    """(detected, expected) exit columns (fractional, full-size panorama pixels).

    ``expected_deg`` are map-frame headings; they are turned into the panorama's frame by
    :func:`frame_correction_deg` before they are placed.
    """
    px_per_deg, left = float(stitch["px_per_deg"]), float(stitch.get("heading_left_deg") or 0.0)
    correction = frame_correction_deg(map_visit, stitch, record)
    detected = [
        _column(float(e["heading_deg"]), left, px_per_deg)
        for e in record.get("exits") or []
        if e.get("heading_deg") is not None
    ]
    expected = [_column(h - correction, left, px_per_deg) for h in expected_deg]
    return detected, expected


def thumbnail(
    map_dir: Path, visit: str, expected_deg: list[float], map_visit: dict[str, Any] | None = None
) -> tuple[bytes, int, int] | None:
    """(JPEG bytes, width, height) of one visit's panorama with its exits drawn, or None when the
    folder lacks the panorama or its stitch record.

    ``expected_deg``: the exits (map-frame headings) the visit should have seen; ``map_visit``:
    the visit's row of map.json (its headings tell how far the map turned the visit).
    """
    if not visit or Path(visit).name != visit or visit in (".", ".."):
        return None  # a visit name is one path component (a map must not point the page elsewhere)
    image = _read_panorama(map_dir / "panoramas" / f"{visit}.png")
    stitch = read_json(map_dir / "visits" / f"{visit}.stitch.json")
    if image is None or stitch is None or stitch.get("px_per_deg") is None:
        return None
    record = read_json(map_dir / "visits" / f"{visit}.exits.json") or {}
    detected, expected = marks(stitch, record, expected_deg, map_visit)
    scale = THUMB_WIDTH / image.shape[1]
    height = max(int(round(image.shape[0] * scale)), 8)
    small = cv2.resize(image, (THUMB_WIDTH, height), interpolation=cv2.INTER_AREA)
    canvas = cv2.cvtColor(small, cv2.COLOR_GRAY2BGR)
    for column in expected:
        _dashed_vline(canvas, int(round(column * scale)) % THUMB_WIDTH, LAYOUT_BGR)
    for column in detected:
        x = int(round(column * scale)) % THUMB_WIDTH
        cv2.line(canvas, (x, height // 4), (x, 3 * height // 4), DETECTED_BGR, 2)
    ok, encoded = cv2.imencode(".jpg", canvas, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return (encoded.tobytes(), THUMB_WIDTH, height) if ok else None


def expected_exits(row: dict[str, Any], report: dict[str, Any], layout: Layout) -> list[float]:
    """Map-frame headings (deg) of the layout node a visit should be at: its true node, else
    the layout node its map node corresponds to; [] when neither is known or unregistered."""
    reg = report.get("registration") or {}
    node = row.get("true_node") or (report.get("correspondence") or {}).get(str(row.get("node")))
    if node is None or reg.get("rotation_deg") is None or not layout.has_node(str(node)):
        return []
    rotation = float(reg["rotation_deg"])
    return [wrap_deg(h - rotation) for h in layout.exits_deg(str(node))]


def strip_items(
    report: dict[str, Any], map_doc: dict[str, Any], layout: Layout, map_dir: Path | None
) -> list[dict[str, Any]]:
    """The strip's thumbnails: [{visit, row, data_uri, width, height}] (empty without a folder)."""
    if map_dir is None or not (Path(map_dir) / "panoramas").is_dir():
        return []
    map_visits = {str(v.get("visit")): v for v in map_doc.get("visits") or []}
    items = []
    for row in pick_visits(report.get("visits") or []):
        visit = str(row.get("visit"))
        made = thumbnail(Path(map_dir), visit, expected_exits(row, report, layout), map_visits.get(visit))
        if made is None:
            continue
        data, width, height = made
        items.append(
            {
                "visit": visit,
                "row": row,
                "width": width,
                "height": height,
                "data_uri": "data:image/jpeg;base64," + base64.b64encode(data).decode("ascii"),
            }
        )
    return items


def caption(row: dict[str, Any]) -> str:
    """One line under a thumbnail: visit, decision, node (and the true node when wrong)."""
    verdict = "right" if row.get("correct") is True else "WRONG" if row.get("correct") is False else ""
    text = f"{row.get('visit')}: {row.get('decision')} {row.get('node')}"
    if row.get("correct") is False and row.get("true_node") is not None:
        text += f" (truly {row['true_node']})"
    if row.get("similarity") is not None and math.isfinite(float(row["similarity"])):
        text += f", similarity {float(row['similarity']):.2f}"
    return text + (f", {verdict}" if verdict else "")
