"""The README's set-up commands and .ci/run stay in step."""

from __future__ import annotations

from tests.conftest import REPO


def _code_lines(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_ci_runs_exactly_the_readme_test_command() -> None:
    readme = (REPO / "README.md").read_text()
    commands = [line for line in _code_lines(readme) if line.startswith("python3 -m venv")]
    assert len(commands) >= 2, "the README must open with the two set-up commands"
    test_command = next(c for c in commands if "pytest" in c)
    assert test_command in _code_lines((REPO / ".ci" / "run").read_text())


def test_readme_first_command_names_a_committed_sample_mission() -> None:
    readme = (REPO / "README.md").read_text()
    first = next(line for line in _code_lines(readme) if line.startswith("python3 -m venv"))
    mission = next(word for word in first.split() if word.startswith("sample_missions/"))
    assert (REPO / mission / "mission.yaml").is_file(), mission
