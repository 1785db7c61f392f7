"""Atomic writes: all or nothing, readable by others, deterministic JSON."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipetopo.io.atomic import atomic_open, dumps_json, write_json, write_png, write_text


def test_failure_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "map.json"
    write_text(target, "old\n")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write("half a ne")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.json"]


def test_written_files_follow_the_umask_not_0600(tmp_path: Path) -> None:
    target = tmp_path / "out" / "map.json"
    write_json(target, {"a": 1})
    mode = stat.S_IMODE(os.stat(target).st_mode)
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask


def test_json_is_deterministic_and_refuses_nan(tmp_path: Path) -> None:
    assert dumps_json({"b": 1, "a": [1.5]}) == '{\n  "b": 1,\n  "a": [\n    1.5\n  ]\n}\n'
    with pytest.raises(ValueError):
        dumps_json({"x": float("nan")})


def test_png_round_trip(tmp_path: Path) -> None:
    image = np.linspace(0.0, 1.0, 12, dtype=np.float32).reshape(3, 4)
    write_png(tmp_path / "p.png", image)
    back = cv2.imread(str(tmp_path / "p.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(back, np.rint(image * 255).astype(np.uint8))


def test_a_file_name_that_is_not_utf8_is_written_as_valid_utf8(tmp_path: Path) -> None:
    # build-map --out o<0xFD> wrote that path into reports/build_map.json: UnicodeEncodeError, exit 3.
    name = os.fsdecode(b"o\xfd")  # 'o\udcfd' to Python
    target = tmp_path / "report.json"
    write_json(target, {"out": f"/data/{name}", name: [name, 1], "plain": "café"})
    data = target.read_bytes()
    data.decode("utf-8")  # strict: no lone surrogate left
    assert json.loads(data) == {"out": "/data/o\\xfd", "o\\xfd": ["o\\xfd", 1], "plain": "café"}
    write_text(tmp_path / "report.md", f"| map | {name} |\n")
    assert (tmp_path / "report.md").read_text(encoding="utf-8") == "| map | o\\xfd |\n"
    assert dumps_json({"a": "café"}) == '{\n  "a": "café"\n}\n'  # valid text is left as it is
