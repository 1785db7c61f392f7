"""What file managers and archivers leave in folders: no one's work, never a visit or an image.

Two rules, because skipping is harmless and removing is not: the reader skips any folder that
looks like litter; ``--overwrite`` removes with a mission only files of known names, and
folders of known names that hold nothing else.
"""

from __future__ import annotations

from pathlib import Path

# macOS Finder's folder settings, Windows Explorer's thumbnail cache and folder settings.
LITTER_FILES = frozenset({".ds_store", "thumbs.db", "desktop.ini"})  # compared in lower case
# An archive's resource forks (zip from macOS), a Synology NAS's thumbnails: removed only when
# all they hold is such litter (a user may keep files anywhere; .Trashes holds trashed files).
LITTER_FOLDERS = frozenset({"__macosx", "@eadir"})
APPLE_DOUBLE = "._"  # macOS's resource fork of the file named after it: `._000.png` is no image
SYNOLOGY = ("SYNOFILE_THUMB", "SYNOPHOTO_")  # @eaDir's thumbnails; its streams end "@SynoEAStream"


def skipped_folder(name: str) -> bool:
    """Whether the reader skips a ``junctions/`` folder named ``name`` (hidden, ``@``, litter)."""
    return name.startswith((".", "@")) or name.lower() in LITTER_FOLDERS


def litter_file_name(name: str) -> bool:
    """Whether a file named ``name`` is an OS's litter (``.DS_Store``, ``Thumbs.db``, ``._x.png``)."""
    return name.lower() in LITTER_FILES or name.startswith(APPLE_DOUBLE)


def removable_litter(path: Path) -> bool:
    """Whether ``path`` may go with a mission it lies in: a plain litter file, or a folder of a
    known litter name holding only litter (folders and such files, no link)."""
    if path.is_symlink():
        return False
    if path.is_dir():
        return path.name.lower() in LITTER_FOLDERS and all(_made_by_the_os(f) for f in path.rglob("*"))
    return path.is_file() and litter_file_name(path.name)


def _made_by_the_os(path: Path) -> bool:
    """Whether ``path``, inside a litter folder, is what the OS puts there (a folder, a fork or
    a thumbnail, never a link)."""
    if path.is_symlink():
        return False
    if path.is_dir():
        return True
    name = path.name
    return path.is_file() and (litter_file_name(name) or name.startswith(SYNOLOGY) or "@Syno" in name)
