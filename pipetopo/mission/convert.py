"""Converting a mission between its forms: folder, MCAP (a file or a folder holding mission.mcap)
and rosbag2 (metadata.yaml beside the .mcap files).

Every output is made in a staging folder (or file) beside the target and renamed into place,
so a failure leaves nothing half written; an existing target is replaced only when asked.
truth.yaml and the layout it names travel with the mission where the target is a folder.
"""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipetopo.config import MissionConfig
from pipetopo.config.strict_yaml import parse_yaml
from pipetopo.errors import MissionError
from pipetopo.io.atomic import replace_path, working_directory_in
from pipetopo.mission import mcap_write, rosbag2
from pipetopo.mission.bag_source import RawBagImage
from pipetopo.mission.images import IMAGE_SUFFIXES, PNG_SIGNATURE
from pipetopo.mission.litter import removable_litter
from pipetopo.mission.model import Mission
from pipetopo.mission.ros_schemas import RIHS01
from pipetopo.mission.targets import TARGETS
from pipetopo.text import first_few

Progress = Callable[[Iterable, int, str], Iterable]


@dataclass(frozen=True)
class Converted:
    """What :func:`convert` wrote: the target, its form, the files and their total size."""

    out: Path
    form: str
    files: tuple[str, ...]
    visits: int
    images: int
    bytes: int


def _number(value: float) -> str:
    """A float as the shortest text that reads back as the same float ('' for NaN)."""
    return "" if value != value else repr(float(value))


def _csv(path: Path, names: list[str], columns: list[np.ndarray]) -> None:
    rows = zip(
        *[[_number(v) for v in np.asarray(c, dtype=np.float64).tolist()] for c in columns], strict=True
    )
    path.write_text(",".join(names) + "\n" + "".join(",".join(r) + "\n" for r in rows), encoding="utf-8")


