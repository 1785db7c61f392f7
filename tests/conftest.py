"""Shared test fixtures: the hand-made tiny mission and the public data in ../shared."""

from __future__ import annotations

import shutil
import signal
from collections.abc import Iterator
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
