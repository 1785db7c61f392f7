"""Reading a mission in the folder form (contract section 1a).

mission.yaml's keys, camera and capture are checked by :mod:`pipetopo.mission.mission_yaml`.
"""

from __future__ import annotations

import itertools
import os
import stat
from pathlib import Path
from typing import Any

from pipetopo.config import MissionConfig, default_config, parse_yaml
from pipetopo.errors import MissionError
from pipetopo.mission import clocks, csvlogs
from pipetopo.mission.bounds import (
    MAX_IMAGES_PER_VISIT,
    MAX_PAN_DEG,
    PIPE_DIAMETER_M,
    burst_direction,
    check_burst_pixels,
    pans_look_like_radians,
    unwrap_pans,
    widest_pan_gap_deg,
)
from pipetopo.mission.images import IMAGE_SUFFIXES, probe_image
from pipetopo.mission.litter import litter_file_name, skipped_folder
from pipetopo.mission.logs import HeadingLog, OdometryLog
from pipetopo.mission.mission_yaml import (
    DEFAULT_LOGS,
    TEXT_KEYS,
    read_header,
    read_log_names,
    read_number,
    read_text,
)
from pipetopo.mission.model import Camera, CaptureSettings, FileImage, Frame, Mission, Visit

MAX_YAML_BYTES = 1_000_000  # mission.yaml is a few hundred bytes
MAX_FRAMES_CSV_BYTES = 10_000_000  # frames.csv: one short row per image
# What marks a mission in the MCAP form (contract section 1b).
MCAP_MARKERS = ("mission.mcap", "metadata.yaml")
LOG_READERS = {"imu": csvlogs.read_imu, "odometry": csvlogs.read_odometry, "range": csvlogs.read_range}


def _regular_file(path: Path, what: str) -> bool:
    """Whether ``path`` is a regular file; False when absent; an error when something else.

    A FIFO or device would block or never end when read, so it is refused by its type.
    """
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return False
    except OSError as err:
        raise MissionError(f"cannot read {what}: {err.strerror or err}", path) from err
    if not stat.S_ISREG(mode):
        raise MissionError(f"{what} is not a regular file (a FIFO, device or folder)", path)
    return True


def _read_yaml_mapping(path: Path) -> dict[str, Any]:
    if not _regular_file(path, "mission.yaml"):
        raise MissionError("mission.yaml not found: this is not a mission folder", path)
    try:
        if path.stat().st_size > MAX_YAML_BYTES:
            raise MissionError(f"mission.yaml is over {MAX_YAML_BYTES} bytes; not a mission file", path)
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise MissionError(f"cannot read mission.yaml: {err}", path) from err
    data = parse_yaml(text, path, MissionError, TEXT_KEYS)
    if not isinstance(data, dict):
        raise MissionError("mission.yaml must be a mapping of keys", path)
    return data


def inside(folder: Path, name: str, what: Path, resolved_folder: Path | None = None) -> Path:
    """Resolve ``name`` within ``folder``, refusing anything that leads out of it.

    Absolute paths, ``..`` and symbolic links pointing outside are refused without being read.
    ``resolved_folder`` (``folder.resolve()``) may be passed to save resolving it per file.
    """
    candidate = Path(name)
    if candidate.is_absolute() or ".." in candidate.parts or name.strip() == "":
        raise MissionError(f"path '{name}' leads outside its folder; refused", what)
    full = folder / candidate
    if len(candidate.parts) == 1 and not full.is_symlink():
        return full  # a plain entry of the folder itself cannot lead out
    try:
        resolved = full.resolve(strict=False)
        root = resolved_folder or folder.resolve(strict=True)
    except (OSError, RuntimeError) as err:
        raise MissionError(f"cannot resolve path '{name}': {err}", what) from err
    if root != resolved and root not in resolved.parents:
        raise MissionError(f"path '{name}' leads outside its folder (a link?); refused", what)
    return full


