"""The versions folder ``.OUT.pipetopo`` beside a published ``OUT``: its layout, and its upkeep.

What lies where (:mod:`pipetopo.io.publish` draws the whole picture)::

    PARENT/OUT -> .OUT.pipetopo/v000007        the link pipetopo publishes
    PARENT/.OUT.pipetopo/
        v000006/, v000007/                    versions (KEEP_VERSIONS of them are kept)
        staging-<pid>/, link-<pid>            a run's version being built, its link being made
        cache/                                per-visit records; ``*.part`` files half written

Upkeep is pruning old versions after a publish, and removing what killed runs left (staging
folders, links, ``*.part`` cache files), only ever under the run lock. Nothing here checks an
``--out`` or publishes (that is :mod:`pipetopo.io.publish`).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from pathlib import Path

from filelock import FileLock, Timeout

VERSION_PREFIX = "v"
VERSION_RE = re.compile(r"^v(\d{6})$")
STAGING_PREFIX = "staging-"
LINK_PREFIX = "link-"  # a run's new link, renamed over OUT
LEGACY_PREFIX = "legacy-"  # a real OUT of older pipetopo versions, kept until superseded
KEEP_VERSIONS = 2  # the current one and the one before (a reader may still walk it)
HOME_RE = re.compile(r"^\..+\.pipetopo$")  # .NAME.pipetopo: a versions folder


def versions_dir(out: Path) -> Path:
    """The hidden sibling folder holding every version, the lock and the cache of ``out``."""
    return out.parent / f".{out.name}.pipetopo"


def versions_owner(home: Path) -> Path:
    """The ``out`` whose versions folder ``home`` (``.NAME.pipetopo``) is: :func:`versions_dir`'s inverse."""
    return home.parent / home.name[1 : -len(".pipetopo")]


def absolute(path: Path) -> Path:
    """``path`` made absolute with its parent resolved (the last part may not exist)."""
    path = Path(os.path.abspath(path))
    return path.parent.resolve() / path.name


def inside_versions(path: str | Path) -> Path | None:
    """The ``.NAME.pipetopo`` versions folder that ``path`` (taken as written, links not
    followed) lies in, or None."""
    path = Path(os.path.abspath(path))
    return next((p for p in (path, *path.parents) if HOME_RE.match(p.name)), None)


def in_staging(path: str | Path) -> bool:
    """Whether ``path`` lies inside a run's staging folder (``.NAME.pipetopo/staging-<pid>/``):
    a folder its run is building, to be published with it."""
    path = absolute(Path(path))
    return any(
        p.name.startswith(STAGING_PREFIX) and HOME_RE.match(p.parent.name) for p in (path, *path.parents)
    )


def published_out(folder: str | Path) -> Path | None:
    """The published ``OUT`` whose version ``folder`` is (``OUT`` itself, or the version folder
    it links to), or None: where a command must not write into ``folder``."""
    folder = Path(folder)
    if folder.is_symlink() and managed_link(folder):
        return folder
    real = Path(os.path.realpath(folder))
    home = real.parent
    if VERSION_RE.match(real.name) and HOME_RE.match(home.name):
        return versions_owner(home)
    return None


def managed_link(path: Path) -> bool:
    """Whether ``path`` is a link pipetopo published (to ``.NAME.pipetopo/vNNNNNN``)."""
    try:
        target = Path(os.readlink(path))
    except OSError:
        return False
    return (
        len(target.parts) == 2
        and target.parts[0] == versions_dir(path).name
        and VERSION_RE.match(target.parts[1]) is not None
    )


def prune(home: Path) -> None:
    """Remove all but the newest KEEP_VERSIONS versions (and legacy folders once superseded)."""
    found = sorted(e.name for e in os.scandir(home) if VERSION_RE.match(e.name))
    for name in found[:-KEEP_VERSIONS]:
        _remove(home / name)
    for entry in os.scandir(home):
        if entry.name.startswith(LEGACY_PREFIX) and len(found) >= KEEP_VERSIONS:
            _remove(Path(entry.path))


def _remove(path: Path) -> None:
    """Remove a version: a folder, or a link found in its place (rmtree refuses a link, and
    ignore_errors would leave it there for good)."""
    if path.is_symlink():
        with contextlib.suppress(OSError):
            path.unlink()
    else:
        shutil.rmtree(path, ignore_errors=True)


def clean_leftovers(home: Path) -> None:
    """Remove the staging folders and links of killed runs, and ``*.part`` files in the cache,
    from the versions folder ``home`` (call only under its lock: a live run's are the same)."""
    for entry in os.scandir(home):
        if entry.name.startswith(STAGING_PREFIX):
            shutil.rmtree(entry.path, ignore_errors=True)
        elif entry.name.startswith(LINK_PREFIX):
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
    cache = home / "cache"
    if cache.is_dir():
        for current, _, files in os.walk(cache):
            for name in files:
                if name.endswith(".part"):
                    with contextlib.suppress(OSError):
                        os.unlink(Path(current) / name)


def clean_after_killed_runs(out: str | Path) -> bool:
    """Remove what killed runs left in ``out``'s versions folder (:func:`clean_leftovers`) under
    its lock, for an output no run publishes to now (a batch's skipped mission); nothing while a
    run holds the lock. True when something was found and removed."""
    home = versions_dir(absolute(Path(out)))
    try:
        with os.scandir(home) as listing:
            if not any(e.name.startswith((STAGING_PREFIX, LINK_PREFIX)) for e in listing):
                return False
        with FileLock(str(home / "lock"), timeout=0):
            clean_leftovers(home)
    except (Timeout, OSError):  # no versions folder; a live run's lock; a lock this user cannot take
        return False
    return True
