"""Reading the contract's CSV files strictly: the file and line of every problem are named."""

from __future__ import annotations

import csv
import io
import math
import warnings
from pathlib import Path

import numpy as np

from pipetopo.errors import MissionError
from pipetopo.mission import logs as bounds
from pipetopo.mission.logs import HeadingLog, OdometryLog, RangeLog, heading_track_rad
from pipetopo.text import first_few

HEADER_LINE = 1
COMMENT = "#"  # the contract has no comments in CSV files: a first line so is named, not read as a header


def _fill_empty_cells(body: str) -> str:
    """``body`` with "nan" in every empty cell, which only allow_empty columns accept.

    Plain replacements (a regular expression took 3.5x as long on a 1.3M-row range.csv); a
    cell of blanks is left as it is, so the parse fails and the text reader names it. A blank
    line stays blank, which the row count then catches.
    """
    body = body.replace(",,", ",nan,").replace(",,", ",nan,")  # twice: ",,," overlaps
    body = body.replace(",\n", ",nan\n").replace(",\r", ",nan\r").replace("\n,", "\nnan,")
    if body.startswith(","):
        body = "nan" + body
    if body.endswith(","):
        body += "nan"
    return body


def _loadtxt(body: str) -> np.ndarray | None:
    """``body``'s rows as float64, shape (rows, columns), or None where numpy's parser refuses."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy warns on an empty input; None says it here
            return np.loadtxt(io.StringIO(body), delimiter=",", dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return None


def _numeric_columns(path: Path) -> dict[str, np.ndarray] | None:
    """Every data cell of a CSV file as float64 by numpy's C parser, or None when any cell is
    not a plain number (or empty), a line is blank, or a row has another length than the
    header: the text reader then names the problem with its line.

    A text NaN ("nan", which float() reads but the contract refuses) must not pass for an
    empty cell: without empty cells any NaN parsed is one; with them the text is searched.
    Quotes, blank lines and short rows fail the parse or the shape check (then read as text).
    """
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return None
    first, _, body = text.partition("\n")
    body = body.rstrip("\r\n")  # the last line's end (blank lines after it hold no rows)
    header = next(csv.reader([first.rstrip("\r")], skipinitialspace=True), None)
    if not header or not body.strip() or first.lstrip().startswith(COMMENT):
        return None
    # Most logs have no empty cell: parsed at once, not scanned for one first (a scan of a
    # 37 MB imu.csv costs as much as half its parse). numpy refuses an empty cell.
    table, empty = _loadtxt(body), False
    if table is None:
        if "nan" in body.lower():
            return None
        filled = _fill_empty_cells(body)
        if filled == body:
            return None  # no empty cell: something else numpy refused
        table, empty, body = _loadtxt(filled), True, filled
        if table is None:
            return None
    columns = [h.strip() for h in header]
    if table.shape != (body.count("\n") + 1, len(columns)) or (not empty and np.isnan(table).any()):
        return None
    found: dict[str, np.ndarray] = {}
    for index, name in enumerate(columns):
        found.setdefault(name, table[:, index])
    return found


class CsvTable:
    """The cells of a CSV file, with line numbers kept for messages.

    Parameters
    ----------
    path
        The CSV file; its first line is the header.
    numeric_first
        Parse straight to numbers with numpy's C parser first (fast for logs of millions of
        rows); the cells are read as text, with their line numbers, only to name a problem.
        False for small tables with text columns, which are read as text at once.
    """

    def __init__(self, path: Path, numeric_first: bool = True):
        self.path = path
        self.numeric: dict[str, np.ndarray] | None = None
        self._columns: list[str] | None = None
        self._cells: list[list[str]] | None = None
        self._lines: list[int] | None = None
        if numeric_first:
            # Empty cells become NaN; any other doubt reads the file as text, which names the line.
            self.numeric = _numeric_columns(path)
            if self.numeric is not None:
                return
        self._read_text()

    def _read_text(self) -> None:
        """Read every cell as text with its line number."""
        path = self.path
        try:
            # utf-8-sig: spreadsheet programs start CSV files with a byte-order mark.
            with path.open(newline="", encoding="utf-8-sig") as handle:
                reader = csv.reader(handle, skipinitialspace=True)
                header = next(reader, None)
                if header is None or not any(h.strip() for h in header):
                    raise MissionError("empty CSV file (no header line)", path)
                first = header[0].strip()
                # A column named '#' (a row number) is a header; '# ...' is a comment or a header
                # written as one (numpy's savetxt): the message says what to do for either.
                if first.startswith(COMMENT) and first != COMMENT:
                    named = ",".join([first[1:].strip(), *header[1:]]).strip()
                    raise MissionError(
                        f"'{','.join(header).strip()}' starts with '#': the contract's CSV files start "
                        "with their column names and have no comment lines; if it is the header, "
                        f"drop the '#' ({named}); if a comment, remove the line",
                        path,
                        HEADER_LINE,
                    )
                columns = [h.strip() for h in header]
                cells, lines = [], []
                for row in reader:
                    if not any(cell.strip() for cell in row):
                        continue  # a blank line
                    if len(row) < len(columns):
                        # Missing trailing cells are empty cells, as pandas and spreadsheets
                        # read them (range.csv: no return); a column that needs a value says so.
                        row = row + [""] * (len(columns) - len(row))
                    if len(row) != len(columns):
                        raise MissionError(
                            f"expected {len(columns)} cells ({','.join(columns)}), found {len(row)}",
                            path,
                            reader.line_num,
                        )
                    cells.append([cell.strip() for cell in row])
                    lines.append(reader.line_num)
        except FileNotFoundError as err:
            raise MissionError("file not found", path) from err
        except (OSError, UnicodeDecodeError, csv.Error) as err:
            raise MissionError(f"malformed CSV: {err}", path) from err
        if not cells:
            raise MissionError("CSV file has a header but no rows", path)
        self._columns, self._cells, self._lines = columns, cells, lines

    @property
    def columns(self) -> list[str]:
        if self._columns is not None:
            return self._columns
        assert self.numeric is not None
        return list(self.numeric)

    def line(self, row: int) -> int:
        """The 1-based file line of data row ``row``."""
        if self._lines is None:
            self._read_text()
        assert self._lines is not None
        return self._lines[row]

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    def require(self, *names: str) -> None:
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise MissionError(
                f"missing column '{missing[0]}' (columns found: {', '.join(self.columns)})",
                self.path,
                HEADER_LINE,
            )

    def text(self, name: str) -> list[str]:
        """Column ``name`` as text."""
        self.require(name)
        if self._cells is None:
            self._read_text()
        assert self._cells is not None and self._columns is not None
        index = self._columns.index(name)
        return [row[index] for row in self._cells]

    def numbers(self, name: str, allow_empty: bool = False) -> np.ndarray:
        """Column ``name`` as float64; empty cells become NaN only where ``allow_empty``."""
        self.require(name)
        if self._cells is None and self.numeric is not None:
            values = self.numeric[name].copy()
            if not np.isinf(values).any() and (allow_empty or not np.isnan(values).any()):
                return values
        # Textual, or something is wrong: read the cells to name the first bad one.
        values = np.empty(len(self.text(name)), dtype=np.float64)
        for row, cell in enumerate(self.text(name)):
            if cell == "":
                if allow_empty:
                    values[row] = math.nan
                    continue
                raise MissionError(f"column '{name}': empty cell", self.path, self.line(row))
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise MissionError(
                    f"column '{name}': '{cell}' is not a finite number", self.path, self.line(row)
                )
            values[row] = value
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
                self.path,
                self.line(row),
            )


MAX_LOG_BYTES = 2 * 1024**3  # a 10-hour 100 Hz IMU log is about 100 MB; this bounds the parse


def _check_size(path: Path) -> None:
    try:
        size = path.stat().st_size
    except OSError as err:
        raise MissionError(f"cannot read log: {err.strerror or err}", path) from err
    if size > MAX_LOG_BYTES:
        raise MissionError(f"log of {size} bytes is over {MAX_LOG_BYTES}; not a pipetopo log", path)


def _bounded_times(table: CsvTable) -> np.ndarray:
    t = table.times()
    wild = np.flatnonzero(np.abs(t) > bounds.MAX_ABS_TIME_S)
    if wild.size:
        raise MissionError(
            f"column 't': {t[wild[0]]:g} s is beyond ±{bounds.MAX_ABS_TIME_S:g} s (times are "
            "seconds, not nanoseconds)",
            table.path,
            table.line(int(wild[0])),
        )
    return t


def _drop(table: CsvTable, bad: np.ndarray, column: str, bound: str, warnings: list[str] | None) -> None:
    """Allow a few impossible samples (a glitch, named in a warning); refuse a log of many."""
    count = int(np.count_nonzero(bad))
    if count == 0:
        return
    first = int(np.flatnonzero(bad)[0])
    if bounds.too_many_glitches(bad):
        raise MissionError(
            f"column '{column}': {count} of {bad.size} samples are impossible for a pipe robot ({bound}), "
            f"the first on this line",
            table.path,
            table.line(first),
        )
    lines = [table.line(int(i)) for i in np.flatnonzero(bad)]
    shown = first_few(lines, 5)
    if warnings is not None:
        warnings.append(f"{table.path.name}: {count} impossible sample(s) dropped ({bound}), line(s) {shown}")


def _refuse_degrees(table: CsvTable, message: str | None) -> None:
    """Refuse a heading logged in degrees (``message``: :func:`pipetopo.mission.logs.degrees_message`
    or ``gyro_degrees_message``, None where it is not): checked before the glitch rule, which
    would drop its turns as impossible samples."""
    if message is not None:
        raise MissionError(message, table.path)


def read_imu(path: Path, warnings: list[str] | None = None) -> HeadingLog:
    """Read ``imu.csv`` in any of its three variants (``yaw_rad``, quaternion, ``gyro_z_rad_s``).

    Samples no pipe robot can produce (a yaw rate over 20 rad/s, a quaternion far from unit
    length) are dropped when they are at most a tenth of the log, named in ``warnings``;
    more is an error.
    """
    _check_size(path)
    table = CsvTable(path)
    t = _bounded_times(table)
    rate_bound = f"yaw rate over {bounds.MAX_YAW_RATE_RAD_S:g} rad/s"
    if table.has("yaw_rad"):
        raw = table.numbers("yaw_rad")
        _refuse_degrees(table, bounds.degrees_message(t, raw, "yaw_rad"))
        bad = bounds.glitches(t, raw, "heading", np.abs(raw) > bounds.MAX_ABS_YAW_RAD)
        _drop(table, bad, "yaw_rad", rate_bound, warnings)
        yaw, source = heading_track_rad(t[~bad], yaw_rad=raw[~bad])
    elif table.has("qw", "qx", "qy", "qz"):
        q = np.stack([table.numbers(c) for c in ("qw", "qx", "qy", "qz")], axis=1)
        with np.errstate(over="ignore"):
            zero = np.flatnonzero(np.linalg.norm(q, axis=1) < 1e-9)
        if zero.size:
            raise MissionError("zero-length quaternion", path, table.line(int(zero[0])))
        unit, far = bounds.unit_quaternions(q)
        bad = bounds.glitches(t, bounds.quaternion_yaw_rad(unit), "heading", far)
        _drop(table, bad, "qw", f"quaternion norm outside 0.5-2 or {rate_bound}", warnings)
        yaw, source = heading_track_rad(t[~bad], quaternion=unit[~bad])
    elif table.has("gyro_z_rad_s"):
        rate = table.numbers("gyro_z_rad_s")
        _refuse_degrees(table, bounds.gyro_degrees_message(t, rate, "gyro_z_rad_s"))
        bad = np.abs(rate) > bounds.MAX_YAW_RATE_RAD_S
        _drop(table, bad, "gyro_z_rad_s", rate_bound, warnings)
        yaw, source = heading_track_rad(t[~bad], gyro_z_rad_s=rate[~bad])
    else:
        raise MissionError(
            "an IMU log needs a 'yaw_rad' column, 'qw,qx,qy,qz' columns or a 'gyro_z_rad_s' "
            f"column (columns found: {', '.join(table.columns)})",
            path,
            HEADER_LINE,
        )
    return HeadingLog(t=t[~bad], yaw_rad=yaw, source=source)


def read_odometry(path: Path, warnings: list[str] | None = None) -> OdometryLog:
    """Read ``odometry.csv`` (``t,distance_m``, distance non-decreasing, speed within 5 m/s).

    A few impossible samples (a decrease, a jump faster than 5 m/s) are dropped and named in
    ``warnings``; more than a tenth of the log is an error.
    """
    _check_size(path)
    table = CsvTable(path)
    t = _bounded_times(table)
    distance = table.numbers("distance_m")
    bad = bounds.glitches(t, distance, "distance", np.abs(distance) > bounds.MAX_DISTANCE_M)
    if bounds.too_many_glitches(bad):
        # The usual mistake is a decreasing column: say so as before, naming its line.
        table.non_decreasing(distance, "distance_m", "cumulative distance decreases")
    _drop(table, bad, "distance_m", f"a decrease or a speed over {bounds.MAX_SPEED_M_S:g} m/s", warnings)
    return OdometryLog(t=t[~bad], distance_m=distance[~bad])


def read_range(path: Path, warnings: list[str] | None = None) -> RangeLog:
    """Read ``range.csv`` (``t,front_m,left_m,right_m``; an empty cell is no return).

    Rows with a range below 0 or over 100 m are dropped (a few, named in ``warnings``).
    """
    _check_size(path)
    table = CsvTable(path)
    t = _bounded_times(table)
    columns = {c: table.numbers(c, allow_empty=True) for c in ("front_m", "left_m", "right_m")}
    bad = np.zeros(t.size, dtype=bool)
    for values in columns.values():
        bad |= (values < 0.0) | (values > bounds.MAX_RANGE_M)
    _drop(table, bad, "front_m", f"a range below 0 or over {bounds.MAX_RANGE_M:g} m", warnings)
    return RangeLog(t=t[~bad], **{c: v[~bad] for c, v in columns.items()})
