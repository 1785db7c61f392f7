"""Imported by the batch's fork server alone (first of ``executors.PRELOAD``): a worker whose batch
is gone before the worker even started leaves without a word.

A worker is forked by the fork server, then reads what the batch sent it, its publish gate's
semaphore among it (:class:`pipetopo.batch.executors.ProcessGate`, found by name). A batch
stopped (SIGINT, SIGTERM) while the fork server was still importing removed that semaphore as it
exited, and the fork server still forks the start it was sent: the worker's read fails
(``FileNotFoundError`` in ``SemLock._rebuild``) and its traceback came on the terminal after the
batch's one line. Nothing is lost (the batch recorded its missions as interrupted), so the
fork server's children drop that one traceback, as a started worker leaves quietly when the
batch is gone (``executors._serve``); any other error is printed as before.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path
from types import TracebackType

_PRINT = sys.excepthook


def removed_semaphore(value: BaseException, tb: TracebackType | None) -> bool:
    """Whether ``value`` is a semaphore's rebuild finding it removed (multiprocessing's own frame)."""
    if not isinstance(value, FileNotFoundError) or tb is None:
        return False
    where = Path(traceback.extract_tb(tb)[-1].filename)
    return where.parent.name == "multiprocessing" and where.name == "synchronize.py"


def _quiet_if_abandoned(kind: type[BaseException], value: BaseException, tb: TracebackType | None) -> None:
    if not removed_semaphore(value, tb):
        _PRINT(kind, value, tb)


sys.excepthook = _quiet_if_abandoned
