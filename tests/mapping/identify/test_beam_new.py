"""A full beam that takes a look-alike's first visit for a known junction keeps the new one."""

from __future__ import annotations

import dataclasses

from pipetopo.config import IdentifyConfig, default_config
from pipetopo.mapping import identify
from pipetopo.simulate.synthetic import score_assignment
from tests.mapping.identify.handmade import observe

# J has K's exits (0, 90, 180 deg); the drive M -> J is dead-reckoned 6 m west, onto K. M has a
# second exit 3 deg beside its pipe to J, so every hypothesis has a twin that left M by it.
POSITIONS = {
    "S": (-10.0, 0.0),
    "K": (0.0, 0.0),
    "Q": (-10.0, 10.0),
    "M": (6.0, 10.0),
    "J": (6.0, 0.0),
    "P": (2.0, 0.0),
}
PIPES = [("S", "K"), ("S", "Q"), ("Q", "M"), ("M", "J"), ("J", "P")]
STUBS = {"K": (0.0, 90.0), "J": (0.0,), "M": (273.0,)}
ROUTE = ["S", "K", "S", "Q", "M", "J", "P"]
LOOKALIKE_VISIT = ROUTE.index("J")


def config(**changes: object) -> IdentifyConfig:
    return dataclasses.replace(default_config().identify, **changes)


def test_the_new_junction_keeps_a_place_in_a_beam_full_of_one_closure() -> None:
    observations = observe(POSITIONS, PIPES, ROUTE, bias={LOOKALIKE_VISIT: (-6.0, 0.0)}, stubs=STUBS)
    settings = {"beam_width": 2, "revise": False, "defer_depth": 0}
    kept = identify.run(observations, config(beam_keeps_new=True, **settings))
    correct, exact = score_assignment(ROUTE, kept.assignment)
    assert exact, f"{len(ROUTE) - correct} visits wrong: {kept.assignment}"
    # At the visit J was better explained as K; leaving it by K's mapped exit says otherwise.
    decision = kept.decisions[LOOKALIKE_VISIT]
    rival = max(decision.evidence["alternatives"], key=lambda a: a["log_likelihood"])
    assert rival["node"] == kept.assignment[ROUTE.index("K")]
    assert rival["log_likelihood"] > decision.log_likelihood
    # The check that the test can fail: without the rule both places go to the closure.
    lost = identify.run(observations, config(beam_keeps_new=False, **settings))
    assert lost.assignment[LOOKALIKE_VISIT] == lost.assignment[ROUTE.index("K")]
