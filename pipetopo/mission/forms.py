"""Which form a mission path is, and reading the bag forms into the mission model.

Forms (contract section 1): ``folder`` (mission.yaml + junctions/), ``mcap`` (one .mcap file),
``mcap-folder`` (a folder holding one .mcap, optionally mission.yaml), ``rosbag2`` (metadata.yaml
beside one or more .mcap files, optionally mission.yaml). :func:`load_bag` reads the last three;
:func:`pipetopo.mission.folder.load_mission` dispatches here, so every command takes every form.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipetopo.config import MissionConfig, check_keys, default_config
from pipetopo.errors import MissionError
from pipetopo.mission import bag_logs, bounds, clocks, mission_yaml, rosbag2
from pipetopo.mission.mcap_read import (
    NS,
    BagIndex,
    BagMission,
    TopicInfo,
    camera_from_info,
    embedded_yaml,
    group_visits,
    index_bag,
    resolve_topics,
    visit_names,
)
from pipetopo.mission.mcap_records import MAGIC
from pipetopo.mission.model import Camera, CaptureSettings, Frame, Visit


@dataclass(frozen=True)
class MissionForm:
    """A mission path's form: ``kind``, the root (folder, or the file itself), its MCAP files and
    the mission.yaml beside them (or None)."""

    kind: str
    root: Path
    files: tuple[Path, ...]
    yaml_path: Path | None


def _is_mcap_file(path: Path) -> bool:
    if path.suffix.lower() == ".mcap":
        return True
    try:
        with path.open("rb") as handle:
            return handle.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def detect_form(path: str | Path) -> MissionForm | None:
    """The bag form of ``path``, or None for the folder form (or anything else: the folder
    reader names what is wrong)."""
    root = Path(path)
    if root.is_file():
        return MissionForm("mcap", root, (root,), None) if _is_mcap_file(root) else None
    if not root.is_dir():
        return None
    yaml_path = root / "mission.yaml"
    beside = yaml_path if yaml_path.is_file() else None
    if (root / "junctions").is_dir():
        return None
    if (root / rosbag2.METADATA).is_file():
        return MissionForm("rosbag2", root, tuple(rosbag2.bag_files(root)), beside)
    found = sorted(p for p in root.iterdir() if p.suffix.lower() == ".mcap" and p.is_file())
    if len(found) > 1:
        raise MissionError(
            f"{len(found)} .mcap files ({', '.join(p.name for p in found[:5])}) and no "
            "metadata.yaml: a mission folder holds one .mcap, a rosbag2 folder lists its "
            "files in metadata.yaml",
            root,
        )
    if found:
        return MissionForm("mcap-folder", root, (found[0],), beside)
    if beside is None and any(p.suffix.lower() == ".db3" for p in root.iterdir()):
        raise MissionError(
            "this folder holds .db3 files (a rosbag2 bag in sqlite3 storage) and no metadata.yaml; "
            "pipetopo reads the mcap storage: convert it with `ros2 bag convert`",
            root,
        )
    return None


def load_bag(form: MissionForm, config: MissionConfig | None = None) -> BagMission:
    """Read a mission in a bag form (contract section 1b).

    Raises
    ------
    MissionError
        One line: a damaged file (what and at which byte), a file that is no mission (the
        topics it holds), ambiguous or mistyped topics, undecodable schemas or messages.
    """
    from pipetopo.mission import folder

    config = config or default_config().mission
    if not form.files:
        raise MissionError("no .mcap file found", form.root)
    where = form.files[0] if form.kind != "rosbag2" else form.root
    index = index_bag(list(form.files), config)
    damage = index.damage
    if damage is not None and index.damage_inside:
        raise MissionError(
            f"{damage.message}; {index.damage_inside}: the bag is damaged there, not cut short "
            "where a recording stopped",
            damage.path,
        )
    if damage is not None and not index.topics:
        raise damage
    try:
        chosen, notes = resolve_topics(index, config, where)
    except MissionError as err:
        if damage is not None:
            raise MissionError(f"{damage.message}; before it: {err.message}", damage.path) from err
        raise
    image_role = "image_compressed" if "image_compressed" in chosen else "image_raw"
    if image_role not in chosen or not index.topics[chosen[image_role]].images:
        what = (
            f"not a pipetopo mission: no images on {config.topics.image_compressed} "
            f"(sensor_msgs/msg/CompressedImage) or {config.topics.image_raw} (sensor_msgs/msg/Image); "
            f"topics found: {index.listing()}"
        )
        if damage is not None:
            raise MissionError(f"{damage.message}; before it, {what}", damage.path)
        raise MissionError(what, where)

    data = embedded_yaml(index, where)
    yaml_where = form.yaml_path or where
    if form.yaml_path is not None:
        data = {**data, **folder._read_yaml_mapping(form.yaml_path)}
    check_keys(data, mission_yaml.MISSION_KEYS, "mission.yaml", MissionError, yaml_where)
    if data.get("format", mission_yaml.MISSION_FORMAT) != mission_yaml.MISSION_FORMAT:
        raise MissionError(f"unsupported format {data.get('format')!r}", yaml_where)
    if "logs" in data:
        notes.append("mission.yaml's 'logs' is ignored: a bag's logs are its topics (mission.topics)")
    camera = _camera(data, index, chosen, config, yaml_where, where)

    images = sorted(index.topics[chosen[image_role]].images, key=lambda item: item[0])
    for _, source, size in images:
        if size != (camera.width, camera.height):
            raise MissionError(
                f"image is {size[0]}x{size[1]}, the mission's camera is {camera.width}x{camera.height}",
                source.name,
            )
    groups = _complete_visits(images, index, config, notes)
    _check_bursts(images, groups, camera, config, where)
    visits, capture = _visits(images, groups, data, index, chosen, yaml_where, notes)
    imu, odometry, ranges = _logs(index, chosen, where, notes)
    clocks.check_clocks(visits, clocks.bag_log_names(chosen, imu, odometry, ranges), where)

    diameter = mission_yaml.read_number(
        data, "pipe_diameter_m", "mission", yaml_where, positive=True, default=None
    )
    name = mission_yaml.read_text(
        data, "name", form.root.stem if form.kind == "mcap" else form.root.resolve().name, yaml_where
    )
    found = notes + folder.mission_warnings(camera, capture, visits, imu, odometry)
    named = clocks.bag_log_names(chosen, imu, odometry, None)
    found += clocks.clock_warnings(visits, {key: log for key, log in named.items() if log is not None})
    return BagMission(
        root=form.root,
        name=name,
        robot=mission_yaml.read_text(data, "robot", "", yaml_where),
        pipe_diameter_m=diameter,
        camera=camera,
        capture=capture,
        visits=visits,
        imu=imu,
        odometry=odometry,
        range=ranges,
        warnings=tuple(found),
        form=form.kind,
        files=tuple(str(f) for f in form.files),
        topics=_topic_infos(index, chosen),
    )


def _complete_visits(images: list, index: BagIndex, config: MissionConfig, notes: list[str]) -> list:
    """The visits' ``(start, end)`` image ranges by the gap rule; damage inside the data drops
    the last one (the cut may have shortened it) and is said in ``notes``."""
    groups = group_visits([t for t, _, _ in images], config.visit_gap_s)
    damage = index.damage
    if damage is not None and index.damage_in_data:
        groups = groups[:-1]
        if not groups:
            raise MissionError(f"{damage.message}; no complete visit before it", damage.path)
        # Before the data end record more messages may have followed, so the last visit found
        # may be short: it is left out whether or not the cut fell inside it.
        notes.append(
            f"{damage}: the bag ends there, before its data end record, so any later messages are "
            f"lost; the {len(groups)} complete visits before it are read, and the last visit found, "
            "which the cut may have shortened, is left out"
        )
    elif damage is not None:
        where = (
            "every chunk's own CRC holds: the damage lies outside the messages"
            if "data section CRC" in damage.message
            else "after the last message: every message was read"
        )
        notes.append(f"{damage} ({where})")
    return groups


def _logs(index: BagIndex, chosen: dict[str, str], where: Path, notes: list[str]) -> tuple:
    """The heading, odometry and range logs of the chosen topics (None where absent)."""
    imu = odometry = None
    if "imu" in chosen and index.topics[chosen["imu"]].columns:
        topic = index.topics[chosen["imu"]]
        t, qw, qx, qy, qz, covariance, gyro = (np.frombuffer(c, dtype=np.float64) for c in topic.columns)
        imu = bag_logs.heading_log(
            t, np.stack([qw, qx, qy, qz], axis=1), covariance != -1.0, gyro, topic.name, where, notes
        )
    if "odometry" in chosen and index.topics[chosen["odometry"]].columns:
        topic = index.topics[chosen["odometry"]]
        t, x, y, z = (np.frombuffer(c, dtype=np.float64) for c in topic.columns)
        odometry = bag_logs.odometry_log(t, np.stack([x, y, z], axis=1), topic.name, where, notes)
    series = {
        f"{role[6:]}_m": tuple(np.frombuffer(c, dtype=np.float64) for c in index.topics[name].columns)
        for role, name in chosen.items()
        if role.startswith("range_") and index.topics[name].columns
    }
    return imu, odometry, bag_logs.range_log(series)


def _topic_infos(index: BagIndex, chosen: dict[str, str]) -> tuple[TopicInfo, ...]:
    """Every topic with its type, count, mean rate (Hz, log time) and use."""
    uses = {name: role for role, name in chosen.items()}
    return tuple(
        TopicInfo(
            t.name,
            t.type,
            t.messages,
            (t.messages - 1) * NS / (t.last_ns - t.first_ns) if t.last_ns > t.first_ns else 0.0,
            uses.get(t.name, ""),
        )
        for t in sorted(index.topics.values(), key=lambda t: t.name)
    )


def _camera(
    data: dict[str, Any],
    index: BagIndex,
    chosen: dict[str, str],
    config: MissionConfig,
    yaml_where: Path,
    where: Path,
) -> Camera:
    if "camera" in data:
        camera = mission_yaml.parse_camera(data["camera"], yaml_where)
    elif "camera_info" in chosen and index.topics[chosen["camera_info"]].camera_info is not None:
        camera = camera_from_info(
            index.topics[chosen["camera_info"]].camera_info, chosen["camera_info"], where
        )
        bounds.check_camera(camera, where)  # the folder reader's physical bounds
    else:
        raise MissionError(
            f"no camera: mission.yaml gives none and there is no CameraInfo on "
            f"{config.topics.camera_info}; topics found: {index.listing()}",
            where,
        )
    if camera.width * camera.height > config.max_image_pixels:
        raise MissionError(
            f"camera of {camera.width}x{camera.height} pixels exceeds mission.max_image_pixels "
            f"({config.max_image_pixels})",
            where,
        )
    return camera


def _check_bursts(
    images: list, groups: list[tuple[int, int]], camera: Camera, config: MissionConfig, where: Path
) -> None:
    """The folder reader's bounds on a burst: image count, and pixels held at once."""

    most = bounds.MAX_IMAGES_PER_VISIT
    budget = config.max_visit_pixels
    for number, (start, end) in enumerate(groups):
        count = end - start
        if count > most:
            raise MissionError(
                f"visit {number} (from {images[start][1].name}) has {count} images; at most "
                f"{most} (check mission.visit_gap_s: the gap rule may have merged visits)",
                where,
            )
        bounds.check_burst_pixels(count, camera, budget, where, visit=str(number))


