"""OUT, the batch's output folder: its own files, the checks that it may be used, and the outputs
of missions gone from the archive (kept and reported, or with ``--prune`` removed).

A mission's outputs under OUT are its link ``OUT/<key>`` and its versions folder
(:func:`pipetopo.io.versions.versions_dir`). Pruning removes them only under OUT, never where they
are or hold a live mission's, nor where the mission may still be there unsearched, nor
what pipetopo did not publish there (a user's folder at ``OUT/<key>``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipetopo.batch import summary
from pipetopo.batch.discover import ArchiveMission, Discovery
from pipetopo.batch.lock import LEASE_NAME, LOCK_NAME
from pipetopo.batch.manifest import JOURNAL_NAME, MANIFEST_NAME, Manifest, foreign_manifest
from pipetopo.errors import BatchError
from pipetopo.io.publish import prune_refusal
from pipetopo.io.versions import HOME_RE, versions_dir, versions_owner

if TYPE_CHECKING:
    from pipetopo.batch.plan import RunState
    from pipetopo.batch.run import BatchOptions


# OUT's own files: a mission at the top of the archive named so is refused (its outputs would replace one).
RESERVED_NAMES = frozenset({MANIFEST_NAME, JOURNAL_NAME, summary.CSV_NAME, summary.JSON_NAME})


def check_out(out: Path, archive: Path) -> Path:
    """OUT made absolute; refused where it is a file, another tool's folder or holds the archive.

    OUT is batch's own when it holds the batch's files, its manifest.json being pipetopo's by
    content (:func:`pipetopo.batch.manifest.foreign_manifest`); a mission's folder under it is
    checked when the mission publishes (:func:`pipetopo.io.publish.check_output_folder`).
    """
    path = Path(os.path.abspath(out))
    if path.exists() and not path.is_dir():
        raise BatchError("--out names an existing file, not a folder", path)
    archive = Path(os.path.abspath(archive))
    if path == archive or archive.resolve().is_relative_to(path.resolve()):
        raise BatchError("the archive lies inside --out; give an output folder beside it", path)
    if path.is_dir():
        names = {e.name for e in os.scandir(path)}
        if names and not names & {MANIFEST_NAME, JOURNAL_NAME, LOCK_NAME, LEASE_NAME}:
            if HOME_RE.match(path.name):  # `--out ..` from inside OUT/<key>: the link's real parent
                raise BatchError(
                    f"--out is the versions folder of {versions_owner(path)}, not a batch's output "
                    "folder (from inside OUT/<key>, '..' is that folder); give OUT's own path",
                    path,
                )
            raise BatchError(
                "--out is a folder that pipetopo batch did not write (no manifest.json); "
                "give a new or empty folder",
                path,
            )
        why = foreign_manifest(path / MANIFEST_NAME) if MANIFEST_NAME in names else None
        if why is not None:  # refused before the lock, whatever the options (--force included)
            raise BatchError(f"{why}; give a new or empty --out", path / MANIFEST_NAME)
    return path


def check_missions(out: Path, missions: list[ArchiveMission]) -> None:
    """Refuse an OUT inside a mission folder (its outputs would be the mission's input)."""
    real = out.resolve()
    for mission in missions:
        if mission.path.is_dir() and real.is_relative_to(mission.path.resolve()):
            raise BatchError(
                f"--out lies inside mission {mission.key}; give an output folder outside every mission", out
            )


def check_prune(manifest: Manifest, archive: Path, missions: list[ArchiveMission]) -> None:
    """Refuse ``--prune`` where it would remove outputs by mistake: no mission found (an empty or
    unmounted archive) or OUT made from another archive."""
    if not missions and manifest.entries:
        raise BatchError(
            "--prune refused: no missions found in the archive (empty or not mounted?); "
            f"it would remove the outputs of all {len(manifest.entries)} missions",
            archive,
        )
    if manifest.archive is not None and manifest.archive != str(archive):
        raise BatchError(
            f"--prune refused: this output folder was made from another archive "
            f"({manifest.archive}); run without --prune or give that archive",
            archive,
        )


def reserved_clash(key: str) -> str | None:
    """The batch's own file a mission's outputs would replace (OUT/<key>), or None."""
    first = key.split("/", 1)[0]
    return first if first in RESERVED_NAMES else None


def _own_paths(out: Path, key: str) -> list[Path]:
    """Where a mission's outputs live under OUT: its link and versions folder, each as named
    and as resolved."""
    paths = [out / key, versions_dir(out / key)]
    return paths + [Path(os.path.realpath(p)) for p in paths]


def _holder_of(out: Path, key: str, live: list[tuple[str, list[Path]]]) -> str | None:
    """The live mission whose outputs the vanished ``key``'s outputs hold (or are), or None:
    a target that is, or is an ancestor of, one of its paths, as named or resolved."""
    targets = _own_paths(out, key)
    for other, paths in live:
        if any(p == t or t in p.parents for p in paths for t in targets):
            return other
    return None


def _remove_outputs(out: Path, target: Path) -> None:
    """Remove a mission's outputs (link or folder, and its versions folder), then the folders
    above it up to OUT that this left empty."""
    with contextlib.suppress(FileNotFoundError):
        if target.is_symlink() or target.is_file():
            target.unlink()
        else:
            shutil.rmtree(target)
    shutil.rmtree(versions_dir(target), ignore_errors=True)
    parent = target.parent
    while parent != out and out in parent.parents:
        try:
            os.rmdir(parent)
        except OSError:  # not empty (or gone): the folders above hold other outputs
            break
        parent = parent.parent


def _unsearched(key: str, root: Path, found: Discovery, live: set[str]) -> tuple[str | None, str | None]:
    """Why a mission missing from this run's missions may still be there: (why its outputs are
    kept, a warning line) or (None, None) when it is gone.

    It lies under a folder the run did not search (a symbolic link, an unreadable folder, a
    dangling .mcap link: warned about already), or inside a folder that is now a mission (a
    mission is never searched inside, so the one below it is hidden, not gone)."""
    source = root / key
    if found.hidden(source):
        return "it lies under a folder not searched (see the warnings)", None
    parts = key.split("/")
    holder = next((k for k in ("/".join(parts[:n]) for n in range(1, len(parts))) if k in live), None)
    if holder is not None and os.path.lexists(source):
        return (
            f"it lies inside mission {holder} (a mission is not searched inside)",
            f"{source}: not searched, inside mission {holder} (a mission inside a mission is not "
            "searched); its outputs are kept",
        )
    return None, None


def record_gone(
    options: BatchOptions,
    manifest: Manifest,
    missions: list[ArchiveMission],
    out: Path,
    found: Discovery,
    root: Path,
    state: RunState,
    report: Callable[[dict[str, Any]], None],
) -> None:
    """Rows of missions in the manifest but no longer in the archive (pruned with ``prune``).

    Pruning runs before the missions, so a vanished mission's outputs in a live one's way
    (inside the folder it publishes to: a mission's sub-folder became the mission) are gone
    before it publishes; it never removes outputs that are or hold a live mission's (a mission
    became a folder of missions), nor those of a mission that is still there but was not
    searched (:func:`_unsearched`): those are kept, the mission reported vanished with why.
    """
    keys = {m.key for m in missions}
    vanished = sorted(set(manifest.entries) - keys)
    live = [(m.key, _own_paths(out, m.key)) for m in missions] if options.prune and vanished else []
    for key in vanished:
        entry = manifest.entries[key]
        status, outputs = "vanished", "kept (--prune removes them)"
        kept, note = _unsearched(key, root, found, keys)
        if note is not None:
            state.notes.append(note)
        if kept is not None:
            outputs = f"kept: {kept}"
        elif (
            options.prune
            and ".." not in Path(key).parts
            and not Path(key).is_absolute()
            and reserved_clash(key) is None
        ):
            holder = _holder_of(out, key, live)
            refusal = prune_refusal(out / key) if holder is None else None
            if holder is not None:
                outputs = f"kept: they hold the outputs of mission {holder}"
            elif refusal is not None:  # e.g. a user's folder its mission was refused to publish over
                outputs = f"kept: {refusal}; --prune removes only what pipetopo published"
            else:
                _remove_outputs(out, out / key)  # only ever under OUT, whatever the manifest says
                manifest.record(key, None)
                status, outputs = "pruned", "removed"
        why = "the mission is no longer in the archive" if kept is None else "the mission was not searched"
        state.gone.append(
            summary.row(mission=key, form=entry.form, status=status, error=f"{why}; outputs {outputs}")
        )
        report(state.gone[-1])
