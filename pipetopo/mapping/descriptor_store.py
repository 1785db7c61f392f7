"""Appearance descriptors kept on disk while a mission is mapped, so memory stays flat in its length.

build-map reduces each visit's panorama to its :class:`~pipetopo.mapping.appearance.Descriptor`
as the visit is done (issue 16). Kept in memory, a descriptor costs 138 kB at the default 48 x 360
(float64 values, bool mask), so a 2,111-visit mission held 290 MB of them. A
:class:`DescriptorStore` appends each one to an unlinked temporary file instead (its valid values
as float64, its mask packed to bits: exact, so every NCC and map is unchanged) and hands back a
:class:`StoredDescriptor`: the shape and heading the NCC needs, a few hundred bytes. Reading one
back is one ``os.pread`` (the page cache, not this process's memory, holds the file).

The file lives beside the outputs (the run's staging folder: disk space is where the outputs go)
but has no name: it is removed when the store is closed or the process ends, even on a crash,
and is never published.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipetopo.mapping.appearance import Descriptor


@dataclass(frozen=True)
class StoredDescriptor:
    """A descriptor written to a :class:`DescriptorStore`: where it lies and what it is.

    Attributes
    ----------
    store
        The store holding its arrays.
    offset, valid_count
        Byte offset of its record in the store's file; number of valid cells.
    shape
        (rows, columns) of the descriptor.
    heading_left_deg, px_per_deg
        As :class:`~pipetopo.mapping.appearance.Descriptor`'s.
    """

    store: DescriptorStore
    offset: int
    valid_count: int
    shape: tuple[int, int]
    heading_left_deg: float
    px_per_deg: float

    def load(self) -> Descriptor:
        """The descriptor itself, read back from the store (equal to the one stored)."""
        return self.store.read(self)


class DescriptorStore:
    """An append-only file of descriptors (one per visit), removed when closed.

    Parameters
    ----------
    folder
        Where the unlinked file is made (build-map: the run's staging folder).
    """

    def __init__(self, folder: str | Path):
        self._file = tempfile.TemporaryFile(dir=folder, prefix=".descriptors-")  # noqa: SIM115 (closed by close())
        self._end = 0
        self.count = 0

    def add(self, descriptor: Descriptor) -> StoredDescriptor:
        """Append ``descriptor``; what to read it back by."""
        mask = np.ascontiguousarray(descriptor.mask, dtype=bool)
        valid = np.ascontiguousarray(descriptor.values[mask], dtype=np.float64)
        record = valid.tobytes() + np.packbits(mask, axis=None).tobytes()
        os.pwrite(self._file.fileno(), record, self._end)
        stored = StoredDescriptor(
            self,
            self._end,
            int(valid.size),
            tuple(descriptor.values.shape),
            descriptor.heading_left_deg,
            descriptor.px_per_deg,
        )
        self._end += len(record)
        self.count += 1
        return stored

    def read(self, stored: StoredDescriptor) -> Descriptor:
        """The descriptor ``stored`` refers to."""
        if stored.store is not self:
            raise ValueError("the descriptor was stored in another store")
        cells = stored.shape[0] * stored.shape[1]
        size = 8 * stored.valid_count + (cells + 7) // 8
        record = os.pread(self._file.fileno(), size, stored.offset)
        if len(record) != size:
            raise OSError(f"descriptor store: {len(record)} of {size} bytes read at {stored.offset}")
        valid = np.frombuffer(record, np.float64, stored.valid_count)
        bits = np.frombuffer(record, np.uint8, offset=8 * stored.valid_count)
        mask = np.unpackbits(bits, count=cells).astype(bool).reshape(stored.shape)
        values = np.zeros(stored.shape, np.float64)
        values[mask] = valid
        return Descriptor(values, mask, stored.heading_left_deg, stored.px_per_deg)

    @property
    def bytes_written(self) -> int:
        """Size of the store's file (bytes)."""
        return self._end

    def close(self) -> None:
        """Remove the file (its records can no longer be read)."""
        self._file.close()

    def __enter__(self) -> DescriptorStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