def _visits(
    images: list,
    groups: list[tuple[int, int]],
    data: dict[str, Any],
    index: BagIndex,
    chosen: dict[str, str],
    yaml_where: Path,
    notes: list[str],
) -> tuple[tuple[Visit, ...], CaptureSettings]:
    """The visits, with pans logged (JointState), from the capture pattern, or estimated."""
    pan_t = pan_rad = np.empty(0)
    if "pan" in chosen and index.topics[chosen["pan"]].columns:
        t, values = (np.frombuffer(c, dtype=np.float64) for c in index.topics[chosen["pan"]].columns)
        order = np.argsort(t, kind="stable")
        pan_t, pan_rad = t[order], values[order]
    capture = mission_yaml.parse_capture(data["capture"], yaml_where) if "capture" in data else None
    names = visit_names(index, len(groups))
    visits, logged_steps, estimated = [], [], []
    for number, (start, end) in enumerate(groups):
        members = images[start:end]
        times = np.array([t / NS for t, _, _ in members]) if members else np.empty(0)
        pans = bag_logs.pans_deg(pan_t, pan_rad, times) if pan_t.size else None
        logged = pans is not None
        if logged:
            logged_steps.extend(np.diff(pans).tolist())
            note = bag_logs.partial_pan_note(pan_t, times, chosen["pan"], names[number])
            notes.extend([note] if note else [])
        elif capture is not None:
            pans = np.arange(len(members)) * capture.yaw_step_deg
        else:
            step = 360.0 / len(members)
            estimated.append(step)
            pans = np.arange(len(members)) * step
        frames = tuple(
            Frame(index=i, source=source, t=t_ns / NS, pan_deg=float(pans[i]), pan_logged=logged)
            for i, (t_ns, source, _) in enumerate(members)
        )
        visits.append(Visit(name=names[number], index=number, frames=frames))
    if capture is None:
        if estimated:
            steps = sorted(set(round(s, 3) for s in estimated))
            notes.append(
                "no capture pattern (mission.yaml capture.yaw_step_deg) and no pan topic: the yaw step is "
                "estimated from the images as 360° over each burst's image count "
                f"({', '.join(f'{s:g}°' for s in steps)}), "
                "turning counter-clockwise; give capture.yaw_step_deg if the camera turns the other way"
            )
            step = float(np.median(estimated))
        else:
            step = float(np.median(logged_steps)) if logged_steps else 360.0
            step = step if step != 0.0 else 360.0
        capture = CaptureSettings(yaw_step_deg=step)
    return tuple(visits), capture
