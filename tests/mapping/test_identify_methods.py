"""Identification methods chosen by name, their own configuration sections, and the old key names."""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import pytest

from pipetopo.config import ConfigDeprecationWarning, IdentifyConfig, default_config, load_config
from pipetopo.errors import ConfigError
from pipetopo.layout import load_layout
from pipetopo.mapping import identify
from pipetopo.simulate.synthetic import SensorErrors, route_explore, simulate_observations

TREE6 = Path(__file__).resolve().parents[2] / "sample_missions" / "tree6" / "layout.yaml"


def test_every_configurable_method_has_a_module() -> None:
    names = typing.get_args(typing.get_type_hints(IdentifyConfig)["method"])
    assert set(names) == set(identify.METHODS)
    for name in names:
        assert identify.method_named(name).name == name
    with pytest.raises(ValueError, match="fused"):
        identify.method_named("thesis-ch5")


def _identify(method: str, **section: float) -> identify.Identification:
    layout = load_layout(TREE6)
    sim = simulate_observations(layout, route_explore(layout, 2), SensorErrors(), 2)
    base = default_config().identify
    own = getattr(base, method.replace("-", "_"))
    config = dataclasses.replace(
        base, method=method, **{method.replace("-", "_"): dataclasses.replace(own, **section)}
    )
    return identify.run(sim.observations, config, sim.appearance)


def test_thesis_ch3_reads_its_threshold() -> None:
    # Similarities lie in [-1, 1]: at -1 every visit matches a known node, above every score none does.
    assert len(_identify("thesis-ch3", ncc_threshold=-1.0).nodes) == 1
    never = _identify("thesis-ch3", ncc_threshold=1.0)
    assert all(d.decision == "new" for d in never.decisions)


def test_thesis_ch4_reads_its_tolerances() -> None:
    # No noisy exit heading matches a neighbour's exactly.
    strict = _identify("thesis-ch4", exit_tolerance_deg=0.0)
    assert all(d.decision == "new" for d in strict.decisions)
    assert any(d.decision == "known" for d in _identify("thesis-ch4").decisions)


@pytest.mark.parametrize("method", ["thesis-ch3", "thesis-ch4"])
def test_thesis_baselines_are_never_revised(method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # The thesis decided each visit once: identify.revise and its reruns are the fused method's.
    from pipetopo.mapping.identify import search

    def refused(*args: object, **kwargs: object) -> None:
        raise AssertionError("a thesis baseline was revised")

    monkeypatch.setattr(search, "Reviser", refused)
    monkeypatch.setattr(search, "contradicted_calls", refused)
    assert not identify.method_named(method).revises
    assert len(_identify(method).decisions) > 1
    assert identify.method_named("fused").revises


@pytest.mark.parametrize(
    ("old", "new", "value"),
    [
        ("identify.thesis_ncc_threshold", ("identify", "thesis_ch3", "ncc_threshold"), 0.5),
        ("identify.thesis_exit_tolerance_deg", ("identify", "thesis_ch4", "exit_tolerance_deg"), 12.0),
        ("identify.thesis_imu_tolerance_deg", ("identify", "thesis_ch4", "imu_tolerance_deg"), 25.0),
        ("identify.nominal_pipe_m", ("identify", "path_search_unknown_length_m"), 3.0),
        ("map.nominal_length_m", ("map", "embed_unknown_length_m"), 2.0),
    ],
)
def test_old_key_names_still_work_and_warn(
    old: str, new: tuple[str, ...], value: float, tmp_path: Path
) -> None:
    def read(config: object) -> object:
        for key in new:
            config = getattr(config, key)
        return config

    assert read(default_config()) != value
    with pytest.warns(ConfigDeprecationWarning, match=".".join(new)):
        assert read(load_config(overrides=[f"{old}={value}"])) == value
    section, key = old.split(".")
    path = tmp_path / "old.yaml"
    path.write_text(f"{section}:\n  {key}: {value}\n")
    with pytest.warns(ConfigDeprecationWarning, match=re.escape(str(path))):
        assert read(load_config([path])) == value


def test_old_and_new_name_together_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "both.yaml"
    path.write_text("identify:\n  thesis_ncc_threshold: 0.4\n  thesis_ch3:\n    ncc_threshold: 0.5\n")
    with pytest.raises(ConfigError, match="both given"):
        load_config([path])
