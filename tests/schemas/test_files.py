"""Contract files are read only when regular and bounded; NaN, Infinity and integers beyond a
double are found by path."""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipetopo.errors import LayoutError, TruthError
from pipetopo.evaluate.inputs import read_truth_yaml
from pipetopo.layout import load_layout
from pipetopo.schemas.files import (
    NON_FINITE,
    TOO_LARGE,
    finite_number,
    non_finite,
    read_regular_text,
    shown_number,
)


@pytest.fixture
def fifo(tmp_path: Path) -> Iterator[Path]:
    """A FIFO; should a reader open it after all, a writer unblocks it in 5 s: the test fails, not hangs."""
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    path = tmp_path / "layout.yaml"
    os.mkfifo(path)
    done = threading.Event()

    def unblock() -> None:
        if not done.wait(5.0):
            with open(path, "w") as stream:
                stream.write("format: unblocked\n")

    thread = threading.Thread(target=unblock, daemon=True)
    thread.start()
    yield path
    done.set()


def test_a_fifo_layout_or_truth_is_refused_unopened(fifo: Path) -> None:
    with pytest.raises(LayoutError, match="not a regular file") as err:
        load_layout(fifo)
    assert err.value.path == fifo
    with pytest.raises(TruthError, match="not a regular file"):
        read_truth_yaml(fifo)


def test_a_device_is_refused_by_its_type() -> None:
    device = Path("/dev/null")  # /dev/zero would never end; /dev/null reads as empty if opened
    if not device.is_char_device():
        pytest.skip("no /dev/null")
    with pytest.raises(LayoutError, match=r"/dev/null: layout is not a regular file"):
        load_layout(device)
    with pytest.raises(TruthError, match="not a regular file"):
        read_truth_yaml(device)


def test_size_bound_folder_and_encoding(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_bytes(b"x" * 101)
    with pytest.raises(LayoutError, match="101 bytes, over 100"):
        read_regular_text(path, "layout", LayoutError, 100)
    assert read_regular_text(path, "layout", LayoutError, 101) == "x" * 101
    with pytest.raises(LayoutError, match="a folder"):
        read_regular_text(tmp_path, "layout", LayoutError, 100)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(LayoutError, match="not UTF-8"):
        read_regular_text(path, "layout", LayoutError, 100)
    with pytest.raises(LayoutError, match="cannot read layout"):
        read_regular_text(tmp_path / "absent", "layout", LayoutError, 100)


def _path(data: object) -> str | None:
    found = non_finite(data)
    return None if found is None else found[0]


def test_non_finite_numbers_are_found_by_their_path() -> None:
    doc = json.loads('{"nodes": [{"id": "N0", "exits_deg": [1.0, NaN]}], "m": {"p": {"q": -Infinity}}}')
    assert _path(doc) == "nodes[0].exits_deg[1]"
    del doc["nodes"]
    assert _path(doc) == "m.p.q"
    assert _path({"a": [1, 2.5, None, "NaN", True]}) is None
    deep: list = [float("nan")]
    for _ in range(5000):
        deep = [deep]
    assert _path(deep) == "[0]" * 5000 + "[0]"


def test_a_geojson_layout_with_nan_is_rejected_naming_where(tmp_path: Path) -> None:
    path = tmp_path / "layout.geojson"
    path.write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"id": "A"},'
        ' "geometry": {"type": "Point", "coordinates": [NaN, 0]}}]}'
    )
    with pytest.raises(LayoutError, match=r"features\[0\]\.geometry\.coordinates\[0\]: NaN"):
        load_layout(path)


@pytest.mark.parametrize(
    ("value", "finite"),
    [
        (0, True),
        (-3.5, True),
        (10**308, True),  # within a double (1.8e308)
        (-(10**308), True),
        (10**309, False),  # beyond: math.isfinite() would raise OverflowError
        (-(10**400), False),
        (float("nan"), False),
        (float("-inf"), False),
        (True, False),
        ("1", False),
        (None, False),
    ],
)
def test_finite_number_takes_integers_beyond_a_double_as_unusable(value: object, finite: bool) -> None:
    assert finite_number(value) is finite


def test_integers_beyond_a_double_are_found_by_their_path_with_their_own_words() -> None:
    doc = {"nodes": [{"id": 10**400, "x": 1}], "a": [float("nan")]}
    assert non_finite(doc) == ("nodes[0].id", TOO_LARGE)
    assert TOO_LARGE.startswith("an integer beyond ±1.8e+308")
    assert non_finite({"a": [float("nan")], "b": -(10**400)}) == ("a[0]", NON_FINITE)
    assert non_finite({"a": [1, 2.5, None, "1" * 500, True, 10**300]}) is None
    assert shown_number(10**400) == "an integer beyond ±1.8e+308" and shown_number(2.5) == "2.5"


def test_a_geojson_layout_with_a_huge_integer_is_rejected_naming_where(tmp_path: Path) -> None:
    path = tmp_path / "layout.geojson"
    path.write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"id": "A"},'
        ' "geometry": {"type": "Point", "coordinates": [1' + "0" * 400 + ", 0]}}]}"
    )
    with pytest.raises(LayoutError, match=r"features\[0\]\.geometry\.coordinates\[0\]: an integer beyond"):
        load_layout(path)
