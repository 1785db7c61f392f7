"""strict_yaml.parse_yaml: libyaml's parser first, the same data and messages as yaml.safe_load."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pipetopo.config.strict_yaml import parse_yaml, read_yaml
from pipetopo.errors import ConfigError
from tests.conftest import REPO


@pytest.mark.parametrize(
    "path",
    sorted([*REPO.glob("configs/*.yaml"), *REPO.glob("sample_missions/**/*.yaml")]),
    ids=lambda p: str(p.relative_to(REPO)),
)
def test_every_yaml_file_of_the_repository_reads_as_safe_load_reads_it(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert parse_yaml(text, path) == yaml.safe_load(text)


def test_a_document_only_python_accepts_gets_python_s_reading() -> None:
    text = 'name: "\\ud800"\n'  # a lone surrogate escape: libyaml refuses it, PyYAML does not
    if hasattr(yaml, "CSafeLoader"):
        with pytest.raises(yaml.YAMLError):
            yaml.load(text, Loader=yaml.CSafeLoader)
    assert parse_yaml(text, None) == {"name": "\ud800"}


@pytest.mark.parametrize("text", ["a: [1, 2\nb: 3\n", "a: 1\n  b: 2\n", "a: 'open\n", "- a\nb: 1\n"])
def test_a_malformed_document_is_named_as_safe_load_names_it(text: str) -> None:
    with pytest.raises(yaml.YAMLError) as python:
        yaml.safe_load(text)
    mark = python.value.problem_mark
    with pytest.raises(ConfigError) as ours:
        parse_yaml(text, "broken.yaml")
    assert f"broken.yaml:{mark.line + 1}:" in str(ours.value)
    assert python.value.problem in str(ours.value)


@pytest.mark.parametrize(
    ("text", "line", "key"),
    [
        ("a: 1\nb: 2\na: 3\n", 3, "'a'"),
        ("stitch:\n  feather: 1\n  px_per_deg: 2\n  feather: 4\n", 4, "'feather'"),
        ("- {x: 1, y: 2, x: 3}\n", 1, "'x'"),
    ],
)
def test_a_key_given_twice_is_refused_naming_its_line(text: str, line: int, key: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_yaml(text, "twice.yaml")
    assert f"twice.yaml:{line}:" in str(err.value)
    assert f"duplicate key {key}" in str(err.value)


def test_merge_keys_may_still_be_overridden_and_equal_looking_keys_of_two_types_differ() -> None:
    text = "base: &b {x: 1, y: 2}\nd:\n  <<: *b\n  x: 5\nn:\n  1: a\n  '1': b\n"
    assert parse_yaml(text, None) == yaml.safe_load(text)
    assert parse_yaml(text, None)["d"] == {"x": 5, "y": 2}


def test_shown_names_a_value_in_yamls_words() -> None:
    from pathlib import Path

    from pipetopo.config.strict_yaml import shown
    from pipetopo.errors import MissionError
    from pipetopo.mission.mission_yaml import read_number

    assert [shown(v) for v in (True, False, None, {"a": 1}, "x", [1, 2], 3.5)] == [
        "true (a boolean)",
        "false (a boolean)",
        "null (no value)",
        "a mapping",
        "'x' (text)",
        "a list [1, 2]",
        "3.5",
    ]
    assert shown(list(range(100))) == "a list of 100 items"
    # The user's mission.yaml with `pipe_diameter_m: true`: before, "got True".
    wanted = r"'mission\.pipe_diameter_m' must be a number, got true \(a boolean\)"
    with pytest.raises(MissionError, match=wanted):
        read_number({"pipe_diameter_m": True}, "pipe_diameter_m", "mission", Path("mission.yaml"))


@pytest.mark.parametrize(
    "written", ["yes", "on", "true", "12:30:00", "2024-03-02", "007", "3.50", "1.5e+3", "0x1F"]
)
@pytest.mark.parametrize("python_parser", [False, True])
def test_free_text_keys_keep_an_unquoted_value_as_written(
    written: str, python_parser: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if python_parser:  # as when libyaml is absent: the composer's plain style reads None, not ""
        from pipetopo.config import strict_yaml

        monkeypatch.setattr(strict_yaml, "_FAST_LOADER", strict_yaml._PythonLoader)
    text = f"name: {written}\nrobot: {written}\nwidth: {written}\ncamera: {{name: {written}}}\n"
    typed = yaml.safe_load(text)
    assert not isinstance(typed["name"], str)  # YAML alone reads another type
    data = parse_yaml(text, "mission.yaml", ConfigError, ("name", "robot"))
    assert data["name"] == written and data["robot"] == written
    assert data["width"] == typed["width"] and data["camera"] == typed["camera"]  # only the keys named


@pytest.mark.parametrize(("text", "value"), [("name:\n", None), ("name: ~\n", None), ("name: [a]\n", ["a"])])
def test_free_text_keys_leave_null_and_collections_to_the_caller(text: str, value: object) -> None:
    assert parse_yaml(text, None, ConfigError, ("name",))["name"] == value


@pytest.mark.parametrize("python_parser", [False, True])
def test_key_paths_reach_ids_in_lists_and_keep_numbers_numbers(
    python_parser: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A layout's and a truth's names sit in lists (``nodes[].id``, ``visits[]``): manhole
    ``0012`` was the octal number 10, ``yes`` True; x/y and other keys keep YAML's numbers."""
    if python_parser:
        from pipetopo.config import strict_yaml

        monkeypatch.setattr(strict_yaml, "_FAST_LOADER", strict_yaml._PythonLoader)
    text = (
        "name: yes\nnodes:\n  - {id: 0012, x: 0012, y: 1e3}\n  - id: '0010'\n    x: 1.5\n  - {id: ~, x: 2}\n"
        "pipes: [{id: 12:30, from: 0012, to: yes, diameter_m: 0.15}]\n"
        "visits: [0012, no, S, 007, '0012', 2024-03-02]\n"
    )
    paths = ("name", "nodes[].id", "pipes[].id", "pipes[].from", "pipes[].to", "visits[]")
    data = parse_yaml(text, None, ConfigError, paths)
    typed = yaml.safe_load(text)
    assert typed["nodes"][0]["id"] == 10 and typed["visits"][0] == 10  # YAML alone
    assert data["name"] == "yes"
    assert [n["id"] for n in data["nodes"]] == ["0012", "0010", None]  # null stays null
    assert [n["x"] for n in data["nodes"]] == [10, 1.5, 2] and data["nodes"][0]["y"] == typed["nodes"][0]["y"]
    assert data["pipes"] == [{"id": "12:30", "from": "0012", "to": "yes", "diameter_m": 0.15}]
    assert data["visits"] == ["0012", "no", "S", "007", "0012", "2024-03-02"]


