"""Least-squares node positions."""

from __future__ import annotations

import numpy as np
import pytest

from pipetopo.mapping.embed import Offset, embed


def test_consistent_offsets_are_reproduced_exactly() -> None:
    truth = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [-1.0, 2.5]])
    pairs = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)]
    offsets = [Offset(a, b, *(truth[b] - truth[a]), 0.1) for a, b in pairs]
    result = embed(4, offsets)
    np.testing.assert_allclose(result.xy, truth, atol=1e-9)
    assert result.residual_rms_m < 1e-9


def test_loop_error_is_spread_by_weight() -> None:
    # A square loop whose last side is measured 0.4 m too long: the error is shared out,
    # mostly by the least certain pipe.
    offsets = [
        Offset(0, 1, 4.0, 0.0, 0.1),
        Offset(1, 2, 0.0, 4.0, 0.1),
        Offset(2, 3, -4.0, 0.0, 0.1),
        Offset(3, 0, 0.0, -4.4, 1.0),
    ]
    result = embed(4, offsets)
    np.testing.assert_allclose(result.xy[0], [0.0, 0.0], atol=1e-9)
    side = result.xy[2, 1] - result.xy[1, 1]
    assert 4.0 < side < 4.01
    assert result.residual_rms_m > 0.0


def test_long_chain_is_exact() -> None:
    n = 2000
    result = embed(n, [Offset(i, i + 1, 1.0, 0.5, 0.2) for i in range(n - 1)])
    np.testing.assert_allclose(result.xy[-1], [n - 1.0, 0.5 * (n - 1)], rtol=1e-9)


def test_unreached_nodes_stay_at_the_origin() -> None:
    result = embed(3, [Offset(0, 1, 2.0, 0.0, 0.1)])
    np.testing.assert_allclose(result.xy, [[0, 0], [2, 0], [0, 0]], atol=1e-9)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        embed(0, [])
    with pytest.raises(ValueError, match="outside"):
        embed(2, [Offset(0, 2, 1.0, 0.0, 0.1)])
    with pytest.raises(ValueError, match="positive sigma"):
        embed(2, [Offset(0, 1, 1.0, 0.0, 0.0)])
