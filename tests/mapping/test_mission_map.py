"""mission_map: a panorama reduced as it is made maps exactly as the panorama itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipetopo.config import load_config
from pipetopo.mapping import mission_map
from pipetopo.mapping.descriptor_store import DescriptorStore
from pipetopo.mission import load_mission
from pipetopo.pipeline import process_visits
from tests.geometry.conftest import write_mission


@pytest.fixture(scope="module")
def geometry(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    root = tmp_path_factory.mktemp("mission")
    write_mission(root, visits=3)
    mission = load_mission(root)
    return mission, process_visits(mission, load_config([], []), None)


@pytest.mark.parametrize("method", ["fused", "thesis-ch3"])
def test_reduced_panoramas_map_the_same(geometry: tuple, method: str) -> None:
    mission, results = geometry
    config = load_config([], [f"identify.method={method}"])
    panoramas = [g.panorama for g in results]
    exits = [g.exits for g in results]
    reduced = [None if p is None else mission_map.describe_visit(p, config) for p in panoramas]
    assert sum(r is not None and r.descriptor is not None for r in reduced) >= 2
    full = mission_map.run(mission, panoramas, exits, config)
    small = mission_map.run(mission, reduced, exits, config)
    assert small.topomap == full.topomap
    assert small.observations == full.observations
    assert small.warnings == full.warnings


def test_the_descriptor_follows_the_method(geometry: tuple) -> None:
    _, results = geometry
    panorama = next(g.panorama for g in results if g.panorama is not None)
    band, raw = (
        mission_map.describe_visit(panorama, load_config([], [f"identify.method={m}"]))
        for m in ("fused", "thesis-ch3")
    )
    assert band.descriptor is not None and raw.descriptor is not None
    assert not np.array_equal(band.descriptor.values, raw.descriptor.values)


@pytest.mark.parametrize("method", ["fused", "thesis-ch3"])
def test_descriptors_on_disk_map_the_same(tmp_path: Path, geometry: tuple, method: str) -> None:
    mission, results = geometry
    config = load_config([], [f"identify.method={method}"])
    panoramas = [g.panorama for g in results]
    exits = [g.exits for g in results]
    with DescriptorStore(tmp_path) as store:
        stored = [None if p is None else mission_map.describe_visit(p, config, store) for p in panoramas]
        assert store.count >= 2
        small = mission_map.run(mission, stored, exits, config)
    full = mission_map.run(mission, panoramas, exits, config)
    assert small.topomap == full.topomap and small.identification == full.identification
