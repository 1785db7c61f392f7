"""The MCAP record reader on damaged mission bags: truncation, bad lengths, corrupt chunks."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.errors import MissionError
from pipetopo.mission import load_mission
from pipetopo.mission.convert import convert
from pipetopo.mission.mcap_records import DamagedMcapError, McapFile
from pipetopo.mission.mcap_scan import ScanState, scan
from pipetopo.mission.mcap_write import WriteOptions
from tests.conftest import REPO

CONFIG = default_config().mission
TREE6 = REPO / "sample_missions" / "tree6"


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    folder = load_mission(TREE6)
    path = tmp_path_factory.mktemp("bag") / "tree6.mcap"
    convert(folder, path, "mcap", CONFIG, options=WriteOptions(chunk_bytes=128 * 1024))
    return path, folder


@pytest.mark.parametrize("fraction", [0.45, 0.8])
def test_a_bag_cut_mid_chunk_keeps_the_complete_visits_before_the_cut(
    bag: tuple, tmp_path: Path, fraction: float
) -> None:
    path, folder = bag
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    mission = load_mission(cut, CONFIG)
    assert 0 < len(mission.visits) < len(folder.visits)
    warning = next(w for w in mission.warnings if "the bag ends there" in w)
    assert "truncated" in warning and str(cut) in warning
    for kept, source in zip(mission.visits, folder.visits, strict=False):
        assert [f.t for f in kept.frames] == [f.t for f in source.frames]
        assert kept.frames[-1].source.read_bytes() == source.frames[-1].source.read_bytes()


def test_a_bag_cut_in_its_first_visit_fails_clearly(bag: tuple, tmp_path: Path) -> None:
    path, _ = bag
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:200_000])
    with pytest.raises(MissionError, match=r"truncated.*no complete visit before it"):
        load_mission(cut, CONFIG)


def test_lengths_beyond_the_file_and_the_chunk_limit_are_refused_unread(bag: tuple, tmp_path: Path) -> None:
    path, _ = bag
    data = bytearray(path.read_bytes())
    # The first chunk follows the header record: find it by walking records.
    pos = 8
    while data[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    huge = bytearray(data)
    huge[pos + 1 : pos + 9] = (2**62).to_bytes(8, "little")
    (tmp_path / "huge.mcap").write_bytes(bytes(huge))
    with pytest.raises(DamagedMcapError, match=f"chunk record at byte {pos} claims {2**62} bytes"):
        list(scan(McapFile(tmp_path / "huge.mcap"), ScanState()))
    claims = bytearray(data)
    claims[pos + 9 + 16 : pos + 9 + 24] = (2**40).to_bytes(8, "little")  # uncompressed size
    (tmp_path / "claims.mcap").write_bytes(bytes(claims))
    with pytest.raises(DamagedMcapError, match=r"above mission\.max_chunk_bytes"):
        list(scan(McapFile(tmp_path / "claims.mcap", max_chunk_bytes=CONFIG.max_chunk_bytes), ScanState()))
    flipped = bytearray(data)
    flipped[pos + 200] ^= 0xFF  # inside the compressed records
    (tmp_path / "flip.mcap").write_bytes(bytes(flipped))
    with pytest.raises(MissionError, match=f"chunk at byte {pos}"):
        load_mission(tmp_path / "flip.mcap", CONFIG)


def test_reading_many_bags_keeps_no_descriptor_open(bag: tuple) -> None:
    import gc
    import os
    import pickle

    path, _ = bag
    before = len(os.listdir("/proc/self/fd"))
    for _ in range(20):
        mission = load_mission(path, CONFIG)
        copy = pickle.loads(pickle.dumps(mission))  # as a batch hands it to a worker
        assert copy.visits[1].frames[0].source.read_bytes() == mission.visits[1].frames[0].source.read_bytes()
        del mission, copy
        gc.collect()
    assert len(os.listdir("/proc/self/fd")) <= before


@pytest.mark.parametrize("left", [0, 8])  # nothing, or the magic bytes alone
def test_a_split_bag_whose_last_file_is_empty_keeps_the_visits_before_it(
    bag: tuple, tmp_path: Path, left: int
) -> None:
    # A recording killed just after rosbag2 opened its next split file leaves that file empty.
    _, folder = bag
    options = WriteOptions(compression="none", chunk_bytes=64 * 1024, split_bytes=600_000)
    convert(folder, tmp_path / "split", "rosbag2", CONFIG, options=options)
    files = sorted((tmp_path / "split").glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    assert len(files) >= 3
    files[-1].write_bytes(files[-1].read_bytes()[:left])
    whole = load_mission(tmp_path / "split", CONFIG)
    warning = next(w for w in whole.warnings if "the bag ends there" in w)
    assert str(files[-1]) in warning
    assert 0 < len(whole.visits) < len(folder.visits)
    for kept, source in zip(whole.visits, folder.visits, strict=False):
        assert [f.t for f in kept.frames] == [f.t for f in source.frames]


def test_a_cut_bag_keeps_the_names_of_the_visits_before_the_cut(bag: tuple, tmp_path: Path) -> None:
    import dataclasses

    _, folder = bag
    named = dataclasses.replace(
        folder, visits=tuple(dataclasses.replace(v, name=f"J{v.index:02d}-entry") for v in folder.visits)
    )
    path = tmp_path / "named.mcap"
    convert(named, path, "mcap", CONFIG, options=WriteOptions(chunk_bytes=128 * 1024))
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: int(len(data) * 0.6)])
    cut = load_mission(tmp_path / "cut.mcap", CONFIG)
    assert 0 < len(cut.visits) < len(folder.visits)
    assert [v.name for v in cut.visits] == [v.name for v in named.visits[: len(cut.visits)]]


def _records(data: bytes) -> list[tuple[int, int, int]]:
    """``(offset, opcode, length)`` of every top-level record, walking from the header."""
    found, pos = [], 8
    while pos + 9 <= len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        found.append((pos, opcode, length))
        if opcode == 0x02:  # footer
            break
        pos += 9 + length
    return found


@pytest.mark.parametrize("which", [0, "middle"])  # the first chunk, and one with whole visits before it
def test_a_flipped_bit_in_a_complete_bag_is_an_error_naming_the_chunk(
    bag: tuple, tmp_path: Path, which: int | str
) -> None:
    # One flipped bit once threw away every visit after it with only a warning (exit 0).
    path, _ = bag
    data = bytearray(path.read_bytes())
    chunks = {pos: length for pos, opcode, length in _records(bytes(data)) if opcode == 0x06}
    chunk = list(chunks)[len(chunks) // 2] if which == "middle" else list(chunks)[which]
    data[chunk + 300] ^= 0x10
    broken = tmp_path / "flip.mcap"
    broken.write_bytes(bytes(data))
    with pytest.raises(MissionError) as caught:
        load_mission(broken, CONFIG)
    message = str(caught.value)
    assert str(broken) in message and f"chunk at byte {chunk}" in message
    after = chunk + 9 + chunks[chunk]
    assert (
        f"the file goes on after it, from byte {after} to its footer (it ends at byte {len(data)})" in message
    )
    assert "damaged" in message


def test_a_record_length_past_the_end_of_a_finished_bag_is_damage_not_a_cut(
    bag: tuple, tmp_path: Path
) -> None:
    path, _ = bag
    data = bytearray(path.read_bytes())
    chunk = [pos for pos, opcode, _ in _records(bytes(data)) if opcode == 0x06][3]
    data[chunk + 1 : chunk + 9] = (len(data) * 2).to_bytes(8, "little")
    (tmp_path / "long.mcap").write_bytes(bytes(data))
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path / "long.mcap", CONFIG)
    message = str(caught.value)
    # A record running past the end has nothing after it: the file is told finished by its footer.
    assert (
        f"record at byte {chunk} claims {len(data) * 2} bytes, the file ends at byte {len(data)}" in message
    )
    assert "the file still has its footer and closing magic: the bag is damaged there" in message
    assert "goes on after it" not in message


def test_a_lost_summary_keeps_every_visit(bag: tuple, tmp_path: Path) -> None:
    # Damage after the data end record: every message was read, so no visit may be dropped.
    path, folder = bag
    data = path.read_bytes()
    data_end = next(pos for pos, opcode, _ in _records(data) if opcode == 0x0F)
    (tmp_path / "nosummary.mcap").write_bytes(data[: data_end + 9 + 4 + 50])
    mission = load_mission(tmp_path / "nosummary.mcap", CONFIG)
    assert [v.name for v in mission.visits] == [v.name for v in folder.visits]
    assert any("every message was read" in w for w in mission.warnings)


def test_damage_outside_the_crc_checked_chunks_keeps_every_visit(bag: tuple, tmp_path: Path) -> None:
    # A message index is covered only by the data section's CRC; every chunk's own CRC holds.
    path, folder = bag
    data = bytearray(path.read_bytes())
    index = next(pos for pos, opcode, length in _records(bytes(data)) if opcode == 0x07 and length > 40)
    data[index + 30] ^= 0x01
    (tmp_path / "index.mcap").write_bytes(bytes(data))
    mission = load_mission(tmp_path / "index.mcap", CONFIG)
    assert len(mission.visits) == len(folder.visits)
    assert any("data section CRC mismatch" in w and "outside the messages" in w for w in mission.warnings)


def test_a_cut_in_a_split_file_that_later_files_follow_is_an_error(bag: tuple, tmp_path: Path) -> None:
    # The intact later files were once ignored: the bag read as ending at the cut (exit 0).
    _, folder = bag
    options = WriteOptions(compression="none", chunk_bytes=64 * 1024, split_bytes=600_000)
    convert(folder, tmp_path / "split", "rosbag2", CONFIG, options=options)
    files = sorted((tmp_path / "split").glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    assert len(files) >= 3
    whole = files[1].read_bytes()
    files[1].write_bytes(whole[:300_000])
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path / "split", CONFIG)
    message = str(caught.value)
    assert str(files[1]) in message and "the file ends at byte 300000" in message
    assert f"{len(files) - 2} more bag file" in message and files[2].name in message
    # A cut in the last file is where a recording stopped: the visits before it load.
    files[1].write_bytes(whole)
    files[-1].write_bytes(files[-1].read_bytes()[:100_000])
    mission = load_mission(tmp_path / "split", CONFIG)
    assert 0 < len(mission.visits) < len(folder.visits)
    assert any(str(files[-1]) in w and "the bag ends there" in w for w in mission.warnings)


def test_a_cut_bag_padded_with_zeros_to_its_size_is_still_a_cut(bag: tuple, tmp_path: Path) -> None:
    # A crash can leave a file at its full size with zeros where the last writes were lost.
    path, folder = bag
    data = path.read_bytes()
    keep = int(len(data) * 0.6)
    padded = tmp_path / "padded.mcap"
    padded.write_bytes(data[:keep] + bytes(len(data) - keep))
    mission = load_mission(padded, CONFIG)
    assert 0 < len(mission.visits) < len(folder.visits)
    assert any("the bag ends there" in w for w in mission.warnings)
    # Cut where a record starts: the warning names the byte where the zeros begin.
    chunk = [pos for pos, opcode, _ in _records(data) if opcode == 0x06][len(folder.visits) // 2]
    padded.write_bytes(data[:chunk] + bytes(len(data) - chunk))
    mission = load_mission(padded, CONFIG)
    assert 0 < len(mission.visits) < len(folder.visits)
    assert any(
        f"only zero bytes from byte {chunk} to its end (byte {len(data)})" in w and "the bag ends there" in w
        for w in mission.warnings
    ), mission.warnings
    one = bytearray(padded.read_bytes())
    one[-100] = 1  # something after the zeros: not a cut
    padded.write_bytes(bytes(one))
    after = len(data) - 100
    with pytest.raises(
        MissionError,
        match=f"a record should start, at byte {chunk} .*the file goes on after it, from byte {after}",
    ):
        load_mission(padded, CONFIG)


def test_a_cut_after_the_last_chunk_says_why_the_last_visit_is_left_out(bag: tuple, tmp_path: Path) -> None:
    """HU4 L5: cut inside the message indexes after the last chunk, every image was read, yet the
    warning said "the visit it cut off": whether more messages followed cannot be told there."""
    path, folder = bag
    data = path.read_bytes()
    pos, last_chunk_end = 8, None
    while data[pos] != 0x0F:  # walk the records up to the data end record
        end = pos + 9 + struct.unpack_from("<Q", data, pos + 1)[0]
        if data[pos] == 0x06:
            last_chunk_end = end
        pos = end
    assert last_chunk_end is not None and data[last_chunk_end] == 0x07  # a message index follows
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: last_chunk_end + 15])
    mission = load_mission(cut, CONFIG)
    assert len(mission.visits) == len(folder.visits) - 1
    warning = next(w for w in mission.warnings if "the bag ends there" in w)
    assert "message index record" in warning and "before its data end record" in warning
    assert "the last visit found, which the cut may have shortened, is left out" in warning
    assert "cut off" not in warning
