"""Swapping signal handlers, all or none: the CLI's SIGTERM and SIGXFSZ, batch's held signals."""

from __future__ import annotations

import signal
from typing import Any

__all__ = ["swap_handlers"]


def swap_handlers(handlers: dict[int, Any]) -> dict[int, Any]:
    """Set each signal's handler (signal number -> handler), returning what each had; all or none.

    ``signal.signal`` first runs a pending Python handler: a SIGTERM landing between two swaps
    raises in the second, which used to leave the first (SIGINT ignored) in place for good. The
    swaps made are undone before the exception goes on. (Blocking the signals would not do: the
    mask is per thread, and another thread of the process takes the signal.)"""
    # Read first, so that a handler running right after a swap (before its result is stored)
    # still leaves what to undo.
    before = {number: signal.getsignal(number) for number in handlers}
    try:
        for number, handler in handlers.items():
            if handler is not None:  # what getsignal gives for a handler set outside Python
                signal.signal(number, handler)
    except BaseException:
        for number, handler in before.items():
            if handler is not None:
                signal.signal(number, handler)
        raise
    return before
