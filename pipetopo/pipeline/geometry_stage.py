"""Running stitch and detect_exits over a mission's visits, writing and resuming records.

Every visit gets its panorama PNG and its records (:mod:`pipetopo.pipeline.records`), then
``reports/stitch.json`` and ``reports/exits.json`` hold the timings. A visit whose records are
current is read back, not recomputed (:mod:`pipetopo.pipeline.resume`); the others are
computed here or in worker processes (:mod:`pipetopo.pipeline.parallel`). A visit that cannot
be processed gets a record with its error; the other visits go on.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipetopo.config import Config
from pipetopo.errors import MissionError, PipetopoError
from pipetopo.geometry import detect_exits, stitch, turn_direction
from pipetopo.geometry.cylinder import _undistorted_extent
from pipetopo.geometry.detect_exits import Exits
from pipetopo.geometry.stitch import Panorama
from pipetopo.io import atomic
from pipetopo.io.outputs import OutputFolder
from pipetopo.io.workers import WorkerPool
from pipetopo.mission.images import decode_grey
from pipetopo.mission.model import Mission, Visit
from pipetopo.pipeline import parallel
from pipetopo.pipeline.records import (
    PackedPanorama,
    VisitGeometry,
    config_digests,
    encode_png,
    exits_from_record,
    exits_record,
    input_fingerprint,
    panorama_from_record,
    quantise_grey,
    sha256_hex,
    stitch_record,
)
from pipetopo.pipeline.resume import RecordCache, Store, resume
from pipetopo.pipeline.stage_reports import stage_report, visit_entry

STAGES = ("stitch", "exits")

Progress = Callable[..., Iterable[Any]]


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


@dataclass(frozen=True)
class Computed:
    """One visit computed (in a worker or here): what its records hold, and the files to write.

    ``panorama`` and ``exits`` are rebuilt from ``records`` (None where failed; the panorama
    also None when ``reduce`` made ``kept`` of it), ``png`` and ``sha`` the panorama PNG and
    its SHA-256 (None without a panorama), ``entries`` the visit's report entries per stage
    (their ``seconds`` filled in by the caller), ``seconds`` the time the work took (s).
    """

    panorama: Panorama | None
    exits: Exits | None
    error: str | None
    records: dict[str, dict[str, Any]]
    png: bytes | None
    sha: str | None
    kept: Any
    entries: dict[str, dict[str, Any]]
    seconds: float


def _read_images(visit: Visit) -> list[bytes | None]:
    """Each frame's encoded bytes, read once for the fingerprint and the decoder.

    None where the source decodes itself (a raw ROS Image message) or cannot be read: the
    decoder and the fingerprint then read it themselves and say what is wrong.
    """
    found: list[bytes | None] = []
    for frame in visit.frames:
        try:
            found.append(None if hasattr(frame.source, "decode_grey") else frame.source.read_bytes())
        except OSError:
            found.append(None)
    return found


def _stitch(
    mission: Mission,
    visit: Visit,
    config: Config,
    heading: float | None,
    data: Sequence[bytes | None] | None = None,
) -> tuple[Panorama | None, np.ndarray | None, str | None]:
    """One visit's panorama, quantised as its PNG holds it, with those (H, W) uint8 grey levels;
    errors come back as a message."""
    try:
        images = [
            decode_grey(
                f.source,
                "uint8",
                (mission.camera.width, mission.camera.height),
                config.mission.max_image_pixels,
                data=None if data is None else data[i],
            )
            for i, f in enumerate(visit.frames)
        ]
        panorama = stitch.run(
            images,
            visit.pans_deg,
            mission.camera,
            heading,
            config.stitch,
            visit.name,
            pan_logged=any(f.pan_logged for f in visit.frames),
            axis_offset_m=mission.capture.axis_offset_m,
            times_s=[f.t for f in visit.frames] if visit.has_times else None,
        )
    except (PipetopoError, ValueError) as err:
        return None, None, str(err)
    image, grey = quantise_grey(panorama.image)
    return dataclasses.replace(panorama, image=image), grey, None


def _exits(panorama: Panorama, config: Config, heading: float | None) -> tuple[Exits | None, str | None]:
    """The panorama's exits (the pipe behind the robot at ``heading`` + 180°), or why not."""
    entry = (0.0 if heading is None else heading) + 180.0
    try:
        return detect_exits.run(panorama, config.exits, entry), None
    except (PipetopoError, ValueError) as err:
        return None, str(err)


