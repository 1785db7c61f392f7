"""The lock on a batch's output tree: one run per OUT at a time.

Every run, local or Dask, takes both locks, each on its own file, so a local and a Dask run
on one OUT exclude each other. The kernel lock (``filelock.FileLock``, flock(2), ``.batch.lock``)
dies with its process, so a killed run never leaves it behind. On storage shared by several
machines a kernel lock may not be honoured, so the lease (``filelock.SoftFileLease``,
``.batch.lease``) covers that: a marker naming its holder (pid, host), renewed by a heartbeat
thread. One left by a killed run is taken over: at once when its holder was on this host and is
gone, otherwise (``soft=True``, a Dask run) once its marker has gone unrenewed for ``LEASE_S``
(filelock measures it while this run waits). The 0-byte file the kernel lock leaves is never
read as a lease.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from pathlib import Path

from filelock import FileLock, SoftFileLease, Timeout

from pipetopo.errors import OutputError

LOCK_NAME = ".batch.lock"
LEASE_NAME = ".batch.lease"
OWNER_NAME = ".batch.owner"
HOLDER_WAIT_S = 1.0  # how long a refused run waits to read who holds the lock
LEASE_S = 30.0  # every run on one OUT must agree on it (filelock checks)


def _missing_folders(out: Path) -> list[Path]:
    """``out`` and its parents that do not exist yet, deepest first (what mkdir would create)."""
    missing: list[Path] = []
    for folder in (out, *out.parents):
        if os.path.lexists(folder):
            break
        missing.append(folder)
    return missing


class BatchLock:
    """Hold the lock on ``out`` for one batch run (a context manager).

    Raises
    ------
    OutputError
        When another run holds it: names that run (pid, host, when it started).
    """

    def __init__(self, out: Path, soft: bool = False):
        self.out = out
        self.soft = soft
        self.path = out / LOCK_NAME
        self.lease = out / LEASE_NAME
        self.owner = out / OWNER_NAME
        self._locks: list[FileLock | SoftFileLease] = []
        self.created: list[Path] = []  # the folders this run created for OUT, deepest first

    def _holder(self, wait: float = 0.0) -> tuple[str, str]:
        """Who holds the lock (as written in the owner file) and on which host.

        A run that has just taken the lock writes the file a moment later: the refusal reads it
        for up to ``wait`` seconds (HOLDER_WAIT_S) before saying only "another run"."""
        deadline = time.monotonic() + wait
        while True:
            try:
                text = self.owner.read_text(encoding="utf-8").split()
                return " ".join(text), text[3]
            except (OSError, IndexError):
                if time.monotonic() > deadline:
                    return "another run", ""
                time.sleep(0.05)

    def _acquire(self) -> bool:
        kernel = FileLock(str(self.path))
        try:
            kernel.acquire(timeout=0.0)
        except Timeout:
            return False
        self._locks.append(kernel)
        lease = SoftFileLease(str(self.lease), lease_duration=LEASE_S)
        # A holder on another host may be gone: only a lease left unrenewed tells (Dask runs wait).
        far = self._holder()[1] not in ("", socket.gethostname())
        for wait in [0.0, LEASE_S * 1.5] if self.soft and far else [0.0]:
            try:
                lease.acquire(timeout=wait)
            except Timeout:
                continue
            self._locks.append(lease)
            return True
        self._release()
        return False

    def _release(self) -> None:
        while self._locks:
            self._locks.pop().release()

    def __enter__(self) -> BatchLock:
        created = self.created = _missing_folders(self.out)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            taken = self._acquire()
            if taken:
                started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
                self.owner.write_text(
                    f"pid {os.getpid()} on {socket.gethostname()} since {started}\n", encoding="utf-8"
                )
        except OSError as err:  # a full disk, a read-only parent: a new OUT is not left behind
            self._undo(created)
            raise OutputError(f"cannot lock the output folder: {err.strerror or err}", self.out) from err
        if not taken:
            holder = self._holder(HOLDER_WAIT_S)[0]
            raise OutputError(
                f"another pipetopo batch is working on this output folder ({holder}); "
                "wait for it to finish or give another --out",
                self.out,
            )
        return self

    def _undo(self, created: list[Path]) -> None:
        """Release what this run took; where it created OUT (``created``: the folders, deepest
        first), remove them with the lock files it made there, unless they hold anything else.
        The files are removed only while this run holds the kernel lock: then they are its own."""
        while len(self._locks) > 1:  # the lease first (it removes its marker), the kernel lock last
            self._locks.pop().release()
        if created and self._locks:
            for path in (self.owner, self.lease, self.path):
                with contextlib.suppress(OSError):
                    path.unlink()
        self._release()
        for folder in created:
            try:
                folder.rmdir()
            except OSError:
                return

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(OSError):
            self.owner.unlink()
        try:  # a new OUT the run wrote nothing to (refused at its start: a full disk) is not kept
            bare = bool(self.created) and set(os.listdir(self.out)) <= {LOCK_NAME, LEASE_NAME, OWNER_NAME}
        except OSError:
            bare = False
        if bare:
            self._undo(self.created)
        else:
            self._release()
