"""Finding the missions of an archive, with the configuration files and survey that apply to each.

An archive is any folder tree. A folder that is a mission (the folder form: mission.yaml and
junctions/; a rosbag2 folder: metadata.yaml beside its .mcap files; a folder holding one .mcap
with mission.yaml or truth.yaml beside it, or named mission.mcap) is one mission and is never
searched inside. Any other ``.mcap`` file is one mission of its own (a bare MCAP file). Hidden
folders and the batch's own output tree are not searched; neither are symbolic links to
folders nor folders that cannot be read, and each of those (and a symbolic link to an .mcap
file that is not there) is named (:attr:`Discovery.skipped`, :attr:`Discovery.not_searched`).

Per mission, :func:`discover` also finds:

- the ``pipetopo.yaml`` files (configuration file syntax) of the folders from the archive's root
  down to the mission's folder, in that order (deeper ones win);
- ``truth.yaml`` in the mission's folder (``<stem>.truth.yaml`` beside a bare .mcap file), and
  the layout it names;
- otherwise a ``layout.yaml`` / ``layout.geojson`` in the mission's folder (``<stem>.layout.yaml``
  beside a bare file) or the nearest ancestor inside the archive (a site's survey).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

from pipetopo.batch.names import utf8_text
from pipetopo.errors import BatchError, MissionError, PipetopoError

CONFIG_NAME = "pipetopo.yaml"
# pipetopo.mission.rosbag2.METADATA: not imported here, so a rerun that skips every mission
# never loads the mission readers (pandas among them); a test checks they agree.
ROSBAG2_METADATA = "metadata.yaml"
TRUTH_NAME = "truth.yaml"
LAYOUT_NAMES = ("layout.yaml", "layout.geojson")
LAYOUT_LINE = re.compile(r"^layout:[ \t]*([^#\n]+?)[ \t]*(?:#.*)?$", re.MULTILINE)


@dataclass(frozen=True)
class ArchiveMission:
    """One mission found in an archive.

    Attributes
    ----------
    key
        Its path relative to the archive, with '/' (``site1/run3``, ``site2/run4.mcap``): the
        manifest's key and its output folder's path under OUT; a name that is not valid UTF-8
        has each undecodable byte as ``\\xNN`` (:mod:`pipetopo.batch.names`).
    path
        The mission (folder or .mcap file), absolute.
    form
        ``folder``, ``mcap``, ``mcap-folder`` or ``rosbag2``.
    configs
        The pipetopo.yaml files that apply, root first.
    truth, layout
        Ground truth and surveyed layout to evaluate against, or None.
    problem
        Why the mission cannot be run (its truth names no layout or a missing one; after
        :func:`confirm_form`, also its form could not be told), or None.
    """

    key: str
    path: Path
    form: str
    configs: tuple[Path, ...]
    truth: Path | None
    layout: Path | None
    problem: str | None = None

    @property
    def inputs(self) -> tuple[Path, ...]:
        """The files beside the mission's own that its outputs depend on (truth, layout)."""
        return tuple(p for p in (self.truth, self.layout) if p is not None)


@dataclass(frozen=True)
class Discovery:
    """What :func:`discover_all` found: the missions (path order) and the folders it did not
    search, each as one line (a symbolic link to a folder, a folder it could not read)."""

    missions: list[ArchiveMission]
    skipped: tuple[str, ...]
    not_searched: tuple[Path, ...] = ()  # those folders (and dangling .mcap links), as found

    def hidden(self, path: Path) -> bool:
        """Whether ``path`` is, or lies under, something not searched (its missions unknown)."""
        return any(path == p or p in path.parents for p in self.not_searched)


def _folder_form(folder: Path, names: set[str]) -> str | None:
    """The form of a folder that is a mission, or None (not one: search inside)."""
    if "mission.yaml" in names and "junctions" in names and (folder / "junctions").is_dir():
        return "folder"
    mcaps = [n for n in names if n.lower().endswith(".mcap") and (folder / n).is_file()]
    if ROSBAG2_METADATA in names and mcaps:
        return "rosbag2"
    if len(mcaps) == 1 and ({"mission.yaml", TRUTH_NAME} & names or mcaps[0] == "mission.mcap"):
        return "mcap-folder"
    return None


def confirm_form(mission: ArchiveMission) -> ArchiveMission:
    """The mission with its form confirmed by the mission reader's own test (a problem it
    raises becomes the mission's). Done only for missions about to run: an unchanged mission
    was read by the last run, and the readers' imports cost a rerun more than its own work."""
    if mission.form == "mcap" or mission.problem is not None:
        return mission
    from pipetopo.mission.forms import detect_form

    try:
        form = detect_form(mission.path)
    except MissionError as err:
        return replace(mission, problem=str(err))
    return replace(mission, form=form.kind if form is not None else "folder")


