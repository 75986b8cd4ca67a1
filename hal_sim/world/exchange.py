"""A one-writer, one-reader exchange of fixed-size records through shared memory, where the reader never waits.

The follower's loop and the physics process (``physics_process.py``) trade their newest hand command and their
newest physics state through two of these. A first prototype used one seqlock slot: a reader that found it
being written spun until it was not, and a FIFO follower stalled 65 ms that way. Here the writer cycles
through :data:`SLOTS` slots and the reader never loops on a slot.

Layout (little-endian, in one buffer of :meth:`Exchange.size` bytes): a u64 ``published`` (the number of the
newest complete record), then :data:`SLOTS` slots of ``[u64 begin][record][u64 end]``. Record *n* (1, 2, …) goes
into slot ``n % SLOTS``: the writer stores ``begin = n``, the record, ``end = n``, then ``published = n``.

What must hold:
- :meth:`Exchange.read` returns ``(n, record)`` of a complete record, never a mix of two: it reads ``published``,
  then that slot's ``end``, record and ``begin``, and takes it only if both say *n*. Otherwise (the writer lapped
  the reader: :data:`SLOTS` records were written during the read) it tries once more with the new
  ``published``, and then gives up: ``None``, counted in :attr:`Exchange.torn`. It never waits and never loops.
- ``None`` before the first record; :attr:`Exchange.published` is the newest record's number, without reading it.
- The sequence words are loaded and stored whole (an aligned u64 through a ``memoryview`` cast: ``struct``
  writes a u64 byte by byte, and a reader saw half-written numbers that way). The ordering argument (a record is
  stored before its ``end``, ``begin`` before the record) relies on stores and loads not being reordered across
  processes, as on x86-64 (TSO), where this runs; a weaker memory model would need fences Python cannot issue.
"""

from __future__ import annotations

import struct
from typing import Any

#: Slots a writer cycles through: a read is torn only if the writer finishes SLOTS - 1 records and starts one
#: more while the reader copies one record (several physics steps on the other core).
SLOTS = 3


class Exchange:
    """Records of one :class:`struct.Struct` at ``offset`` in ``buf`` (a writable buffer shared by two processes)."""

    def __init__(self, buf: Any, offset: int, record: struct.Struct) -> None:
        if offset % 8:
            raise ValueError(f"an exchange starts on an 8-byte boundary, not at {offset}")
        self.buf = buf
        self.offset = offset
        self.record = record
        self.slot_size = 8 + ((record.size + 7) // 8) * 8 + 8
        # the sequence words, read and written whole through a u64 view (one aligned 8-byte load or store):
        # struct packs a u64 byte by byte, and a reader could see half of one
        self._words = memoryview(buf).cast("B")[: len(buf) // 8 * 8].cast("Q")
        self.written = 0  # writer side: the number of the newest record written
        self.torn = 0  # reader side: reads that gave up (the writer lapped them twice)

    @staticmethod
    def size(record: struct.Struct) -> int:
        """Bytes an exchange of ``record`` takes."""
        return 8 + SLOTS * (8 + ((record.size + 7) // 8) * 8 + 8)

    def _slot(self, n: int) -> int:
        """Byte offset of record ``n``'s slot (its ``begin`` word)."""
        return self.offset + 8 + (n % SLOTS) * self.slot_size

    def release(self) -> None:
        """Drop the view of the buffer (an mmap cannot close while one exists)."""
        self._words.release()

    # ------------------------------------------------------------------ writer
    def write(self, *values: Any) -> int:
        """Publish one record; returns its number."""
        n = self.written + 1
        at = self._slot(n)
        words = self._words
        words[at >> 3] = n  # begin
        self.record.pack_into(self.buf, at + 8, *values)
        words[(at + self.slot_size - 8) >> 3] = n  # end
        words[self.offset >> 3] = n  # published
        self.written = n
        return n

    # ------------------------------------------------------------------ reader
    @property
    def published(self) -> int:
        """The newest complete record's number (0: none yet)."""
        return int(self._words[self.offset >> 3])

    def read(self) -> tuple[int, tuple[Any, ...]] | None:
        """``(n, record)`` of the newest complete record, or ``None`` (none yet, or torn twice: counted)."""
        words, head = self._words, self.offset >> 3
        for _ in range(2):
            n = words[head]
            if n == 0:
                return None
            at = self._slot(n)
            end = words[(at + self.slot_size - 8) >> 3]
            values = self.record.unpack_from(self.buf, at + 8)
            begin = words[at >> 3]
            if begin == end == n:
                return n, values
        self.torn += 1
        return None
