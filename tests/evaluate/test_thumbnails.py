"""Panorama thumbnails read from a map folder whose path is not UTF-8."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

# In a child process: cv2.imread on such a path crashed the process (SIGSEGV), not the test.
_SCRIPT = """
import os, sys
from pathlib import Path
from pipetopo.evaluate import thumbnails
from tests.evaluate.report_fixture import make_case, write_map_folder

root = sys.argv[1]
_, map_doc, _ = make_case()
plain = write_map_folder(Path(root) / "plain", map_doc)
odd = write_map_folder(Path(os.fsdecode(os.fsencode(root) + b"/m\\xfd")), map_doc)
shown = thumbnails.thumbnail(plain, "0000", [])
assert shown is not None
assert thumbnails.thumbnail(odd, "0000", []) == shown
"""


def test_a_map_folder_whose_path_is_not_utf8_gives_the_same_thumbnail(tmp_path: Path) -> None:
    # `evaluate` on a map at m<0xFD> ended in a segmentation fault (exit 139): cv2.imread got
    # the path as a str with a lone surrogate.
    probe = Path(os.fsdecode(os.fsencode(tmp_path) + b"/probe\xfd"))
    try:
        probe.mkdir()
    except (OSError, UnicodeError):
        pytest.skip("this file system does not take file names that are not UTF-8")
    done = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
