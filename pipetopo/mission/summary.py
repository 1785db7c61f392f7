"""What ``pipetopo inspect`` reports of a mission: one record per visit and per log."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from pipetopo.mission.model import Mission


@dataclass(frozen=True)
class VisitSummary:
    """One visit as the inspect table shows it (times s, heading degrees, distance m)."""

    name: str
    images: int
    width: int
    height: int
    start_s: float | None
    duration_s: float | None
    heading_deg: float | None
    distance_m: float | None
    pan_logged: bool


@dataclass(frozen=True)
class LogSummary:
    """One log: its file, variant, time span (s), sample count and mean rate (Hz)."""

    name: str
    source: str
    start_s: float
    end_s: float
    samples: int
    rate_hz: float


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, type, message count, mean rate (Hz) and use (a mission.topics key)."""

    topic: str
    type: str
    messages: int
    rate_hz: float
    use: str


@dataclass(frozen=True)
class MissionSummary:
    """Everything ``pipetopo inspect`` prints."""

    mission: str
    robot: str
    root: str
    form: str
    camera: dict[str, float | int | list[float]]
    yaw_step_deg: float
    visits: tuple[VisitSummary, ...]
    logs: tuple[LogSummary, ...]
    warnings: tuple[str, ...]
    files: tuple[str, ...] = ()
    topics: tuple[TopicSummary, ...] = ()

    def to_dict(self) -> dict:
        return asdict(self)


def summarize(mission: Mission) -> MissionSummary:
    """Summarize a mission for inspection.

    Every image's size and completeness were checked when the mission was read, so the
    summary reads no file.

    Parameters
    ----------
    mission
        The mission.
    """
    visits = []
    for visit in mission.visits:
        start, end = visit.start_time, visit.end_time
        visits.append(
            VisitSummary(
                name=visit.name,
                images=len(visit.frames),
                width=mission.camera.width,
                height=mission.camera.height,
                start_s=start,
                duration_s=(end - start) if start is not None and end is not None else None,
                heading_deg=mission.visit_heading_deg(visit),
                distance_m=mission.distance_since_previous_m(visit),
                pan_logged=any(f.pan_logged for f in visit.frames),
            )
        )
    logs = []
    for name in ("imu", "odometry", "range"):
        log = getattr(mission, name)
        if log is None:
            continue
        start, end = log.span_s
        logs.append(
            LogSummary(
                name=name,
                source=getattr(log, "source", "-"),
                start_s=start,
                end_s=end,
                samples=int(log.t.size),
                rate_hz=log.rate_hz,
            )
        )
    camera = {
        "width": mission.camera.width,
        "height": mission.camera.height,
        "hfov_deg": mission.camera.hfov_deg,
        "fx": mission.camera.fx,
        "fy": mission.camera.fy,
        "cx": mission.camera.cx,
        "cy": mission.camera.cy,
        "distortion": list(mission.camera.distortion),
        "occluded_bottom": mission.camera.occluded_bottom,
    }
    # Bag forms (pipetopo.mission.mcap_read.BagMission) add their form, files and topics.
    topics = tuple(
        TopicSummary(t.topic, t.type, t.messages, t.rate_hz, t.use) for t in getattr(mission, "topics", ())
    )
    return MissionSummary(
        mission=mission.name,
        robot=mission.robot,
        root=str(mission.root),
        form=getattr(mission, "form", "folder"),
        camera=camera,
        yaw_step_deg=mission.capture.yaw_step_deg,
        visits=tuple(visits),
        logs=tuple(logs),
        warnings=mission.warnings,
        files=tuple(getattr(mission, "files", ())),
        topics=topics,
    )