def _image_file(source: object) -> tuple[str, bytes]:
    """File suffix and bytes of one image: encoded images unchanged, raw ones as lossless PNG."""
    if isinstance(source, RawBagImage):
        message = source.message()
        grey_or_colour = _raw_pixels(message)
        ok, data = cv2.imencode(".png", grey_or_colour, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        if not ok:
            raise MissionError("cannot encode a raw image as PNG", source.name)
        return ".png", data.tobytes()
    data = source.read_bytes()  # type: ignore[attr-defined]
    return (".png" if data.startswith(PNG_SIGNATURE) else ".jpg"), data


def _raw_pixels(message: object) -> np.ndarray:
    """The pixels of a raw Image at full depth (mono8/mono16 grey, rgb8/bgr8 as BGR)."""
    from pipetopo.mission.bag_source import RAW_ENCODINGS

    encoding = str(message.encoding).lower()  # type: ignore[attr-defined]
    channels, depth = RAW_ENCODINGS[encoding]
    width, height, step = int(message.width), int(message.height), int(message.step)  # type: ignore[attr-defined]
    data = np.frombuffer(bytes(message.data), dtype=np.uint8)[: step * height]  # type: ignore[attr-defined]
    rows = data.reshape(height, step)[:, : width * channels * depth]
    if depth == 2:
        order = ">u2" if int(message.is_bigendian) else "<u2"  # type: ignore[attr-defined]
        return np.ascontiguousarray(rows).view(order).reshape(height, width).astype(np.uint16)
    pixels = np.ascontiguousarray(rows).reshape(height, width, channels) if channels == 3 else rows
    return pixels[:, :, ::-1].copy() if encoding == "rgb8" else np.ascontiguousarray(pixels)


def _write_folder(mission: Mission, root: Path, progress: Progress | None) -> tuple[int, int]:
    junctions = root / "junctions"
    junctions.mkdir()
    images = 0
    written = 0
    visits: Iterable = (
        mission.visits if progress is None else progress(mission.visits, len(mission.visits), "convert")
    )
    for visit in visits:
        folder = junctions / visit.name
        folder.mkdir()
        logged = any(f.pan_logged for f in visit.frames)
        lines = ["file,t,pan_deg" if logged else ("file,t" if visit.has_times else "file")]
        for frame in visit.frames:
            suffix, data = _image_file(frame.source)
            name = f"{frame.index:03d}{suffix}"
            (folder / name).write_bytes(data)
            written += len(data)
            images += 1
            row = (
                [name]
                + ([_number(frame.t)] if frame.t is not None else [])
                + ([_number(frame.pan_deg)] if logged else [])
            )
            lines.append(",".join(row))
        (folder / "frames.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    data = mcap_write.mission_yaml_data(mission)
    if mission.imu is not None:
        _csv(root / "imu.csv", ["t", "yaw_rad"], [mission.imu.t, mission.imu.yaw_rad])
    if mission.odometry is not None:
        _csv(root / "odometry.csv", ["t", "distance_m"], [mission.odometry.t, mission.odometry.distance_m])
    if mission.range is not None:
        r = mission.range
        _csv(root / "range.csv", ["t", "front_m", "left_m", "right_m"], [r.t, r.front_m, r.left_m, r.right_m])
    (root / "mission.yaml").write_text(mcap_write.dump_yaml(data), encoding="utf-8")
    return images, written


def _copy_truth(mission: Mission, root: Path) -> None:
    """Copy truth.yaml, and the layout it names when that lies beside it, into ``root``."""
    truth = mission.truth_path
    if truth is None or mission.root.is_file():
        return
    shutil.copyfile(truth, root / "truth.yaml")
    try:
        # The name as written, as evaluate reads it (``layout: 2024-03-02`` is a file name).
        data = parse_yaml(truth.read_text(encoding="utf-8"), truth, MissionError, text_keys=("layout",))
    except (MissionError, OSError, UnicodeDecodeError):
        return
    layout = data.get("layout") if isinstance(data, dict) else None
    if isinstance(layout, str) and "/" not in layout and (truth.parent / layout).is_file():
        shutil.copyfile(truth.parent / layout, root / layout)


def _write_bag(
    mission: Mission,
    root: Path,
    target: str,
    config: MissionConfig,
    options: mcap_write.WriteOptions,
    name: str,
) -> list[mcap_write.WrittenFile]:
    if target == "mcap":
        paths = iter([root / "mission.mcap"])
        options = mcap_write.WriteOptions(options.compression, options.chunk_bytes, 0, options.embed)
    else:
        paths = (root / f"{name}_{i}.mcap" for i in itertools.count())
    files, types = mcap_write.write_mcap(mission, paths, config.topics, options)
    if target == "rosbag2":
        totals: dict[str, int] = {}
        for file in files:
            for topic, count in file.counts.items():
                totals[topic] = totals.get(topic, 0) + count
        text = rosbag2.metadata_yaml(
            [
                {
                    "path": f.path.name,
                    "start_ns": f.start_ns,
                    "end_ns": f.end_ns,
                    "messages": sum(f.counts.values()),
                }
                for f in files
            ],
            [
                {"name": t, "type": types[t], "messages": n, "hash": RIHS01[types[t]]}
                for t, n in totals.items()
            ],
        )
        (root / rosbag2.METADATA).write_text(text, encoding="utf-8")
    return files


def convert(
    mission: Mission,
    out: str | Path,
    target: str,
    config: MissionConfig,
    *,
    options: mcap_write.WriteOptions | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
) -> Converted:
    """Write ``mission`` to ``out`` in form ``target`` (``mcap``, ``rosbag2`` or ``folder``).

    ``--to mcap`` with an ``out`` ending in ``.mcap`` writes that one file (without truth.yaml);
    otherwise a folder holding ``mission.mcap``. ``rosbag2`` writes ``out/<name>_0.mcap`` (more
    with ``split_bytes``) and ``out/metadata.yaml``.

    Raises
    ------
    MissionError
        If the target exists and ``overwrite`` is false, the mission cannot be held by a bag
        faithfully (:func:`pipetopo.mission.mcap_write.check_faithful`), or writing fails.
    """
    if target not in TARGETS:
        raise MissionError(f"unknown target form '{target}'; one of {', '.join(TARGETS)}")
    out = Path(out)
    options = options or mcap_write.WriteOptions()
    check_out(out, Path(mission.root), overwrite)
    if target != "folder":
        mcap_write.check_faithful(mission, config.visit_gap_s, config.topics.image_compressed)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    try:
        os.chmod(staging, 0o755)
        bare = target == "mcap" and out.suffix.lower() == ".mcap"
        if target == "folder":
            images, _ = _write_folder(mission, staging, progress)
            files = sorted(str(p.relative_to(staging)) for p in staging.rglob("*") if p.is_file())
        else:
            written = _write_bag(mission, staging, target, config, options, out.stem if bare else out.name)
            images = sum(len(v.frames) for v in mission.visits)
            files = [w.path.name for w in written]
        if not bare:
            _copy_truth(mission, staging)
        size = sum(p.stat().st_size for p in staging.rglob("*") if p.is_file())
        replace_path(staging / "mission.mcap" if bare else staging, out)
    except OSError as err:
        raise MissionError(f"cannot write the converted mission: {err.strerror or err}", out) from err
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    form = "mcap" if bare else {"mcap": "mcap-folder"}.get(target, target)
    return Converted(out, form, tuple(files) if not bare else (out.name,), len(mission.visits), images, size)


# What a folder written by convert or simulate holds; --overwrite replaces only such a folder.
MISSION_MARKERS = ("mission.yaml", "metadata.yaml", "mission.mcap")
# What a mission folder written by pipetopo (any form) or to the contract holds at its top level.
MISSION_FILES = (*MISSION_MARKERS, "imu.csv", "odometry.csv", "range.csv", "truth.yaml", "layout.yaml")
MISSION_SUFFIXES = (".mcap", ".db3")  # a rosbag2's splits


def _plain_file(path: Path) -> bool:
    return path.is_file() and not path.is_symlink()


def _foreign(folder: Path) -> list[str]:
    """What of ``folder`` (holding a mission marker) is no mission's, relative to it: anything
    but the files of MISSION_FILES and MISSION_SUFFIXES and, in ``junctions/``, visit folders of
    images and their frames.csv. OS litter (:func:`removable_litter`) is no one's work, at any level."""
    found = []
    for path in sorted(folder.iterdir()):
        if path.name != "junctions" or not path.is_dir() or path.is_symlink():
            if not (
                _plain_file(path) and (path.name in MISSION_FILES or path.suffix.lower() in MISSION_SUFFIXES)
            ) and not removable_litter(path):
                found.append(path.name)
            continue
        for visit in sorted(path.iterdir()):
            if removable_litter(visit):
                continue
            if not visit.is_dir() or visit.is_symlink():
                found.append(f"junctions/{visit.name}")
                continue
            found.extend(
                f"junctions/{visit.name}/{f.name}"
                for f in sorted(visit.iterdir())
                if not (_plain_file(f) and (f.suffix.lower() in IMAGE_SUFFIXES or f.name == "frames.csv"))
                and not removable_litter(f)
            )
    return found


def _check_not_working_directory(out: Path, target: Path) -> None:
    """Refuse an ``out`` (``target``: resolved) that is the working directory or holds it:
    replacing it would leave the shell in a deleted folder (``--out .`` cannot even be renamed)."""
    which = working_directory_in(target)
    if which is not None:
        raise MissionError(
            f"the output {which} the working directory: replacing it would remove the folder "
            "this shell is in; run from outside it (cd ..) or give another output",
            out,
        )


def check_out(out: Path, source: Path | None, overwrite: bool, what: str = "mission") -> None:
    """Refuse an ``out`` whose replacement would destroy the input or something not a mission.

    ``source`` is the input (a mission's root, a layout file; None when there is none, as for a
    random layout) and ``what`` names it in the message. ``out`` may be replaced (with
    ``overwrite``) only when it is a mission: a folder with one of :data:`MISSION_MARKERS` that
    holds nothing a mission does not (:func:`_foreign`; OS litter aside), or an
    ``.mcap`` file; never when it is
    ``source``, lies inside it or holds it, nor when it is the working directory or holds it.

    Raises
    ------
    MissionError
        If ``out`` may not be written.
    """
    target = out.resolve()
    if source is not None:
        root = source.resolve()
        if target == root or root in target.parents or target in root.parents:
            where = ", lie inside it" if root.is_dir() else ""  # a layout file holds nothing
            raise MissionError(f"the output must not be the {what}{where} or hold it", out)
    _check_not_working_directory(out, target)
    if not out.exists() and not out.is_symlink():
        return
    if not overwrite:
        raise MissionError("the output exists; pass --overwrite to replace it", out)
    if out.is_dir() and not out.is_symlink():
        if any((out / name).is_file() for name in MISSION_MARKERS):
            # A marker alone is not enough: metadata.yaml is a common name. Whatever else the
            # folder holds must be a mission's too, or it would be lost with it.
            foreign = _foreign(out)
            if not foreign:
                return
            shown = first_few(foreign, 5)
            raise MissionError(
                f"the output holds what a mission does not ({shown}); --overwrite replaces only "
                "a mission: move those away or remove the folder yourself",
                out,
            )
    elif out.is_file() and out.suffix.lower() == ".mcap":
        return
    raise MissionError(
        "the output exists and is not a mission (a folder with mission.yaml, metadata.yaml or "
        "mission.mcap, or an .mcap file); --overwrite replaces only a mission: remove it yourself",
        out,
    )
