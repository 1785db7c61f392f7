"""Identification's inputs simulated over a shared EPANET layout (tests using it take the
``shared_data`` fixture, so they skip where /work/shared is absent)."""

from __future__ import annotations

from pathlib import Path

from pipetopo.layout import load_layout
from pipetopo.simulate import synthetic


def simulated(shared_data: Path, name: str, visits: int, seed: int) -> synthetic.SyntheticMission:
    """The first ``visits`` visits of an exploring route over ``epanet-<name>.yaml``, observed
    with the default sensor errors (route and errors from ``seed``)."""
    layout = load_layout(shared_data / "layouts" / f"epanet-{name}.yaml", merge_zero_length=True)
    route = synthetic.route_explore(layout, seed)[:visits]
    return synthetic.simulate_observations(layout, route, synthetic.SensorErrors(), seed)
