"""A lock-free single-producer / single-consumer ring of skeleton frames in ``multiprocessing.shared_memory``.

The MediaPipe device host (producer, in the tracker environment) writes one slot per camera frame; the
``skeleton.mediapipe`` driver (consumer, on the control loop) reads the newest one without blocking. The design is
the MYO ring's (``drivers/myo/ring.py``: one writer per field, the counter published last, the error text under a
sequence lock) with a seqlock per slot, since a consumer wants the newest whole frame rather than every sample.
This module imports only the standard library, numpy and ``drivers/shm_ring.py`` (the segment's life and the
error text, shared with the MYO ring): it is loaded in both environments.

Memory layout (little-endian, offsets in bytes; docs/skeleton.md)::

    0    u32  magic 0x4B53504D ("MPSK")    4    u16  layout version (1)     6   u16  joints (25)
    8    u32  capacity (slots, power of 2)  12   u32  host state (HostState)
    16   u64  write_count: frames ever published; written LAST, after the slot
    24   i64  heartbeat_ns: host CLOCK_MONOTONIC at its last loop turn
    32   u64  camera_frames   40  u64  bodies (frames with a person)   48  u64  read_failures
    56   u64  inference_ns_sum (pose + hands, all frames)   64  u64  inference_ns_max
    72   u32  stop_requested (written by the consumer only)   76  u32  error_seq (odd while the text changes)
    80   f32  camera fps reported by OpenCV (0 unknown)   84  u32  frame width   88  u32  frame height
    128  128 B  last error, UTF-8, NUL padded
    256  slots: capacity × SLOT_SIZE

Slot (SLOT_SIZE = 768 bytes)::

    0    u64  seq: odd while the host writes the slot, 2·n after its n-th write
    8    u64  frame number (SkeletonFrame.seq, from 1)   16  i64  stamp_ns (CLOCK_MONOTONIC right after capture)
    24   i64  done_ns (after inference)   32  u8[25]  tracking   57  u8[2]  hand states (left, right)
    64   f64[25][3]  joints, m (camera frame)

What must hold: the consumer never returns a frame mixed from two writes (it copies a slot between two equal even
``seq`` loads and re-checks ``write_count`` has not lapped it); a slot written n times has ``seq == 2 n``; the host
publishes ``write_count`` only after the slot's ``seq`` is even again. As in the MYO ring, ordering relies on
x86-64 (TSO) keeping the producer's stores in program order.
"""

from __future__ import annotations

from enum import IntEnum
from multiprocessing import shared_memory

import numpy as np

from ..shm_ring import SeqText, SharedRing, attach_segment, create_segment

MAGIC = 0x4B53504D
VERSION = 1
N_JOINTS = 25
HEADER_SIZE = 256
ERROR_OFFSET, ERROR_SIZE = 128, 128
SLOT_SIZE = 768

HEADER = np.dtype(
    {
        "names": [
            "magic",
            "version",
            "joints",
            "capacity",
            "host_state",
            "write_count",
            "heartbeat_ns",
            "camera_frames",
            "bodies",
            "read_failures",
            "inference_ns_sum",
            "inference_ns_max",
            "stop_requested",
            "error_seq",
            "camera_fps",
            "width",
            "height",
        ],
        "formats": [
            *("<u4", "<u2", "<u2", "<u4", "<u4", "<u8", "<i8"),
            *("<u8", "<u8", "<u8", "<u8", "<u8", "<u4", "<u4", "<f4", "<u4", "<u4"),
        ],
        "offsets": [0, 4, 6, 8, 12, 16, 24, 32, 40, 48, 56, 64, 72, 76, 80, 84, 88],
        "itemsize": HEADER_SIZE,
    }
)

SLOT = np.dtype(
    {
        "names": ["seq", "frame", "stamp_ns", "done_ns", "tracking", "hands", "joints"],
        "formats": ["<u8", "<u8", "<i8", "<i8", ("u1", (N_JOINTS,)), ("u1", (2,)), ("<f8", (N_JOINTS, 3))],
        "offsets": [0, 8, 16, 24, 32, 57, 64],
        "itemsize": SLOT_SIZE,
    }
)
assert 64 + 8 * 3 * N_JOINTS <= SLOT_SIZE

STAT_FIELDS = ("camera_frames", "bodies", "read_failures", "inference_ns_sum", "inference_ns_max")


class HostState(IntEnum):
    STARTING = 0
    LOADING = 1  # importing mediapipe and building the graphs (several seconds)
    STREAMING = 2  # the camera is open and frames are coming
    ENDED = 3  # a video file ended (without looping)
    STOPPED = 4
    FAILED = 5


