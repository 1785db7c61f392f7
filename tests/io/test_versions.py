"""The versions folder beside a published OUT: its names, pruning, and killed runs' leftovers."""

from __future__ import annotations

import os
from pathlib import Path

from pipetopo.io.versions import clean_after_killed_runs, published_out, versions_dir
from tests.io.published import write_version


def test_published_out_names_the_link_of_a_version(tmp_path: Path) -> None:
    out = tmp_path / "out"
    version = write_version(out, "one")
    assert published_out(out) == out
    assert published_out(version) == out
    assert published_out(tmp_path) is None


def test_a_link_in_place_of_an_old_version_is_pruned(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = write_version(out, "one")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("keep")
    os.rename(first, tmp_path / "moved")
    first.symlink_to(elsewhere)  # e.g. left by an older pipetopo; rmtree refuses a link
    for text in ("two", "three"):
        write_version(out, text)
    assert not os.path.lexists(first)  # unlinked, not left for good
    assert (elsewhere / "keep.txt").read_text() == "keep"  # its target never entered


def test_a_killed_runs_staging_is_removed_only_when_no_run_holds_the_lock(tmp_path: Path) -> None:
    from filelock import FileLock

    out = tmp_path / "out"
    write_version(out, "one")
    stale = versions_dir(out) / "staging-999999"
    (stale / "panoramas").mkdir(parents=True)
    (stale / "panoramas" / "0000.png").write_text("partial")
    lock = FileLock(str(versions_dir(out) / "lock"), timeout=0)
    with lock:  # a live run: its staging folder is not touched
        assert not clean_after_killed_runs(out) and stale.is_dir()
    assert clean_after_killed_runs(out) and not stale.exists()
    assert (out / "map.json").read_text() == "one"  # the published version is untouched
    assert not clean_after_killed_runs(out) and not clean_after_killed_runs(tmp_path / "none")
