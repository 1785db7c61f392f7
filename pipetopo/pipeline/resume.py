"""Resuming the geometry stage: the records kept across runs and their reuse.

With a :class:`RecordCache` the records live in the run's cache, outside any published output
version (panoramas named by their hash, so old and new never share a file), and are linked
into the output folder; without one they are read back from the output folder itself. A
record is reused only when its configuration digest, input fingerprint and panorama SHA-256
all match: a run killed between writing a panorama and its record can never pair a stale
record with a new panorama (or the reverse).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipetopo.io import atomic
from pipetopo.io.outputs import OutputFolder
from pipetopo.pipeline.records import (
    VisitGeometry,
    exits_from_record,
    panorama_from_record,
    read_json,
    read_panorama_png,
    sha256_hex,
)


@dataclass(frozen=True)
class RecordCache:
    """Per-visit records kept across runs, outside any published output version.

    ``visits/<visit>.<stage>.json`` and ``panoramas/<visit>.<sha256[:16]>.png``: a panorama is
    named by its content, so a record can only ever point at the bytes it was written with.
    """

    root: Path

    def record(self, visit: str, stage: str) -> Path:
        return self.root / "visits" / f"{visit}.{stage}.json"

    def panorama(self, visit: str, sha: str) -> Path:
        return self.root / "panoramas" / f"{visit}.{sha[:16]}.png"

    def forget_other_panoramas(self, visit: str, sha: str) -> None:
        """Remove the visit's panoramas that its current record does not name."""
        folder = self.root / "panoramas"
        keep = self.panorama(visit, sha).name
        prefix = f"{visit}."
        for entry in os.scandir(folder):
            rest = entry.name[len(prefix) :]
            if (
                entry.name.startswith(prefix)
                and entry.name != keep
                and len(rest) == 20
                and rest.endswith(".png")
            ):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)


class Store:
    """Where a visit's records are read and written: the cache, else the output folder."""

    def __init__(self, out: OutputFolder, cache: RecordCache | None):
        self.out, self.cache = out, cache

    def record(self, visit: str, stage: str) -> Path:
        return self.cache.record(visit, stage) if self.cache else self.out.visit_record(visit, stage)

    def panorama(self, visit: str, sha: str) -> Path:
        return self.cache.panorama(visit, sha) if self.cache else self.out.panorama_png(visit)

    def has_records(self, visit: str, stages: Sequence[str]) -> bool:
        """Whether the visit has a record file for every stage (current or not)."""
        return all(self.record(visit, stage).is_file() for stage in stages)

    def write(self, visit: str, records: dict[str, dict[str, Any]], png: bytes | None) -> None:
        """Panorama first, then the records that name it (each file atomic)."""
        sha = records["stitch"].get("panorama_sha256")
        if png is not None:
            atomic.write_bytes(self.panorama(visit, sha), png)
        for stage, record in records.items():
            atomic.write_json(self.record(visit, stage), record)
        if self.cache is not None and sha:
            self.cache.forget_other_panoramas(visit, sha)

    def export(self, visit: str, stages: Sequence[str], sha: str | None) -> None:
        """Link the visit's current files from the cache into the output folder."""
        if self.cache is None:
            return
        pairs = [(self.cache.record(visit, stage), self.out.visit_record(visit, stage)) for stage in stages]
        if sha:
            pairs.append((self.cache.panorama(visit, sha), self.out.panorama_png(visit)))
        for source, target in pairs:
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(source, target)  # cache files are never changed in place, only replaced
            except FileExistsError:
                os.unlink(target)
                os.link(source, target)
            except OSError:
                shutil.copyfile(source, target)


def resume(
    store: Store,
    visit: str,
    stages: Sequence[str],
    digests: dict[str, str],
    fingerprint: str,
    heading: float | None,
) -> tuple[VisitGeometry, str | None] | None:
    """The visit's results from its records, when they are complete and current; else None.

    Also returns the panorama's SHA-256 (None for a failed stitch).
    """
    records = {}
    for stage in stages:
        record = read_json(store.record(visit, stage))
        if (
            record is None
            or record.get("config_digest") != digests[stage]
            or record.get("input_fingerprint") != fingerprint
        ):
            return None
        records[stage] = record
    stitched = records["stitch"]
    if stitched.get("status") != "ok":
        return VisitGeometry(visit, None, None, heading, stitched.get("error"), True, 0.0), None
    sha = stitched.get("panorama_sha256")
    if not isinstance(sha, str) or any(r.get("panorama_sha256") != sha for r in records.values()):
        return None  # an exits record found on another panorama than this stitch record's
    try:
        data = store.panorama(visit, sha).read_bytes()
        if sha256_hex(data) != sha:
            return None  # the panorama is not the one the record was written with
        image, valid = read_panorama_png(data)
        panorama = panorama_from_record(stitched, image, valid)
        found = None
        if "exits" in records:
            if records["exits"]["status"] != "ok":
                error = records["exits"]["error"]
                return VisitGeometry(visit, panorama, None, heading, error, True, 0.0), sha
            found = exits_from_record(records["exits"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return VisitGeometry(visit, panorama, found, heading, None, True, 0.0), sha
