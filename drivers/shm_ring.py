"""What the device hosts' shared-memory rings share: the segment's life and the error text under a sequence lock.

Used by the MYO sample ring (``drivers/myo/ring.py``) and the skeleton frame ring
(``drivers/mediapipe/frame_ring.py``). Standard library and numpy only: the MediaPipe tracker host loads it in
its own environment, where teleimpedance is not installed.

What must hold:
- The consumer creates (owns) the segment and alone unlinks it; a producer that attaches never does (before
  Python 3.13 an attaching process registers the segment with its resource tracker, which would unlink it when
  that process exits: :func:`attach_segment` unregisters it).
- :meth:`SharedRing.close` is idempotent; after :meth:`SharedRing.unlink` the mappings stay valid.
- The error text has one writer: :meth:`SeqText.set` makes the sequence odd, rewrites the text, makes it even;
  :meth:`SeqText.get` copies it between two equal even reads, so a reader never sees it torn or half cleared.
- :func:`stop_host` asks a host to stop through the ring's ``stop_requested`` word, waits a bounded time, then
  terminates and kills it (a child of this process), and releases the ring whatever happened.
"""

from __future__ import annotations

import subprocess
import sys
from multiprocessing import shared_memory

import numpy as np


def create_segment(size: int) -> shared_memory.SharedMemory:
    """A new zero-filled segment of ``size`` bytes."""
    shm = shared_memory.SharedMemory(create=True, size=size)
    shm.buf[:size] = bytes(size)
    return shm


def attach_segment(name: str) -> shared_memory.SharedMemory:
    """The existing segment ``name``, attached without registering it for unlinking at this process's exit."""
    shm = shared_memory.SharedMemory(name=name)
    if sys.version_info < (3, 13):
        from multiprocessing import resource_tracker

        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
    return shm


class SeqText:
    """A NUL-padded UTF-8 text of ``size`` bytes at ``offset`` in ``buf``, guarded by the u32 ``seq`` (a 0-d
    view into the same buffer)."""

    __slots__ = ("seq", "size", "text")

    def __init__(self, buf, offset: int, size: int, seq: np.ndarray) -> None:
        self.text = np.ndarray((size,), dtype=np.uint8, buffer=buf, offset=offset)
        self.size = size
        self.seq = seq

    def set(self, message: str) -> None:
        """Replace the text (no-op if unchanged: no window for a reader)."""
        raw = message.encode("utf-8", "replace")[: self.size - 1]
        text = np.zeros(self.size, np.uint8)
        text[: len(raw)] = np.frombuffer(raw, dtype=np.uint8)
        if np.array_equal(text, self.text):
            return
        seq = int(self.seq[()])
        self.seq[()] = seq + 1  # odd: being rewritten
        self.text[:] = text
        self.seq[()] = seq + 2

    def get(self, attempts: int = 100) -> str | None:
        """The text (``None`` if empty), or a note that it kept changing for ``attempts`` reads."""
        for _ in range(attempts):
            before = int(self.seq[()])
            if before % 2:
                continue
            raw = bytes(self.text)
            if int(self.seq[()]) == before:
                return raw.split(b"\0", 1)[0].decode("utf-8", "replace") or None
        return "(the host's error text kept changing while it was read)"


class SharedRing:
    """One end of a ring in a shared segment: ``owner`` (the consumer, which created it) or an attached producer.

    Subclasses build their numpy views on ``shm.buf`` and list their attribute names in ``_views`` so that
    :meth:`close` drops them before unmapping (a live buffer export would make ``SharedMemory.close`` fail).
    """

    _views: tuple[str, ...] = ()

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self.shm: shared_memory.SharedMemory | None = shm
        self.owner = owner
        self._unlinked = False

    @property
    def name(self) -> str:
        assert self.shm is not None
        return self.shm.name

    def unlink(self) -> None:
        """Owner only: remove the segment's name now (mappings stay valid); close() then only unmaps."""
        if self.owner and self.shm is not None and not self._unlinked:
            self._unlinked = True
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass

    def close(self) -> None:
        """Release this end; the owner also unlinks the segment. Idempotent."""
        if self.shm is None:
            return
        shm, self.shm = self.shm, None
        for view in self._views:
            setattr(self, view, None)
        shm.close()
        if self.owner and not self._unlinked:
            self._unlinked = True
            try:
                shm.unlink()
            except FileNotFoundError:
                pass


def stop_host(process: subprocess.Popen, ring: SharedRing, wait_s: float = 3.0) -> None:
    """Ask the host to stop (``ring.header["stop_requested"] = 1``), wait ``wait_s``, terminate it if needed (our
    own child), release the ring."""
    try:
        if ring.shm is not None:
            ring.header["stop_requested"] = 1  # type: ignore[attr-defined]
        try:
            process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            process.terminate()
            try:
                process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
    finally:
        ring.close()
