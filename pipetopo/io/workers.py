"""Worker processes that never outlive the run that started them.

Both process pools of pipetopo (build-map's ``--jobs`` in :mod:`pipetopo.pipeline.parallel` and
batch's local executor in :mod:`pipetopo.batch.executors`) start workers that must leave when
their run dies, even by SIGKILL, so that no worker keeps computing or holds the run's pipes open.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import threading
import time
from collections.abc import Callable

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Linux: have the kernel SIGKILL this process when its parent exits (elsewhere a no-op)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _watch(parent: int, poll_s: float, check: Callable[[], None] | None) -> None:
    while True:
        if check is not None:
            check()
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass
        time.sleep(poll_s)


def watch_parent(parent: int, poll_s: float, check: Callable[[], None] | None = None) -> None:
    """Exit this process when ``parent`` is gone, polled every ``poll_s`` seconds in a daemon thread
    (covers systems without PR_SET_PDEATHSIG); ``check`` runs at each poll (e.g. a memory bound)."""
    threading.Thread(target=_watch, args=(parent, poll_s, check), daemon=True).start()
