"""A lock-free single-producer / single-consumer ring of EMG samples in ``multiprocessing.shared_memory``.

The device host (producer) writes samples and status; the control process (consumer) reads them without
blocking and without a lock. Memory layout (all little-endian, offsets in bytes; documented in docs/emg.md)::

    0    u32  magic 0x524F594D ("MYOR")     4    u16  layout version (2)    6   u16  channels
    8    u32  capacity (slots, power of 2)   12   u32  host state (HostState)
    16   u64  write_count: samples ever published; written LAST, after the slot data
    24   i64  heartbeat_ns: host CLOCK_MONOTONIC at its last loop turn
    32   u64  dropped_notifications    40  u64  corrupt_notifications    48  u64  connects
    56   u64  failed_connects          64  u64  disconnects              72  u64  imu_samples
    80   u64  buffer_overflow          88  u64  long_gaps                96  u64  stalls
    104  i32  battery percent (-1 unknown)   108  u32  stop_requested (written by the consumer only)
    112  u16 x 4  firmware major, minor, patch, hardware_rev   120  u32  error_seq (odd while the text changes)
    128  128 B  last error, UTF-8, NUL padded
    256  i64[capacity]  stamps_ns
    256 + 8 * capacity  int8[capacity][channels]  samples

Rules that make it lock-free: every field has exactly one writer; the producer fills slots
``write_count .. write_count + n - 1`` (mod capacity) and only then stores the new ``write_count`` with one
aligned 8-byte store; the consumer loads ``write_count``, copies the slots it has not read, then loads
``write_count`` again and discards whatever the producer may have overwritten meanwhile (counted as
``overrun``). The error text is guarded by ``error_seq`` (a sequence lock): the producer makes it odd, rewrites
the text, makes it even; the consumer copies the text between two equal even reads, so it never sees a torn or
half-cleared message. Ordering relies on the producer's data stores becoming visible before its counter store, which
x86-64 (TSO) guarantees; on weakly ordered CPUs the re-check still bounds the damage to the samples it counts.
"""

from __future__ import annotations

from enum import IntEnum
from multiprocessing import shared_memory

import numpy as np

from ..shm_ring import SeqText, SharedRing, attach_segment, create_segment

MAGIC = 0x524F594D
VERSION = 2
HEADER_SIZE = 256
ERROR_OFFSET, ERROR_SIZE = 128, 128

HEADER = np.dtype(
    {
        "names": [
            "magic",
            "version",
            "channels",
            "capacity",
            "host_state",
            "write_count",
            "heartbeat_ns",
            "dropped_notifications",
            "corrupt_notifications",
            "connects",
            "failed_connects",
            "disconnects",
            "imu_samples",
            "buffer_overflow",
            "long_gaps",
            "stalls",
            "battery",
            "stop_requested",
            "firmware",
            "error_seq",
        ],
        "formats": [
            "<u4",
            "<u2",
            "<u2",
            "<u4",
            "<u4",
            "<u8",
            "<i8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<u8",
            "<i4",
            "<u4",
            ("<u2", (4,)),
            "<u4",
        ],
        "offsets": [0, 4, 6, 8, 12, 16, 24, 32, 40, 48, 56, 64, 72, 80, 88, 96, 104, 108, 112, 120],
        "itemsize": HEADER_SIZE,
    }
)

#: Counters the host copies from its session statistics (same names as ``ConnectionStats`` fields).
STAT_FIELDS = (
    "dropped_notifications",
    "corrupt_notifications",
    "connects",
    "failed_connects",
    "disconnects",
    "imu_samples",
    "buffer_overflow",
    "long_gaps",
    "stalls",
)


class HostState(IntEnum):
    STARTING = 0
    SCANNING = 1
    CONNECTING = 2
    STREAMING = 3
    RECONNECTING = 4
    STOPPED = 5
    FAILED = 6


def ring_size(capacity: int, channels: int) -> int:
    return HEADER_SIZE + capacity * (8 + channels)


