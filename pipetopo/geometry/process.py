"""Running stitch and detect_exits over a mission's visits, with records and resumption.

For every visit: ``panoramas/<visit>.png`` (grey, with the valid mask as its alpha channel),
``visits/<visit>.stitch.json`` and ``visits/<visit>.exits.json``; then ``reports/stitch.json``
and ``reports/exits.json`` with the timings. A visit whose records carry the same configuration
digest and input fingerprint (images, pans, camera, heading) is read back, not recomputed. A
visit that cannot be processed gets a record with its error; the other visits go on.

A stitch record names the SHA-256 of its panorama PNG, and an exits record names the panorama
it was found on, both checked on reuse: a run killed between writing a panorama and its record
can never pair a stale record with a new panorama (or the reverse). With a :class:`RecordCache`
the records live in the cache (panoramas named by their hash, so old and new never share a
file) and are linked into ``out``; without one they are read back from ``out`` itself.

What is returned is built from the records in both cases (values rounded as they are stored,
the panorama quantised to 8 bits as in its PNG), so a resumed run gives exactly what a fresh
run gives.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import shutil
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipetopo.config import Config, config_to_dict
from pipetopo.errors import MissionError, PipetopoError
from pipetopo.geometry import detect_exits, parallel, stitch
from pipetopo.geometry.cylinder import _undistorted_extent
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


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class RecordCache:
    """Per-visit records kept across runs, outside any published output version.

    ``visits/<visit>.<stage>.json`` and ``panoramas/<visit>.<sha256[:16]>.png``: a panorama is
    named by its content, so a record can only ever point at the bytes it was written with.
    """

    root: Path

    def record(self, visit: str, stage: str) -> Path:
        return self.root / "visits" / f"{visit}.{stage}.json"

    def panorama(self, visit: str, sha: str) -> Path:
        return self.root / "panoramas" / f"{visit}.{sha[:16]}.png"

    def forget_other_panoramas(self, visit: str, sha: str) -> None:
        """Remove the visit's panoramas that its current record does not name."""
        folder = self.root / "panoramas"
        keep = self.panorama(visit, sha).name
        prefix = f"{visit}."
        for entry in os.scandir(folder):
            rest = entry.name[len(prefix):]
            if (entry.name.startswith(prefix) and entry.name != keep and len(rest) == 20
                    and rest.endswith(".png")):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)


class _Store:
    """Where a visit's records are read and written: the cache, else the output folder."""

    def __init__(self, out: OutputFolder, cache: RecordCache | None):
        self.out, self.cache = out, cache

    def record(self, visit: str, stage: str) -> Path:
        return self.cache.record(visit, stage) if self.cache else self.out.visit_record(visit, stage)

    def panorama(self, visit: str, sha: str) -> Path:
        return self.cache.panorama(visit, sha) if self.cache else self.out.panorama_png(visit)

    def write(self, visit: str, records: dict[str, dict[str, Any]], png: bytes | None) -> None:
        """Panorama first, then the records that name it (each file atomic)."""
        sha = records["stitch"].get("panorama_sha256")
        if png is not None:
            atomic.write_bytes(self.panorama(visit, sha), png)
        for stage, record in records.items():
            atomic.write_json(self.record(visit, stage), record)
        if self.cache is not None and sha:
            self.cache.forget_other_panoramas(visit, sha)

    def export(self, visit: str, stages: Sequence[str], sha: str | None) -> None:
        """Link the visit's current files from the cache into the output folder."""
        if self.cache is None:
            return
        pairs = [(self.cache.record(visit, stage), self.out.visit_record(visit, stage)) for stage in stages]
        if sha:
            pairs.append((self.cache.panorama(visit, sha), self.out.panorama_png(visit)))
        for source, target in pairs:
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(source, target)  # cache files are never changed in place, only replaced
            except FileExistsError:
                os.unlink(target)
                os.link(source, target)
            except OSError:
                shutil.copyfile(source, target)