def _plain_file(entry: os.DirEntry[str] | None) -> bool:
    """Whether a folder entry is a regular file that is not a symbolic link."""
    return entry is not None and not entry.is_symlink() and entry.is_file()


def _read_visit(
    folder: Path, index: int, capture: CaptureSettings, root: Path, resolved_root: Path, found: list[str]
) -> Visit:
    """One visit folder; a warning is appended to ``found`` for images frames.csv leaves out."""
    # One directory scan gives every entry's type, instead of two stat calls per image.
    with os.scandir(folder) as scan:
        entries = {entry.name: entry for entry in scan}
    frames_csv = folder / "frames.csv"
    if "frames.csv" in entries and _regular_file(frames_csv, "frames.csv"):
        if not _plain_file(entries["frames.csv"]):
            inside(root, f"junctions/{folder.name}/frames.csv", frames_csv, resolved_root)
        if frames_csv.stat().st_size > MAX_FRAMES_CSV_BYTES:
            raise MissionError(f"frames.csv is over {MAX_FRAMES_CSV_BYTES} bytes", frames_csv)
        table = csvlogs.CsvTable(frames_csv, numeric_first=False)
        names = table.text("file")
        if len(names) > MAX_IMAGES_PER_VISIT:
            raise MissionError(
                f"{len(names)} images in one visit; at most {MAX_IMAGES_PER_VISIT} (one per "
                "half degree) are held at once",
                frames_csv,
            )
        times = table.times("t") if table.has("t") else None
        pans = table.numbers("pan_deg") if table.has("pan_deg") else None
        if pans is not None:
            _check_pans(pans, table)
            # A pan logged as an angle in [0, 360) crosses 0 mid-burst; the other steps say which way.
            pans = unwrap_pans(pans, direction=burst_direction(pans))
        frames = []
        first_line: dict[str, int] = {}
        for i, name in enumerate(names):
            line = table.line(i)
            if name == "":
                raise MissionError("empty cell in column 'file'", frames_csv, line)
            if name in first_line:
                raise MissionError(
                    f"image '{name}' is listed twice (first on line {first_line[name]})", frames_csv, line
                )
            first_line[name] = line
            if _plain_file(entries.get(name)):
                path = folder / name
            else:
                try:
                    path = inside(folder, name, frames_csv)
                    present = _regular_file(path, f"image '{name}'")
                except MissionError as err:
                    raise MissionError(err.message, frames_csv, line) from err
                if not present:
                    raise MissionError(f"image '{name}' does not exist", frames_csv, line)
            if path.suffix.lower() not in IMAGE_SUFFIXES:
                raise MissionError(f"'{name}' is not a PNG or JPEG file", frames_csv, line)
            logged = pans is not None
            frames.append(
                Frame(
                    index=i,
                    source=FileImage(path),
                    t=float(times[i]) if times is not None else None,
                    pan_deg=float(pans[i]) if logged else i * capture.yaw_step_deg,
                    pan_logged=logged,
                )
            )
        found += _unlisted_images(folder, entries, names)  # after the rows: their own errors first
    else:
        names = sorted(
            n for n in entries if Path(n).suffix.lower() in IMAGE_SUFFIXES and not litter_file_name(n)
        )
        files = []
        for name in names:
            if not _plain_file(entries[name]):
                path = inside(folder, name, folder / name)
                if not _regular_file(path, "image"):
                    continue
            files.append(folder / name)
        if len(files) > MAX_IMAGES_PER_VISIT:
            raise MissionError(
                f"{len(files)} images in one visit; at most {MAX_IMAGES_PER_VISIT} (one per "
                "half degree) are held at once",
                folder,
            )
        frames = [
            Frame(index=i, source=FileImage(p), t=None, pan_deg=i * capture.yaw_step_deg)
            for i, p in enumerate(files)
        ]
    if not frames:
        raise MissionError("visit folder holds no PNG or JPEG images", folder)
    return Visit(name=folder.name, index=index, frames=tuple(frames))


