"""The lock on OUT: a second holder is refused with who holds it; a soft lock left by a dead
process (or with a stale heartbeat) is taken over, a live one is not."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipetopo.batch import lock as lock_module
from pipetopo.batch.lock import LEASE_NAME, LOCK_NAME, OWNER_NAME, BatchLock
from pipetopo.errors import OutputError

HOLD = (
    "import sys, time; from pipetopo.batch.lock import BatchLock; from pathlib import Path\n"
    "with BatchLock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(60)\n"
)


def test_kernel_lock_refuses_a_second_run_and_dies_with_its_process(tmp_path: Path) -> None:
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=f"another pipetopo batch .*pid {holder.pid} on"):
            BatchLock(tmp_path).__enter__()
    finally:
        holder.kill()
        holder.wait()
    with BatchLock(tmp_path):  # killed: the kernel released it
        assert (tmp_path / OWNER_NAME).read_text().startswith(f"pid {os.getpid()} ")
    assert not (tmp_path / OWNER_NAME).exists()


def _holder(out: Path, soft: bool, lease: float | None = None) -> subprocess.Popen:
    """A process holding the lock on ``out`` (until killed)."""
    setup = f"import pipetopo.batch.lock as m; m.LEASE_S = {lease}\n" if lease else ""
    code = setup + HOLD.replace("BatchLock(Path(sys.argv[1]))", f"BatchLock(Path(sys.argv[1]), soft={soft})")
    process = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "held"
    return process


def test_soft_lock_of_a_killed_run_is_taken_over_at_once(tmp_path: Path) -> None:
    holder = _holder(tmp_path, soft=True)
    with pytest.raises(OutputError, match=f"pid {holder.pid} on {socket.gethostname()}"):
        BatchLock(tmp_path, soft=True).__enter__()
    holder.kill()
    holder.wait()
    started = time.monotonic()
    with BatchLock(tmp_path, soft=True):
        assert f"pid {os.getpid()}" in (tmp_path / OWNER_NAME).read_text()
    assert time.monotonic() - started < lock_module.LEASE_S / 2


def _remote_holder(out: Path, lease: float) -> subprocess.Popen:
    """A process holding only the lease on ``out``, as a run on another host does whose kernel
    lock this host does not see."""
    code = (
        "import sys, time; from filelock import SoftFileLease\n"
        f"with SoftFileLease(sys.argv[1], lease_duration={lease}):\n"
        "    print('held', flush=True); time.sleep(60)\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", code, str(out / LEASE_NAME)], stdout=subprocess.PIPE, text=True
    )
    assert process.stdout.readline().strip() == "held"
    return process


@pytest.mark.parametrize(("first", "second"), [(False, True), (True, False)])
def test_a_local_and_a_dask_run_exclude_each_other(tmp_path: Path, first: bool, second: bool) -> None:
    holder = _holder(tmp_path, soft=first)
    try:
        with pytest.raises(OutputError, match=f"pid {holder.pid} on"):
            BatchLock(tmp_path, soft=second).__enter__()
    finally:
        holder.kill()
        holder.wait()


def test_the_file_a_finished_local_run_leaves_does_not_block_a_dask_run(tmp_path: Path) -> None:
    with BatchLock(tmp_path):
        pass
    assert (tmp_path / LOCK_NAME).exists()  # flock leaves its 0-byte file behind
    started = time.monotonic()
    with BatchLock(tmp_path, soft=True):
        assert f"pid {os.getpid()}" in (tmp_path / OWNER_NAME).read_text()
    with BatchLock(tmp_path):  # and the other way round
        pass
    assert time.monotonic() - started < lock_module.LEASE_S / 2


def test_soft_lock_of_another_host_is_taken_once_its_lease_is_not_renewed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(lock_module, "LEASE_S", 0.5)
    holder = _remote_holder(tmp_path, lease=0.5)
    try:
        os.kill(holder.pid, signal.SIGSTOP)  # its heartbeat stops, as on a host that went down
        (tmp_path / OWNER_NAME).write_text(f"pid {holder.pid} on elsewhere since 2026-01-01T00:00:00Z\n")
        with BatchLock(tmp_path, soft=True):
            assert f"pid {os.getpid()}" in (tmp_path / OWNER_NAME).read_text()
    finally:
        holder.kill()
        holder.wait()


def test_a_renewed_lease_of_another_host_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lock_module, "LEASE_S", 0.5)
    holder = _remote_holder(tmp_path, lease=0.5)
    try:
        (tmp_path / OWNER_NAME).write_text(f"pid {holder.pid} on elsewhere since 2026-01-01T00:00:00Z\n")
        with pytest.raises(OutputError, match="elsewhere"):
            BatchLock(tmp_path, soft=True).__enter__()
    finally:
        holder.kill()
        holder.wait()


def test_the_refusal_names_a_holder_that_has_just_taken_the_lock(tmp_path: Path) -> None:
    # The holder takes the kernel lock and writes its owner line only a moment later.
    code = (
        "import sys, time; from filelock import FileLock\n"
        "lock = FileLock(sys.argv[1] + '/.batch.lock'); lock.acquire()\n"
        "print('held', flush=True); time.sleep(0.4)\n"
        "open(sys.argv[1] + '/.batch.owner', 'w').write('pid 4242 on elsewhere since then\\n')\n"
        "time.sleep(60)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match="pid 4242 on elsewhere"):
            BatchLock(tmp_path).__enter__()
    finally:
        holder.kill()
        holder.wait()


def test_a_full_disk_names_out_and_leaves_no_new_out_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    class FullDisk(lock_module.SoftFileLease):  # the lease's marker cannot be written
        def acquire(self, *args: object, **kwargs: object) -> None:
            raise OSError(28, os.strerror(28))

    monkeypatch.setattr(lock_module, "SoftFileLease", FullDisk)
    out = tmp_path / "new" / "out"
    with pytest.raises(OutputError, match="out: cannot lock the output folder: No space left on device"):
        BatchLock(out).__enter__()
    assert not (tmp_path / "new").exists()  # exit 2: a new OUT is not created
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "manifest.json").write_text("{}")
    with pytest.raises(OutputError, match="cannot lock the output folder"):
        BatchLock(tmp_path / "old").__enter__()
    assert sorted(os.listdir(tmp_path / "old")) == [LOCK_NAME, "manifest.json"]  # an OUT of before: kept
    monkeypatch.undo()
    with BatchLock(out):  # a run that writes nothing in a new OUT leaves none either
        assert (out / OWNER_NAME).is_file()
    assert not (tmp_path / "new").exists()
