"""Running stitch and detect_exits over a mission's visits, with records and resumption.

For every visit: ``panoramas/<visit>.png`` (grey, with the valid mask as its alpha channel),
``visits/<visit>.stitch.json`` and ``visits/<visit>.exits.json``; then ``reports/stitch.json``
and ``reports/exits.json`` with the timings. A visit whose records carry the same configuration
digest and input fingerprint (images, pans, camera, heading) is read back, not recomputed. A
visit that cannot be processed gets a record with its error; the other visits go on.

What is returned is built from the records in both cases (values rounded as they are stored,
the panorama quantised to 8 bits as in its PNG), so a resumed run gives exactly what a fresh
run gives.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pipetopo.config import Config, config_to_dict
from pipetopo.errors import PipetopoError
from pipetopo.geometry import detect_exits, stitch
from pipetopo.geometry.detect_exits import Exit, Exits
from pipetopo.geometry.stitch import Panorama
from pipetopo.io import atomic
from pipetopo.io.outputs import OutputFolder
from pipetopo.mission.images import decode_grey
from pipetopo.mission.model import Mission, Visit

# Bump when a change of the algorithms should invalidate records written before it.
GEOMETRY_VERSION = 1
STITCH_FORMAT = "pipetopo.stitch/1"
EXITS_FORMAT = "pipetopo.exits/1"
STAGES = ("stitch", "exits")
DIGITS = 6

Progress = Callable[..., Iterable[Any]]


@dataclass(frozen=True)
class VisitGeometry:
    """What the geometry stages made of one visit.

    Attributes
    ----------
    visit
        The visit's name.
    panorama, exits
        The results, or None where the stage failed (see ``error``) or was not run.
    heading_deg
        IMU heading at capture start (deg, mission frame), or None (headings are then relative
        to the body at capture start).
    error
        Why the visit could not be processed, or None.
    reused
        Whether the results were read back from earlier records.
    seconds
        Time spent on the visit in this run (s; not written to the per-visit records).
    """

    visit: str
    panorama: Panorama | None
    exits: Exits | None
    heading_deg: float | None
    error: str | None
    reused: bool
    seconds: float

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


def input_fingerprint(mission: Mission, visit: Visit, heading_deg: float | None) -> str:
    """Digest of everything of the mission a visit's geometry depends on, image bytes included."""
    hasher = hashlib.sha256()
    hasher.update(json.dumps({
        "camera": config_to_dict(mission.camera),
        "axis_offset_m": mission.capture.axis_offset_m,
        "pans_deg": [float(f.pan_deg) for f in visit.frames],
        "pan_logged": [bool(f.pan_logged) for f in visit.frames],
        "t": [None if f.t is None else repr(float(f.t)) for f in visit.frames],
        "heading_deg": None if heading_deg is None else repr(float(heading_deg)),
    }, sort_keys=True).encode("utf-8"))
    for frame in visit.frames:
        data = frame.source.read_bytes()
        hasher.update(len(data).to_bytes(8, "little"))
        hasher.update(data)
    return hasher.hexdigest()[:32]


# ---------------------------------------------------------------------------------------------
# Records: what is written, and the results rebuilt from it
# ---------------------------------------------------------------------------------------------


def quantise(image: np.ndarray) -> np.ndarray:
    """The float image as its 8-bit PNG holds it (0..1 in steps of 1/255)."""
    return (np.clip(np.rint(image * 255.0), 0, 255) / 255.0).astype(np.float32)


def panorama_png(panorama: Panorama) -> np.ndarray:
    """(H, W, 4) uint8 BGRA: the grey panorama, alpha 255 where valid, 0 elsewhere."""
    grey = np.clip(np.rint(panorama.image * 255.0), 0, 255).astype(np.uint8)
    alpha = np.where(panorama.valid, 255, 0).astype(np.uint8)
    return np.dstack([grey, grey, grey, alpha])


