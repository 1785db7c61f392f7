"""Publishing an output folder: one atomic step, the lock, refusals, migration, clean-up."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from pipetopo.errors import OutputError
from pipetopo.io import publish
from pipetopo.io.publish import Publisher, check_output_folder
from pipetopo.io.versions import versions_dir
from tests.io.published import write_version

LEGACY_MAP = json.dumps({"format": "pipetopo.map/1", "mission": "m", "nodes": [], "edges": [], "visits": []})


def test_publish_swaps_a_link_to_complete_versions(tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = write_version(out, "one")
    assert out.is_symlink() and out.resolve() == first.resolve()
    assert (out / "map.json").read_text() == "one"
    second = write_version(out, "two")
    assert (out / "map.json").read_text() == "two" and (out / "panoramas" / "0000.png").read_text() == "two"
    assert first.is_dir()  # the previous version stays for readers still inside it
    third = write_version(out, "three")
    assert not first.exists() and second.is_dir() and third.is_dir()
    # Nothing of the runs is left but versions, the cache, the lock.
    names = sorted(p.name for p in versions_dir(out).iterdir())
    assert names == ["lock", second.name, third.name]


def test_a_failed_run_leaves_the_previous_outputs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    write_version(out, "old")
    with pytest.raises(RuntimeError), Publisher(out).run() as run:
        (run.staging / "map.json").write_text("half")
        raise RuntimeError("stage failed")
    assert (out / "map.json").read_text() == "old"
    assert not [p for p in versions_dir(out).iterdir() if p.name.startswith("staging-")]


def test_a_full_disk_is_one_line_and_keeps_the_old_outputs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    write_version(out, "old")
    with pytest.raises(OutputError) as info, Publisher(out).run() as run:
        with open("/dev/full", "w") as full:  # injected: every write fails with ENOSPC
            full.write("x" * 10_000)
            full.flush()
        run.publish()
    assert "No space left on device" in str(info.value) and "unchanged" in str(info.value)
    assert (out / "map.json").read_text() == "old"


def test_a_second_run_is_refused_while_one_holds_the_lock(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with Publisher(out).run():
        with pytest.raises(OutputError) as info, Publisher(out).run():
            pass
        assert "in use by another pipetopo run" in str(info.value)
        assert f"pid {os.getpid()}" in str(info.value)
    with Publisher(out).run():  # released
        pass


def test_unusable_output_folders_are_refused_before_any_work(tmp_path: Path) -> None:
    mission = tmp_path / "mission"
    (mission / "junctions").mkdir(parents=True)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("x")
    cases = [
        (a_file, None, "existing file"),
        (foreign, None, "did not write"),
        (mission / "junctions" / "out", mission, "inside the mission"),
        (mission / "out", mission, "inside the mission"),
        (tmp_path, mission, "lies inside --out"),
    ]
    for out, owner, fragment in cases:
        with pytest.raises(OutputError) as info:
            check_output_folder(out, owner)
        assert fragment in str(info.value), (out, str(info.value))
    assert sorted(p.name for p in (mission / "junctions").iterdir()) == []


def test_a_read_only_parent_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def read_only(self: Path, *args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    monkeypatch.setattr(publish.Path, "mkdir", read_only)
    with pytest.raises(OutputError) as info, Publisher(tmp_path / "out").run():
        pass
    assert "Read-only file system" in str(info.value)


@pytest.mark.parametrize("exchange", [True, False])
def test_a_folder_of_older_versions_is_migrated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exchange: bool
) -> None:
    if not exchange:
        monkeypatch.setattr(publish, "_exchange", lambda first, second: False)
    out = tmp_path / "out"
    (out / "reports").mkdir(parents=True)
    (out / "reports" / "build_map.json").write_text("{}")
    (out / "map.json").write_text(LEGACY_MAP)
    new = write_version(out, "new")
    assert out.is_symlink() and (out / "map.json").read_text() == "new"
    kept = [p for p in versions_dir(out).iterdir() if p.is_dir() and p != new]
    assert [(p / "map.json").read_text() for p in kept] == [LEGACY_MAP]


def test_leftovers_of_a_killed_run_are_removed_under_the_lock(tmp_path: Path) -> None:
    out = tmp_path / "out"
    write_version(out, "one")
    home = versions_dir(out)
    (home / "staging-99999").mkdir()
    (home / "staging-99999" / "map.json").write_text("half")
    (home / "cache" / "visits").mkdir(parents=True)
    (home / "cache" / "visits" / ".0000.stitch.json.abc.part").write_text("{")
    with Publisher(out).run():
        assert not (home / "staging-99999").exists()
        assert not list((home / "cache").rglob("*.part"))
    assert (out / "map.json").read_text() == "one"


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): p.read_text() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_users_folder_with_a_reports_folder_is_never_taken_over(tmp_path: Path) -> None:
    # The hostile user's case: a project folder that happens to hold reports/.
    out = tmp_path / "myproj"
    (out / "reports").mkdir(parents=True)
    (out / "reports" / "q3.docx").write_text("q3")
    (out / "notes.txt").write_text("notes")
    (out / "map.json").write_text(json.dumps({"format": "someone.else/2"}))
    before = _tree(out)
    for _ in range(3):
        with pytest.raises(OutputError) as info:
            write_version(out, "new")
        assert "did not write" in str(info.value) and "--force" not in str(info.value)
    assert not out.is_symlink() and _tree(out) == before
    assert not versions_dir(out).exists()


def test_an_old_output_folder_holding_a_users_file_is_refused_naming_it(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "reports").mkdir(parents=True)
    (out / "map.json").write_text(LEGACY_MAP)
    (out / "reports" / "q3.docx").write_text("q3")
    (out / "notes.txt").write_text("notes")
    with pytest.raises(OutputError) as info:
        check_output_folder(out)
    assert "notes.txt" in str(info.value) and "reports/q3.docx" in str(info.value)
    (out / "notes.txt").unlink()
    (out / "reports" / "q3.docx").unlink()
    assert check_output_folder(out) == out  # pipetopo's files alone: taken over


def test_old_outputs_are_recognised_by_what_their_files_say(tmp_path: Path) -> None:
    stitch = tmp_path / "stitch"  # what `pipetopo stitch` wrote before publishing existed
    (stitch / "visits").mkdir(parents=True)
    (stitch / "panoramas").mkdir()
    (stitch / "visits" / "0000.stitch.json").write_text(json.dumps({"format": "pipetopo.stitch/1"}))
    (stitch / "panoramas" / "0000.png").write_bytes(b"png")
    run_only = tmp_path / "run"
    run_only.mkdir()
    (run_only / "run.json").write_text(json.dumps({"command": "build-map", "versions": {"pipetopo": "0.1"}}))
    evaluation = tmp_path / "evaluation"
    evaluation.mkdir()
    (evaluation / "report.json").write_text(json.dumps({"format": "pipetopo.report/1"}))
    (evaluation / "report.md").write_text("#")
    for folder, kind in ((stitch, "map"), (run_only, "map"), (evaluation, "evaluation")):
        assert check_output_folder(folder, kind=kind) == folder
    # A map is never replaced by an evaluation, nor an evaluation by a map.
    for folder, kind, what in (
        (stitch, "evaluation", "holds a map"),
        (evaluation, "map", "holds an evaluation"),
    ):
        with pytest.raises(OutputError) as info:
            check_output_folder(folder, kind=kind)
        assert what in str(info.value)
    # Names without pipetopo's content are not enough.
    fake = tmp_path / "fake"
    (fake / "visits").mkdir(parents=True)
    (fake / "visits" / "a.stitch.json").write_text("{}")
    (fake / "run.json").write_text(json.dumps({"command": "make"}))
    with pytest.raises(OutputError, match="did not write"):
        check_output_folder(fake)


def test_a_fifo_named_map_json_is_not_opened(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "map.json")  # opening it for reading would wait forever
    with pytest.raises(OutputError, match="did not write"):
        check_output_folder(out)


def test_inside_a_versions_folder_and_too_long_names_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    version = write_version(out, "one")
    for inside in (version, version / "sub", versions_dir(out) / "x"):
        with pytest.raises(OutputError) as info:
            check_output_folder(inside)
        assert "a version is never modified" in str(info.value), inside
    # Through the link, into the version, is refused too (R4: build-map wrote into a batch
    # mission's published outputs, which the next batch --force dropped without a word), but for
    # batch's own publishing (a mission inside another's folder, docs/batch.md).
    with pytest.raises(OutputError) as info:
        check_output_folder(out / "sub")
    assert "lies inside the published folder" in str(info.value) and str(out) in str(info.value)
    with publish.publishing_for_batch():
        assert check_output_folder(out / "sub") == version / "sub"
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    longest = tmp_path / ("n" * (limit - len(".") - len(".pipetopo")))
    assert check_output_folder(longest) == longest
    longer = tmp_path / ("n" * (len(longest.name) + 1))
    with pytest.raises(OutputError) as info:
        check_output_folder(longer)
    assert f"at most {len(longest.name)} bytes" in str(info.value)


def test_an_old_map_folder_with_a_published_evaluation_in_it_is_taken_over(tmp_path: Path) -> None:
    out = tmp_path / "old"
    out.mkdir()
    (out / "map.json").write_text(LEGACY_MAP)
    with Publisher(out / "evaluation", kind="evaluation").run() as run:  # evaluate's old default
        (run.staging / "report.json").write_text(json.dumps({"format": "pipetopo.report/1"}))
        run.publish()
    assert check_output_folder(out) == out
    (out / ".notes.pipetopo").mkdir()  # hidden, but not the versions of a name pipetopo writes
    with pytest.raises(OutputError, match=r"\.notes\.pipetopo"):
        check_output_folder(out)


def _old_map_folder(out: Path) -> None:
    """An output folder as build-map wrote it before publishing, with evaluate's old default
    evaluation/ in it: every file a name pipetopo writes there."""
    for sub in ("visits", "panoramas", "reports", "evaluation/reports"):
        (out / sub).mkdir(parents=True)
    (out / "map.json").write_text(
        json.dumps({"format": "pipetopo.map/1", "visits": [{"visit": "0000"}, {"visit": "0001"}]})
    )
    (out / "visits" / "0000.stitch.json").write_text(json.dumps({"format": "pipetopo.stitch/1"}))
    for visit in ("0000", "0001"):
        (out / "panoramas" / f"{visit}.png").write_bytes(b"png")
    for stage in ("stitch", "exits", "build_map"):
        (out / "reports" / f"{stage}.json").write_text("{}")
    (out / "evaluation" / "report.json").write_text(json.dumps({"format": "pipetopo.report/1"}))
    (out / "evaluation" / "report.md").write_text("#")
    (out / "evaluation" / "reports" / "evaluate.json").write_text("{}")


@pytest.mark.parametrize(
    ("users", "shown"),
    [
        (
            ("evaluation/notes.txt", "evaluation/mydocs/q3.docx"),
            ("evaluation/mydocs", "evaluation/notes.txt"),
        ),
        (("reports/budget.json",), ("reports/budget.json",)),
        (("panoramas/holiday.png",), ("panoramas/holiday.png",)),  # a .png, but of no visit named
        (("visits/notes.json",), ("visits/notes.json",)),
        (("evaluation/reports/budget.json",), ("evaluation/reports/budget.json",)),
        (("evaluation/panoramas/0000.png",), ("evaluation/panoramas",)),  # an evaluation has none
    ],
)
def test_users_files_inside_an_old_outputs_sub_folders_are_refused(
    tmp_path: Path, users: tuple[str, ...], shown: tuple[str, ...]
) -> None:
    # The reviewer's case: only top-level names and file endings were checked, so these were
    # moved into v000000 and deleted two runs later.
    out = tmp_path / "c4"
    _old_map_folder(out)
    assert check_output_folder(out) == out  # pipetopo's files alone: taken over
    for name in users:
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("mine")
    before = _tree(out)
    for _ in range(3):
        with pytest.raises(OutputError) as info:
            write_version(out, "new")
        assert f"did not write ({', '.join(shown)})" in str(info.value)
    assert not out.is_symlink() and _tree(out) == before


def test_an_old_evaluation_folder_is_checked_as_one(tmp_path: Path) -> None:
    out = tmp_path / "ev"
    (out / "reports").mkdir(parents=True)
    (out / "report.json").write_text(json.dumps({"format": "pipetopo.report/1"}))
    (out / "reports" / "evaluate.json").write_text("{}")
    assert check_output_folder(out, kind="evaluation") == out
    (out / "reports" / "stitch.json").write_text("{}")  # evaluate never wrote a stage report of build-map's
    with pytest.raises(OutputError, match=r"reports/stitch\.json"):
        check_output_folder(out, kind="evaluation")


def test_a_users_link_into_a_version_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "sv"
    version = write_version(out, "one")
    link = tmp_path / "mylink"
    link.symlink_to(Path(".sv.pipetopo") / version.name)
    with pytest.raises(OutputError) as info:
        check_output_folder(link)
    assert "a version is never modified" in str(info.value)
    assert sorted(p.name for p in versions_dir(out).iterdir()) == ["lock", version.name]
    # A user's link to the published folder itself publishes there, as a new version.
    (tmp_path / "tosv").symlink_to("sv")
    assert check_output_folder(tmp_path / "tosv") == out
    with Publisher(tmp_path / "tosv").run() as run:
        (run.staging / "map.json").write_text("two")
        new = run.publish()
    assert (out / "map.json").read_text() == "two" and new.parent == versions_dir(out)
    assert (tmp_path / "tosv").readlink() == Path("sv") and (version / "map.json").read_text() == "one"


def test_prune_refusal_accepts_only_what_pipetopo_wrote(tmp_path: Path) -> None:
    published = tmp_path / "pub"
    write_version(published, "one")
    old = tmp_path / "old"
    _old_map_folder(old)
    (tmp_path / "empty").mkdir()
    for path in (published, old, tmp_path / "empty", tmp_path / "absent"):
        assert publish.prune_refusal(path) is None, path
    users = tmp_path / "users"
    users.mkdir()
    (users / "file.txt").write_text("mine")
    (old / "notes.txt").write_text("mine")
    (tmp_path / "link").symlink_to(users)
    (tmp_path / "file").write_text("mine")
    for path, why in (
        (users, "a folder pipetopo did not write"),
        (old, "holds files pipetopo did not write (notes.txt)"),
        (tmp_path / "link", "a symbolic link pipetopo did not make"),
        (tmp_path / "file", "a file pipetopo did not write"),
    ):
        assert why in (publish.prune_refusal(path) or ""), path


def _batch_mission_folder(top: Path, key: str, named: str | None = None) -> Path:
    """A mission's outputs as batch publishes them at ``top/key`` (batch.json naming ``named``)."""
    folder = top / key
    folder.parent.mkdir(parents=True, exist_ok=True)
    with Publisher(folder).run() as run:
        (run.staging / "map.json").write_text(LEGACY_MAP)
        (run.staging / "batch.json").write_text(json.dumps({"mission": named or key}))
        run.publish()
    return folder