@dataclass(frozen=True)
class Stitched:
    """A visit stitched, its PNG made: the first half of :func:`compute_visit`.

    ``remote`` says the second half (:func:`finish_visit`: exits, records, ``reduce``) has
    work a worker can do with the panorama :meth:`packed` for the pipe; ``seconds`` is the
    time taken so far (s); ``grey`` the panorama's 8 bits (None once packed).
    """

    visit: str
    heading: float | None
    panorama: Panorama | PackedPanorama | None
    error: str | None
    png: bytes | None
    sha: str | None
    digests: dict[str, str]
    fingerprint: str
    reduce: Callable[[Panorama], Any] | None
    remote: bool
    seconds: float
    grey: np.ndarray | None = None

    def packed(self) -> Stitched:
        """The same, its panorama as 8-bit grey and a bit mask (a quarter of the bytes)."""
        panorama = self.panorama
        packed = PackedPanorama.of(panorama, self.grey) if panorama is not None else None
        return dataclasses.replace(self, panorama=packed, grey=None)


def stitch_visit(
    mission: Mission,
    config: Config,
    stages: Sequence[str],
    visit: Visit,
    heading: float | None,
    digests: dict[str, str],
    fingerprint: str | None,
    reduce: Callable[[Panorama], Any] | None = None,
) -> Stitched:
    """The first half of :func:`compute_visit`: images read, fingerprinted, decoded and
    stitched, the panorama's PNG and hash made.

    ``mission`` needs only its camera and capture settings; ``fingerprint`` None has it
    computed here from the image bytes the decoder reads anyway. ``reduce`` (picklable), when
    given, turns the panorama into what the caller keeps, where it is computed, so its pixels
    never travel.
    """
    start = time.perf_counter()
    data = _read_images(visit)
    if fingerprint is None:
        fingerprint = input_fingerprint(mission, visit, heading, data)
    panorama, grey, error = _stitch(mission, visit, config, heading, data)
    png = encode_png(panorama, grey) if panorama is not None else None
    sha = sha256_hex(png) if png is not None else None
    remote = panorama is not None and "exits" in stages
    return Stitched(
        visit.name,
        heading,
        panorama,
        error,
        png,
        sha,
        digests,
        fingerprint,
        reduce,
        remote,
        time.perf_counter() - start,
        grey,
    )


def finish_visit(mission: Mission, config: Config, stages: Sequence[str], done: Stitched) -> Computed:
    """The second half of :func:`compute_visit`: exits found, records built, ``reduce`` applied.

    A worker runs it for a visit stitched by the run's own process when workers are used, so
    that process never imports what finding exits needs (scipy.signal, docs/speed.md).
    """
    start = time.perf_counter()
    panorama = done.panorama.unpack() if isinstance(done.panorama, PackedPanorama) else done.panorama
    found, error = None, done.error
    if panorama is not None and "exits" in stages:
        found, error = _exits(panorama, config, done.heading)
    visit, heading = done.visit, done.heading
    records = _records(
        visit, stages, panorama, found, error, heading, done.digests, done.fingerprint, done.sha
    )
    # What the records hold, so that fresh and resumed runs agree exactly.
    if panorama is not None:
        panorama = panorama_from_record(records["stitch"], panorama.image, panorama.valid)
    if found is not None:
        found = exits_from_record(records["exits"])
    made = VisitGeometry(visit, panorama, found, heading, error, False, 0.0)
    entries = {stage: visit_entry(made, stage) for stage in stages}
    kept = None
    if done.reduce is not None and panorama is not None:
        kept, panorama = done.reduce(panorama), None
    seconds = done.seconds + time.perf_counter() - start
    return Computed(panorama, found, error, records, done.png, done.sha, kept, entries, seconds)


def compute_visit(mission: Mission, config: Config, stages: Sequence[str], *args: Any) -> Computed:
    """One visit's geometry, its records, PNG and hash: the work a worker process does.

    :func:`stitch_visit` (whose arguments follow ``stages``) then :func:`finish_visit`.
    """
    return finish_visit(mission, config, stages, stitch_visit(mission, config, stages, *args))