def _read_survey(path: Path) -> tuple[Path | None, str | None]:
    """The layout a truth.yaml names (relative to it), or why it cannot be used.

    Returns (layout, None); (None, problem) where the truth names no layout or one that is not
    there: its node names refer to that layout, so no other (a site's survey) may stand in;
    (None, None) where the file cannot be read (the evaluation names what is wrong with it).
    A simulator's truth.yaml runs to megabytes of per-visit detail: the top-level ``layout:``
    line is read first (a rerun parses every mission's), the whole YAML only without one.
    """
    # The layout's name as written (``layout: 2024-03-02`` is a file, not a date), as evaluate's
    # truth reader takes it; imported here, so a rerun that finds no truth never loads it.
    from pipetopo.config.strict_yaml import parse_yaml

    try:
        text = path.read_text(encoding="utf-8")
        found = LAYOUT_LINE.search(text)
        data = parse_yaml(f"layout: {found.group(1)}\n" if found else text, path, text_keys=("layout",))
        name = data.get("layout") if isinstance(data, dict) else None
    except (OSError, UnicodeDecodeError, PipetopoError):
        return None, None
    if not isinstance(name, str) or not name:
        return None, f"{path}: truth names no layout (layout: a path relative to it)"
    candidate = (path.parent / name).resolve()
    if not candidate.is_file():
        return None, f"{path}: truth names layout {name!r}, which is not there ({candidate})"
    return candidate, None


def _nearest_layout(folders: list[Path], own: list[Path]) -> Path | None:
    for candidate in own:
        if candidate.is_file():
            return candidate
    for folder in reversed(folders):
        for name in LAYOUT_NAMES:
            if (folder / name).is_file():
                return folder / name
    return None


def _mission(
    archive: Path, path: Path, form: str, folders: list[Path], problem: str | None
) -> ArchiveMission:
    """Assemble one mission with its configuration chain, truth and layout."""
    # Valid UTF-8 (undecodable bytes as \xNN): the key is written to the manifest and summary
    # and names the outputs under OUT; ``path`` keeps the real name to read the mission by.
    key = utf8_text(path.relative_to(archive).as_posix())
    configs = tuple(f / CONFIG_NAME for f in folders if (f / CONFIG_NAME).is_file())
    if form == "mcap":
        stem = path.name[: -len(path.suffix)] if path.suffix else path.name
        truth_file = path.parent / f"{stem}.truth.yaml"
        own_layouts = [path.parent / f"{stem}.{name}" for name in LAYOUT_NAMES]
    else:
        truth_file = path / TRUTH_NAME
        own_layouts = [path / name for name in LAYOUT_NAMES]
        configs += ((path / CONFIG_NAME),) if (path / CONFIG_NAME).is_file() else ()
    truth = truth_file if truth_file.is_file() else None
    named, wrong = _read_survey(truth) if truth else (None, None)
    layout = named if named or wrong else _nearest_layout(folders, own_layouts)
    problem = problem or wrong
    return ArchiveMission(key, path, form, configs, truth, layout, problem)


def discover(archive: str | Path, skip: tuple[Path, ...] = ()) -> list[ArchiveMission]:
    """Every mission under ``archive``, at any depth, in path order (:func:`discover_all`'s)."""
    return discover_all(archive, skip).missions


def discover_all(archive: str | Path, skip: tuple[Path, ...] = ()) -> Discovery:
    """Every mission under ``archive``, at any depth, and the folders not searched.

    Parameters
    ----------
    archive
        The archive's root folder.
    skip
        Folders not to search (the batch's output tree when it lies inside the archive).

    Raises
    ------
    BatchError
        If ``archive`` is not a folder.
    """
    root = Path(os.path.abspath(archive))
    if not root.is_dir():
        raise BatchError("the archive is not a folder", root)
    root = root.resolve()
    if _folder_form(root, {e.name for e in os.scandir(root)}) is not None:
        raise BatchError(
            "the archive is itself a mission; give the folder that holds missions (or use build-map)", root
        )
    skipped = {Path(os.path.abspath(s)).resolve() for s in skip}
    found: list[ArchiveMission] = []
    notes: list[tuple[Path, str]] = []
    _walk(root, root, [], skipped, found, notes)
    return Discovery(
        sorted(found, key=lambda m: m.key), tuple(n for _, n in notes), tuple(p for p, _ in notes)
    )


def _walk(
    archive: Path,
    folder: Path,
    ancestors: list[Path],
    skipped: set[Path],
    found: list[ArchiveMission],
    notes: list[tuple[Path, str]],
) -> None:
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except OSError as err:
        notes.append(
            (
                folder,
                f"{folder}: not searched, cannot read the folder ({err.strerror or err}); "
                "missions in it are not run",
            )
        )
        return
    names = {e.name for e in entries}
    chain = [*ancestors, folder]
    form = _folder_form(folder, names) if folder != archive else None
    if form is not None:
        found.append(_mission(archive, folder, form, ancestors, None))
        return
    for entry in entries:
        if entry.name.startswith("."):
            continue
        path = Path(entry.path)
        if entry.is_dir(follow_symlinks=False):
            if path not in skipped:
                _walk(archive, path, chain, skipped, found, notes)
        elif entry.is_symlink() and entry.is_dir():
            notes.append(
                (
                    path,
                    f"{path}: not searched, a symbolic link to a folder ({os.readlink(path)}); "
                    "give the archive the folder itself, or link the files",
                )
            )
        elif entry.name.lower().endswith(".mcap") and entry.is_file():
            found.append(_mission(archive, path, "mcap", chain, None))
        elif entry.name.lower().endswith(".mcap") and entry.is_symlink() and not os.path.exists(path):
            notes.append(
                (
                    path,
                    f"{path}: not searched, a symbolic link to a file that is not there "
                    f"({os.readlink(path)}); its mission is not run, its outputs kept",
                )
            )
