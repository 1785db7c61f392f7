"""Shared test fixtures: the hand-made tiny mission and the public data in ../shared."""

from __future__ import annotations

import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures"
TINY_MISSION = FIXTURES / "tiny_mission"
SHARED_DATA = REPO.parent / "shared" / "data"
# pyproject's `--numprocesses=auto` asks for one worker a core; each worker holds its own
# renders and imports (a few hundred MB), so a many-core machine gets at most this many.
MOST_WORKERS = 4


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """Workers for ``-n auto``: PYTEST_XDIST_AUTO_NUM_WORKERS if set, else the cores, at most
    MOST_WORKERS."""
    del config
    if (asked := os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS")) is not None:
        return int(asked)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(MOST_WORKERS, cores))


@pytest.fixture
def tiny_mission(tmp_path: Path) -> Path:
    """A writable copy of the hand-made tiny mission (3 visits of 4 images, 32x24)."""
    target = tmp_path / "tiny_mission"
    shutil.copytree(TINY_MISSION, target)
    return target


@pytest.fixture(scope="session")  # a path: module fixtures can build on it too
def shared_data() -> Path:
    """../shared/data beside the repository; the test is skipped where it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA


def pytest_configure(config: pytest.Config) -> None:
    """Python's own SIGINT handler even where the suite was started with SIGINT ignored.

    A command started in the background of a non-interactive shell (``cmd &``) inherits SIGINT
    ignored, and Python then installs no KeyboardInterrupt handler. The tests that raise SIGINT,
    here or in the pipetopo processes started from here (which inherit the ignore), expect what a
    pipetopo started from a terminal has.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True)
def _signal_handlers_kept() -> Iterator[None]:
    """Fail the test that leaves pytest's SIGINT or SIGTERM handler changed, and put it back:
    a later test raising that signal in this process would meet another handler."""
    before = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    yield
    changed = [number for number, handler in before.items() if signal.getsignal(number) != handler]
    for number in changed:
        signal.signal(number, before[number])
    if changed:
        names = ", ".join(signal.Signals(number).name for number in changed)
        pytest.fail(f"the test left the {names} handler changed in pytest's process", pytrace=False)