def test_only_a_mission_folder_inside_a_batch_output_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    held = _batch_mission_folder(out, "site1/run1")
    # No batch's manifest or lock above it: a mission's outputs copied out of OUT, a map folder.
    assert check_output_folder(held) == held
    (out / "manifest.json").write_text(json.dumps({"format": "pipetopo.batch-manifest/1", "missions": {}}))
    with pytest.raises(OutputError) as info:
        check_output_folder(held)
    assert str(info.value) == (
        f"{held}: --out is mission site1/run1's folder in the pipetopo batch output {out} (its "
        "batch.json names the mission, that folder holds batch's manifest): batch publishes there "
        "and would replace this run's outputs; give another --out"
    )
    restored = tmp_path / "restored" / "site1" / "run1"  # a real folder, as cp -rL leaves it
    restored.parent.mkdir(parents=True)
    restored.mkdir()
    for name in ("map.json", "batch.json"):
        (restored / name).write_bytes((held / name).read_bytes())
    assert check_output_folder(restored) == restored
    (tmp_path / "restored" / ".batch.lock").touch()  # a batch's lock, its manifest damaged or not yet
    with pytest.raises(OutputError, match="mission site1/run1's folder in the pipetopo batch output"):
        check_output_folder(restored)
    with publish.publishing_for_batch():  # batch's own worker publishes there
        assert check_output_folder(restored) == restored
    # Not where its batch.json puts it (another mission's name), nor under another tool's manifest.
    elsewhere = _batch_mission_folder(out, "site2/run9", named="site1/run1")
    assert check_output_folder(elsewhere) == elsewhere
    (out / "manifest.json").write_text(json.dumps({"format": "someone.else/1"}))
    assert check_output_folder(held) == held


