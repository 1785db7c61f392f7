"""Publishing an output folder as one atomic step, under a lock.

A run never writes into the folder users read. ``OUT`` is a symbolic link to a complete,
immutable version folder; a run builds the next version in a staging folder and then swaps
the link with one ``rename(2)``, so a reader of ``OUT/map.json`` sees the old complete outputs
or the new complete ones, never a mix and never half a file::

    PARENT/OUT -> .OUT.pipetopo/v000007        relative symbolic link (what users open)
    PARENT/.OUT.pipetopo/
        lock, owner                           the run lock (filelock) and who holds it
        v000006/, v000007/                    the previous and the current version
        staging-<pid>/                        the version being built (removed on failure)
        cache/                                per-visit records kept for resumption

The same mechanism serves a whole mission (build-map) and a batch of missions: a run is
``with Publisher(out).run() as run: ...write under run.staging...; run.publish()``. Why each
instant is safe, including a killed run and a folder written by older versions of pipetopo,
is in docs/reliability.md. The versions folder's names, its pruning and the removal of what
killed runs left are in :mod:`pipetopo.io.versions`.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import errno
import os
import shutil
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from filelock import FileLock, Timeout

from pipetopo.errors import OutputError
from pipetopo.io.atomic import working_directory_in
from pipetopo.io.ownership import folder_kind, foreign_entries, json_document, json_format
from pipetopo.io.versions import (
    LEGACY_PREFIX,
    LINK_PREFIX,
    STAGING_PREFIX,
    VERSION_PREFIX,
    VERSION_RE,
    absolute,
    clean_leftovers,
    inside_versions,
    managed_link,
    prune,
    versions_dir,
    versions_owner,
)
from pipetopo.text import utf8_text

RENAME_EXCHANGE = 2
BATCH_RECORD = "batch.json"  # what pipetopo batch adds to each mission's outputs
# A batch's OUT holds these (pipetopo.batch.lock, pipetopo.batch.manifest; io does not import batch).
BATCH_LOCK, BATCH_MANIFEST, BATCH_MANIFEST_FORMAT = ".batch.lock", "manifest.json", "pipetopo.batch-manifest/"
# True while a batch worker publishes its mission (:func:`publishing_for_batch`): only then may
# a folder batch published be published again.
_FOR_BATCH = contextvars.ContextVar("pipetopo_publishing_for_batch", default=False)


@contextlib.contextmanager
def publishing_for_batch() -> Iterator[None]:
    """Within it (this thread), a mission folder of a batch's OUT (a published link whose
    version holds ``batch.json``) may be published over: pipetopo batch's own worker."""
    token = _FOR_BATCH.set(True)
    try:
        yield
    finally:
        _FOR_BATCH.reset(token)


