"""Writing a simulated mission in the folder form (contract section 1a) with its truth.

Everything is written into a temporary folder beside the target, then renamed into place, so
a failure (or an interrupt) never leaves half a mission; an existing target is only replaced
when asked. The output is deterministic: fixed number formats, fixed key order, PNG/JPEG
encoders without timestamps.

Layout of the written mission::

    MISSION/
      mission.yaml  truth.yaml  layout.yaml
      imu.csv  odometry.csv  range.csv
      junctions/<visit>/000.png ... frames.csv   (file,t[,pan_deg])
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
import yaml

from pipetopo.errors import MissionError
from pipetopo.io.atomic import replace_path
from pipetopo.layout import dump_layout
from pipetopo.mission.convert import check_out
from pipetopo.simulate import readback
from pipetopo.simulate.run import SimulatedMission, SimVisit

T = TypeVar("T")
FOLDER_MODE = 0o755
Progress = Callable[[Iterable[T], int, str], Iterable[T]]

# Number formats of the CSV logs: enough digits for the sensors' resolution, no more.
TIME_FORMAT = "{:.4f}"
FORMATS = {
    "t": TIME_FORMAT,
    "yaw_rad": "{:.7f}",
    "qw": "{:.9f}",
    "qx": "{:.1f}",
    "qy": "{:.1f}",
    "qz": "{:.9f}",
    "gyro_z_rad_s": "{:.7f}",
    "distance_m": "{:.5f}",
    "front_m": "{:.4f}",
    "left_m": "{:.4f}",
    "right_m": "{:.4f}",
    "pan_deg": "{:.4f}",
}


@dataclass(frozen=True)
class WriteSummary:
    """What :func:`write_mission` wrote.

    Attributes
    ----------
    root
        The mission folder.
    visits, images
        How many visits and image files.
    bytes
        Total size of the files written.
    """

    root: Path
    visits: int
    images: int
    bytes: int


def csv_text(columns: Sequence[tuple[str, np.ndarray]]) -> str:
    """CSV text of named columns (header line first); NaN becomes an empty cell."""
    names = [name for name, _ in columns]
    cells = []
    for name, values in columns:
        spec = FORMATS.get(name, "{:.6f}")
        numbers = np.asarray(values, dtype=np.float64).tolist()
        cells.append(["" if v != v else spec.format(v) for v in numbers])  # v != v: NaN
    rows = map(",".join, zip(*cells, strict=True))
    return ",".join(names) + "\n" + "".join(row + "\n" for row in rows)


def log_columns(sim: SimulatedMission) -> dict[str, list[tuple[str, np.ndarray]]]:
    """The columns of imu.csv, odometry.csv and range.csv, by file name."""
    return {
        "imu.csv": list(sim.imu),
        "odometry.csv": [("t", sim.odometry_t_s), ("distance_m", sim.odometry_m)],
        "range.csv": [
            ("t", sim.range_t_s),
            ("front_m", sim.range_m[:, 0]),
            ("left_m", sim.range_m[:, 1]),
            ("right_m", sim.range_m[:, 2]),
        ],
    }


def _yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100, default_flow_style=None)


def mission_yaml(sim: SimulatedMission) -> dict[str, Any]:
    """mission.yaml's content for ``sim``."""
    diameters = sorted(p.diameter_m for p in sim.layout.pipes)
    return {
        "format": "pipetopo.mission/1",
        "name": sim.name,
        "robot": sim.robot,
        "pipe_diameter_m": float(diameters[len(diameters) // 2]),
        **readback.header(sim.settings),  # camera, capture: as checked before rendering
        "logs": {"imu": "imu.csv", "odometry": "odometry.csv", "range": "range.csv"},
    }


def encode_image(image: np.ndarray, image_format: str, jpeg_quality: int) -> bytes:
    """PNG or JPEG bytes of a (H, W) uint8 image (deterministic encoders)."""
    if image_format == "png":
        ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    else:
        ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as {image_format}")
    return data.tobytes()


def frames_csv(visit: SimVisit, files: Sequence[str]) -> str:
    """frames.csv of one visit: file, t and, when logged, pan_deg."""
    lines = ["file,t,pan_deg" if visit.pans_logged_deg is not None else "file,t"]
    for i, name in enumerate(files):
        row = f"{name},{TIME_FORMAT.format(visit.frame_times_s[i])}"
        if visit.pans_logged_deg is not None:
            row += "," + FORMATS["pan_deg"].format(visit.pans_logged_deg[i])
        lines.append(row)
    return "\n".join(lines) + "\n"


def write_mission(
    sim: SimulatedMission,
    out: str | Path,
    *,
    overwrite: bool = False,
    progress: Progress | None = None,
    source: str | Path | None = None,
) -> WriteSummary:
    """Write ``sim`` as a mission folder with truth.yaml and layout.yaml.

    Parameters
    ----------
    sim
        The simulated mission; each visit's images are rendered here, one visit at a time.
    out
        The mission folder to create.
    overwrite
        Replace ``out`` if it exists and is a mission (as ``convert --overwrite``:
        :func:`pipetopo.mission.convert.check_out`); any other existing ``out`` is an error.
    progress
        Wraps the visit loop, e.g. a progress bar: ``progress(iterable, total, desc)``.
    source
        The layout file simulated, if any: ``out`` must not be it or hold it.

    Returns
    -------
    WriteSummary

    Raises
    ------
    MissionError
        If ``out`` exists and ``overwrite`` is false or it is not a mission, if it holds
        ``source``, or if it cannot be written.
    """
    out = Path(out)
    check_out(out, None if source is None else Path(source), overwrite, "input layout")
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent))
    try:
        # mkdtemp makes the folder private; a mission folder is as readable as any other.
        os.chmod(staging, FOLDER_MODE)
        summary = _write_into(sim, staging, progress)
        replace_path(staging, out)
    except OSError as err:
        shutil.rmtree(staging, ignore_errors=True)
        raise MissionError(f"cannot write the mission: {err.strerror or err}", out) from err
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return WriteSummary(root=out, visits=summary.visits, images=summary.images, bytes=summary.bytes)


