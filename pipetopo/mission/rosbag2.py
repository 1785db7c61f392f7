"""rosbag2 folders: ``metadata.yaml`` beside one or more ``.mcap`` files (split bags).

:func:`bag_files` reads the metadata a reader needs (storage, compression, the files in order);
:func:`metadata_yaml` writes metadata version 9, as rosbag2 (Jazzy) and rosbags write it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from pipetopo.config import parse_yaml
from pipetopo.errors import MissionError

METADATA = "metadata.yaml"
VERSION = 9


def bag_files(folder: Path) -> list[Path]:
    """The MCAP files of a rosbag2 folder, in the order its metadata lists them.

    Raises
    ------
    MissionError
        On malformed metadata, a storage other than mcap, file- or message-level compression,
        or a listed file that is missing or leads outside the folder.
    """
    from pipetopo.mission.folder import inside

    path = folder / METADATA
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise MissionError(f"cannot read metadata.yaml: {err}", path) from err
    data = parse_yaml(text, path, MissionError)
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise MissionError("not a rosbag2 metadata.yaml (no 'rosbag2_bagfile_information' mapping)", path)
    storage = str(info.get("storage_identifier", ""))
    if storage != "mcap":
        raise MissionError(
            f"this rosbag2 bag stores '{storage}' (sqlite3 .db3 files?); pipetopo reads the mcap "
            "storage: convert it with `ros2 bag convert`",
            path,
        )
    mode = str(info.get("compression_mode", "") or "").strip().lower()
    if mode not in ("", "none"):
        raise MissionError(
            f"this rosbag2 bag is compressed per {mode.lower()} "
            f"({info.get('compression_format')}); decompress it with `ros2 bag convert`",
            path,
        )
    names = info.get("relative_file_paths")
    if not names:
        names = [f.get("path") for f in info.get("files") or [] if isinstance(f, dict)]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise MissionError("metadata.yaml lists no bag files (relative_file_paths)", path)
    files = []
    for name in names:
        file = inside(folder, name, path)
        if not file.is_file():
            raise MissionError(f"bag file '{name}' listed in metadata.yaml does not exist", path)
        if any(file.samefile(seen) for seen in files):  # its messages would be read twice
            raise MissionError(f"bag file '{name}' is listed twice in metadata.yaml", path)
        files.append(file)
    return files


def metadata_yaml(files: list[dict[str, Any]], topics: list[dict[str, Any]]) -> str:
    """metadata.yaml (version 9) of a bag.

    Parameters
    ----------
    files
        Per file: ``path`` (relative), ``start_ns``, ``end_ns``, ``messages``.
    topics
        Per topic: ``name``, ``type``, ``messages``, ``hash`` (RIHS01 type hash, or '').
    """
    start = min(f["start_ns"] for f in files)
    end = max(f["end_ns"] for f in files)
    info = {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f["messages"] for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t["name"],
                    "type": t["type"],
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [],
                    "type_description_hash": t["hash"],
                },
                "message_count": t["messages"],
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": [
            {
                "path": f["path"],
                "starting_time": {"nanoseconds_since_epoch": f["start_ns"]},
                "duration": {"nanoseconds": f["end_ns"] - f["start_ns"]},
                "message_count": f["messages"],
            }
            for f in files
        ],
        "custom_data": {},
        "ros_distro": "pipetopo",
    }
    return yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False, default_flow_style=False)