def _unlisted_images(folder: Path, entries: dict[str, os.DirEntry[str]], names: list[str]) -> list[str]:
    """A warning naming the image files of a visit folder that its frames.csv does not list.

    Where frames.csv exists it says which images the visit has (contract 1a: one row per image),
    so the others are left out; a stray ``preview.JPG`` is common, a cut frames.csv is not silent.
    """
    listed = {os.path.normpath(name) for name in names}
    images = [
        name
        for name, entry in entries.items()
        if Path(name).suffix.lower() in IMAGE_SUFFIXES and not name.startswith(".") and entry.is_file()
    ]
    left_out = sorted(name for name in images if name not in listed)
    if not left_out:
        return []
    shown = ", ".join(left_out[:5]) + (f", ... ({len(left_out)} in all)" if len(left_out) > 5 else "")
    return [
        f"junctions/{folder.name}: frames.csv lists {len(images) - len(left_out)} of the "
        f"{len(images)} images; left out: {shown}"
    ]


def _check_pans(pans: Any, table: csvlogs.CsvTable) -> None:
    """Logged pans must lie within a few turns of the body (a servo cannot wind up further)."""
    import numpy as np

    wild = np.flatnonzero(np.abs(pans) > MAX_PAN_DEG)
    if wild.size:
        row = int(wild[0])
        raise MissionError(
            f"column 'pan_deg': {pans[row]:g} is beyond ±{MAX_PAN_DEG:g}° (a camera servo "
            "turns a few times at most)",
            table.path,
            table.line(row),
        )


def load_mission(path: str | Path, config: MissionConfig | None = None) -> Mission:
    """Read a mission folder (contract section 1a).

    Images are not decoded; the first image of every visit has its header read so that a
    size mismatch is found now, not half way through a map.

    Parameters
    ----------
    path
        The mission folder (holding mission.yaml).
    config
        Mission reading options; the defaults when None.

    Returns
    -------
    Mission
        The frozen mission record.

    Raises
    ------
    MissionError
        On anything missing, malformed or inconsistent, naming the file (and line).
    """
    root = Path(path)
    if not root.exists():
        missing = "MCAP file" if root.suffix.lower() == ".mcap" else "mission folder"
        raise MissionError(f"{missing} not found", root)
    from pipetopo.mission import forms  # the bag forms (contract 1b): an .mcap file, a rosbag2 folder

    bag = forms.detect_form(root)
    if bag is not None:
        return forms.load_bag(bag, config)
    if not root.is_dir():
        raise MissionError(
            "a mission is a folder holding mission.yaml, an .mcap file or a rosbag2 folder", root
        )
    yaml_path = root / "mission.yaml"
    data = _read_yaml_mapping(yaml_path)
    settings = config or default_config().mission
    camera, capture = read_header(data, yaml_path, settings)
    diameter = read_number(data, "pipe_diameter_m", "mission", yaml_path, positive=True, default=None)
    if diameter is not None and not PIPE_DIAMETER_M[0] <= diameter <= PIPE_DIAMETER_M[1]:
        raise MissionError(
            f"'pipe_diameter_m' must be {PIPE_DIAMETER_M[0]:g} to {PIPE_DIAMETER_M[1]:g} m "
            f"(service pipes to the largest sewers), got {diameter}",
            yaml_path,
        )
    name = read_text(data, "name", root.resolve().name, yaml_path)
    robot = read_text(data, "robot", "", yaml_path)
    log_names = read_log_names(data, yaml_path)

    junctions = root / "junctions"
    if not junctions.is_dir():
        if any((root / name).exists() for name in MCAP_MARKERS) or any(root.glob("*.mcap")):
            return forms.load_bag(
                forms.MissionForm("mcap-folder", root, tuple(sorted(root.glob("*.mcap"))), yaml_path), config
            )
        raise MissionError("no junctions/ folder", junctions)
    resolved_root = root.resolve()
    folders, skipped = _visit_folders(root, junctions, resolved_root)
    unlisted: list[str] = []
    visits = tuple(
        _read_visit(folder, i, capture, root, resolved_root, unlisted) for i, folder in enumerate(folders)
    )
    order_note = _check_visit_order(visits, junctions)
    _check_visit_images(visits, camera, settings.max_visit_pixels, junctions)
    logs, found = _read_logs(root, yaml_path, log_names, data.get("logs", {}))

    clocks.check_clocks(visits, {log_names[key]: logs.get(key) for key in LOG_READERS}, root)
    found = (
        [f"junctions/{name}: not a visit folder, skipped" for name in skipped] + unlisted + order_note + found
    )
    found += mission_warnings(camera, capture, visits, logs.get("imu"), logs.get("odometry"))
    found += clocks.clock_warnings(visits, {log_names[key]: logs.get(key) for key in ("imu", "odometry")})
    return Mission(
        root=root,
        name=name,
        robot=robot,
        pipe_diameter_m=diameter,
        camera=camera,
        capture=capture,
        visits=visits,
        imu=logs.get("imu"),
        odometry=logs.get("odometry"),
        range=logs.get("range"),
        warnings=tuple(found),
    )


