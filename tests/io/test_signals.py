"""Swapping signal handlers all or none."""

from __future__ import annotations

import os
import signal

import pytest

from pipetopo.io.signals import swap_handlers


def test_a_signal_between_two_swaps_leaves_no_swap_behind(monkeypatch: pytest.MonkeyPatch) -> None:
    # signal.signal runs a pending Python handler first: a SIGTERM landing after SIGINT's swap
    # raised in SIGTERM's and left SIGINT ignored in the caller's process for good.
    class LandedError(Exception):
        pass

    def on_term(*_: object) -> None:
        raise LandedError

    real = signal.signal
    before = real(signal.SIGINT, signal.default_int_handler), real(signal.SIGTERM, on_term)
    calls = []

    def lands_after_the_first(number: int, handler: object) -> object:
        previous = real(number, handler)
        calls.append(number)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGTERM)  # between the two swaps
        return previous

    monkeypatch.setattr(signal, "signal", lands_after_the_first)
    try:
        with pytest.raises(LandedError):
            swap_handlers({signal.SIGINT: signal.SIG_IGN, signal.SIGTERM: signal.SIG_IGN})
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # undone
        assert signal.getsignal(signal.SIGTERM) is on_term
        assert swap_handlers({signal.SIGINT: signal.SIG_IGN}) == {signal.SIGINT: signal.default_int_handler}
    finally:
        monkeypatch.undo()
        real(signal.SIGINT, before[0])
        real(signal.SIGTERM, before[1])
