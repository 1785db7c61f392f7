"""Output folders under faults: a killed run, a changed configuration, two runs at once, SIGTERM,
a full disk, --out in the wrong place. Each fault is injected (the tests run as root)."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import time
from pathlib import Path

import pytest

from pipetopo.config import default_config
from pipetopo.io import atomic
from pipetopo.io.versions import versions_dir
from pipetopo.mapping import graph_io
from pipetopo.pipeline.records import config_digests
from tests.reliability.helpers import cli, one_line_error, outputs, pipetopo, tiny_copy

# Another configuration whose panoramas have the same size but other pixels: a stale pair is then
# only found by the record naming its panorama (a size check alone passes it).
OTHER = ("--set", "stitch.feather=false", "--set", "stitch.exposure_compensation=false")

# SIGKILL the run between a visit's panorama and its stitch record (the fault of issue 12).
KILL_MID_VISIT = """
import os, signal
from pipetopo.config import default_config
from pipetopo.pipeline.records import config_digests
from pipetopo.io import atomic
real = atomic.write_json
def write_json(path, data):
    if path.name == "0001.stitch.json":
        os.kill(os.getpid(), signal.SIGKILL)
    real(path, data)
atomic.write_json = write_json
"""


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    return tiny_copy(tmp_path / "mission")


def test_killed_run_then_other_configuration_matches_a_clean_run(mission: Path, tmp_path: Path) -> None:
    clean_a, clean_b, out = tmp_path / "clean_a", tmp_path / "clean_b", tmp_path / "out"
    assert cli("build-map", str(mission), "--out", str(clean_a))[0] == 0
    assert cli("build-map", str(mission), "--out", str(clean_b), *OTHER)[0] == 0
    assert outputs(clean_a) != outputs(clean_b)

    assert cli("build-map", str(mission), "--out", str(out))[0] == 0
    killed = pipetopo("build-map", str(mission), "--out", str(out), *OTHER, hook=KILL_MID_VISIT)
    assert killed.returncode == -9
    assert outputs(out) == outputs(clean_a)  # the killed run published nothing
    # Rerun with the first configuration: the new panorama of 0001 is never paired with its old record.
    assert cli("build-map", str(mission), "--out", str(out))[0] == 0
    assert outputs(out) == outputs(clean_a)
    killed = pipetopo("build-map", str(mission), "--out", str(out), *OTHER, hook=KILL_MID_VISIT)
    assert killed.returncode == -9
    assert cli("build-map", str(mission), "--out", str(out), *OTHER)[0] == 0
    assert outputs(out) == outputs(clean_b)


def test_a_second_run_on_the_same_out_is_refused(mission: Path, tmp_path: Path) -> None:
    out, go = tmp_path / "out", tmp_path / "go"
    # The first run holds the lock until the test has tried a second one.
    hold = f"""
import time
from pathlib import Path
from pipetopo.io import atomic
real = atomic.write_json
def write_json(path, data):
    deadline = time.monotonic() + 60
    while not Path({str(go)!r}).exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    real(path, data)
atomic.write_json = write_json
"""
    first = pipetopo("build-map", str(mission), "--out", str(out), hook=hold, wait=False)
    owner = versions_dir(out) / "owner"
    deadline = time.monotonic() + 60
    while not owner.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    code, _, stderr = cli("build-map", str(mission), "--out", str(out), *OTHER)
    assert code == 2
    assert "in use by another pipetopo run" in one_line_error(stderr)
    go.write_text("go")
    assert first.wait(timeout=120) == 0
    records = [json.loads(r.read_text()) for r in (out / "visits").glob("*.stitch.json")]
    digest = config_digests(default_config())["stitch"]
    assert len(records) == 3 and all(r["config_digest"] == digest for r in records)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_cleans_up_like_sigint(
    mission: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signum: int, code: int
) -> None:
    out = tmp_path / "out"
    assert cli("build-map", str(mission), "--out", str(out))[0] == 0
    before = outputs(out)
    real = atomic.os.fsync

    def fsync(descriptor: int) -> None:  # the signal arrives inside an atomic write
        os.kill(os.getpid(), signum)
        real(descriptor)

    # Python's own SIGINT handler, as a pipetopo started from a shell has: in the whole suite an
    # earlier test leaves SIGINT ignored in this process (not traced yet; each half alone does not).
    held = signal.signal(signal.SIGINT, signal.default_int_handler)
    monkeypatch.setattr(atomic.os, "fsync", fsync)
    try:
        exit_code, _, stderr = cli("build-map", str(mission), "--out", str(out), *OTHER)
    finally:
        monkeypatch.undo()
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, held)
    assert exit_code == code, stderr
    assert "earlier outputs are unchanged" in one_line_error(stderr)
    assert outputs(out) == before
    home = versions_dir(out)
    assert not list(home.rglob("*.part")) and not list(home.glob("staging-*"))


def test_a_full_disk_mid_run_is_one_line_and_keeps_the_old_map(
    mission: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    assert cli("build-map", str(mission), "--out", str(out))[0] == 0
    before = outputs(out)
    real = graph_io.write_map

    def write_map(target: object, *args: object, **kwargs: object) -> None:
        real(target, *args, **kwargs)  # the map is written, then the disk is full
        raise OSError(errno.ENOSPC, "No space left on device", str(target))

    monkeypatch.setattr(graph_io, "write_map", write_map)
    code, _, stderr = cli("build-map", str(mission), "--out", str(out), *OTHER)
    assert code == 2
    line = one_line_error(stderr)
    assert "No space left on device" in line and "unchanged" in line
    assert outputs(out) == before
    assert not list(versions_dir(out).glob("staging-*"))


def test_a_file_size_limit_mid_run_is_one_line(
    mission: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    real = graph_io.write_map
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)

    def write_map(*args: object, **kwargs: object) -> None:
        # RLIMIT_FSIZE makes writes past it fail (EFBIG once SIGXFSZ is ignored), as a full disk does.
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, hard))
        try:
            real(*args, **kwargs)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))

    monkeypatch.setattr(graph_io, "write_map", write_map)
    code, _, stderr = cli("build-map", str(mission), "--out", str(out))
    assert code == 2
    assert "cannot write outputs: File too large" in one_line_error(stderr)
    assert not out.exists() and not list(versions_dir(out).glob("staging-*"))


def test_out_in_the_wrong_place_is_refused_before_any_work(mission: Path, tmp_path: Path) -> None:
    a_file = tmp_path / "map.txt"
    a_file.write_text("x")
    for out, fragment in ((a_file, "existing file"), (mission / "junctions" / "out", "inside the mission")):
        code, _, stderr = cli("build-map", str(mission), "--out", str(out))
        assert code == 2
        assert fragment in one_line_error(stderr)
    assert sorted(p.name for p in (mission / "junctions").iterdir()) == ["0000", "0001", "0002"]
    assert cli("inspect", str(mission))[0] == 0
