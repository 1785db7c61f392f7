"""evidence.match and align_exits: the written-out angle arithmetic gives the definition's bits."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from pipetopo.angles import wrap180
from pipetopo.config import default_config
from pipetopo.mapping.identify.evidence import _anchors, match

HEADINGS = st.lists(
    st.one_of(st.floats(-720.0, 720.0), st.sampled_from([0.0, 20.0, -20.0, 180.0, -180.0, 359.999])),
    max_size=6,
)


def _match_by_definition(observed, stored, rotation, tolerance, last=frozenset()):  # type: ignore[no-untyped-def]
    """match as first written: wrap180 and abs, smallest residual first, one-to-one."""
    pairs = [
        (abs(wrap180(s - (o + rotation))), i, j, wrap180(s - (o + rotation)))
        for i, o in enumerate(observed)
        for j, s in enumerate(stored)
        if abs(wrap180(s - (o + rotation))) <= tolerance
    ]
    pairs.sort(key=(lambda p: (p[2] in last, p)) if last else None)
    used_i: set[int] = set()
    used_j: set[int] = set()
    chosen = []
    for _, i, j, r in pairs:
        if i not in used_i and j not in used_j:
            used_i.add(i)
            used_j.add(j)
            chosen.append((i, j, r))
    return sorted(chosen)


@settings(max_examples=400, deadline=None)
@given(HEADINGS, HEADINGS, st.floats(-400.0, 400.0), st.sampled_from([0.0, 5.0, 20.0, 40.0]), st.data())
def test_match_gives_the_definitions_pairs_and_residuals(observed, stored, rotation, tolerance, data) -> None:  # type: ignore[no-untyped-def]
    last = frozenset(data.draw(st.sets(st.integers(0, max(len(stored) - 1, 0)))) if stored else frozenset())
    got = match(observed, stored, rotation, tolerance, last)
    want = _match_by_definition(observed, stored, rotation, tolerance, last)
    assert repr(got) == repr(want)  # repr: the same floats to the last bit, -0.0 included


@settings(max_examples=300, deadline=None)
@given(HEADINGS, HEADINGS, st.floats(-180.0, 180.0), st.floats(0.5, 200.0))
def test_anchors_are_the_definitions(observed, stored, prior, sigma) -> None:  # type: ignore[no-untyped-def]
    tolerance = default_config().identify.exit_match_tolerance_deg
    want = [prior] + [
        wrap180(s - o)
        for o in observed
        for s in stored
        if abs(wrap180(wrap180(s - o) - prior)) <= 3.0 * sigma
        and abs(wrap180(wrap180(s - o) - prior)) > 0.5 * tolerance
    ]
    assert repr(_anchors(observed, stored, prior, sigma, tolerance)) == repr(want)
