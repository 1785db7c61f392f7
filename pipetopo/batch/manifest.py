"""The batch manifest: per mission, what its outputs were made from, never half-written.

``OUT/manifest.json`` records, per mission key, the fingerprint of its inputs (file names, sizes
and modification times; with ``--verify`` also a digest of their contents), the digest of the
effective configuration, the pipetopo version, the outcome and its summary row, and the SHA-256
of the map.json it published. A mission whose three match the manifest,
whose last outcome was ``ok`` and whose outputs are still the ones it published is skipped.

During a run each finished mission is appended to ``OUT/manifest.journal`` as one JSON line,
written by one ``write(2)`` and fsync'd (a line cut short by a crash has no newline and is
ignored); at the end of the run the journal is folded into manifest.json (replaced in one
rename), then removed. Reading replays the journal over manifest.json, so a killed run leaves
the manifest of the missions finished before it, and a mission costs one line, not a rewrite
of every mission's record (docs/benchmarks.md, section "Batch", has the numbers).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipetopo.batch.lock import LEASE_NAME, LOCK_NAME, OWNER_NAME
from pipetopo.batch.names import utf8_text
from pipetopo.batch.summary import JSON_NAME, SUMMARY_FORMAT
from pipetopo.config import Config, config_to_dict
from pipetopo.errors import BatchError, OutputError
from pipetopo.io.atomic import dumps_json, write_json
from pipetopo.io.ownership import json_document, json_format
from pipetopo.io.publish import BATCH_RECORD

MANIFEST_NAME = "manifest.json"
JOURNAL_NAME = "manifest.journal"
MANIFEST_FORMAT = "pipetopo.batch-manifest/1"
CHUNK = 1 << 20
DIGEST_PREFIX = "sha256:"  # an entry's ``published``: its map.json's digest


def _loads(text: str | bytes) -> Any:
    """``text`` parsed as JSON; nesting too deep for Python's parser (a RecursionError) is a
    ValueError, as any other unparsable text: a damaged manifest, never an internal error."""
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError("JSON nested too deep to parse") from None


def _files(path: Path) -> list[tuple[str, str]]:
    """Every file of a mission as (name relative to its folder, path), in os.walk's order
    (sorted, a folder's files before its sub-folders'; links to folders not entered).

    Strings and ``os.scandir``, not Path objects: a rerun fingerprints every file of every
    mission, and path objects cost twice the system calls.
    """
    if path.is_file():
        return [(path.name, str(path))]
    found: list[tuple[str, str]] = []
    _walk(os.path.abspath(path), "", found)
    return found


def _walk(folder: str, prefix: str, found: list[tuple[str, str]]) -> None:
    try:
        with os.scandir(folder) as listing:
            entries = list(listing)
    except OSError:
        return  # as os.walk: an unreadable folder adds nothing
    files, folders = [], []
    for entry in entries:
        try:
            inside = entry.is_dir()
        except OSError:
            inside = False
        if not inside:
            files.append(entry.name)
        elif not entry.is_symlink():
            folders.append(entry.name)
    found.extend((prefix + name, os.path.join(folder, name)) for name in sorted(files))
    for name in sorted(folders):
        _walk(os.path.join(folder, name), f"{prefix}{name}/", found)


def _kind(mode: int) -> str | None:
    """None for a regular file; else what it is (a FIFO, a device, a socket: never opened, so
    a stray FIFO in a mission folder cannot hang the run)."""
    if stat.S_ISREG(mode):
        return None
    for test, name in (
        (stat.S_ISFIFO, "fifo"),
        (stat.S_ISCHR, "char-device"),
        (stat.S_ISBLK, "block-device"),
        (stat.S_ISSOCK, "socket"),
    ):
        if test(mode):
            return name
    return "special"


def _content(path: str) -> str:
    digest = hashlib.sha256()
    # O_NONBLOCK: a file turned into a FIFO since its stat must not block the open.
    descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with open(descriptor, "rb") as handle:
        kind = _kind(os.fstat(descriptor).st_mode)
        if kind is not None:
            return kind
        while block := handle.read(CHUNK):
            digest.update(block)
    return digest.hexdigest()


def fingerprint(mission: Path, extra: tuple[Path, ...] = (), verify: bool = False) -> tuple[str, str | None]:
    """The fingerprint of a mission's inputs: (names + sizes + mtimes digest, contents digest).

    Parameters
    ----------
    mission
        The mission folder or file; every file under it counts.
    extra
        Files beside it that its outputs depend on (truth, layout).
    verify
        Also hash every file's contents (the second item; None without it).

    A file that vanishes while it is read counts as missing (the mission is then run, and its
    reader names what is wrong). Only regular files are hashed: a FIFO, device or socket is
    fingerprinted by its type alone (never opened: reading a FIFO would wait forever).
    """
    stats, contents = hashlib.sha256(), hashlib.sha256() if verify else None
    root = mission if mission.is_dir() else mission.parent
    for name, path in [*_files(mission), *((os.path.relpath(p, root), str(p)) for p in extra)]:
        try:
            info = os.stat(path)
            kind = _kind(info.st_mode)
            if kind is not None:
                stats.update(f"{name}\0{kind}\n".encode())
                if contents is not None:
                    contents.update(f"{name}\0{kind}\n".encode())
                continue
            stats.update(f"{name}\0{info.st_size}\0{info.st_mtime_ns}\n".encode())
            if contents is not None:
                contents.update(f"{name}\0{_content(path)}\n".encode())
        except OSError:
            stats.update(f"{name}\0missing\n".encode())
    return stats.hexdigest(), contents.hexdigest() if contents is not None else None


# Files only a batch run leaves in OUT (its lock, lease and owner, its journal), and the
# summary's format: a folder holding one is batch's, whatever became of its manifest.
BATCH_FILES = (LOCK_NAME, LEASE_NAME, OWNER_NAME, JOURNAL_NAME)
SUMMARY_PREFIX = SUMMARY_FORMAT.split("/")[0] + "/"


def _batch_output(out: Path) -> bool:
    """Whether ``out``'s other files show a pipetopo batch wrote it (see :data:`BATCH_FILES`)."""
    if any(os.path.lexists(out / name) for name in BATCH_FILES):
        return True
    return json_format(out / JSON_NAME).startswith(SUMMARY_PREFIX)  # "" where it is damaged