def _resume(store: _Store, visit: str, stages: Sequence[str], digests: dict[str, str],
            fingerprint: str, heading: float | None) -> tuple[VisitGeometry, str | None] | None:
    """The visit's results from its records, when they are complete and current; else None.

    Also returns the panorama's SHA-256 (None for a failed stitch).
    """
    records = {}
    for stage in stages:
        record = _read_json(store.record(visit, stage))
        if (record is None or record.get("config_digest") != digests[stage]
                or record.get("input_fingerprint") != fingerprint):
            return None
        records[stage] = record
    stitched = records["stitch"]
    if stitched.get("status") != "ok":
        return VisitGeometry(visit, None, None, heading, stitched.get("error"), True, 0.0), None
    sha = stitched.get("panorama_sha256")
    if not isinstance(sha, str) or any(r.get("panorama_sha256") != sha for r in records.values()):
        return None  # an exits record found on another panorama than this stitch record's
    try:
        data = store.panorama(visit, sha).read_bytes()
        if _sha256(data) != sha:
            return None  # the panorama is not the one the record was written with
        image, valid = read_panorama_png(data)
        panorama = panorama_from_record(stitched, image, valid)
        found = None
        if "exits" in records:
            if records["exits"]["status"] != "ok":
                error = records["exits"]["error"]
                return VisitGeometry(visit, panorama, None, heading, error, True, 0.0), sha
            found = exits_from_record(records["exits"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return VisitGeometry(visit, panorama, found, heading, None, True, 0.0), sha


def check_panorama_size(mission: Mission, config: Config) -> None:
    """Refuse, before anything is allocated, a panorama larger than mission.max_image_pixels x 2.

    The panorama is (cylinder height) x round(360 * px_per_deg) pixels; both follow from the
    camera and ``stitch.px_per_deg``, so its size is known before any image is decoded.
    """
    camera = mission.camera
    px_per_deg = config.stitch.px_per_deg or stitch.native_px_per_deg(camera)
    width, px_per_deg = stitch.panorama_width(px_per_deg)
    _, _, y_top, y_bottom = _undistorted_extent(camera)
    scale = px_per_deg * 180.0 / math.pi
    reach = max(-y_top, y_bottom)
    height = 2 * math.ceil(reach * scale) + 1 if math.isfinite(reach) else math.inf
    limit = 2 * config.mission.max_image_pixels
    if not width * height <= limit:
        raise MissionError(
            f"the panoramas would be {width}x{height} pixels, over twice mission.max_image_pixels "
            f"({limit}); set stitch.px_per_deg lower (now {px_per_deg:.3g} px/deg)",
            mission.root / "mission.yaml",
        )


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


def _encode_png(panorama: Panorama) -> bytes:
    ok, encoded = cv2.imencode(".png", panorama_png(panorama))
    if not ok:
        raise ValueError(f"could not encode the panorama of shape {panorama.image.shape} as PNG")
    return encoded.tobytes()


def compute_visit(mission: Mission, config: Config, stages: Sequence[str], index: int,
                  heading: float | None) -> parallel.Computed:
    """One visit's panorama, exits and panorama PNG: the work a worker process does."""
    start = time.perf_counter()
    panorama, found, error = _compute(mission, mission.visits[index], config, stages, heading)
    png = _encode_png(panorama) if panorama is not None else None
    return parallel.Computed(panorama, found, error, png, time.perf_counter() - start)


def process_visits(mission: Mission, config: Config, out: OutputFolder | None,
                   progress: Progress | None = None,
                   stages: Sequence[str] = STAGES, cache: RecordCache | None = None,
                   jobs: int = 1, keep: Callable[[Panorama], Any] | None = None) -> list[VisitGeometry]:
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
    cache
        Where records are resumed from and written (then linked into ``out``); None uses
        ``out`` itself.
    jobs
        Worker processes computing visits (>= 1; 1 computes in this process). Results are
        taken in visit order, so everything returned and written is the same for every value.
    keep
        Reduces each panorama as soon as its visit is done (``kept``); the panorama itself is
        then dropped (``panorama`` None), so memory does not grow with its pixels per visit.

    Returns
    -------
    list of VisitGeometry
        One per visit, in visit order; failed visits carry their error.

    Raises
    ------
    MissionError
        If the panoramas would be too large (checked before any image is decoded).
    """
    stages = tuple(s for s in STAGES if s in stages)
    if "stitch" not in stages:
        raise ValueError(f"stages must include 'stitch', got {stages}")
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    check_panorama_size(mission, config)
    digests = config_digests(config)
    store = _Store(out, cache) if out is not None else None
    started = time.perf_counter()
    with parallel.Runner(mission, config, stages, jobs) as runner:
        finished = _finish_in_order(mission, stages, digests, store, runner)
        if progress is not None:
            finished = progress(finished, total=len(mission.visits), desc="geometry")
        results, entries = [], []
        for result in finished:
            entries.append({stage: visit_entry(result, stage) for stage in stages})
            if keep is not None and result.panorama is not None:
                result = dataclasses.replace(result, panorama=None, kept=keep(result.panorama))
            results.append(result)
    if out is not None:
        total = time.perf_counter() - started
        for stage in stages:
            report = _report(mission, stage, digests[stage], results, [e[stage] for e in entries], total)
            atomic.write_json(out.stage_report(stage), report)
    return results


def _finish_in_order(mission: Mission, stages: tuple[str, ...], digests: dict[str, str],
                     store: _Store | None, runner: parallel.Runner) -> Iterator[VisitGeometry]:
    """Each visit's result in visit order: resumed here, or computed by ``runner`` ahead of use."""
    pending: deque[tuple[Visit, float | None, str, float, Any]] = deque()
    for visit in mission.visits:
        start = time.perf_counter()
        heading = mission.visit_heading_deg(visit)
        fingerprint = input_fingerprint(mission, visit, heading) if store is not None else ""
        resumed = _resume(store, visit.name, stages, digests, fingerprint, heading) if store else None
        if resumed is not None:
            assert store is not None
            store.export(visit.name, stages, resumed[1])
            task: Any = dataclasses.replace(resumed[0], seconds=time.perf_counter() - start)
        else:
            task = runner.submit(visit, heading)
        pending.append((visit, heading, fingerprint, time.perf_counter() - start, task))
        while len(pending) > runner.window:
            yield _finish(store, stages, digests, *pending.popleft())
    while pending:
        yield _finish(store, stages, digests, *pending.popleft())


def _finish(store: _Store | None, stages: tuple[str, ...], digests: dict[str, str], visit: Visit,
            heading: float | None, fingerprint: str, seconds: float, task: Any) -> VisitGeometry:
    """The visit's records written (for a computed visit) and its result built from them."""
    if isinstance(task, VisitGeometry):
        return task
    start = time.perf_counter()
    computed: parallel.Computed = task.result()
    panorama, found, error, png = computed.panorama, computed.exits, computed.error, computed.png
    stitch_error = error if panorama is None else None
    sha = _sha256(png) if png is not None else None
    records = {"stitch": stitch_record(visit.name, panorama, stitch_error, heading, digests["stitch"],
                                       fingerprint)}
    if "exits" in stages:
        exits_error = error if found is None else None
        if exits_error is None and found is None:
            exits_error = "no panorama"
        records["exits"] = exits_record(visit.name, found, exits_error, digests["exits"], fingerprint)
    if sha is not None:
        for record in records.values():
            record["panorama_sha256"] = sha
    if store is not None:
        store.write(visit.name, records, png)
        store.export(visit.name, stages, sha)
    # Return what the records hold, so that fresh and resumed runs agree exactly.
    if panorama is not None:
        panorama = panorama_from_record(records["stitch"], panorama.image, panorama.valid)
    if found is not None:
        found = exits_from_record(records["exits"])
    seconds += computed.seconds + time.perf_counter() - start
    return VisitGeometry(visit.name, panorama, found, heading, error, False, seconds)


def stage_report(mission: Mission, stage: str, digest: str, results: Sequence[VisitGeometry],
                 seconds_total: float) -> dict[str, Any]:
    """``reports/<stage>.json``: counts, failures and timings of one run."""
    return _report(mission, stage, digest, results, [visit_entry(r, stage) for r in results],
                   seconds_total)


def visit_entry(r: VisitGeometry, stage: str) -> dict[str, Any]:
    """One visit's entry in ``reports/<stage>.json`` (taken while its panorama is still held)."""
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
    return entry


def _report(mission: Mission, stage: str, digest: str, results: Sequence[VisitGeometry],
            per_visit: list[dict[str, Any]], seconds_total: float) -> dict[str, Any]:
    computed = [r for r in results if not r.reused]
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
        "warnings": list(mission.warnings),
    }

