"""csvlogs.CsvTable: the numeric fast parse agrees with the text reader, cell for cell."""

from __future__ import annotations

import contextlib
import random
from pathlib import Path

import numpy as np
import pytest

from pipetopo.errors import MissionError
from pipetopo.mission.csvlogs import CsvTable

# Cells of every kind the logs meet: plain numbers, blanks, text the contract refuses.
CELLS = ["0", "-2.5", " 3", "4 ", "1e3", "+7", ".5", "5.", "", " ", "nan", "NaN", "inf", "1e400", "x", '"5"']


def _outcome(path: Path, columns: list[str], allow_empty: bool, numeric_first: bool = True) -> list[object]:
    """Columns found, then per column its values (NaN as -999) or the error naming file and line."""
    try:
        table = CsvTable(path, numeric_first=numeric_first)
    except MissionError as err:
        return [str(err)]
    found: list[object] = [tuple(table.columns)]
    for name in columns:
        try:
            found.append(np.nan_to_num(table.numbers(name, allow_empty=allow_empty), nan=-999.0).tolist())
        except MissionError as err:
            found.append(str(err))
    return found


@pytest.mark.parametrize("seed", [3, 11])
def test_the_numeric_parse_gives_what_the_text_reader_gives(tmp_path: Path, seed: int) -> None:
    # The text reader is the reference (every cell stripped, float(), blank lines skipped);
    # the fast parse must return the same numbers or leave the file to it.
    rng = random.Random(seed)
    fast = 0
    for k in range(300):
        columns = ["t", "a", "b"][: rng.randint(1, 3)]
        rows = []
        for _ in range(rng.randint(1, 6)):
            cells = [rng.choice(CELLS) if rng.random() < 0.15 else repr(rng.uniform(-5, 5)) for _ in columns]
            rows.append(",".join(cells))
        eol = "\r\n" if rng.random() < 0.2 else "\n"
        path = tmp_path / f"log{k}.csv"
        path.write_text(",".join(columns) + eol + eol.join(rows) + eol, encoding="utf-8", newline="")
        allow = rng.random() < 0.5
        assert _outcome(path, columns, allow) == _outcome(path, columns, allow, False), path.read_text()
        with contextlib.suppress(MissionError):
            fast += CsvTable(path).numeric is not None
    assert 100 < fast < 300  # both paths were taken


def test_a_text_nan_is_refused_even_among_empty_cells(tmp_path: Path) -> None:
    path = tmp_path / "range.csv"
    path.write_text("t,front_m\n0,1\n1,\n2,nan\n")
    table = CsvTable(path)
    with pytest.raises(MissionError, match=r"range.csv:4.*'nan' is not a finite number"):
        table.numbers("front_m", allow_empty=True)


def test_empty_cells_are_nan_where_allowed_and_named_elsewhere(tmp_path: Path) -> None:
    path = tmp_path / "range.csv"
    path.write_text("t,front_m,left_m\n0,,1\n1,2,\n")
    table = CsvTable(path)
    assert table.numeric is not None  # the fast parse took it
    assert np.isnan(table.numbers("front_m", allow_empty=True)).tolist() == [True, False]
    with pytest.raises(MissionError, match=r"range.csv:3: column 'left_m': empty cell"):
        table.numbers("left_m")


def test_a_short_row_has_empty_trailing_cells(tmp_path: Path) -> None:
    # Writers that drop trailing separators (pandas and spreadsheets read them as empty cells).
    path = tmp_path / "range.csv"
    path.write_text("t,front_m,left_m\n0,1,1\n1,2\n")
    table = CsvTable(path)
    assert table.numbers("front_m").tolist() == [1.0, 2.0]
    left = table.numbers("left_m", allow_empty=True)
    assert left[0] == 1.0 and np.isnan(left[1])
    with pytest.raises(MissionError, match=r"range.csv:3: column 'left_m': empty cell"):
        table.numbers("left_m")


def test_a_long_row_is_named_whatever_columns_are_read(tmp_path: Path) -> None:
    path = tmp_path / "range.csv"
    path.write_text("t,front_m,left_m\n0,1,1\n1,2,3,4\n")
    with pytest.raises(MissionError, match=r"range.csv:3: expected 3 cells"):
        CsvTable(path)


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_the_fast_parse_reads_empty_cells_as_the_text_reader_does(tmp_path: Path, newline: str) -> None:
    rng = np.random.default_rng(7)
    cells = rng.choice(["", "1", "2.5", "-3e-2"], size=(300, 4), p=[0.3, 0.3, 0.2, 0.2])
    cells[:, 0] = np.arange(300).astype(str)  # t, never empty
    cells[0, 1] = cells[-1, 3] = ""  # empty at a row's start of data and at the file's end
    path = tmp_path / "range.csv"
    path.write_text(newline.join(["t,front_m,left_m,right_m", *(",".join(r) for r in cells)]), newline="")
    fast, text = CsvTable(path), CsvTable(path, numeric_first=False)
    assert fast.numeric is not None  # the fast parse took it
    for column, name in enumerate(("t", "front_m", "left_m", "right_m")):
        a, b = fast.numbers(name, allow_empty=True), text.numbers(name, allow_empty=True)
        assert np.array_equal(a, b, equal_nan=True)
        assert np.isnan(a).tolist() == [c == "" for c in cells[:, column]]


@pytest.mark.parametrize("comment", ["# recorded by robot X", "#t,yaw_rad", "  # note"])
@pytest.mark.parametrize("numeric_first", [True, False])
def test_a_comment_as_the_first_line_is_named_at_line_1(
    tmp_path: Path, comment: str, numeric_first: bool
) -> None:
    # Before: "imu.csv:2: expected 1 cells (# recorded by robot X), found 2": the wrong line,
    # the comment called the header (HU4 L1). The contract's CSV files have no comments.
    path = tmp_path / "imu.csv"
    path.write_text(f"{comment}\nt,yaw_rad\n0.0,0.1\n1.0,0.2\n")
    with pytest.raises(MissionError) as caught:
        CsvTable(path, numeric_first=numeric_first)
    assert str(caught.value).startswith(f"{path}:1: '{comment.strip()}' starts with '#'")
    assert "no comment lines; if it is the header, drop the '#'" in str(caught.value)


@pytest.mark.parametrize("numeric_first", [True, False])
def test_a_column_named_hash_is_a_header_not_a_comment(tmp_path: Path, numeric_first: bool) -> None:
    # Before the line-1 check it loaded; the check refused it (REVFIX 5): '#' is a row-number column.
    path = tmp_path / "imu.csv"
    path.write_text("#,t,yaw_rad\n1,0.0,0.1\n2,1.0,0.2\n")
    table = CsvTable(path, numeric_first=numeric_first)
    assert table.columns == ["#", "t", "yaw_rad"]
    assert table.numbers("yaw_rad").tolist() == [0.1, 0.2]