def ring_size(capacity: int) -> int:
    return HEADER_SIZE + capacity * SLOT_SIZE


class FrameRing(SharedRing):
    """One end of the ring: :meth:`create` for the consumer (owner), :meth:`attach` for the producer."""

    _views = ("header", "_write_count", "slots", "_seqs", "_text")

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        super().__init__(shm, owner)
        buf = shm.buf
        self.header = np.ndarray((), dtype=HEADER, buffer=buf)
        if int(self.header["magic"]) != MAGIC or int(self.header["version"]) != VERSION:
            raise ValueError(f"shared memory {shm.name} is not a skeleton frame ring of layout version {VERSION}")
        self.capacity = int(self.header["capacity"])
        self._write_count = np.ndarray((1,), dtype="<u8", buffer=buf, offset=16)
        self._text = SeqText(buf, ERROR_OFFSET, ERROR_SIZE, self.header["error_seq"])
        self.slots = np.ndarray((self.capacity,), dtype=SLOT, buffer=buf, offset=HEADER_SIZE)
        self._seqs = np.ndarray(
            (self.capacity,), dtype="<u8", buffer=buf, offset=HEADER_SIZE, strides=(SLOT_SIZE,)
        )  # each slot's seq word, one aligned 8-byte store each
        self._mask = self.capacity - 1
        self._written = int(self._write_count[0])  # producer's private copy
        self.torn = 0  # consumer: copies discarded because the host was writing that slot

    # ----------------------------------------------------------- creation
    @classmethod
    def create(cls, capacity: int = 8) -> FrameRing:
        if capacity < 2 or capacity & (capacity - 1):
            raise ValueError(f"ring capacity must be a power of two >= 2, got {capacity}")
        shm = create_segment(ring_size(capacity))
        header = np.ndarray((), dtype=HEADER, buffer=shm.buf)
        header["magic"], header["version"], header["joints"], header["capacity"] = MAGIC, VERSION, N_JOINTS, capacity
        del header
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str) -> FrameRing:
        return cls(attach_segment(name), owner=False)

    # ----------------------------------------------------------- producer
    def write(
        self,
        stamp_ns: int,
        done_ns: int,
        joints: np.ndarray,
        tracking: np.ndarray,
        hands: tuple[int, int],
    ) -> int:
        """Publish one frame; returns its frame number (1, 2, ...)."""
        n = self._written
        i = n & self._mask
        seq = int(self._seqs[i])
        self._seqs[i] = seq + 1  # odd: being written
        slot = self.slots[i]
        slot["frame"] = n + 1
        slot["stamp_ns"] = stamp_ns
        slot["done_ns"] = done_ns
        slot["tracking"] = tracking
        slot["hands"] = hands
        slot["joints"] = joints
        self._seqs[i] = seq + 2
        self._written = n + 1
        self._write_count[0] = self._written  # publish: the one store the consumer synchronises on
        return n + 1

    def set_state(self, state: HostState) -> None:
        self.header["host_state"] = int(state)

    def heartbeat(self, now_ns: int) -> None:
        self.header["heartbeat_ns"] = now_ns

    def set_error(self, message: str) -> None:
        """Replace the error text under ``error_seq`` (the MYO ring's rule: a reader never sees it torn)."""
        self._text.set(message)

    # ----------------------------------------------------------- consumer
    @property
    def write_count(self) -> int:
        return int(self._write_count[0])

    def last_error(self, attempts: int = 100) -> str | None:
        return self._text.get(attempts)

    def read_newest(self, attempts: int = 4) -> np.void | None:
        """A copy of the newest whole frame (a structured :data:`SLOT` record), or ``None`` if none was published
        (or, rarely, the host kept rewriting it for ``attempts`` tries: counted in :attr:`torn`)."""
        for _ in range(attempts):
            w = int(self._write_count[0])
            if w == 0:
                return None
            i = (w - 1) & self._mask
            before = int(self._seqs[i])
            if before % 2 == 0:
                copy = self.slots[i].copy()
                if int(self._seqs[i]) == before and int(copy["frame"]) == w:
                    return copy
            self.torn += 1
        return None

    def status(self) -> dict:
        """The host's counters and state (for reports; not for the loop)."""
        h = self.header
        out = {name: int(h[name]) for name in STAT_FIELDS}
        out.update(
            host_state=HostState(int(h["host_state"])).name.lower(),
            write_count=self.write_count,
            heartbeat_ns=int(h["heartbeat_ns"]),
            camera_fps=float(h["camera_fps"]),
            size=(int(h["width"]), int(h["height"])),
            last_error=self.last_error(),
            torn=self.torn,
        )
        return out
