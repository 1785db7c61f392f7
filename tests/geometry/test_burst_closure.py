"""The choice of one step per pair that closes a burst's turn with the best total NCC."""

from __future__ import annotations

from pipetopo.geometry.burst_closure import close_by_search
from pipetopo.geometry.ncc import PairAlignment


def test_close_by_search_picks_the_closing_candidates() -> None:
    def option(step: float, ncc: float = 0.8, measured: bool = True) -> PairAlignment:
        return PairAlignment(step, ncc, measured)

    # Ten 30° pairs, one pair whose window result (30°) was weak but that has a 60° candidate,
    # and a closing pair whose nominal is 60° with a 30° candidate: the loop closes one way only.
    options = [[option(30.0 + 0.01 * k)] for k in range(9)]
    options.append([option(30.0, 0.1, False), option(60.2, 0.7), option(2.0, 0.3)])
    options.append([option(29.6, 0.6), option(60.0, 0.0, False)])
    chosen = close_by_search(options, 1.0, 3.0)
    assert chosen is not None
    assert [round(c.step_deg, 1) for c in chosen[-2:]] == [60.2, 29.6]
    assert abs(sum(c.step_deg for c in chosen) - 360.0) <= 3.0
    assert close_by_search([[option(30.0)]] * 4, 1.0, 3.0) is None
    clockwise = close_by_search(
        [[option(-90.0)], [option(-90.0)], [option(-180.0), option(-90.0)], [option(-90.0)]], -1.0, 3.0
    )
    assert clockwise is not None and [c.step_deg for c in clockwise] == [-90.0] * 4