class EmgRing(SharedRing):
    """One end of the ring. :meth:`create` for the consumer (owner), :meth:`attach` for the producer."""

    _views = ("header", "_write_count", "_error", "stamps", "samples", "_text")

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        super().__init__(shm, owner)
        buf = shm.buf
        self.header = np.ndarray((), dtype=HEADER, buffer=buf)
        if int(self.header["magic"]) != MAGIC or int(self.header["version"]) != VERSION:
            raise ValueError(f"shared memory {shm.name} is not an EMG ring of layout version {VERSION}")
        self.capacity = int(self.header["capacity"])
        self.channels = int(self.header["channels"])
        self._write_count = np.ndarray((1,), dtype="<u8", buffer=buf, offset=16)
        self._text = SeqText(buf, ERROR_OFFSET, ERROR_SIZE, self.header["error_seq"])
        self._error = self._text.text
        self.stamps = np.ndarray((self.capacity,), dtype="<i8", buffer=buf, offset=HEADER_SIZE)
        self.samples = np.ndarray(
            (self.capacity, self.channels), dtype=np.int8, buffer=buf, offset=HEADER_SIZE + 8 * self.capacity
        )
        self._mask = self.capacity - 1
        self._written = int(self._write_count[0])  # producer's private copy
        self._read = int(self._write_count[0])  # consumer's position
        self.overrun = 0  # samples the consumer lost because the producer lapped it

    # ----------------------------------------------------------- creation
    @classmethod
    def create(cls, capacity: int = 8192, channels: int = 8) -> EmgRing:
        if capacity < 2 or capacity & (capacity - 1):
            raise ValueError(f"ring capacity must be a power of two >= 2, got {capacity}")
        shm = create_segment(ring_size(capacity, channels))
        header = np.ndarray((), dtype=HEADER, buffer=shm.buf)
        header["magic"], header["version"], header["channels"], header["capacity"] = MAGIC, VERSION, channels, capacity
        header["battery"] = -1
        del header
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str) -> EmgRing:
        return cls(attach_segment(name), owner=False)

    # ----------------------------------------------------------- producer
    def write(self, stamps: np.ndarray, samples: np.ndarray) -> None:
        """Publish ``n`` samples. More than ``capacity`` at once keeps only the newest ``capacity``."""
        n = len(stamps)
        if n == 0:
            return
        cap = self.capacity
        w = self._written
        if n > cap:
            w += n - cap
            stamps, samples, n = stamps[-cap:], samples[-cap:], cap
        start = w & self._mask
        first = min(n, cap - start)
        self.stamps[start : start + first] = stamps[:first]
        self.samples[start : start + first] = samples[:first]
        if first < n:
            self.stamps[: n - first] = stamps[first:]
            self.samples[: n - first] = samples[first:]
        self._written = w + n
        self._write_count[0] = self._written  # publish: the one store the consumer synchronises on

    def set_state(self, state: HostState) -> None:
        self.header["host_state"] = int(state)

    def heartbeat(self, now_ns: int) -> None:
        self.header["heartbeat_ns"] = now_ns

    def set_error(self, message: str) -> None:
        """Replace the error text (no-op if unchanged), under ``error_seq`` so a reader never sees it torn."""
        self._text.set(message)

    def last_error(self, attempts: int = 100) -> str | None:
        """The host's last error text, copied between two equal even ``error_seq`` reads (None if none).

        The producer holds the sequence odd only for one 128-byte copy, so a retry almost never repeats; after
        ``attempts`` changing reads (a host rewriting it without pause) the text is reported as unreadable."""
        return self._text.get(attempts)

    # ----------------------------------------------------------- consumer
    def read_new(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Everything published since the previous call: ``(stamps (n,), samples (n, C) int8, lost)``.

        ``lost`` counts samples overwritten before this consumer could read them (also added to ``overrun``).
        """
        w = int(self._write_count[0])
        r = self._read
        lost = 0
        if w - r > self.capacity:
            lost = w - r - self.capacity
            r = w - self.capacity
        n = w - r
        if n <= 0:
            return _EMPTY_STAMPS, np.zeros((0, self.channels), np.int8), 0
        start = r & self._mask
        end = start + n
        if end <= self.capacity:
            stamps = self.stamps[start:end].copy()
            samples = self.samples[start:end].copy()
        else:
            stamps = np.concatenate((self.stamps[start:], self.stamps[: end - self.capacity]))
            samples = np.concatenate((self.samples[start:], self.samples[: end - self.capacity]))
        w2 = int(self._write_count[0])
        clobbered = w2 - self.capacity - r  # slots rewritten while we copied them
        if clobbered > 0:
            clobbered = min(clobbered, n)
            stamps, samples = stamps[clobbered:], samples[clobbered:]
            lost += clobbered
        self._read = w
        self.overrun += lost
        return stamps, samples, lost

    def status(self) -> dict:
        """A snapshot of the host's status fields (for reports; not for the 1 kHz path)."""
        h = self.header
        out = {name: int(h[name]) for name in STAT_FIELDS}
        out.update(
            host_state=HostState(int(h["host_state"])).name.lower(),
            write_count=int(self._write_count[0]),
            heartbeat_ns=int(h["heartbeat_ns"]),
            battery_percent=None if int(h["battery"]) < 0 else int(h["battery"]),
            firmware=tuple(int(v) for v in h["firmware"]),
            last_error=self.last_error(),
            overrun=self.overrun,
        )
        return out


_EMPTY_STAMPS = np.zeros(0, np.int64)
_EMPTY_STAMPS.flags.writeable = False