def foreign_manifest(path: Path) -> str | None:
    """Why ``path`` (an existing manifest.json) is not a manifest pipetopo batch wrote, or None
    when it is one: a JSON object whose ``format`` is ``pipetopo.batch-manifest/...``, or a
    damaged one (empty, cut, no format) in a folder whose other files show a batch wrote it
    (a full disk or a copy cut short; :meth:`Manifest.load` then names ``--force``). Anything
    else is someone else's, and neither the run nor ``--force`` replaces it."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return "not a pipetopo batch manifest (not a regular file)"
        data = _loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        why, name = getattr(err, "strerror", None) or err, None
    else:
        name = data.get("format") if isinstance(data, dict) else None
        if isinstance(name, str) and name.startswith(MANIFEST_FORMAT.split("/")[0] + "/"):
            return None
        why = f"format is {name!r}"
    if name is None and _batch_output(path.parent):  # another tool's format is never damage
        return None
    return f"not a pipetopo batch manifest ({why}): this folder is not one pipetopo batch wrote"


def map_digest(folder: Path) -> str:
    """``sha256:<hex>`` of ``folder``'s map.json: what the manifest records as published
    (OSError where it cannot be read)."""
    return DIGEST_PREFIX + _content(str(folder / "map.json"))


def known_digest(value: str | None) -> bool:
    """Whether ``value`` (an entry's ``published``) is a digest :func:`map_digest` gave."""
    return (
        isinstance(value, str) and value.startswith(DIGEST_PREFIX) and len(value) == len(DIGEST_PREFIX) + 64
    )


def config_digest(config: Config) -> str:
    """SHA-256 of the effective configuration's deterministic JSON."""
    return hashlib.sha256(dumps_json(config_to_dict(config)).encode()).hexdigest()


@dataclass
class Entry:
    """One mission's record: its inputs' fingerprint, config digest, version and outcome."""

    form: str
    fingerprint: str
    content_digest: str | None
    config_digest: str
    pipetopo: str
    status: str
    row: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] | None = None
    # The SHA-256 of the map.json batch published for it (``sha256:<hex>``, :func:`map_digest`);
    # None (or "", or this field's unreleased link form) for an entry recorded before: not known.
    published: str | None = None

    def replaced_why(self, out: Path, key: str) -> str | None:
        """Why ``out`` (the mission's OUT/<key>, holding a map.json) no longer holds the outputs
        batch published (another run's, a copy, a hand edit), or None: they are batch's.

        Judged by content, a link or a real folder alike (a copy restored with ``cp -rL``): the
        ``batch.json`` only batch writes, and map.json's digest. An entry without the digest
        (recorded before batch kept it) is judged by batch.json alone and gets the digest now
        (the manifest saves it), so later copies and edits are told apart as well."""
        folder = Path(os.path.realpath(out))  # one version read throughout: a link swapped meanwhile
        if not (folder / BATCH_RECORD).is_file():
            return "no batch.json beside its map.json: another run's outputs"
        named = json_document(folder / BATCH_RECORD)  # another mission's copied over: its name
        named = named.get("mission") if isinstance(named, dict) else None
        if named != key:
            return f"its batch.json names {utf8_text(str(named)) if named else 'no mission'}, not {key}"
        try:
            digest = map_digest(folder)
        except OSError as err:
            return f"its map.json cannot be read: {err.strerror or err}"
        if not known_digest(self.published):
            self.published = digest
        elif digest != self.published:
            return "its map.json is not the one batch published"
        return None

    def replaced(self, out: Path, why: str) -> str:
        """The warning of a mission redone although unchanged: ``out`` is no longer batch's (``why``)."""
        with contextlib.suppress(OSError):  # a real folder has no link to name
            why = f"{why}; it links to {os.readlink(out)}"
        return f"{utf8_text(str(out))} was replaced since this batch published it ({why}): redone"

    def unchanged(self, fingerprint: str, content: str | None, config: str, version: str) -> bool:
        """Whether outputs made from these inputs are current: by contents where both digests
        are known (``--verify``), else by names, sizes and times."""
        if content is not None and self.content_digest is not None:
            same_inputs = content == self.content_digest
        else:
            same_inputs = fingerprint == self.fingerprint
        return (
            self.status == "ok" and same_inputs and config == self.config_digest and version == self.pipetopo
        )