def test_text_keys_are_given_back_from_the_one_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    """A layout of unquoted numeric ids was parsed twice (a 20 000-node one: 3.6 s, then 6.0 s)."""

    def parsed_again(*args: object, **kwargs: object) -> None:
        raise AssertionError("the text was parsed a second time")

    monkeypatch.setattr(yaml, "compose", parsed_again)
    data = parse_yaml("nodes:\n  - {id: 0012, x: 1}\n", None, ConfigError, ("nodes[].id",))
    assert data == {"nodes": [{"id": "0012", "x": 1}]}


@pytest.mark.parametrize("python_parser", [False, True])
def test_a_key_given_over_a_merge_key_is_the_one_written_back(
    python_parser: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    # R4: the merged pairs come first in the constructed node, and the mapping's own key wins.
    if python_parser:
        from pipetopo.config import strict_yaml

        monkeypatch.setattr(strict_yaml, "_FAST_LOADER", strict_yaml._PythonLoader)
    text = "base: &b {id: 0007, x: 1}\nnodes:\n  - <<: *b\n    id: 0012\n  - <<: *b\n  - {id: 0010, <<: *b}\n"
    data = parse_yaml(text, None, ConfigError, ("nodes[].id",))
    assert [n["id"] for n in data["nodes"]] == ["0012", "0007", "0010"]
    assert [n["x"] for n in data["nodes"]] == [1, 1, 1]


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("x: 1" + "0" * 5000 + "\n", "an integer of over 4300 digits"),  # int()'s limit, sys.int_info
        ("when: 2024-13-45\n", "month must be in 1..12"),  # a date datetime cannot hold
    ],
)
def test_a_value_no_python_type_holds_is_malformed_yaml_not_a_value_error(text: str, reason: str) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_yaml(text, "layout.yaml")
    assert str(caught.value) == f"layout.yaml:1: malformed YAML: {reason} (a value YAML's types cannot hold)"


BIG = "1" * 4301  # one digit over Python's int-string limit (sys.int_info.default_max_str_digits)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        (f"camera:\n  width: 64\n  height: {BIG}\n", 3),
        (f"nodes:\n  - {{id: A, x: 0}}\n  - {{id: B,\n     x: {BIG}}}\n", 4),  # in a flow mapping
        (f"a: 1\nb: [1, 2,\n  {BIG}]\n", 3),
        (f"a: 1\n? {BIG}\n: 2\n", 2),  # a key (explicit: a simple key is at most 1024 characters)
        ("a: 1\n\nwhen: 2024-13-45\n", 3),
    ],
)
def test_a_value_no_python_type_holds_names_its_line(text: str, line: int, tmp_path: Path) -> None:
    # Before: "config.yaml: malformed YAML: an integer of over 4300 digits ...", no line.
    path = tmp_path / "config.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        read_yaml(path)
    assert caught.value.line == line, str(caught.value)
    assert str(caught.value).startswith(f"{path}:{line}: malformed YAML: ")
    assert "(a value YAML's types cannot hold)" in str(caught.value)


def test_a_refusal_with_only_a_context_mark_names_its_line(tmp_path: Path) -> None:
    # PyYAML refuses a base-60 integer of over 1,000 places with a mark of context only.
    path = tmp_path / "config.yaml"
    path.write_text("a: 1\nx: 1" + ":1" * 1000 + "\n")
    with pytest.raises(ConfigError) as caught:
        read_yaml(path)
    assert caught.value.line == 2, str(caught.value)