def _records(
    visit: str,
    stages: Sequence[str],
    panorama: Panorama | None,
    found: Exits | None,
    error: str | None,
    heading: float | None,
    digests: dict[str, str],
    fingerprint: str,
    sha: str | None,
) -> dict[str, dict[str, Any]]:
    """The visit's stitch (and exits) records."""
    stitch_error = error if panorama is None else None
    records = {
        "stitch": stitch_record(visit, panorama, stitch_error, heading, digests["stitch"], fingerprint)
    }
    if "exits" in stages:
        exits_error = error if found is None else None
        if exits_error is None and found is None:
            exits_error = "no panorama"
        records["exits"] = exits_record(visit, found, exits_error, digests["exits"], fingerprint)
    if sha is not None:
        for record in records.values():
            record["panorama_sha256"] = sha
    return records


def process_visits(
    mission: Mission,
    config: Config,
    out: OutputFolder | None,
    progress: Progress | None = None,
    stages: Sequence[str] = STAGES,
    cache: RecordCache | None = None,
    jobs: int = 1,
    keep: Callable[[Any], Any] | None = None,
    reduce: Callable[[Panorama], Any] | None = None,
    pool: WorkerPool | None = None,
    on_idle: Callable[[], None] | None = None,
) -> list[VisitGeometry]:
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
        Processes computing visits (>= 1, this one included; 1 computes here alone). Results
        are taken in visit order, so everything returned and written is the same for every value.
    keep
        Reduces each panorama as soon as its visit is done (``kept``); the panorama itself is
        then dropped (``panorama`` None), so memory does not grow with its pixels per visit.
        Called here, in visit order.
    reduce
        With ``keep``: a picklable function applied to the panorama where it is computed (a
        worker), so only its result travels; ``keep`` then receives ``reduce(panorama)``.
    pool
        Workers started already (``workers.PIPELINE_SETUP``, build-map), used in place of ``jobs - 1``
        new ones when the mission is long enough for workers; their owner shuts them down.
    on_idle
        Called once, the first time this process would wait for a worker's result (never with
        one process): usually at the end, once it has submitted every visit; earlier if more
        than the runner's window of results are held unfinished (a worker slow to start on a
        long mission). build-map imports the modules of its end there, not before its first
        visit (docs/speed.md, sixth pass).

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
    store = Store(out, cache) if out is not None else None
    started = time.perf_counter()
    # What new workers import before their first visit (parallel.WARM): find_peaks for exits,
    # identification for build-map's describe_visit.
    warm = "stitch" if "exits" not in stages else "build-map" if keep and reduce else "geometry"
    split = (stitch_visit, finish_visit)
    with parallel.Runner(mission, config, stages, jobs, warm=warm, pool=pool, split=split) as runner:
        reducing = reduce if keep else None
        finished = _finish_in_order(mission, stages, digests, store, runner, reducing, on_idle)
        if progress is not None:
            finished = progress(finished, total=len(mission.visits), desc="geometry")
        results, entries = [], []
        for result, entry in finished:
            entries.append(entry)
            if keep is not None and (result.panorama is not None or result.kept is not None):
                reduced = result.kept
                if result.panorama is not None:
                    reduced = reduce(result.panorama) if reduce is not None else result.panorama
                result = dataclasses.replace(result, panorama=None, kept=keep(reduced))
            results.append(result)
    _check_turn_direction(mission, config, entries)
    if out is not None:
        total = time.perf_counter() - started
        for stage in stages:
            report = stage_report(mission, stage, digests[stage], results, [e[stage] for e in entries], total)
            atomic.write_json(out.stage_report(stage), report)
    return results


Finished = tuple[VisitGeometry, dict[str, dict[str, Any]]]