def read_panorama_png(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Image (float32 0..1) and valid mask of a panorama PNG written by :func:`panorama_png`."""
    decoded = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if decoded is None or decoded.ndim != 3 or decoded.shape[2] != 4:
        raise ValueError("not a panorama PNG (grey + alpha)")
    return decoded[:, :, 0].astype(np.float32) / np.float32(255.0), decoded[:, :, 3] > 127


def stitch_record(visit: str, panorama: Panorama | None, error: str | None, heading_deg: float | None,
                  digest: str, fingerprint: str) -> dict[str, Any]:
    """The JSON record of one visit's stitch."""
    record: dict[str, Any] = {
        "format": STITCH_FORMAT, "visit": visit, "config_digest": digest, "input_fingerprint": fingerprint,
        "status": "error" if error else "ok", "error": error,
        "heading_deg": None if heading_deg is None else _round(heading_deg),
    }
    if panorama is not None:
        record.update({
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
        })
    return record


def panorama_from_record(record: dict[str, Any], image: np.ndarray, valid: np.ndarray) -> Panorama:
    """Rebuild a :class:`Panorama` from its record and PNG pixels."""
    if image.shape != (record["height"], record["width"]):
        raise ValueError("panorama PNG does not match its record")
    return Panorama(
        visit=record["visit"], image=image, valid=valid, px_per_deg=float(record["px_per_deg"]),
        heading_left_deg=float(record["heading_left_deg"]),
        image_yaw_deg=tuple(float(v) for v in record["image_yaw_deg"]),
        loop_residual_deg=float(record["loop_residual_deg"]), method=str(record["method"]),
        warnings=tuple(str(w) for w in record["warnings"]),
        closes_circle=bool(record.get("closes_circle", True)), weight=float(record.get("weight", 1.0)),
    )


def exits_record(visit: str, exits: Exits | None, error: str | None, digest: str,
                 fingerprint: str) -> dict[str, Any]:
    """The JSON record of one visit's exits."""
    record: dict[str, Any] = {
        "format": EXITS_FORMAT, "visit": visit, "config_digest": digest, "input_fingerprint": fingerprint,
        "status": "error" if error else "ok", "error": error,
    }
    if exits is not None:
        record.update({
            "method": exits.method,
            "entry_heading_deg": None if exits.entry_heading_deg is None else _round(exits.entry_heading_deg),
            "count": exits.count,
            "dead_end": exits.dead_end,
            "exits": [
                {"heading_deg": _round(e.heading_deg), "confidence": _round(e.confidence),
                 "width_deg": _round(e.width_deg), "clock": None if e.clock is None else _round(e.clock)}
                for e in exits.exits
            ],
            "profile": [round(float(v), 4) for v in exits.profile],
        })
    return record


def exits_from_record(record: dict[str, Any]) -> Exits:
    """Rebuild :class:`Exits` from its record."""
    entry = record["entry_heading_deg"]
    return Exits(
        visit=record["visit"],
        exits=tuple(
            Exit(float(e["heading_deg"]), float(e["confidence"]), float(e["width_deg"]),
                 None if e["clock"] is None else float(e["clock"]))
            for e in record["exits"]
        ),
        entry_heading_deg=None if entry is None else float(entry),
        profile=np.asarray(record["profile"], dtype=np.float32),
        method=str(record["method"]),
    )


def _read_json(path: Any) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _resume(out: OutputFolder, visit: str, stages: Sequence[str], digests: dict[str, str],
            fingerprint: str, heading: float | None) -> VisitGeometry | None:
    """The visit's results from its records, when they are complete and current; else None."""
    records = {}
    for stage in stages:
        record = _read_json(out.visit_record(visit, stage))
        if (record is None or record.get("config_digest") != digests[stage]
                or record.get("input_fingerprint") != fingerprint):
            return None
        records[stage] = record
    stitched = records["stitch"]
    if stitched["status"] != "ok":
        return VisitGeometry(visit, None, None, heading, stitched["error"], True, 0.0)
    try:
        image, valid = read_panorama_png(out.panorama_png(visit).read_bytes())
        panorama = panorama_from_record(stitched, image, valid)
        found = None
        if "exits" in records:
            if records["exits"]["status"] != "ok":
                return VisitGeometry(visit, panorama, None, heading, records["exits"]["error"], True, 0.0)
            found = exits_from_record(records["exits"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return VisitGeometry(visit, panorama, found, heading, None, True, 0.0)


def _compute(mission: Mission, visit: Visit, config: Config, stages: Sequence[str],
             heading: float | None) -> tuple[Panorama | None, Exits | None, str | None]:
    """Stitch (and find exits) for one visit; errors come back as a message."""
    try:
        images = [decode_grey(f.source, "uint8", (mission.camera.width, mission.camera.height),
                              config.mission.max_image_pixels) for f in visit.frames]
        panorama = stitch.run(
            images, visit.pans_deg, mission.camera, heading, config.stitch, visit.name,
            pan_logged=any(f.pan_logged for f in visit.frames), axis_offset_m=mission.capture.axis_offset_m,
            times_s=[f.t for f in visit.frames] if visit.has_times else None,
        )
    except (PipetopoError, ValueError) as err:
        return None, None, str(err)
    panorama = dataclasses.replace(panorama, image=quantise(panorama.image))
    if "exits" not in stages:
        return panorama, None, None
    entry = (0.0 if heading is None else heading) + 180.0
    try:
        return panorama, detect_exits.run(panorama, config.exits, entry), None
    except (PipetopoError, ValueError) as err:
        return panorama, None, str(err)


def process_visits(mission: Mission, config: Config, out: OutputFolder | None,
                   progress: Progress | None = None,
                   stages: Sequence[str] = STAGES) -> list[VisitGeometry]:
    """Stitch every visit's panorama and find its exits, writing and resuming records.

    Parameters
    ----------
    mission
        The mission (images are decoded visit by visit).
    config
        The whole configuration (``stitch`` and ``exits`` sections).
    out
        The output folder; None computes everything in memory and writes nothing.
    progress
        ``progress(items, total=..., desc=...)`` wrapping the visit loop (a progress bar).
    stages
        ``("stitch", "exits")`` (default) or ``("stitch",)``.

    Returns
    -------
    list of VisitGeometry
        One per visit, in visit order; failed visits carry their error.
    """
    stages = tuple(s for s in STAGES if s in stages)
    if "stitch" not in stages:
        raise ValueError(f"stages must include 'stitch', got {stages}")
    digests = config_digests(config)
    visits: Iterable[Visit] = mission.visits
    if progress is not None:
        visits = progress(mission.visits, total=len(mission.visits), desc="geometry")
    results = []
    started = time.perf_counter()
    for visit in visits:
        start = time.perf_counter()
        heading = mission.visit_heading_deg(visit)
        fingerprint = input_fingerprint(mission, visit, heading) if out is not None else ""
        resumed = _resume(out, visit.name, stages, digests, fingerprint, heading) if out is not None else None
        if resumed is not None:
            results.append(dataclasses.replace(resumed, seconds=time.perf_counter() - start))
            continue
        panorama, found, error = _compute(mission, visit, config, stages, heading)
        stitch_error = error if panorama is None else None
        records = {"stitch": stitch_record(visit.name, panorama, stitch_error, heading, digests["stitch"],
                                           fingerprint)}
        if "exits" in stages:
            exits_error = error if found is None else None
            if exits_error is None and found is None:
                exits_error = "no panorama"
            records["exits"] = exits_record(visit.name, found, exits_error, digests["exits"], fingerprint)
        if out is not None:
            if panorama is not None:
                atomic.write_png(out.panorama_png(visit.name), panorama_png(panorama))
            for stage, record in records.items():
                atomic.write_json(out.visit_record(visit.name, stage), record)
        # Return what the records hold, so that fresh and resumed runs agree exactly.
        if panorama is not None:
            panorama = panorama_from_record(records["stitch"], panorama.image, panorama.valid)
        if found is not None:
            found = exits_from_record(records["exits"])
        results.append(VisitGeometry(visit.name, panorama, found, heading, error, False,
                                     time.perf_counter() - start))
    if out is not None:
        total = time.perf_counter() - started
        for stage in stages:
            atomic.write_json(out.stage_report(stage), stage_report(mission, stage, digests[stage], results,
                                                                    total))
    return results


def stage_report(mission: Mission, stage: str, digest: str, results: Sequence[VisitGeometry],
                 seconds_total: float) -> dict[str, Any]:
    """``reports/<stage>.json``: counts, failures and timings of one run."""
    computed = [r for r in results if not r.reused]
    per_visit = []
    for r in results:
        entry: dict[str, Any] = {"visit": r.visit, "status": "error" if r.error else "ok",
                                 "reused": r.reused, "seconds": round(r.seconds, 4)}
        if r.error:
            entry["error"] = r.error
        if stage == "stitch" and r.panorama is not None:
            entry["loop_residual_deg"] = _round(r.panorama.loop_residual_deg)
            entry["warnings"] = list(r.panorama.warnings)
        if stage == "exits" and r.exits is not None:
            entry["count"] = r.exits.count
            entry["headings_deg"] = [_round(h) for h in r.exits.headings_deg]
        per_visit.append(entry)
    compute_seconds = sum(r.seconds for r in computed)
    return {
        "stage": stage,
        "mission": mission.name,
        "config_digest": digest,
        "visits": len(results),
        "computed": len(computed),
        "reused": len(results) - len(computed),
        "failed": sum(1 for r in results if r.error),
        "seconds_total": round(seconds_total, 4),
        "seconds_per_computed_visit": round(compute_seconds / len(computed), 4) if computed else 0.0,
        "per_visit": per_visit,
    }