def test_the_root_folder_is_refused_in_one_line(tmp_path: Path) -> None:
    # Before: StopIteration in _check_name (Path('/').parents is empty): "internal error", exit 3.
    with pytest.raises(OutputError, match="--out is the root folder"):
        check_output_folder("/", tmp_path)
    link = tmp_path / "maps"
    link.symlink_to("/")  # a user's link to the root: followed, then refused the same way
    with pytest.raises(OutputError, match="--out is the root folder"):
        check_output_folder(link)


@pytest.mark.parametrize("given", [".", "ABSOLUTE", ".."])
def test_the_working_directory_as_a_real_folder_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, given: str
) -> None:
    # Before: published, moving the shell's folder into .E.pipetopo: `ls` there showed nothing.
    (tmp_path / "E").mkdir()
    if given == "..":
        (tmp_path / "E" / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "E" / ("sub" if given == ".." else ""))
    out = tmp_path / "E" if given == "ABSOLUTE" else Path(given)
    which = "holds" if given == ".." else "is"
    with pytest.raises(OutputError, match=f"--out {which} the working directory"):
        Publisher(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["E"]
    monkeypatch.chdir(tmp_path)
    if given == "..":
        (tmp_path / "E" / "sub").rmdir()
    assert Publisher(Path("E")).out == tmp_path / "E"  # from beside it, as before