def _write_into(sim: SimulatedMission, root: Path, progress: Progress | None) -> WriteSummary:
    written = 0

    def put(path: Path, data: bytes | str) -> None:
        nonlocal written
        payload = data.encode("utf-8") if isinstance(data, str) else data
        path.write_bytes(payload)
        written += len(payload)

    output = sim.settings.output
    suffix = ".png" if output.image_format == "png" else ".jpg"
    junctions = root / "junctions"
    junctions.mkdir()
    visits: Iterable[SimVisit] = sim.visits
    if progress is not None:
        visits = progress(sim.visits, len(sim.visits), "simulate")
    images = 0
    for visit in visits:
        folder = junctions / visit.name
        folder.mkdir()
        files = []
        for i, image in enumerate(sim.images(visit)):
            name = f"{i:03d}{suffix}"
            put(folder / name, encode_image(image, output.image_format, output.jpeg_quality))
            files.append(name)
            images += 1
        put(folder / "frames.csv", frames_csv(visit, files))
    for name, columns in log_columns(sim).items():
        put(root / name, csv_text(columns))
    put(root / "layout.yaml", dump_layout(sim.layout))
    put(root / "truth.yaml", _yaml(sim.truth("layout.yaml")))
    put(root / "mission.yaml", _yaml(mission_yaml(sim)))
    return WriteSummary(root=root, visits=len(sim.visits), images=images, bytes=written)


def write_mission_as(
    sim: SimulatedMission,
    out: str | Path,
    form: str,
    *,
    overwrite: bool = False,
    progress: Progress | None = None,
    mission_config: Any = None,
    source: str | Path | None = None,
) -> WriteSummary:
    """Write ``sim`` in ``form``: ``folder``, or ``mcap`` / ``rosbag2`` (docs/mcap.md).

    A bag is made from the folder form, written first into a staging folder beside ``out`` and
    removed afterwards, so both forms hold the same images, stamps and logs. ``mission_config``
    (the ``mission:`` section: topic names, visit_gap_s) shapes the bag; the defaults when None.
    A timeline the bag could not hold is refused before any image is rendered
    (:func:`pipetopo.simulate.readback.check_bag_times`: ConfigError naming the settings).
    ``overwrite`` and ``source`` as for :func:`write_mission`.
    """
    if form == "folder":
        return write_mission(sim, out, overwrite=overwrite, progress=progress, source=source)
    from pipetopo.config import default_config
    from pipetopo.mission import load_mission
    from pipetopo.mission.convert import convert

    out = Path(out)
    check_out(out, None if source is None else Path(source), overwrite, "input layout")
    config = mission_config or default_config().mission
    readback.check_bag_times(sim.visits, sim.settings, config.visit_gap_s)  # before rendering
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".folder", dir=out.parent))
    try:
        folder = write_mission(sim, staging / "mission", progress=progress)
        done = convert(load_mission(folder.root, config), out, form, config, overwrite=overwrite)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return WriteSummary(root=out, visits=folder.visits, images=folder.images, bytes=done.bytes)
