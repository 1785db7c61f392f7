"""Reading the contract's CSV files strictly: the file and line of every problem are named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipetopo.errors import MissionError
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog, heading_track_rad

HEADER_LINE = 1


class CsvTable:
    """The raw cells of a CSV file, with line numbers kept for messages.

    Parameters
    ----------
    path
        The CSV file; its first line is the header.
    """

    def __init__(self, path: Path):
        self.path = path
        try:
            frame = pd.read_csv(
                path, dtype=str, keep_default_na=False, skip_blank_lines=False,
                skipinitialspace=True,
            )
        except FileNotFoundError as err:
            raise MissionError("file not found", path) from err
        except pd.errors.EmptyDataError as err:
            raise MissionError("empty CSV file (no header line)", path) from err
        except (pd.errors.ParserError, UnicodeDecodeError, OSError) as err:
            raise MissionError(f"malformed CSV: {str(err).strip().splitlines()[0]}", path) from err
        frame.columns = [str(c).strip() for c in frame.columns]
        # Blank lines stay in as empty rows so that row i is line i + 2; drop them now.
        blank = (frame == "").all(axis=1)
        self.lines = (np.flatnonzero(~blank.to_numpy()) + HEADER_LINE + 1).astype(np.int64)
        self.frame = frame[~blank]
        if len(self.frame) == 0:
            raise MissionError("CSV file has a header but no rows", path)

    @property
    def columns(self) -> list[str]:
        return list(self.frame.columns)

    def has(self, *names: str) -> bool:
        return all(n in self.frame.columns for n in names)

    def require(self, *names: str) -> None:
        missing = [n for n in names if n not in self.frame.columns]
        if missing:
            raise MissionError(
                f"missing column '{missing[0]}' (columns found: {', '.join(self.columns)})",
                self.path, HEADER_LINE,
            )

    def text(self, name: str) -> list[str]:
        self.require(name)
        return [s.strip() for s in self.frame[name].tolist()]

    def numbers(self, name: str, allow_empty: bool = False) -> np.ndarray:
        """Column ``name`` as float64; empty cells become NaN only where ``allow_empty``."""
        self.require(name)
        raw = self.frame[name].str.strip()
        values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64, copy=True)
        empty = (raw == "").to_numpy()
        bad = ~np.isfinite(values) & ~(empty & allow_empty)
        if np.any(bad):
            row = int(np.flatnonzero(bad)[0])
            cell = raw.iloc[row]
            what = "empty cell" if cell == "" else f"'{cell}' is not a finite number"
            raise MissionError(f"column '{name}': {what}", self.path, int(self.lines[row]))
        values[empty] = np.nan
        return values

    def times(self, name: str = "t") -> np.ndarray:
        """Column ``name`` as non-decreasing times (s)."""
        t = self.numbers(name)
        self.non_decreasing(t, name, "time goes backwards")
        return t

    def non_decreasing(self, values: np.ndarray, name: str, what: str) -> None:
        back = np.flatnonzero(np.diff(values) < 0)
        if back.size:
            row = int(back[0]) + 1
            raise MissionError(
                f"column '{name}': {what} ({values[row]:g} after {values[row - 1]:g})",
                self.path, int(self.lines[row]),
            )


def read_imu(path: Path) -> HeadingLog:
    """Read ``imu.csv`` in any of its three variants (``yaw_rad``, quaternion, ``gyro_z_rad_s``)."""
    table = CsvTable(path)
    t = table.times()
    if table.has("yaw_rad"):
        yaw, source = heading_track_rad(t, yaw_rad=table.numbers("yaw_rad"))
    elif table.has("qw", "qx", "qy", "qz"):
        q = np.stack([table.numbers(c) for c in ("qw", "qx", "qy", "qz")], axis=1)
        norms = np.linalg.norm(q, axis=1)
        zero = np.flatnonzero(norms < 1e-9)
        if zero.size:
            raise MissionError("zero-length quaternion", path, int(table.lines[zero[0]]))
        yaw, source = heading_track_rad(t, quaternion=q / norms[:, None])
    elif table.has("gyro_z_rad_s"):
        yaw, source = heading_track_rad(t, gyro_z_rad_s=table.numbers("gyro_z_rad_s"))
    else:
        raise MissionError(
            "an IMU log needs a 'yaw_rad' column, 'qw,qx,qy,qz' columns or a 'gyro_z_rad_s' "
            f"column (columns found: {', '.join(table.columns)})",
            path, HEADER_LINE,
        )
    return HeadingLog(t=t, yaw_rad=yaw, source=source)


def read_odometry(path: Path) -> OdometryLog:
    """Read ``odometry.csv`` (``t,distance_m``, distance non-decreasing)."""
    table = CsvTable(path)
    t = table.times()
    distance = table.numbers("distance_m")
    table.non_decreasing(distance, "distance_m", "cumulative distance decreases")
    return OdometryLog(t=t, distance_m=distance)


def read_range(path: Path) -> RangeLog:
    """Read ``range.csv`` (``t,front_m,left_m,right_m``; an empty cell is no return)."""
    table = CsvTable(path)
    t = table.times()
    columns = {c: table.numbers(c, allow_empty=True) for c in ("front_m", "left_m", "right_m")}
    return RangeLog(t=t, **columns)
