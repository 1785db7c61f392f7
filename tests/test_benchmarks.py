"""Every benchmark imports as a module and answers ``--help``; the docs/benchmarks.md sections."""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from pathlib import Path

import pytest

import benchmarks
from benchmarks import report

# report.py is the helper the others use, not a benchmark.
NOT_YET = {"report"}
MODULES = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name not in NOT_YET)


def test_every_benchmark_is_found() -> None:
    files = {p.stem for p in Path(benchmarks.__file__).parent.glob("*.py")} - {"__init__"} - NOT_YET
    assert set(MODULES) == files and len(MODULES) >= 15


@pytest.mark.parametrize("name", MODULES)
def test_benchmark_answers_help(
    name: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    environment = dict(os.environ)
    try:
        module = importlib.import_module(f"benchmarks.{name}")
    finally:  # render.py and simulate.py pin numpy's threads for their own process
        os.environ.clear()
        os.environ.update(environment)
    monkeypatch.setattr(sys, "argv", [f"benchmarks.{name}", "--help"])
    with pytest.raises(SystemExit) as stopped:
        module.main()
    assert stopped.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_a_section_is_replaced_between_its_markers_and_nothing_else() -> None:
    doc = (
        "# B\n\nintro\n\n<!-- a:begin -->\nold a\n<!-- a:end -->\n\nprose\n\n"
        "<!-- b:begin -->\nold b\n<!-- b:end -->\n"
    )
    new = report.replace_section(doc, "a", "## A\n\nnew a\n")
    assert new == doc.replace("old a", "## A\n\nnew a")
    assert report.replace_section(new, "a", "old a") == doc


def test_a_missing_section_is_added_at_the_end() -> None:
    new = report.replace_section("# B\n\ntext\n\n", "c", "## C")
    assert new == "# B\n\ntext\n\n<!-- c:begin -->\n## C\n<!-- c:end -->\n"


@pytest.mark.parametrize(
    "doc",
    [
        "<!-- a:begin -->\nx\n",
        "<!-- a:end -->\n<!-- a:begin -->\n",
        "<!-- a:begin -->\n<!-- a:end -->\n<!-- a:begin -->\n<!-- a:end -->\n",
    ],
)
def test_broken_markers_are_refused(doc: str) -> None:
    with pytest.raises(ValueError, match="section 'a'"):
        report.replace_section(doc, "a", "y")


def test_section_tees_what_is_printed_into_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# B\n\n<!-- t:begin -->\nold\n<!-- t:end -->\n\nafter\n")
    with report.section("t", doc=doc):
        print("## T\n\n| a |\n|---|")
    assert capsys.readouterr().out == "## T\n\n| a |\n|---|\n"
    assert doc.read_text() == "# B\n\n<!-- t:begin -->\n## T\n\n| a |\n|---|\n<!-- t:end -->\n\nafter\n"
    with pytest.raises(RuntimeError), report.section("t", doc=doc):
        print("half")
        raise RuntimeError("the benchmark failed")
    with report.section("t", write=False, doc=doc):
        print("not written")
    assert "half" not in doc.read_text() and "not written" not in doc.read_text()


def test_the_repository_document_has_one_pair_of_markers_per_benchmark() -> None:
    text = report.DOC.read_text(encoding="utf-8")
    for name in (
        "ingest",
        "simulate",
        "render",
        "geometry",
        "exit_cues",
        "bursts",
        "mapping",
        "scaling",
        "evaluate",
        "robustness",
        "mcap",
        "batch",
        "startup",
    ):
        begin, end = report.markers(name)
        assert text.count(begin) == 1 and text.count(end) == 1 and text.index(begin) < text.index(end), name
        inside = text[text.index(begin) + len(begin) + 1 : text.index(end) - 1]
        assert report.replace_section(text, name, inside) == text