def _check_turn_direction(
    mission: Mission, config: Config, entries: Sequence[dict[str, dict[str, Any]]]
) -> None:
    """Refuse a mission whose camera pans turn the other way than logged (HOSTILE H1): most
    bursts' pairs fail at the logged steps and match at the reversed ones
    (:mod:`pipetopo.geometry.turn_direction`; only such visits' images are decoded again)."""
    stitched = [
        (v, e["stitch"]["warnings"])
        for v, e in zip(mission.visits, entries, strict=True)
        if "warnings" in e["stitch"]
    ]
    failing = [
        v
        for v, w in stitched
        if turn_direction.unreliable_share(w, len(v.frames)) >= turn_direction.MIN_UNRELIABLE_SHARE
    ]
    if len(failing) <= turn_direction.MISSION_SHARE * len(stitched):
        return
    size, limit = (mission.camera.width, mission.camera.height), config.mission.max_image_pixels
    checks = {
        v.name: turn_direction.check_steps(
            [decode_grey(f.source, "uint8", size, limit) for f in v.frames],
            v.pans_deg,
            mission.camera,
            config.stitch,
        )
        for v in failing
    }
    if any(f.pan_logged for v in failing for f in v.frames):
        where = mission.root / "junctions" / failing[0].name / "frames.csv"
        fix = "the logged pans (frames.csv pan_deg) turn the other way: negate them"
        if not where.is_file():
            where, fix = mission.root, "the logged pans (the pan topic) turn the other way: negate them"
    else:
        step = mission.capture.yaw_step_deg
        where, fix = (
            mission.root / "mission.yaml",
            f"capture.yaw_step_deg turns the other way: set it to {-step:g}",
        )
    message = turn_direction.mission_message(checks, len(stitched), fix)
    if message is not None:
        raise MissionError(message, where)


def _finish_in_order(
    mission: Mission,
    stages: tuple[str, ...],
    digests: dict[str, str],
    store: Store | None,
    runner: parallel.Runner,
    reduce: Callable[[Panorama], Any] | None,
    idle: Callable[[], None] | None = None,
) -> Iterator[Finished]:
    """Each visit's result and report entries in visit order: resumed here, or computed by
    ``runner`` (a worker, or here when none has room) ahead of use; ``idle`` called once, before
    the first wait for a result not done. While ``idle`` is to come, the last visits may queue
    deeper in the workers (``parallel.END_QUEUED_PER_WORKER``): this process idles sooner, and
    its ``idle`` work overlaps theirs."""
    pending: deque[tuple[Visit, float | None, float, Any]] = deque()
    last = parallel.END_QUEUED_PER_WORKER * (runner.jobs - 1)
    for index, visit in enumerate(mission.visits):
        start = time.perf_counter()
        heading = mission.visit_heading_deg(visit)
        resumed, fingerprint = None, None if store is not None else ""
        # Without a record to compare, the fingerprint is left to the computing process, which
        # reads the image bytes anyway (read and hashed once, not twice).
        if store is not None and store.has_records(visit.name, stages):
            fingerprint = input_fingerprint(mission, visit, heading)
            resumed = resume(store, visit.name, stages, digests, fingerprint, heading)
        if resumed is not None:
            assert store is not None
            store.export(visit.name, stages, resumed[1])
            task: Any = parallel.Done(dataclasses.replace(resumed[0], seconds=time.perf_counter() - start))
        else:
            near_end = idle is not None and len(mission.visits) - index <= last
            spare = parallel.END_QUEUED_PER_WORKER if near_end else 0
            task = runner.submit(visit, heading, digests, fingerprint, reduce, spare=spare)
        pending.append((visit, heading, time.perf_counter() - start, task))
        # Finish whatever is ready; wait for the oldest only when too many are held.
        while pending and (pending[0][3].done() or len(pending) > runner.window):
            idle = _before_wait(pending[0][3], idle)
            yield _finish(stages, store, *pending.popleft())
    while pending:
        idle = _before_wait(pending[0][3], idle)
        yield _finish(stages, store, *pending.popleft())


def _before_wait(task: Any, idle: Callable[[], None] | None) -> Callable[[], None] | None:
    """``idle()`` if ``task`` is not done (this process would wait for it); what is left to call."""
    if idle is None or task.done():
        return idle
    idle()
    return None


def _finish(
    stages: tuple[str, ...],
    store: Store | None,
    visit: Visit,
    heading: float | None,
    seconds: float,
    task: Any,
) -> Finished:
    """The visit's files written (for a computed visit) and its result."""
    start = time.perf_counter()
    done = task.result()
    if isinstance(done, VisitGeometry):
        return done, {stage: visit_entry(done, stage) for stage in stages}
    computed: Computed = done
    if store is not None:
        store.write(visit.name, computed.records, computed.png)
        store.export(visit.name, stages, computed.sha)
    seconds += computed.seconds + time.perf_counter() - start
    result = VisitGeometry(
        visit.name, computed.panorama, computed.exits, heading, computed.error, False, seconds, computed.kept
    )
    entries = {stage: {**entry, "seconds": round(seconds, 4)} for stage, entry in computed.entries.items()}
    return result, entries