def _visit_folders(root: Path, junctions: Path, resolved_root: Path) -> tuple[list[Path], list[str]]:
    """The visit folders of ``junctions/`` in name order, and the names of litter folders skipped."""
    inside(root, "junctions", junctions, resolved_root)
    folders, skipped = [], []
    for entry in sorted(junctions.iterdir()):
        if not entry.is_dir():
            continue
        if skipped_folder(entry.name):
            skipped.append(entry.name)  # file-manager and archive litter, not a visit
            continue
        inside(root, f"junctions/{entry.name}", entry, resolved_root)
        folders.append(entry)
    if not folders:
        raise MissionError("junctions/ holds no visit folders", junctions)
    return folders, skipped


def _numeric_order_differs(names: list[str]) -> tuple[str, str] | None:
    """Two all-digit visit names whose text order is not their number order ('10' before '2')."""
    numbers = [name for name in names if name.isdigit()]
    for a, b in itertools.pairwise(numbers):
        if int(a) > int(b):
            return a, b
    return None


def _check_visit_order(visits: tuple[Visit, ...], junctions: Path) -> list[str]:
    """Refuse visits whose capture times go backwards in name order; a warning where untimed
    all-digit names sort otherwise as text than as numbers (the return: warnings).

    Contract 1a: visit folders are named so that they sort in time order; name order is the
    visit order every stage uses, so times running against it make a wrong map.
    """
    swapped = _numeric_order_differs([visit.name for visit in visits])
    previous = None
    for visit in visits:
        if not visit.has_times:
            continue
        start, end = visit.start_time, visit.end_time
        if previous is not None and start < previous.end_time:
            pair = _numeric_order_differs([previous.name, visit.name]) or swapped
            hint = (
                f"; the names sort as text ({pair[0]} before {pair[1]}): zero-pad the numbers "
                f"({int(pair[1]):04d}, {int(pair[0]):04d})"
                if pair
                else ""
            )
            raise MissionError(
                f"visits are not in time order: visit {visit.name} (t={start:.9g} to {end:.9g} s) "
                f"starts before visit {previous.name} (t={previous.start_time:.9g} to "
                f"{previous.end_time:.9g} s) ends, yet sorts after it: visit folders are taken "
                f"in name order (contract: named so that they sort in time order){hint}",
                junctions / visit.name,
            )
        previous = visit
    if swapped and not all(visit.has_times for visit in visits):
        return [
            f"junctions/: visit folders are taken in name order, and {swapped[0]} sorts before "
            f"{swapped[1]} as text; without capture times (frames.csv t) the order cannot be "
            f"checked: zero-pad the numbers ({int(swapped[1]):04d}, {int(swapped[0]):04d}) if "
            f"{swapped[1]} came first"
        ]
    return []


