"""Shared test fixtures: the hand-made tiny mission and the public data in ../shared."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures"
TINY_MISSION = FIXTURES / "tiny_mission"
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture
def tiny_mission(tmp_path: Path) -> Path:
    """A writable copy of the hand-made tiny mission (3 visits of 4 images, 32x24)."""
    target = tmp_path / "tiny_mission"
    shutil.copytree(TINY_MISSION, target)
    return target


@pytest.fixture
def shared_data() -> Path:
    """../shared/data beside the repository; the test is skipped where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA
