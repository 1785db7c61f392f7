"""Imported by a test batch's fork server (added to ``executors.PRELOAD``): holds its start-up.

With ``PIPETOPO_TEST_READY`` and ``PIPETOPO_TEST_GO`` set (two file paths), it makes the first
file and waits (60 s at most) until the test makes the second: the batch's first worker start
stays in flight meanwhile, as it does while a real fork server imports (2 to 3 s).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

_READY, _GO = os.environ.get("PIPETOPO_TEST_READY"), os.environ.get("PIPETOPO_TEST_GO")
if _READY and _GO:
    Path(_READY).touch()
    _deadline = time.monotonic() + 60
    while not Path(_GO).exists() and time.monotonic() < _deadline:
        time.sleep(0.01)