class Manifest:
    """``OUT/manifest.json`` and its journal: entries by mission key.

    :meth:`record` appends one mission to the journal; :meth:`save` folds everything into
    manifest.json (one rename) and removes the journal.
    """

    def __init__(self, path: Path, entries: dict[str, Entry] | None = None, archive: str | None = None):
        self.path = path
        self.journal = path.with_name(JOURNAL_NAME)
        self.entries: dict[str, Entry] = entries or {}
        self.archive = archive  # the archive's absolute path its outputs were made from (None: unknown)

    @classmethod
    def load(cls, out: Path) -> Manifest:
        """Read the manifest of ``out`` with its journal replayed (empty where there is none).

        Raises
        ------
        BatchError
            If either exists but is not a manifest (names the file). A file that is not
            pipetopo's (:func:`foreign_manifest`) is refused whatever the options; one of
            pipetopo's it cannot read (another format version, damaged entries) names
            ``--force``, which starts afresh.
        """
        path = out / MANIFEST_NAME
        manifest = cls(path)
        if path.exists():
            why = foreign_manifest(path)
            if why is not None:
                raise BatchError(f"{why}; give a new or empty --out", path)
            try:
                data = _loads(path.read_text(encoding="utf-8"))
                if data.get("format") != MANIFEST_FORMAT:
                    raise ValueError(f"format is {data.get('format')!r}, not {MANIFEST_FORMAT!r}")
                manifest.entries = {key: Entry(**value) for key, value in data["missions"].items()}
                manifest.archive = data.get("archive")
            except (OSError, ValueError, TypeError, KeyError, AttributeError) as err:
                raise BatchError(
                    f"a batch manifest this pipetopo cannot read ({err}); --force starts afresh, "
                    "redoing every mission",
                    path,
                ) from err
        manifest._replay()
        return manifest

    def _replay(self) -> None:
        """Apply the journal's complete lines in order (a torn last line is skipped)."""
        try:
            data = self.journal.read_bytes()
        except FileNotFoundError:
            return
        except OSError as err:
            raise BatchError(
                f"cannot read the manifest's journal: {err.strerror or err}", self.journal
            ) from err
        for number, line in enumerate(data.split(b"\n")[:-1], start=1):  # the last: "" or torn
            try:
                item = _loads(line)
                value = item["entry"]
                entry = None if value is None else Entry(**value)
                key = item["mission"]
            except (ValueError, TypeError, KeyError) as err:
                raise BatchError(
                    f"line {number}: not a manifest journal line ({err}); --force starts afresh, "
                    "redoing every mission",
                    self.journal,
                ) from err
            if entry is None:
                self.entries.pop(key, None)
            else:
                self.entries[key] = entry

    def record(self, key: str, entry: Entry | None) -> None:
        """Set (``None``: forget) one mission: one fsync'd line appended to the journal
        (OutputError naming it when it cannot be written)."""
        if entry is None:
            self.entries.pop(key, None)
        else:
            self.entries[key] = entry
        line = (
            json.dumps(
                {"mission": key, "entry": None if entry is None else vars(entry)},
                sort_keys=True,
                separators=(",", ":"),
            )
            + "\n"
        )
        data = line.encode()
        try:
            descriptor = os.open(self.journal, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                size = os.fstat(descriptor).st_size
                try:
                    if os.write(descriptor, data) != len(data):
                        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                    os.fsync(descriptor)
                except OSError:  # a part of the line would run into the next one: cut it off
                    with contextlib.suppress(OSError):
                        os.ftruncate(descriptor, size)
                    raise
            finally:
                os.close(descriptor)
        except OSError as err:  # a full disk, a read-only OUT: that file named
            raise OutputError(f"cannot write: {err.strerror or err}", self.journal) from err

    def save(self) -> None:
        """Fold every entry into manifest.json, replaced in one rename (keys sorted: the same
        entries give the same bytes), then remove the journal.

        Raises
        ------
        OutputError
            When manifest.json cannot be written (a full disk): it and the journal are left as
            they were, so the next run still reads every mission recorded."""
        document = {
            "format": MANIFEST_FORMAT,
            "archive": self.archive,
            "missions": {key: vars(self.entries[key]) for key in sorted(self.entries)},
        }
        try:
            write_json(self.path, document)
        except OSError as err:
            raise OutputError(f"cannot write: {err.strerror or err}", self.path) from err
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.journal)
