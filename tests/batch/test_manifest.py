"""Fingerprints tell changed inputs; the manifest round-trips and refuses a foreign file."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from pipetopo.batch.lock import LOCK_NAME
from pipetopo.batch.manifest import JOURNAL_NAME, MANIFEST_NAME, Entry, Manifest, config_digest, fingerprint
from pipetopo.config import load_config
from pipetopo.errors import BatchError
from tests.batch.archives import corrupt_mcap, tiny


def test_fingerprint_follows_names_sizes_and_times(tmp_path: Path) -> None:
    mission = tiny(tmp_path / "m")
    first, _ = fingerprint(mission)
    assert fingerprint(mission)[0] == first
    log = mission / "odometry.csv"
    info = log.stat()
    os.utime(log, ns=(info.st_atime_ns, info.st_mtime_ns + 1_000_000_000))
    touched, _ = fingerprint(mission)
    assert touched != first
    (mission / "junctions" / "0002" / "extra.txt").write_text("x")
    assert fingerprint(mission)[0] not in (first, touched)


def test_verify_sees_contents_not_times(tmp_path: Path) -> None:
    mission = tiny(tmp_path / "m")
    _, before = fingerprint(mission, verify=True)
    log = mission / "odometry.csv"
    info = log.stat()
    os.utime(log, ns=(info.st_atime_ns, info.st_mtime_ns + 5_000_000_000))
    assert fingerprint(mission, verify=True)[1] == before  # only touched: same contents
    log.write_text(log.read_text().replace("0", "1", 1))
    assert fingerprint(mission, verify=True)[1] != before


def test_extra_inputs_count_and_a_missing_one_is_not_an_error(tmp_path: Path) -> None:
    mission = tiny(tmp_path / "m")
    layout = tmp_path / "layout.yaml"
    layout.write_text("a")
    with_layout, _ = fingerprint(mission, (layout,))
    layout.write_text("ab")
    assert fingerprint(mission, (layout,))[0] != with_layout
    layout.unlink()
    assert fingerprint(mission, (layout,))[0] not in (with_layout,)


def test_config_digest_changes_with_a_value() -> None:
    assert config_digest(load_config()) == config_digest(load_config())
    assert config_digest(load_config()) != config_digest(load_config([], ["identify.method=thesis-ch4"]))


def test_manifest_round_trip_and_unchanged(tmp_path: Path) -> None:
    manifest = Manifest.load(tmp_path)
    assert manifest.entries == {}
    entry = Entry("folder", "f" * 64, None, "c" * 64, "1.0", "ok", {"mission": "a"}, {"coverage": 1.0})
    manifest.entries["b/a"] = entry
    manifest.save()
    again = Manifest.load(tmp_path)
    assert again.entries == {"b/a": entry}
    assert entry.unchanged("f" * 64, None, "c" * 64, "1.0")
    assert not entry.unchanged("f" * 64, None, "c" * 64, "1.1")
    assert not entry.unchanged("e" * 64, None, "c" * 64, "1.0")
    assert entry.unchanged("f" * 64, "d" * 64, "c" * 64, "1.0")  # no digest recorded: by stats
    verified = Entry("folder", "f" * 64, "d" * 64, "c" * 64, "1.0", "ok")
    assert verified.unchanged("e" * 64, "d" * 64, "c" * 64, "1.0")  # touched, same contents
    assert not verified.unchanged("f" * 64, "b" * 64, "c" * 64, "1.0")  # same times, new contents
    failed = Entry("folder", "f" * 64, None, "c" * 64, "1.0", "failed")
    assert not failed.unchanged("f" * 64, None, "c" * 64, "1.0")  # a failed mission is retried
    first = (tmp_path / MANIFEST_NAME).read_bytes()
    again.save()
    assert (tmp_path / MANIFEST_NAME).read_bytes() == first


def test_a_foreign_manifest_is_named_and_force_is_never_offered(tmp_path: Path) -> None:
    # Not pipetopo's (another format, not JSON, not an object): refused, --force not named.
    for text in ('{"format": "something/1"}', '{"format": "pipetop', "[1, 2]", '{"mine": 1}'):
        (tmp_path / MANIFEST_NAME).write_text(text)
        with pytest.raises(BatchError) as info:
            Manifest.load(tmp_path)
        message = str(info.value)
        assert "manifest.json: not a pipetopo batch manifest" in message, text
        assert "--force" not in message and "new or empty --out" in message, text
    # pipetopo's own manifest it cannot read (another format version, broken entries): --force.
    for text in (
        '{"format": "pipetopo.batch-manifest/9", "missions": {}}',
        '{"format": "pipetopo.batch-manifest/1", "missions": {"a": {"form": 1}}}',
    ):
        (tmp_path / MANIFEST_NAME).write_text(text)
        with pytest.raises(BatchError, match=r"cannot read.*--force starts afresh"):
            Manifest.load(tmp_path)


DEEP = "[" * 100_000 + "]" * 100_000  # deeper than Python's json can parse (RecursionError)


def test_a_manifest_nested_too_deep_is_damaged_not_a_bug(tmp_path: Path) -> None:
    manifest = Manifest.load(tmp_path)
    manifest.entries["a"] = _entry(1)
    manifest.save()
    path = tmp_path / MANIFEST_NAME
    text = path.read_text().rstrip()
    path.write_text(text[:-1] + f', "x": {DEEP}}}')
    # A folder with nothing else of a batch's: someone else's file, refused, --force not offered.
    with pytest.raises(BatchError, match=r"manifest\.json: not a pipetopo batch manifest \(JSON nested"):
        Manifest.load(tmp_path)
    (tmp_path / LOCK_NAME).write_bytes(b"")  # a batch's OUT: its own manifest, damaged
    with pytest.raises(BatchError, match=r"manifest\.json: a batch manifest this pipetopo cannot read"):
        Manifest.load(tmp_path)
    path.unlink()
    (tmp_path / JOURNAL_NAME).write_text('{"mission": "a", "entry": ' + DEEP + "}\n")
    with pytest.raises(BatchError, match=r"manifest\.journal: line 1: not a manifest journal line"):
        Manifest.load(tmp_path)


def _entry(index: int) -> Entry:
    return Entry(
        "folder",
        f"{index:064x}",
        None,
        "c" * 64,
        "1.0",
        "ok",
        {"mission": f"m{index}", "visits": 9},
        {"coverage": 1.0, "visits_correct": 0.9},
    )


def test_a_finished_mission_is_one_journal_line_not_a_rewrite(tmp_path: Path) -> None:
    manifest = Manifest.load(tmp_path)
    for index in range(1000):
        manifest.entries[f"site/m{index:04d}"] = _entry(index)
    manifest.save()
    folded = (tmp_path / MANIFEST_NAME).read_bytes()
    manifest.record("site/new", _entry(5000))
    manifest.record("site/m0001", None)  # forgotten (pruned)
    assert (tmp_path / MANIFEST_NAME).read_bytes() == folded  # not rewritten per mission
    lines = (tmp_path / JOURNAL_NAME).read_bytes().splitlines()
    assert len(lines) == 2 and len(lines[0]) < 1000  # one short line each, whatever the manifest holds
    again = Manifest.load(tmp_path)  # what a killed run leaves: manifest.json + journal
    assert again.entries["site/new"] == _entry(5000) and "site/m0001" not in again.entries
    assert len(again.entries) == 1000
    again.save()
    assert not (tmp_path / JOURNAL_NAME).exists()
    assert Manifest.load(tmp_path).entries == again.entries


def test_a_journal_line_cut_short_is_ignored(tmp_path: Path) -> None:
    manifest = Manifest.load(tmp_path)
    manifest.record("a", _entry(1))
    manifest.record("b", _entry(2))
    journal = tmp_path / JOURNAL_NAME
    data = journal.read_bytes()
    journal.write_bytes(data[: len(data) - 20])  # a crash in the middle of the second line
    assert set(Manifest.load(tmp_path).entries) == {"a"}
    journal.write_bytes(b'{"mission": "a", "entry": {"form": 1}}\n')
    with pytest.raises(BatchError, match=r"manifest\.journal: line 1: not a manifest journal line"):
        Manifest.load(tmp_path)


def _fingerprint_as_first_written(mission: Path, extra: tuple[Path, ...] = ()) -> str:
    """The fingerprint as the first manifests recorded it (os.walk and Path objects)."""
    root = mission if mission.is_dir() else mission.parent
    files = [mission] if mission.is_file() else []
    for current, dirs, names in os.walk(mission):
        dirs.sort()
        files.extend(Path(current) / name for name in sorted(names))
    digest = hashlib.sha256()
    for path in [*files, *extra]:
        name = os.path.relpath(path, root)
        try:
            info = path.stat()
            digest.update(f"{name}\0{info.st_size}\0{info.st_mtime_ns}\n".encode())
        except OSError:
            digest.update(f"{name}\0missing\n".encode())
    return digest.hexdigest()


def test_fingerprints_of_earlier_manifests_still_match(tmp_path: Path) -> None:
    # The walk was rewritten for speed: an unchanged mission must keep its recorded fingerprint.
    mission = tiny(tmp_path / "m")
    (mission / "b").mkdir()
    (mission / "b" / "z.txt").write_text("z")
    (mission / "a.txt").write_text("a")
    (mission / "b.txt").write_text("b")
    (mission / "linked").symlink_to(mission / "b", target_is_directory=True)  # listed, not entered
    (mission / "file-link").symlink_to(mission / "a.txt")
    (mission / "broken").symlink_to(tmp_path / "nowhere")
    layout = tmp_path / "layout.yaml"
    layout.write_text("x")
    bare = corrupt_mcap(tmp_path / "bare.mcap")
    for path, extra in ((mission, (layout, tmp_path / "gone.yaml")), (bare, (layout,))):
        assert fingerprint(path, extra)[0] == _fingerprint_as_first_written(path, extra)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_in_a_mission_is_fingerprinted_by_its_type_never_opened(tmp_path: Path) -> None:
    import threading

    mission = tiny(tmp_path / "m")
    os.mkfifo(mission / "stray.fifo")
    box: list = []
    thread = threading.Thread(target=lambda: box.append(fingerprint(mission, verify=True)), daemon=True)
    thread.start()
    thread.join(10)  # opening the FIFO to read it would wait here forever (no writer)
    assert box, "fingerprint blocked on a FIFO"
    stats, content = box[0]
    assert fingerprint(mission, verify=True) == (stats, content)
    (mission / "stray.fifo").unlink()
    (mission / "stray.fifo").write_bytes(b"")  # a regular file in its place: another input
    other = fingerprint(mission, verify=True)
    assert other[0] != stats and other[1] != content