def _inside(child: Path, parent: Path) -> bool:
    return child == parent or parent in child.parents


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        descriptor = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def _exchange(first: Path, second: Path) -> bool:
    """Swap two paths atomically with ``renameat2(RENAME_EXCHANGE)``; False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    result = renameat2(at_fdcwd, os.fsencode(first), at_fdcwd, os.fsencode(second), RENAME_EXCHANGE)
    if result != 0:
        code = ctypes.get_errno()
        if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
            return False
        raise OSError(code, os.strerror(code), str(second))
    return True


def check_output_folder(out: str | Path, mission: str | Path | None = None, kind: str = "map") -> Path:
    """Refuse an output folder that cannot be used, before any work is done.

    Parameters
    ----------
    out
        The ``--out`` folder.
    mission
        The mission folder read by the run: ``out`` may not lie inside it, nor it inside ``out``.
    kind
        What the run publishes: ``"map"`` (build-map, stitch, exits) or ``"evaluation"``; a
        folder holding the other kind is refused (an evaluation never replaces a map).

    Returns
    -------
    Path
        ``out`` made absolute (a symbolic link of the user's own is followed).

    Raises
    ------
    OutputError
        When ``out`` is an existing file, a folder pipetopo did not write (the rule is in
        :mod:`pipetopo.io.ownership`), inside a versions folder, overlaps the mission, is (or
        holds) the working directory as a real folder, holds the
        other kind of output, is a mission's folder in a batch's output (:func:`batch_mission`;
        outside :func:`publishing_for_batch`),
        or its name leaves no room for ``.NAME.pipetopo`` beside it.
    """
    path = absolute(Path(out))
    followed = _follow_user_links(path)  # a link of the user's own: publish where it points
    if followed != path:
        _check_name(followed, followed)  # a user's link into a version would change that version
        path = followed
    if path.exists() and not path.is_dir():
        raise OutputError("--out names an existing file, not a folder", path)
    _check_name(path, Path(out))
    home = inside_versions(Path(os.path.realpath(path.parent)) / path.name)
    if home is not None and not _FOR_BATCH.get():  # through a published folder's link, into a version
        raise OutputError(
            f"--out lies inside the published folder {versions_owner(home)} (its versions are never "
            "modified; the next run there would drop it); give a folder beside it",
            path,
        )
    if mission is not None:
        root = Path(mission).resolve()
        target = path.resolve() if path.is_symlink() else path
        if _inside(target, root) or _inside(versions_dir(path), root):
            raise OutputError(f"--out lies inside the mission folder {root}; give a folder outside it", path)
        if _inside(root, target) or _inside(root, versions_dir(path)):
            raise OutputError(f"the mission {root} lies inside --out; give another output folder", path)
    _check_not_working_directory(path)
    try:
        found = folder_kind(path, published=path.is_symlink()) if path.is_dir() else None
        if path.is_dir() and not path.is_symlink():
            _check_real_folder(path, found)
    except OSError as err:
        raise OutputError(f"cannot read the output folder: {err.strerror or err}", path) from err
    if found is not None and found != kind:
        what = "a map (map.json)" if found == "map" else "an evaluation (report.json)"
        raise OutputError(f"--out holds {what}, which this run would replace; give another folder", path)
    held = None if _FOR_BATCH.get() else batch_mission(path)
    if held is not None:
        key, top = held
        raise OutputError(
            f"--out is mission {key}'s folder in the pipetopo batch output {top} (its batch.json "
            "names the mission, that folder holds batch's manifest): batch publishes there and "
            "would replace this run's outputs; give another --out",
            path,
        )
    return path


def _check_not_working_directory(path: Path) -> None:
    """Refuse a real folder ``path`` that is the working directory or holds it: publishing
    moves it into ``.NAME.pipetopo`` for a link, and the shell would be left in the old folder."""
    which = working_directory_in(path) if path.is_dir() and not path.is_symlink() else None
    if which is not None:
        raise OutputError(
            f"--out {which} the working directory: publishing moves that folder aside for a "
            "link, leaving this shell in the old one; run from outside it (cd ..) or give another --out",
            path,
        )


def batch_mission(path: Path) -> tuple[str, Path] | None:
    """``(key, OUT)`` where ``path`` is mission ``key``'s folder in the pipetopo batch output
    ``OUT``: ``path`` (a link or a real folder, a restored copy) holds the ``batch.json`` batch
    writes, which names ``key``, and is ``OUT/<key>`` of a folder holding batch's lock or its
    manifest (by its format). None otherwise: a mission's folder copied out of OUT alone is
    just a map folder, which no batch publishes to."""
    record = json_document(path / BATCH_RECORD)
    key = record.get("mission") if isinstance(record, dict) else None
    if not isinstance(key, str) or not key:
        return None
    parts = key.split("/")
    if len(parts) >= len(path.parts) or [utf8_text(p) for p in path.parts[-len(parts) :]] != parts:
        return None
    top = path.parents[len(parts) - 1]
    if os.path.lexists(top / BATCH_LOCK):
        return key, top
    form = json_format(top / BATCH_MANIFEST)
    return (key, top) if form.startswith(BATCH_MANIFEST_FORMAT) else None


def _follow_user_links(path: Path) -> Path:
    """``path`` with its user's links followed (each made absolute, its parent resolved), up to
    a link pipetopo published (kept: publishing replaces it) or a path that is no link."""
    for _ in range(40):  # as the kernel's ELOOP limit
        if not path.is_symlink() or managed_link(path):
            return path
        path = absolute(path.parent / os.readlink(path))
    raise OutputError("--out is a loop of symbolic links", path)


def prune_refusal(path: Path) -> str | None:
    """Why ``path`` (a vanished mission's ``OUT/<key>`` in a batch) must not be removed, or None:
    it is absent, a link pipetopo published, or a real folder pipetopo wrote whose every entry
    is pipetopo's (:mod:`pipetopo.io.ownership`). Anything else is the user's."""
    if not os.path.lexists(path) or managed_link(path):
        return None
    if path.is_symlink():
        return f"{path} is a symbolic link pipetopo did not make"
    if not path.is_dir():
        return f"{path} is a file pipetopo did not write"
    try:
        kind = folder_kind(path)
        foreign = foreign_entries(path, kind=kind) if kind is not None else []
        with os.scandir(path) as listing:
            empty = next(listing, None) is None
    except OSError as err:
        return f"{path} cannot be read ({err.strerror or err})"
    if kind is None and not empty:
        return f"{path} is a folder pipetopo did not write"
    if foreign:
        return f"{path} holds files pipetopo did not write ({', '.join(foreign)})"
    return None


def _check_name(path: Path, given: Path) -> None:
    """Refuse a path written into pipetopo's versions folders (``given``, as the caller wrote it;
    batch publishes a mission inside a folder that is another's link on purpose, see
    docs/batch.md), the file system's root (no name: nothing can stand beside it), or a name
    too long for ``.NAME.pipetopo``."""
    if path.parent == path:
        raise OutputError(
            "--out is the root folder, which holds everything else (the mission too); give a "
            "folder for the outputs (an unset variable, as in --out $MAPS/, gives /)",
            path,
        )
    inside = inside_versions(given)
    if inside is not None:
        owner = versions_owner(inside)
        raise OutputError(
            f"--out lies inside {inside}, where pipetopo keeps the versions of {owner} "
            "(a version is never modified); give a folder outside it",
            path,
        )
    existing = next(p for p in path.parents if p.exists())
    try:
        limit = os.pathconf(existing, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    needed = len(os.fsencode(versions_dir(path).name))
    if needed > limit:
        raise OutputError(
            f"--out's name is {len(os.fsencode(path.name))} bytes long: pipetopo keeps its versions "
            f"beside it in .NAME.pipetopo, which this file system allows for names of at most "
            f"{limit - (needed - len(os.fsencode(path.name)))} bytes; give a shorter --out",
            path,
        )


def _check_real_folder(path: Path, kind: str | None) -> None:
    """A real (not published) folder may be taken over only when it is empty or pipetopo's own
    (``kind``: what :func:`folder_kind` found in it)."""
    with os.scandir(path) as listing:
        if next(listing, None) is None:
            return
    if kind is None:
        raise OutputError(
            "--out names a folder that pipetopo did not write (no map.json or report.json of "
            "pipetopo's); give a new or empty folder",
            path,
        )
    foreign = foreign_entries(path, kind=kind)
    if foreign:
        raise OutputError(
            f"--out holds files pipetopo did not write ({', '.join(foreign)}); a run replaces the "
            "whole folder: move them out or give another folder",
            path,
        )


def _holder(owner: Path) -> str:
    try:
        text = owner.read_text(encoding="utf-8").strip()
    except OSError:
        text = ""
    return text or "another process"


@dataclass
class Run:
    """One locked run on an output folder.

    Attributes
    ----------
    out
        The published path (a link once published).
    staging
        The folder to write this run's version into.
    cache
        The folder that survives runs (per-visit records for resumption).
    """

    out: Path
    staging: Path
    cache: Path
    published: Path | None = None

    def publish(self) -> Path:
        """Make the staging folder the current version of ``out`` in one atomic step.

        Returns the new version folder. Older versions beyond the last two are pruned.
        """
        home = self.staging.parent
        numbers = [int(m.group(1)) for e in os.scandir(home) if (m := VERSION_RE.match(e.name))]
        version = home / f"{VERSION_PREFIX}{max(numbers, default=0) + 1:06d}"
        _fsync_tree(self.staging)
        os.rename(self.staging, version)
        link = home / f"{LINK_PREFIX}{os.getpid()}"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(link)
        os.symlink(Path(home.name) / version.name, link)
        if self.out.is_dir() and not self.out.is_symlink():
            self._migrate(link, numbers)
        else:
            os.replace(link, self.out)  # rename(2) over the old link: atomic
        _fsync_dir(self.out.parent)
        self.published = version
        prune(home)
        return version

    def _migrate(self, link: Path, numbers: list[int]) -> None:
        """Replace a real folder of older pipetopo versions by the link, keeping it as a version."""
        legacy = self.staging.parent / f"{VERSION_PREFIX}{min(numbers, default=1) - 1:06d}"
        if legacy.exists() or min(numbers, default=1) - 1 < 0:
            legacy = self.staging.parent / f"{LEGACY_PREFIX}{os.getpid()}"
        if _exchange(link, self.out):
            os.rename(link, legacy)  # ``link`` now names the old real folder
        else:
            # Without renameat2 there is an instant with no OUT at all (never a mixed one).
            os.rename(self.out, legacy)
            os.replace(link, self.out)


def _fsync_tree(folder: Path) -> None:
    """Flush the folder entries of a staged version (files are flushed as they are written)."""
    for current, dirs, _ in os.walk(folder):
        for name in dirs:
            _fsync_dir(Path(current) / name)
    _fsync_dir(folder)


class Publisher:
    """Runs on one output folder: checks, the lock, staging, publishing and clean-up.

    Parameters
    ----------
    out
        The ``--out`` folder.
    mission
        The mission folder read (``out`` may not overlap it), or None.
    kind
        What is published: ``"map"`` or ``"evaluation"`` (see :func:`check_output_folder`).
    """

    def __init__(self, out: str | Path, mission: str | Path | None = None, kind: str = "map"):
        self.out = check_output_folder(out, mission, kind)
        self.home = versions_dir(self.out)

    @contextlib.contextmanager
    def run(self) -> Iterator[Run]:
        """Lock ``out``, give a staging folder, and remove it unless it was published.

        Raises
        ------
        OutputError
            When another run holds the lock, or the folder cannot be written (read-only, full).
        """
        try:
            self.home.mkdir(parents=True, exist_ok=True)
            lock = FileLock(str(self.home / "lock"), timeout=0)
            lock.acquire()
        except Timeout as err:
            raise OutputError(
                f"in use by another pipetopo run ({_holder(self.home / 'owner')}); "
                "wait for it or give another --out",
                self.out,
            ) from err
        except OSError as err:
            raise OutputError(f"cannot write the output folder: {err.strerror or err}", self.out) from err
        try:
            staging = self.home / f"{STAGING_PREFIX}{os.getpid()}"
            try:
                (self.home / "owner").write_text(
                    f"pid {os.getpid()} on {socket.gethostname()}\n", encoding="utf-8"
                )
                clean_leftovers(self.home)
                staging.mkdir()
            except OSError as err:
                raise OutputError(f"cannot write the output folder: {err.strerror or err}", self.out) from err
            run = Run(self.out, staging, self.home / "cache")
            try:
                yield run
            except OSError as err:
                if err.errno is None:
                    raise
                where = f" ({err.filename})" if err.filename else ""
                raise OutputError(
                    f"cannot write outputs: {err.strerror}{where}; the previous outputs are unchanged",
                    self.out,
                ) from err
            finally:
                if run.published is None:
                    shutil.rmtree(staging, ignore_errors=True)
        finally:
            with contextlib.suppress(OSError):
                (self.home / "owner").unlink()
            lock.release()