def _check_visit_images(visits: tuple[Visit, ...], camera: Camera, budget: int, junctions: Path) -> None:
    """Reject a visit over the pixel budget, or an image whose size is not the camera's."""
    for visit in visits:
        check_burst_pixels(len(visit.frames), camera, budget, junctions / visit.name)
        for frame in visit.frames:
            # Header and last kilobyte only: the size and completeness of every image are
            # known before anything is computed or written.
            size = probe_image(frame.source)
            if size != (camera.width, camera.height):
                raise MissionError(
                    f"image is {size[0]}x{size[1]}, mission.yaml's camera is {camera.width}x{camera.height}",
                    frame.source.name,
                )


def _read_logs(
    root: Path, yaml_path: Path, log_names: dict[str, str], named: dict[str, Any]
) -> tuple[dict[str, Any], list[str]]:
    """Read the logs present; return them by kind and the warnings (logs named but absent, glitches).

    ``named`` is mission.yaml's ``logs`` mapping (empty when it has none).
    """
    logs: dict[str, Any] = {}
    absent: list[str] = []
    glitches: list[str] = []
    for key, reader in LOG_READERS.items():
        log_path = inside(root, log_names[key], yaml_path)
        if _regular_file(log_path, f"the {key} log"):
            logs[key] = reader(log_path, warnings=glitches)
        elif log_names[key] != DEFAULT_LOGS[key]:
            # A name of its own that is not there is a mistake; the default name is only the
            # contract's "these are the defaults", which a recorder may write with no log.
            raise MissionError(f"log file '{log_names[key]}' named in mission.yaml does not exist", log_path)
        elif key in named:
            absent.append(f"{log_names[key]}: named in mission.yaml but absent, the mission has no {key} log")
    return logs, absent + glitches


MAX_LISTED_SHORT = 5  # bursts short of 360° warned one by one; more are one line


def mission_warnings(
    camera: Camera,
    capture: CaptureSettings,
    visits: tuple[Visit, ...],
    imu: HeadingLog | None,
    odometry: OdometryLog | None,
) -> list[str]:
    """Problems that do not stop a mission being read, but that a user should know."""
    found, short, radians = [], [], 0
    step = abs(capture.yaw_step_deg)
    for visit in visits:
        if not visit.has_times:
            if imu is not None or odometry is not None:
                found.append(f"visit {visit.name}: no capture times (frames.csv), logs cannot be tied to it")
        else:
            for log_name, log in (("imu", imu), ("odometry", odometry)):
                if log is not None and not (log.t[0] <= visit.start_time and visit.end_time <= log.t[-1]):
                    found.append(f"visit {visit.name}: not covered by the {log_name} log")
        # Timed or not, logged pans or nominal: the stitcher's rule, before seconds of stitching.
        gap = widest_pan_gap_deg(visit.pans_deg)
        if gap < camera.hfov_deg:
            continue
        count = f"{len(visit.frames)} image{'s' * (len(visit.frames) != 1)}"
        if any(f.pan_logged for f in visit.frames):
            radians += pans_look_like_radians(visit.pans_deg, camera.hfov_deg)
            short.append(f"visit {visit.name}: {count} whose logged pans leave a {gap:.0f}° gap")
        else:
            short.append(f"visit {visit.name}: {count} of {step:g}° steps")
    fov = f"{camera.hfov_deg:.0f}° field of view"
    if len(short) > MAX_LISTED_SHORT:  # one line, not one per visit (132 one-image visits of a bag)
        names = ", ".join(line.split(":")[0].removeprefix("visit ") for line in short[:MAX_LISTED_SHORT])
        found.append(
            f"{len(short)} visits' bursts do not cover 360° with the {fov} ({names}, ...); "
            f"the first, {short[0]}"
        )
    else:
        found += [f"{line} with a {fov} do not cover 360°" for line in short]
    if radians:
        found.append(
            f"{radians} of those visits' frames.csv pan_deg look like radians (read as radians "
            "their pans cover 360°): convert pan_deg to degrees (x 180/pi)"
        )
    if imu is None:
        found.append("no IMU log: headings are relative to each visit's first image")
    if odometry is None:
        found.append("no odometry log: pipe lengths are unknown")
    return found
